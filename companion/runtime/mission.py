"""The flight sequence: preflight → arm → take off → hand over → track → land → disarm.

Pure logic (no I/O, no clock): `FlightDirector.step` is called once per control step with the
companion time ``t`` [s], the latest state estimate (None while mocap is lost) and what the
vehicle reports, and returns a `Demand`: which controller flies, on which reference, and which
one-shot `Action` (arm, offboard, disarm, autoland) the runtime should start.

Phases (`Phase`, ``Demand.phase``) and what flies:

  preflight     idle setpoints; wait for fresh mocap, a live link, the load on the ground (cable
                slack) or hanging taut; record the ground heights and the start pose.
  arming        idle setpoints streamed ≥ ``stream_before_s`` (PX4 wants ≥ 2 Hz for > 1 s
                before OFFBOARD), then ``offboard`` and ``arm`` actions.
  takeoff       vehicle-only (quad-only controller on the vehicle's own position) climbing to
                ℓ + ``takeoff_lift_m`` above the load (straight up to a point over the load, from
                wherever the vehicle stands, e.g. ``land_offset_m`` beside it); the feedforward mass ramps from m_Q to
                m_Q + m_L while the cable is taut, so the lift-off is not a thrust step.
  liftoff       vehicle-only hold until the load has been off the ground and the cable taut for
                ``liftoff_settle_s``.
  handover      both controllers run; thrust and rates blend vehicle → slung-load with a C^6
                smoothstep over ``handover_s``. The slung-load estimator Δ̄ is seeded from the
                vehicle controller's integral (the thrust deficit it learned), the load
                reference holds the load where it was.
  goto_start    slung-load; the load moves to the trajectory's start (rest to rest).
  track         slung-load on the trajectory (shifted to start now).
  goto_land     slung-load; the load moves above its take-off spot.
  lower         slung-load; the load is lowered until it rests (cable slack or on the ground).
  release       vehicle-only, blended back from slung-load, mass ramps back to m_Q; descends
                until the side-step cannot pull the cable taut (`Landing.release_height`).
  sidestep      vehicle-only; moves ``land_offset_m`` aside so it does not land on the load.
  descend       vehicle-only; descends to the ground it took off from; touchdown detected on
                mocap (height and speed) → idle thrust → ``disarm``.
  coast         (from goto_start / track / goto_land) no mocap pose at all: slung-load on the
                running reference, on the observer's model (companion.runtime.mission_outage).
  coast_load    the same with the load marker alone missing (the vehicle's pose corrects the
                model); frames back → the interrupted phase on a C^6 re-join of its reference.
  done          exit ``completed``.

Short outages (companion.runtime.mission_outage): in goto_start, track and goto_land a blackout
up to ``safety.blackout_coast_s``, or the load marker alone missing up to
``safety.occlusion_coast_s``, is flown through (``coast`` / ``coast_load``) and the reference
re-joined from the load's actual state; ``outages`` records each. Longer ones, and any outage
in another phase, take the failsafe below.

Failsafes: mocap older than ``mocap_timeout_s`` → ``mocap_lost``: level attitude at hover
thrust; back within ``land_after_s`` → ``recover`` (still level for ``recover_settle_s`` while
the estimator re-converges), then the interrupted phase resumes on its running reference —
except a move or track of the load, which ``brake``s the vehicle to a stop vehicle-only and then
lands (``lower_vehicle``, ``sidestep``, ``descend``; the observer keeps its state and learned
biases); else the ``autoland`` action (the autopilot's LAND) and ``autoland`` until disarmed. A
slack cable in a slung-load phase → ``slack_hold`` (vehicle-only hold), then land. `request_land` (Ctrl-C,
geofence, limits) starts the landing from the current state; a second request → autoland.
The vehicle leaving offboard by itself (its failsafe) → ``vehicle_failsafe``: stop commanding,
wait for it to disarm. Only `companion kill` disarms in the air (not decided here).

Exit rules (companion.runtime.exits): ground contact while the load is carried, the geofence,
``safety.max_tilt_deg`` and the load-error bound, judged each step on fresh mocap. The first
breach is the mission's ``exit`` (``crashed: ...`` / ``diverged: ...``) whatever follows: the
director lands — from a slung-load phase by the vehicle-only ``brake`` path of a mocap outage,
else as `request_land` — and how the landing went (``landed early: crashed: ...``,
``autoland: ...``) is ``ended`` and a ``mission_end`` event. With the vehicle link lost, the
vehicle's own failsafe flies it (PX4 COM_OBL_RC_ACT, ArduPilot GUID_TIMEOUT): a breach then is
recorded (``failsafe_verdict``), nothing commanded. If the vehicle's failsafe ends the mission
(``vehicle_failsafe``), the exit says that first and the breach after it: ``vehicle_failsafe:
vehicle landed and disarmed; while the vehicle's failsafe flew it: crashed: load left the
geofence ...`` (a load swinging out, or set down, under an autopilot that does not know it is
there); otherwise, the link back and offboard still on, the breach is the verdict as above.
Either way the exit never reads ``completed``.

How a step runs: the vehicle's link and mode are watched (link lost / back, ``vehicle_failsafe``);
a stale estimate in the air starts an outage (`Outages.watch`); the handlers of the phases that
run before the exit rules (vehicle_failsafe, autoland and the outage phases) fly; then, on fresh
mocap in the air, the exit rules are judged; then the other phases' handlers fly. Each phase has
one handler, looked up in a table (`FlightDirector.handlers`); a handler returns the Demand, or
None when it entered another phase whose handler then runs in the same step (arming → takeoff,
mocap_lost → recover → the resumed phase, coast → reacquire → the re-joined phase). The
handover, goto_start, track and goto_land handlers first check for a slack cable. The parts
the director owns, each with its own state: the landing phases (`Landing`,
companion.runtime.mission_landing), the outages (`Outages`, companion.runtime.mission_outage),
the exit rules (`ExitRules`, companion.runtime.exits); they share the phase and its timers
(`PhaseClock`), the references (`References`), the actions (`Actions`) and the take-off `Site`
(companion.runtime.mission_types).
"""

from __future__ import annotations

import math

from companion.control.types import VehicleModel
from companion.runtime.exits import ExitRules
from companion.runtime.mission_landing import Landing
from companion.runtime.mission_outage import Outages
from companion.runtime.mission_types import (  # noqa: F401 - re-exported for flight.py and the tools
    AIRBORNE_PHASES,
    OUTAGE_PHASES,
    SLUNG_PHASES,
    VEHICLE_PHASES,
    Action,
    Actions,
    Demand,
    Exit,
    Handler,
    MissionConfig,
    Mode,
    Phase,
    PhaseClock,
    Plan,
    References,
    SafetyConfig,
    Site,
    StepInput,
    VehicleView,
    as_xyz,
    heading_of,
)
from companion.trajectory.reference import Trajectory
from companion.trajectory.segment import Shifted
from companion.trajectory.timewarp import smoothstep

# the phases whose handlers run before the exit rules are judged (the others' run after)
BEFORE_EXIT_RULES = frozenset((Phase.VEHICLE_FAILSAFE, Phase.AUTOLAND, Phase.MOCAP_LOST, Phase.RECOVER) + OUTAGE_PHASES)
AFTER_EXIT_RULES = frozenset(Phase) - BEFORE_EXIT_RULES
# A failed OFFBOARD is asked again this many times, each after another stream_before_s of idle
# setpoints: the link's own PX4 check ("setpoints at >= 2 Hz for > 1 s") resets on a stream gap
# (a host hiccup at speed 4 is 0.5 s of flight) and refused 1 in 3 short SITL flights under load.
OFFBOARD_RETRIES = 2
# The take-off hands over once the load is this fraction of ``takeoff_lift_m`` off its ground
# (`MissionDirector._takeoff`). Not 1: the top of the climb is planned on the unstretched cable
# from the CoMs, and the load hangs lower by the cable's stretch and the attachment offset
# (1 + 1 cm in the default plant; 13-14 cm of a 15 cm lift when settled).
LIFT_FRACTION = 2.0 / 3.0


class FlightDirector:
    """See the module docstring. ``events`` collects (t, kind, text); ``exit`` is None while
    flying, else "completed", the first ``crashed: ...`` / ``diverged: ...`` ``verdict`` of the
    exit rules, or the reason the mission stopped; ``ended``: how the mission itself ended (equal
    to ``exit`` without a verdict); ``outages``: [start, end] [s] of each mocap outage
    (mission_outage); ``site``: where it took off. ``ground_z_ned`` [m] (the floor, for an
    airborne start) and ``landing_gear_m`` [m] (the vehicle's CoM above the floor when landed) are
    the runtime's to set before the first step."""

    def __init__(self, model: VehicleModel, trajectory: Trajectory, cfg: MissionConfig = MissionConfig(),
                 safety: SafetyConfig = SafetyConfig()) -> None:
        self.m, self.cfg, self.safety, self.traj = model, cfg, safety, trajectory
        self.exit: str | None = None
        self.verdict: str | None = None
        self.failsafe_verdict: str | None = None  # the first breach while the vehicle link was lost
        self.ended: str | None = None
        self.track_t0: float | None = None
        self.track_t1: float | None = None
        self.ground_z_ned = 0.0
        self.landing_gear_m = 0.05
        self.site = Site()
        self._rules = ExitRules(safety)
        self._clock = PhaseClock(on_enter=self._rules.entered)
        self._refs = References(model, cfg.taut_ramp_s, self._clock)
        self._actions = Actions()
        self._offboard_tries = 0        # OFFBOARD asked again after a failure (OFFBOARD_RETRIES)
        self._stream_from = -math.inf   # [s] the idle stream before the mode switch counts from here too
        self._landing = Landing(model, cfg, self._clock, self._refs, self._actions, self.site, self.finish)
        self._outages = Outages(model, cfg, safety, self._clock, self._refs, self._actions, self._landing)
        self._t_prev: float | None = None
        self._link_lost = False
        self._after_handover = Phase.GOTO_START
        self._handover_stalled = False  # a loop stall in the hand-over: restart it on the next step
        self.handlers: dict[Phase, Handler] = {
            Phase.PREFLIGHT: self._preflight, Phase.ARMING: self._arming, Phase.TAKEOFF: self._takeoff,
            Phase.LIFTOFF: self._liftoff, Phase.SLACK_HOLD: self._slack_hold,
            Phase.HANDOVER: self._taut_or_hold(self._handover),
            Phase.GOTO_START: self._taut_or_hold(self._goto_start), Phase.TRACK: self._taut_or_hold(self._track),
            Phase.VEHICLE_FAILSAFE: self._vehicle_failsafe, Phase.AUTOLAND: self._autoland_phase,
            Phase.DONE: lambda s: Demand(Phase.DONE, Mode.NONE),
            **self._landing.handlers(), **self._outages.handlers()}
        self.handlers[Phase.GOTO_LAND] = self._taut_or_hold(self.handlers[Phase.GOTO_LAND])
        missing = set(Phase) - set(self.handlers)
        if missing:
            raise AssertionError(f"phases without a handler: {sorted(missing)}")

    # ---- state ------------------------------------------------------------------------------
    @property
    def phase(self) -> Phase:
        return self._clock.phase

    @property
    def t_phase(self) -> float:
        """[s] when the current phase was entered."""
        return self._clock.t_phase

    @property
    def events(self) -> list[tuple[float, str, str]]:
        return self._clock.events

    @property
    def outages(self) -> list[list]:
        return self._outages.outages

    @property
    def load_plan(self) -> Plan:
        """The load's current reference and when it ends (read-only use)."""
        return self._refs.load_plan

    # ---- inputs from the runtime ------------------------------------------------------------
    def event(self, t: float, kind: str, text: str) -> None:
        self._clock.event(t, kind, text)

    def loop_stall(self, t0: float, t1: float) -> None:
        """The runtime's loop made no step from ``t0`` to ``t1`` [s] (`Outages.stall`). In the
        hand-over the blend restarts on the next step (`_handover`)."""
        self._outages.stall(t0, t1)
        if self.phase == Phase.HANDOVER:  # (a stall longer than blackout_coast_s left it: mocap_lost)
            self._handover_stalled = True

    def action_result(self, t: float, action: Action, ok: bool, message: str = "") -> None:
        """The runtime reports how a requested action ended."""
        self._actions.result(t, action, ok)
        self.event(t, f"action_{'ok' if ok else 'failed'}", f"{action}: {message}".rstrip(": "))
        if ok:
            return
        if action == Action.OFFBOARD and self.phase == Phase.ARMING and self._offboard_tries < OFFBOARD_RETRIES:
            self._offboard_tries += 1
            self._stream_from = t
            self.event(t, "offboard_retry", f"asking again after {self.cfg.stream_before_s:g} s more of idle "
                       f"setpoints ({self._offboard_tries} of {OFFBOARD_RETRIES})")
            return
        if action in (Action.OFFBOARD, Action.ARM):
            self.finish(t, f"{Exit.REFUSED}: {action}: {message}")
        elif action == Action.AUTOLAND:
            self.finish(t, f"{Exit.AUTOLAND_FAILED}: {message}")

    def request_land(self, t: float, reason: str) -> None:
        """Land from wherever we are (Ctrl-C, geofence, limits); a second request → autoland."""
        self._landing.note_request(reason)
        self.event(t, "land_request", reason)
        ph = self.phase
        if ph in (Phase.PREFLIGHT, Phase.ARMING):
            self.finish(t, f"{Exit.ABORTED}: {reason}")
        elif self._landing.requests > 1 or ph in (Phase.MOCAP_LOST, Phase.RECOVER):
            self._clock.autoland(t, reason)
        elif ph in OUTAGE_PHASES:
            self._outages.deferred_land = True
        elif ph in SLUNG_PHASES:
            self._clock.enter(t, Phase.GOTO_LAND)
        elif ph in (Phase.TAKEOFF, Phase.LIFTOFF, Phase.SLACK_HOLD):
            self._clock.enter(t, Phase.DESCEND_DIRECT)

    def finish(self, t: float, reason: str) -> None:
        """End the mission: ``exit`` = the verdict if there is one, else ``reason``."""
        if self.exit is None:
            self._outages.close(t)
            self.ended = reason
            if self.verdict is not None or self.failsafe_verdict is not None:
                self.event(t, "mission_end", reason)
            if self.verdict is not None:
                self.exit = self.verdict
            elif self.failsafe_verdict is not None and self.phase == Phase.VEHICLE_FAILSAFE:
                self.exit = f"{reason}; while the vehicle's failsafe flew it: {self.failsafe_verdict}"
            else:
                self.exit = self.failsafe_verdict if self.failsafe_verdict is not None else reason
            self.event(t, "exit", self.exit)
            self._clock.phase = Phase.DONE

    # ---- the step ---------------------------------------------------------------------------
    def step(self, t: float, est, vehicle: VehicleView, mocap_age_s: float, *, pose_age_s: float | None = None,
             load_now=None) -> Demand:
        """One control step at ``t`` [s]: ``est`` the latest estimate (from the last complete
        frame; None before one), ``mocap_age_s`` [s] the age of that frame, ``pose_age_s`` [s]
        the age of the newest vehicle pose (complete frame or vehicle-only; None = the same),
        ``load_now()`` → (p_L_ned, v_L_ned, q_ned, omega_L_ned) of the load at ``t`` (the
        observer's; None = use ``est``), asked for only at a re-join after an outage."""
        dt = 0.0 if self._t_prev is None else max(0.0, t - self._t_prev)
        self._t_prev = t
        if self.exit is not None:
            return Demand(Phase.DONE, Mode.NONE)
        fresh = est is not None and mocap_age_s <= self.safety.mocap_timeout_s
        pose_age = mocap_age_s if pose_age_s is None else min(pose_age_s, mocap_age_s)
        s = StepInput(t, est, vehicle, dt, fresh, mocap_age_s, pose_age, load_now)
        self._watch_vehicle(s)
        dem = self._outages.watch(s)
        if dem is None:
            dem = self._run(s, BEFORE_EXIT_RULES)
        if dem is None and fresh and self.phase in AIRBORNE_PHASES:
            dem = self._judge(s)
        if dem is None:
            dem = self._run(s, AFTER_EXIT_RULES)
        if dem is None:
            raise AssertionError(f"phase {self.phase}: no handler returned a Demand")
        return dem

    def _run(self, s: StepInput, stage: frozenset[Phase]) -> Demand | None:
        """The current phase's handler, and the next one's while a handler enters another phase
        of ``stage`` (returns None); None once the phase has left ``stage``."""
        while self.phase in stage:
            dem = self.handlers[self.phase](s)
            if dem is not None:
                return dem
        return None

    def _watch_vehicle(self, s: StepInput) -> None:
        """In the air: report the vehicle link lost / back (the vehicle's own failsafe acts; we keep
        streaming); the vehicle leaving offboard control by itself → vehicle_failsafe."""
        ph, t, vehicle = self.phase, s.t, s.vehicle
        if ph not in AIRBORNE_PHASES:
            return
        if vehicle.link_alive == self._link_lost:
            self._link_lost = not vehicle.link_alive
            self.event(t, "link_lost" if self._link_lost else "link_back",
                       "no vehicle heartbeat: its own failsafe is in charge" if self._link_lost else "")
        if self._actions.done >= {Action.OFFBOARD, Action.ARM}:
            if vehicle.link_alive and (not vehicle.offboard or not vehicle.armed):
                what = f"mode {vehicle.mode}" if vehicle.armed else "disarmed"
                self.event(t, "vehicle_failsafe", f"the vehicle left offboard control ({what})")
                self._clock.enter(t, Phase.VEHICLE_FAILSAFE)

    def _judge(self, s: StepInput) -> Demand | None:
        """The exit rules on a fresh estimate; on the first breach record the verdict and land:
        the autopilot's LAND for a severe one; from a slung-load phase the vehicle-only brake and
        landing (`Landing.start_brake`, the path that lands after a mocap outage); otherwise
        `request_land`. A later severe breach → autoland. With the vehicle link lost only the
        verdict is recorded. Returns the Demand to fly now when the landing starts with one
        (autoland, or the brake's controller seed), else None."""
        t, est = s.t, s.state
        found, severe = self._rules.breach(t, est, self.phase, self._refs.load_plan.traj, self.site.ground_L_z,
                                           self.site.ground_Q_z)
        if found is None or not s.vehicle.link_alive:  # link lost: the vehicle flies its own failsafe
            if found is not None and self.verdict is None and self.failsafe_verdict is None:
                self.failsafe_verdict = found
                self.event(t, found.partition(":")[0], f"{found} (vehicle link lost: its own failsafe flies it)")
            return None
        first = self.verdict is None
        if first:
            self.verdict = found
            self.event(t, found.partition(":")[0], found)
        if severe and self.phase != Phase.AUTOLAND:
            self._clock.autoland(t, found)
        elif first and self.phase in SLUNG_PHASES:
            self.event(t, "land_request", found)
            return self._landing.start_brake(t, est, why=found)
        elif first:
            self.request_land(t, found)
        if self.phase == Phase.AUTOLAND:
            return Demand(Phase.AUTOLAND, Mode.NONE, action=self._actions.request(Action.AUTOLAND))
        return None

    # ---- the phases -------------------------------------------------------------------------
    def _preflight(self, s: StepInput) -> Demand:
        """Idle; with fresh mocap and a live link: record the site (on the ground: the load closer
        than ℓ − 2 cm and below the vehicle; in the air: taut and armed) and arm; neither for 5 s
        → the mission fails."""
        if not (s.fresh and s.vehicle.link_alive):
            return Demand(Phase.PREFLIGHT, Mode.IDLE)
        t, est, site = s.t, s.state, self.site
        d = math.dist(as_xyz(est.p_L_ned), as_xyz(est.p_Q_ned))
        self._refs.yaw_ref = heading_of(est.R_ned_frd.tolist())
        site.p_L0, site.p_Q0 = as_xyz(est.p_L_ned), as_xyz(est.p_Q_ned)
        if est.taut and s.vehicle.armed:
            site.hover_start = True
            site.ground_L_z = self.ground_z_ned  # the arena floor (config), not measured
            site.ground_Q_z = self.ground_z_ned - self.landing_gear_m
            self.event(t, "preflight", "airborne start: cable taut, vehicle armed")
        elif d < self.m.cable_length - 0.02 and site.p_L0[2] > site.p_Q0[2]:
            site.ground_L_z, site.ground_Q_z = site.p_L0[2], site.p_Q0[2]
            self.event(t, "preflight", f"on the ground: load {d:.2f} m from the vehicle, cable slack")
        else:
            if self._clock.held("preflight_bad", True, t, 5.0):
                self.finish(t, f"{Exit.PREFLIGHT_FAILED}: load neither resting (cable slack) nor hanging "
                               f"taut (distance {d:.3f} m, cable {self.m.cable_length:.3f} m)")
            return Demand(Phase.PREFLIGHT, Mode.IDLE)
        self._clock.enter(t, Phase.ARMING)
        return Demand(Phase.PREFLIGHT, Mode.IDLE)

    def _arming(self, s: StepInput) -> Demand | None:
        """Idle setpoints for ``stream_before_s``, then offboard, then arm; armed → take off (climb
        to ℓ + ``takeoff_lift_m`` above the load's ground; None: its handler runs next), or for an
        airborne start liftoff (a hold where the vehicle is, the load's weight in the feedforward)."""
        t, c, refs, actions = s.t, self.cfg, self._refs, self._actions
        if t - max(self._clock.t_phase, self._stream_from) < c.stream_before_s:
            return Demand(Phase.ARMING, Mode.IDLE)
        if Action.OFFBOARD not in actions.done:
            return Demand(Phase.ARMING, Mode.IDLE, action=actions.request(Action.OFFBOARD))
        if Action.ARM not in actions.done and not s.vehicle.armed:
            return Demand(Phase.ARMING, Mode.IDLE, action=actions.request(Action.ARM))
        if actions.pending is not None:
            return Demand(Phase.ARMING, Mode.IDLE)
        actions.done.add(Action.ARM)
        if self.site.hover_start:
            self._clock.enter(t, Phase.LIFTOFF)
            refs.w_taut = 1.0
            refs.plan(refs.veh_plan, t, self.site.p_Q0, self.site.p_Q0, c.climb_speed)
        else:
            self._clock.enter(t, Phase.TAKEOFF)
            # the top of the climb is over the LOAD, not over the vehicle: a vehicle that landed
            # ``land_offset_m`` beside its load (the last mission) would otherwise lift it off
            # swinging and drag it (the soak: "the load did not lift off" at every later take-off);
            # on the straight climb the cable goes taut only near the top, nearly over the load
            p = as_xyz(s.state.p_Q_ned)
            p_L = self.site.p_L0
            top = (p_L[0], p_L[1], self.site.ground_L_z - self.m.cable_length - c.takeoff_lift_m)
            refs.plan(refs.veh_plan, t, p, top, c.climb_speed)
        return None

    def _takeoff(self, s: StepInput) -> Demand:
        """Vehicle-only climb; at its top, the load off the ground by ``LIFT_FRACTION`` of
        ``takeoff_lift_m`` and the cable taut for ``liftoff_settle_s`` → hand-over; not within
        ``phase_timeout_s`` → land, saying how high the load got.

        The hold waits for the vehicle law's integral to make up a thrust deficit (the default
        plant's 10 %). The rule was half the lift, which a vehicle 6.5 cm under its top (the
        integral saturated at the old ``quad_only.i_max``) met by noise only: the soak's "load did
        not lift off" in 51 of 587 missions, and hand-overs with the load 7 cm up."""
        t, est, c = s.t, s.state, self.cfg
        veh_end = self._refs.veh_plan.t_end
        height = self.site.ground_L_z - float(est.p_L_ned[2])
        need = LIFT_FRACTION * c.takeoff_lift_m
        if t >= veh_end and self._clock.held("lift", height >= need and est.taut, t, c.liftoff_settle_s):
            return self._start_handover(s)
        if t > veh_end + c.phase_timeout_s:
            self.request_land(t, f"take-off: the load did not lift off ({100 * height:.1f} cm above its ground, "
                                 f"{100 * need:.1f} cm needed; cable {'taut' if est.taut else 'slack'})")
        return self._refs.fly_vehicle(est, s.dt)

    def _liftoff(self, s: StepInput) -> Demand:
        """Vehicle-only hold; taut for ``liftoff_settle_s`` → hand-over."""
        if self._clock.held("lift", s.state.taut, s.t, self.cfg.liftoff_settle_s):
            return self._start_handover(s)
        return self._refs.fly_vehicle(s.state, s.dt)

    def _slack_hold(self, s: StepInput) -> Demand:
        """Vehicle-only hold after a slack cable; taut again for 0.5 s → hand over to the landing;
        slack for 3 s → land vehicle-only."""
        t, est = s.t, s.state
        if t - self._clock.t_phase > 3.0:
            self.request_land(t, "cable slack for 3 s")
            return self._refs.fly_vehicle(est, s.dt)
        if self._clock.held("retaut", est.taut, t, 0.5):
            self.event(t, "land_request", "cable slack in flight")
            self._landing.note_request("cable slack in flight")
            return self._start_handover(s, then=Phase.GOTO_LAND)
        return self._refs.fly_vehicle(est, s.dt)

    def _handover(self, s: StepInput) -> Demand:
        """Blend vehicle → slung-load over ``handover_s`` (C^6 smoothstep), the load held where it
        was; then the move to the trajectory's start (or to the landing).

        After a loop stall (`loop_stall`) the hand-over starts again from b = 0 (the vehicle-only
        law), the slung-load law re-seeded from the estimate: its timer ran on through the stall,
        and the slung-load law's first step back flies on the observer's prediction over the
        whole stall. Measured (soak, paper-lab SITL 2x, a 562 ms stall 0.78 s into the 1 s
        hand-over): the hand-over had ended meanwhile and the law alone, on a 0.6 s prediction
        (Ψ = 1.03), sent ω = (−5.0, 3.3) rad/s; the vehicle flipped (141°) and hit the ground."""
        t, est, c, refs = s.t, s.state, self.cfg, self._refs
        if self._handover_stalled:
            self._handover_stalled = False
            self.event(t, "handover_restart", f"after the loop stall, {t - self._clock.t_phase:.2f} s into the "
                                              f"{c.handover_s:g} s hand-over: from the vehicle-only law again")
            return self._start_handover(s, then=self._after_handover)
        if t - self._clock.t_phase >= c.handover_s:
            nxt = self._after_handover
            self._clock.enter(t, nxt)
            p = as_xyz(est.p_L_ned)
            if nxt == Phase.GOTO_START:
                r0 = self.traj.sample(0.0)
                refs.plan(refs.load_plan, t, p, as_xyz(r0.p_ned_derivs[0]), c.move_speed, yaw1=float(r0.yaw_derivs[0]))
            else:
                self._landing.plan_land(t, p)
            return refs.fly_slung()
        b = smoothstep(min(1.0, (t - self._clock.t_phase) / c.handover_s))
        return refs.fly_blend(est, s.dt, b)

    def _goto_start(self, s: StepInput) -> Demand:
        """Slung-load move to the trajectory's start; there → track (the trajectory shifted to now)."""
        t, refs = s.t, self._refs
        if t >= refs.load_plan.t_end:
            self._clock.enter(t, Phase.TRACK)
            self.track_t0 = t
            # the segment ended on the start heading mod 2π; continue on the trajectory's own
            refs.yaw_ref = float(self.traj.sample(0.0).yaw_derivs[0])
            refs.load_plan = Plan(Shifted(self.traj, t), t + self.traj.duration)
            self.event(t, "track_start", f"{getattr(self.traj, 'kind', '')} for {self.traj.duration:.1f} s")
        return refs.fly_slung()

    def _track(self, s: StepInput) -> Demand:
        """Slung-load on the trajectory; at its end → goto_land from where the reference ends."""
        t, refs = s.t, self._refs
        if t >= refs.load_plan.t_end:
            self.track_t1 = t
            assert refs.load_plan.traj is not None  # the trajectory, planned at the track's start
            end = refs.load_plan.traj.sample(t)
            refs.yaw_ref = float(end.yaw_derivs[0])
            self.event(t, "track_end", "")
            self._clock.enter(t, Phase.GOTO_LAND)
            self._landing.plan_land(t, as_xyz(end.p_ned_derivs[0]))
        return refs.fly_slung()

    def _vehicle_failsafe(self, s: StepInput) -> Demand:
        """The vehicle's own failsafe flies: command nothing; disarmed → the mission ends."""
        return self._landed_by_vehicle(s) or Demand(Phase.VEHICLE_FAILSAFE, Mode.NONE)

    def _autoland_phase(self, s: StepInput) -> Demand:
        """The autopilot's LAND (asked for until it is accepted); disarmed → the mission ends."""
        return self._landed_by_vehicle(s) or Demand(Phase.AUTOLAND, Mode.NONE,
                                                    action=self._actions.request(Action.AUTOLAND))

    # ---- helpers ----------------------------------------------------------------------------
    def _landed_by_vehicle(self, s: StepInput) -> Demand | None:
        if s.vehicle.link_alive and not s.vehicle.armed:
            self.finish(s.t, f"{self.phase}: vehicle landed and disarmed")
            return Demand(Phase.DONE, Mode.NONE)
        return None

    def _taut_or_hold(self, handler: Handler) -> Handler:
        """``handler`` behind the slack-cable check of a slung-load phase: slack for
        ``slack_timeout_s`` → slack_hold (a vehicle-only hold where the vehicle is)."""
        def guarded(s: StepInput) -> Demand | None:
            if s.state.taut:
                self._clock.forget("slack")
                return handler(s)
            if not self._clock.held("slack", True, s.t, self.cfg.slack_timeout_s):
                return handler(s)
            self.event(s.t, "slack_cable", f"cable slack in {self.phase}: vehicle-only hold")
            self._clock.enter(s.t, Phase.SLACK_HOLD)
            p = as_xyz(s.state.p_Q_ned)
            self._refs.plan(self._refs.veh_plan, s.t, p, p, self.cfg.climb_speed)
            return self._refs.fly_vehicle(s.state, s.dt, seed=Mode.VEHICLE)
        return guarded

    def _start_handover(self, s: StepInput, then: Phase = Phase.GOTO_START) -> Demand:
        self._after_handover = then
        self._clock.enter(s.t, Phase.HANDOVER)
        p = as_xyz(s.state.p_L_ned)
        self._refs.plan(self._refs.load_plan, s.t, p, p, self.cfg.move_speed)
        return self._refs.fly_blend(s.state, 0.0, 0.0, seed=Mode.SLUNGLOAD)
