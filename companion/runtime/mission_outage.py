"""Mocap outages in the flight director (companion.runtime.mission): the short ones flown
through (``coast``, ``coast_load``, ``reacquire`` and the re-join after them)
and the failsafe for the others (``mocap_lost``, ``recover``).

In a load move or the track (``mission_types.CARRY_PHASES``), when no complete frame has come
for ``safety.mocap_timeout_s``:

  coast        no pose of either body (a blackout). The slung-load law keeps flying the
               running reference on the observer's prediction, which coasts on the model and
               the setpoints already sent (companion.estimation.observer; the runtime advances
               it, holds the drag fit and the law's Δ̄ meanwhile).
  coast_load   the vehicle's pose still comes, the load marker does not (an occlusion): the
               same, with the observer corrected by the vehicle's pose.
  reacquire    complete frames are back: for ``mission.reacquire_s`` (and until frames have
               come over three quarters of it) the law still flies the coasted model while a
               copy of the observer re-acquires the frames (its growing-memory start), so that
               the re-join starts from a converged estimate.

Coast and coast_load switch as the vehicle's pose goes and comes; losing the frames again in
reacquire goes back to coasting (the same outage). After reacquire the interrupted phase
resumes on a ``Rejoin.from_load`` of its reference: a C^6 blend from the load's actual
position, velocity and cable direction (the acceleration a hanging load has with it) back onto
the reference, which kept running, over ``mission.rejoin_s`` — longer (up to twice that) when
the offsets would make the blend's snap and crackle large; the law then starts with no
position, velocity or cable-direction error, and the heading never left the reference. A land
request meanwhile is acted on at the re-join.

Why the cable direction is matched (SITL, circle, paper-lab; README "Mocap outages"): a 0.5 s
blackout leaves the model 1–2 cm, 1–2° and ~5 cm/s off; re-joining at the load's position and
velocity only left the cable 2–6° off q^d and the load 6–13 cm off for 2 s, as a 0.1 s gust of
0.3 N does; with the cable direction matched the law stayed within 1–2 cm of the re-join's path.
Matching the cable's rate (the jerk) as well swung the reference's acceleration 2 m/s² off the
circle's and the vehicle past 45°, so it is not matched.

Longer outages take the failsafe: a blackout older than ``safety.blackout_coast_s`` (no pose
of the vehicle for that long), or the load unseen for more than ``safety.occlusion_coast_s``,
→ ``mocap_lost`` (level attitude at hover thrust); frames back within ``safety.land_after_s``
→ ``recover`` → the vehicle-only brake and landing (`Landing.start_brake`), else the
autopilot's LAND. Outside the carried phases (take-off, hand-over, lowering, the landing) every
outage takes that path at once; ``blackout_coast_s = 0`` / ``occlusion_coast_s = 0``
switch coasting off.

``outages``: [start, end] [s, the director's clock] of every outage, coasted or not: from the
capture time of the last complete frame before it to that of the first one after (end None
while open; closed at the mission's end otherwise).

`Outages` is a part the director owns: `watch` reads each step's `StepInput` and starts an
outage; its handlers fly the outage phases. It keeps the outages, the phase an outage
interrupted (``before_lost``) and a land request deferred to the re-join (``deferred_land``); it
changes phase on the shared `PhaseClock`, re-joins on the `References`, asks for the autopilot's
LAND through `Actions` and hands the vehicle-only landing to `Landing`. Pure logic, like the
director.
"""

from __future__ import annotations

import math

from companion.control.types import VehicleModel
from companion.runtime.mission_landing import Landing
from companion.runtime.mission_types import (
    AIRBORNE_PHASES,
    CARRY_PHASES,
    OUTAGE_PHASES,
    SLUNG_PHASES,
    Action,
    Actions,
    Demand,
    Handler,
    MissionConfig,
    Mode,
    Phase,
    PhaseClock,
    Plan,
    References,
    SafetyConfig,
    StepInput,
    as_xyz,
)
from companion.trajectory.segment import Rejoin

_NOT_WATCHED = (Phase.MOCAP_LOST, Phase.RECOVER) + OUTAGE_PHASES  # the outage's own phases
_SELF_CLOSING = (Phase.COAST, Phase.COAST_LOAD, Phase.MOCAP_LOST)  # their handlers close the outage
_MOVES = (Phase.GOTO_START, Phase.TRACK, Phase.GOTO_LAND)  # resumed after mocap_lost by the vehicle-only brake


class Outages:
    """coast / coast_load / reacquire and the re-join, mocap_lost / recover (module docstring)."""

    def __init__(self, model: VehicleModel, cfg: MissionConfig, safety: SafetyConfig, clock: PhaseClock,
                 refs: References, actions: Actions, landing: Landing) -> None:
        self.m, self.cfg, self.safety = model, cfg, safety
        self.clock, self.refs, self.actions, self.landing = clock, refs, actions, landing
        self.outages: list[list] = []  # [t_start, t_end or None] [s]
        self.before_lost: Phase | None = None  # the phase the last outage interrupted
        self.deferred_land = False  # a land request during a coast, acted on at the re-join
        self._reacq_t0 = 0.0  # [s] capture time of the first frame back
        self._stall_rejoin = False  # a loop stall in a carried phase: re-join on the next fresh frame

    def handlers(self) -> dict[Phase, Handler]:
        return {Phase.COAST: self.coast, Phase.COAST_LOAD: self.coast, Phase.REACQUIRE: self.reacquire,
                Phase.MOCAP_LOST: self.mocap_lost, Phase.RECOVER: self.recover}

    def watch(self, s: StepInput) -> Demand | None:
        """A stale estimate in the air starts an outage: a coast in a carried phase (its Demand),
        else ``mocap_lost`` (None: that phase's handler runs next). Stale = on two steps >= 5 ms
        apart: a loop that was itself held up (the first frame it sees afterwards is the last one
        from before) catches up instead of failing safe."""
        ph, t = self.clock.phase, s.t
        if s.fresh and ph not in _SELF_CLOSING and self.outages and self.outages[-1][1] is None:
            # complete frames back in a phase that does not handle outages (e.g. vehicle_failsafe,
            # entered meanwhile): the outage ends here all the same
            self.clock.event(t, "mocap_back", f"after {self._outage_s(t):.2f} s (in {ph})")
            self.close(s.state.t)
        if self._stall_rejoin and s.fresh:
            self._stall_rejoin = False
            if ph in CARRY_PHASES and self.refs.load_plan.traj is not None:
                self._rejoin_from_load(s, f"{ph} after the loop stall")
        stale = ph in AIRBORNE_PHASES and ph not in _NOT_WATCHED and not s.fresh
        if stale and (s.est is None or self.clock.held("stale", True, t, 0.005)):
            pose_fresh = s.pose_age_s <= self.safety.mocap_timeout_s
            if self._can_coast(ph, pose_fresh):
                return self._start_coast(t, ph, s.est, s.mocap_age_s, pose_fresh)
            self._open(t, s.est, s.mocap_age_s)
            self.clock.event(t, "mocap_lost", f"no complete mocap frame for {s.mocap_age_s * 1e3:.0f} ms")
            self.before_lost = ph
            self.clock.enter(t, Phase.MOCAP_LOST)
        elif not stale:
            self.clock.forget("stale")
        return None

    def stall(self, t0: float, t1: float) -> None:
        """The runtime's own loop was held up from ``t0`` to ``t1`` [s] (its process stopped or
        starved of CPU): no setpoint went out meanwhile and the vehicle held the last one, open
        loop. Recorded as an outage [t0, t1] (inside an open one it is part of that one), so that
        the flight's figures leave its transient out as they do an outage's. In a carried phase
        the reference then re-joins from the load's state on the next fresh frame, as after a
        coast (`_rejoin_from_load`; the runtime holds the law's Δ̄ and the drag fit over
        ``rejoin_s`` as it does then): measured (paper-lab in-process, the setpoint held 0.3 s
        at 6 times of the circle), the load's RMS error 2–8 s after the stall was 1.1–10.2 cm
        without the re-join and the hold, 0.8–2.3 cm with them (0.45–0.52 cm undisturbed). In the
        hand-over the director restarts the blend from the vehicle-only law (`FlightDirector._handover`).
        Held longer than ``safety.blackout_coast_s`` (what a coast may last) in the air →
        ``mocap_lost``, the failsafe path (level, recover, the vehicle-only brake and landing),
        not the law from wherever the vehicle went meanwhile."""
        ph, held = self.clock.phase, t1 - t0
        if ph not in AIRBORNE_PHASES:
            return
        self.clock.event(t1, "loop_stall", f"no control step for {held * 1e3:.0f} ms: the vehicle held the last setpoint")
        if self.outages and self.outages[-1][1] is None:
            return
        self.outages.append([float(t0), float(t1)])
        self._stall_rejoin = ph in CARRY_PHASES
        if held > self.safety.blackout_coast_s and ph not in _NOT_WATCHED:
            self._stall_rejoin = False
            self.outages[-1][1] = None  # closed by mocap_lost when frames are (or are seen to be) back
            self.clock.event(t1, "mocap_lost", f"control loop held up for {held:.2f} s > safety.blackout_coast_s "
                                               f"{self.safety.blackout_coast_s:g} s")
            self.before_lost = ph
            self.clock.enter(t1, Phase.MOCAP_LOST)

    def close(self, t_end: float) -> None:
        """Close the open outage (if any) at ``t_end`` [s]."""
        if self.outages and self.outages[-1][1] is None:
            self.outages[-1][1] = float(t_end)

    # ---- the phases -------------------------------------------------------------------------
    def coast(self, s: StepInput) -> Demand | None:
        """coast / coast_load: the slung-load law on the running reference (on the observer's
        model); frames back → reacquire (whose handler runs next)."""
        if s.fresh:
            self.clock.event(s.t, "mocap_back", f"after {self._outage_s(s.t):.2f} s")
            self.close(s.state.t)
            self.clock.enter(s.t, Phase.REACQUIRE)
            self._reacq_t0 = float(s.state.t)
            return None
        return self._coasting(s)

    def reacquire(self, s: StepInput) -> Demand | None:
        """Still the coasted law while the observer re-acquires; the re-join once frames have come
        over most of ``reacquire_s`` (one frame and then none is not a re-acquired estimate: that
        goes back to coasting at ``mocap_timeout_s``). None once re-joined."""
        if s.fresh:
            T = self.cfg.reacquire_s
            if s.t - self.clock.t_phase >= T and s.state.t - self._reacq_t0 >= 0.75 * T:
                self._rejoin(s)
                return None
            return self._coast_demand()
        self.outages[-1][1] = None  # lost again before the re-join: the same outage goes on
        return self._coasting(s)

    def mocap_lost(self, s: StepInput) -> Demand | None:
        """Level at hover thrust; frames back → recover (None: its handler runs next); none for
        ``land_after_s`` → the autopilot's LAND."""
        t = s.t
        if s.fresh:
            self.clock.event(t, "mocap_back", f"after {self._outage_s(t):.2f} s")
            self.close(s.state.t)
            self.clock.enter(t, Phase.RECOVER)
            return None
        if t - self.clock.t_phase >= self.safety.land_after_s:
            self.clock.autoland(t, f"mocap lost for {t - self.clock.t_phase:.2f} s")
            return Demand(Phase.AUTOLAND, Mode.NONE, action=self.actions.request(Action.AUTOLAND))
        return self.level(Phase.MOCAP_LOST)

    def recover(self, s: StepInput) -> Demand | None:
        """Still level while the estimator re-converges on the new frames, then resume the phase
        we were in (its reference kept running: a track resumes where it is now): a move or the
        track by the vehicle-only brake and landing, a slack cable by slack_hold; None when the
        resumed phase's handler is to run."""
        t = s.t
        if not s.fresh:
            self.clock.enter(t, Phase.MOCAP_LOST)
            return self.level(Phase.MOCAP_LOST)
        est = s.state
        if t - self.clock.t_phase < self.cfg.recover_settle_s:
            return self.level(Phase.RECOVER)
        back = self.before_lost
        assert back is not None  # mocap_lost is entered from a phase, or from a coast that recorded it
        self.clock.event(t, "resume", str(back))
        self.clock.enter(t, back)
        if back not in SLUNG_PHASES:
            return None
        refs = self.refs
        if not est.taut:
            self.clock.enter(t, Phase.SLACK_HOLD)
            p = as_xyz(est.p_Q_ned)
            refs.plan(refs.veh_plan, t, p, p, self.cfg.climb_speed)
            return refs.fly_vehicle(est, s.dt, seed=Mode.VEHICLE)
        if back in _MOVES:
            return self.landing.start_brake(t, est)
        return refs.fly_slung()  # the observer kept running (and its learned biases)

    def level(self, phase: Phase) -> Demand:
        """Level at hover thrust (the total mass if the load was carried, else the ramped one); the
        heading follows the interrupted reference (so that a tangent-heading trajectory has no yaw
        error to recover from afterwards)."""
        slung = self.before_lost in SLUNG_PHASES
        mass = self.m.m_T if slung else self.m.m_Q + self.refs.w_taut * self.m.m_L
        return Demand(phase, Mode.LEVEL, ref_load=self.refs.load_plan.traj if slung else None, mass_ff=mass)

    # ---- helpers ----------------------------------------------------------------------------
    def _open(self, t: float, est, mocap_age_s: float) -> None:
        """Record the start of an outage (the last complete frame's capture time)."""
        if self.outages and self.outages[-1][1] is None:
            return
        t0 = float(est.t) if est is not None else t - mocap_age_s
        self.outages.append([t0, None])

    def _outage_s(self, t: float) -> float:
        """[s] since the open outage started (0 if none is open)."""
        return t - self.outages[-1][0] if self.outages and self.outages[-1][1] is None else 0.0

    def _can_coast(self, ph: Phase, pose_fresh: bool) -> bool:
        s = self.safety
        return ph in CARRY_PHASES and (s.occlusion_coast_s > 0.0 if pose_fresh else s.blackout_coast_s > 0.0)

    def _start_coast(self, t: float, ph: Phase, est, mocap_age_s: float, pose_fresh: bool) -> Demand:
        self.before_lost = ph
        self.deferred_land = False
        self._open(t, est, mocap_age_s)
        self._enter_coast(t, pose_fresh, mocap_age_s)
        return self._coast_demand()

    def _enter_coast(self, t: float, pose_fresh: bool, age_s: float) -> None:
        if pose_fresh:
            self.clock.event(t, "coast_load", f"load marker not seen for {age_s * 1e3:.0f} ms: flying on the model, "
                                              "corrected by the vehicle's pose")
            self.clock.enter(t, Phase.COAST_LOAD)
        else:
            self.clock.event(t, "coast", f"no mocap pose for {age_s * 1e3:.0f} ms: flying on the model")
            self.clock.enter(t, Phase.COAST)

    def _coast_demand(self) -> Demand:
        return Demand(self.clock.phase, Mode.SLUNGLOAD, ref_load=self.refs.load_plan.traj, mass_ff=self.m.m_T)

    def _coasting(self, s: StepInput) -> Demand:
        """No complete frame: beyond the coast's limits → mocap_lost; else coast (no vehicle pose)
        or coast_load (the vehicle's pose fresh), switching as the vehicle's pose goes and comes."""
        sf, t = self.safety, s.t
        pose_age_s, mocap_age_s = s.pose_age_s, s.mocap_age_s
        pose_fresh = pose_age_s <= sf.mocap_timeout_s
        what = None
        if not pose_fresh and pose_age_s > sf.blackout_coast_s:
            what = f"no mocap pose for {pose_age_s:.2f} s > safety.blackout_coast_s {sf.blackout_coast_s:g} s"
        elif mocap_age_s > max(sf.occlusion_coast_s, sf.blackout_coast_s) or (pose_fresh and sf.occlusion_coast_s <= 0.0):
            what = f"load marker not seen for {mocap_age_s:.2f} s > safety.occlusion_coast_s {sf.occlusion_coast_s:g} s"
        if what is None:
            self.clock.forget("coast_limit")
        elif not self.clock.held("coast_limit", True, t, 0.005):
            # beyond the limit on two steps >= 5 ms apart, as `watch` starts an outage: a loop
            # that was itself held up (its first step back still has the frame from before) sees
            # the frames that came meanwhile on its next step (measured: a 0.3 s loop stall at the
            # end of a 2 s occlusion took mocap_lost at 2.18 s with frames back at 2.0 s)
            what = None
        if what is not None:
            self.clock.event(t, "mocap_lost", what)
            self.clock.enter(t, Phase.MOCAP_LOST)
            return self.level(Phase.MOCAP_LOST)
        ph = self.clock.phase
        if ph == Phase.REACQUIRE or pose_fresh != (ph == Phase.COAST_LOAD):
            self._enter_coast(t, pose_fresh, pose_age_s if not pose_fresh else mocap_age_s)
        return self._coast_demand()

    def _rejoin(self, s: StepInput) -> None:
        """Frames are back and re-acquired: resume the interrupted phase on a C^6 blend from the
        load's state (`Rejoin.from_load`: its position and velocity and the cable's direction;
        the observer's state if ``load_now`` gives one, else the estimate)."""
        t, back = s.t, self.before_lost
        assert back is not None  # a coast starts in a carried phase, on its reference
        self._rejoin_from_load(s, str(back))
        self.clock.enter(t, back)
        if self.deferred_land:
            self.deferred_land = False
            self.clock.enter(t, Phase.GOTO_LAND)


    def _rejoin_from_load(self, s: StepInput, what: str) -> None:
        """The load's reference ← `Rejoin.from_load` of it from the load's state now (the
        observer's if ``load_now`` gives one, else the estimate), with a ``rejoin`` event."""
        t, est, refs = s.t, s.state, self.refs
        base = refs.load_plan.traj
        assert base is not None  # only called in a carried phase, on its reference
        state = s.load_now() if s.load_now is not None else None
        if state is None:
            state = (est.p_L_ned, est.v_L_ned, est.q_ned, est.omega_L_ned)
        p, v, q, w = (as_xyz(x) for x in state)
        rj = Rejoin.from_load(base, t, p, v, q, w, self.cfg.rejoin_s, g=self.m.g)
        refs.load_plan = Plan(rj, refs.load_plan.t_end)
        off, voff, aoff = (math.hypot(*rj.e[k]) for k in range(3))
        self.clock.event(t, "rejoin", f"{what}: load {off * 100:.1f} cm, {voff * 100:.0f} cm/s, {aoff:.2f} m/s2 off "
                                      f"the reference; C6 blend back onto it over {rj.T:.2f} s")


__all__ = ["Outages", "OUTAGE_PHASES"]
