"""Mocap outages in the flight director (companion.runtime.mission): the short ones flown
through (issue #9 item 4: ``coast``, ``coast_load``, ``reacquire`` and the re-join after them)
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

Measured (SITL, circle, paper-lab; README "Mocap outages"): a 0.5 s blackout leaves the model
1–2 cm, 1–2° and ~5 cm/s off; re-joining the reference at the load's position and velocity only
left the cable 2–6° off q^d and the load 6–13 cm off for 2 s, as a 0.1 s gust of 0.3 N does;
with the cable direction matched the law stayed within 1–2 cm of the re-join's path.
Matching the cable's rate (the jerk) as well once swung the reference's acceleration 2 m/s² off
the circle's and the vehicle past 45° (speed 3, a flight already swinging at the outage).

Longer outages take the failsafe: a blackout older than ``safety.blackout_coast_s`` (no pose
of the vehicle for that long), or the load unseen for more than ``safety.occlusion_coast_s``,
→ ``mocap_lost`` (level attitude at hover thrust); frames back within ``safety.land_after_s``
→ ``recover`` → the vehicle-only brake and landing (`LandingPhases._start_brake`), else the
autopilot's LAND. Outside the carried phases (take-off, hand-over, lowering, the landing) every
outage takes that path at once, as before; ``blackout_coast_s = 0`` / ``occlusion_coast_s = 0``
switch coasting off.

``outages``: [start, end] [s, the director's clock] of every outage, coasted or not: from the
capture time of the last complete frame before it to that of the first one after (end None
while open; closed at the mission's end otherwise). A mixin of `FlightDirector`; pure logic,
like the director.
"""

from __future__ import annotations

import math

from companion.runtime.mission_types import (AIRBORNE_PHASES, CARRY_PHASES, OUTAGE_PHASES, SLUNG_PHASES, Demand, Plan,
                                             as_xyz)
from companion.trajectory.segment import Rejoin


class OutagePhases:
    """coast / coast_load and the re-join (module docstring)."""

    def _outage_step(self, t: float, ph: str, est, fresh: bool, mocap_age_s: float, pose_age_s: float | None,
                     load_now, dt: float) -> tuple[Demand | None, str]:
        """The director's step for mocap outages: a stale estimate in the air starts one (a coast
        in a carried phase, else ``mocap_lost``); the coasts, ``mocap_lost`` and ``recover`` run
        here. Returns (the Demand to fly, or None to go on with the phase's own step; the phase)."""
        c, s = self.cfg, self.safety
        # a short outage in a carried phase is flown through (coast / coast_load), any other →
        # mocap_lost
        pose_age = mocap_age_s if pose_age_s is None else min(pose_age_s, mocap_age_s)
        stale = ph in AIRBORNE_PHASES and ph not in ("mocap_lost", "recover") + OUTAGE_PHASES and not fresh
        # lost = stale on two steps >= 5 ms apart: a loop that was itself held up (the first
        # frame it sees afterwards is the last one from before) catches up instead of failing safe
        if stale and (est is None or self._held("stale", True, t, 0.005)):
            pose_fresh = pose_age <= s.mocap_timeout_s
            if self._can_coast(ph, pose_fresh):
                return self._start_coast(t, ph, est, mocap_age_s, pose_fresh), self.phase
            self._outage_open(t, est, mocap_age_s)
            self.event(t, "mocap_lost", f"no complete mocap frame for {mocap_age_s * 1e3:.0f} ms")
            self._before_lost = ph
            self._enter(t, "mocap_lost")
            ph = "mocap_lost"
        elif not stale:
            self._since.pop("stale", None)
        if ph in OUTAGE_PHASES:
            dem = self._coast_step(t, est, fresh, mocap_age_s, pose_age, load_now)
            if dem is not None:
                return dem, self.phase
            ph = self.phase  # resumed on the re-join: that phase's step below
        if ph == "mocap_lost":
            if fresh:
                self.event(t, "mocap_back", f"after {self._outage_s(t):.2f} s")
                self._outage_close(est.t)
                self._enter(t, "recover")
                ph = "recover"
            elif t - self.t_phase >= s.land_after_s:
                self._autoland(t, f"mocap lost for {t - self.t_phase:.2f} s")
                return Demand("autoland", "none", action=self._action("autoland")), self.phase
            else:
                return self._level(ph), self.phase
        if ph == "recover":
            # still level while the estimator re-converges on the new frames, then resume the
            # phase we were in (its reference kept running: a track resumes where it is now)
            if not fresh:
                self._enter(t, "mocap_lost")
                return self._level("mocap_lost"), self.phase
            if t - self.t_phase < c.recover_settle_s:
                return self._level(ph), self.phase
            back = self._before_lost
            self.event(t, "resume", back)
            self._enter(t, back)
            if back in SLUNG_PHASES:
                if not est.taut:
                    self._enter(t, "slack_hold")
                    p = as_xyz(est.p_Q_ned)
                    self._plan(self._veh_plan, t, p, p, c.climb_speed)
                    return self._vehicle(t, est, dt, seed="vehicle"), self.phase
                if back in ("goto_start", "track", "goto_land"):
                    return self._start_brake(t, est), self.phase
                return self._slung(t), self.phase  # the observer kept running (and its learned biases)
            ph = back
        return None, ph

    def _outage_open(self, t: float, est, mocap_age_s: float) -> None:
        """Record the start of an outage (the last complete frame's capture time)."""
        if self.outages and self.outages[-1][1] is None:
            return
        t0 = float(est.t) if est is not None else t - mocap_age_s
        self.outages.append([t0, None])

    def _outage_close(self, t_end: float) -> None:
        if self.outages and self.outages[-1][1] is None:
            self.outages[-1][1] = float(t_end)

    def _outage_s(self, t: float) -> float:
        """[s] since the open outage started (0 if none is open)."""
        return t - self.outages[-1][0] if self.outages and self.outages[-1][1] is None else 0.0

    def _can_coast(self, ph: str, pose_fresh: bool) -> bool:
        s = self.safety
        return ph in CARRY_PHASES and (s.occlusion_coast_s > 0.0 if pose_fresh else s.blackout_coast_s > 0.0)

    def _start_coast(self, t: float, ph: str, est, mocap_age_s: float, pose_fresh: bool) -> Demand:
        self._before_lost = ph
        self._deferred_land = False
        self._outage_open(t, est, mocap_age_s)
        self._enter_coast(t, pose_fresh, mocap_age_s)
        return self._coast_demand()

    def _enter_coast(self, t: float, pose_fresh: bool, mocap_age_s: float) -> None:
        if pose_fresh:
            self.event(t, "coast_load", f"load marker not seen for {mocap_age_s * 1e3:.0f} ms: flying on the model, "
                                        "corrected by the vehicle's pose")
            self._enter(t, "coast_load")
        else:
            self.event(t, "coast", f"no mocap pose for {mocap_age_s * 1e3:.0f} ms: flying on the model")
            self._enter(t, "coast")

    def _coast_demand(self) -> Demand:
        return Demand(self.phase, "slungload", ref_load=self._load_plan.traj, mass_ff=self.m.m_T)

    def _coast_step(self, t: float, est, fresh: bool, mocap_age_s: float, pose_age_s: float,
                    load_now) -> Demand | None:
        """One step in coast / coast_load / reacquire: a Demand, or None once the interrupted
        phase has resumed (the caller then runs that phase's step)."""
        s = self.safety
        if fresh:
            T = self.cfg.reacquire_s
            if self.phase != "reacquire":
                self.event(t, "mocap_back", f"after {self._outage_s(t):.2f} s")
                self._outage_close(est.t)
                self._enter(t, "reacquire")
                self._reacq_t0 = float(est.t)
            # re-join once frames have come over most of the window (one frame and then none is
            # not a re-acquired estimate: that goes back to coasting at mocap_timeout_s)
            if t - self.t_phase >= T and est.t - self._reacq_t0 >= 0.75 * T:
                self._rejoin(t, est, load_now)
                return None
            return self._coast_demand()
        if self.phase == "reacquire":  # lost again before the re-join: the same outage goes on
            self.outages[-1][1] = None
        pose_fresh = pose_age_s <= s.mocap_timeout_s
        what = None
        if not pose_fresh and pose_age_s > s.blackout_coast_s:
            what = f"no mocap pose for {pose_age_s:.2f} s > safety.blackout_coast_s {s.blackout_coast_s:g} s"
        elif mocap_age_s > max(s.occlusion_coast_s, s.blackout_coast_s) or (pose_fresh and s.occlusion_coast_s <= 0.0):
            what = f"load marker not seen for {mocap_age_s:.2f} s > safety.occlusion_coast_s {s.occlusion_coast_s:g} s"
        if what is not None:
            self.event(t, "mocap_lost", what)
            self._enter(t, "mocap_lost")
            return self._level("mocap_lost")
        if self.phase == "reacquire" or pose_fresh != (self.phase == "coast_load"):
            self._enter_coast(t, pose_fresh, pose_age_s if not pose_fresh else mocap_age_s)
        return self._coast_demand()

    def _rejoin(self, t: float, est, load_now) -> None:
        """Frames are back and re-acquired: resume the interrupted phase on a C^6 blend from the
        load's state (`Rejoin.from_load`: position, velocity and the cable's direction and rate)."""
        back = self._before_lost
        state = load_now() if load_now is not None else None
        if state is None:
            state = (est.p_L_ned, est.v_L_ned, est.q_ned, est.omega_L_ned)
        p, v, q, w = (as_xyz(x) for x in state)
        base = self._load_plan.traj
        rj = Rejoin.from_load(base, t, p, v, q, w, self.cfg.rejoin_s, g=self.m.g)
        self._load_plan = Plan(rj, self._load_plan.t_end)
        off, voff, aoff = (math.hypot(*rj.e[k]) for k in range(3))
        self.event(t, "rejoin", f"{back}: load {off * 100:.1f} cm, {voff * 100:.0f} cm/s, {aoff:.2f} m/s2 off "
                                f"the reference; C6 blend back onto it over {rj.T:.2f} s")
        self._enter(t, back)
        if self._deferred_land:
            self._deferred_land = False
            self._enter(t, "goto_land")


__all__ = ["OutagePhases", "OUTAGE_PHASES"]
