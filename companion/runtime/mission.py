"""The flight sequence: preflight → arm → take off → hand over → track → land → disarm.

Pure logic (no I/O, no clock): `FlightDirector.step(t, est, vehicle)` is called once per control
step with the companion time ``t`` [s], the latest state estimate (None while mocap is lost)
and what the vehicle reports, and returns a `Demand`: which controller flies, on which
reference, and which one-shot action (arm, offboard, disarm, autoland) the runtime should start.

Phases (``Demand.phase``) and what flies:

  preflight     idle setpoints; wait for fresh mocap, a live link, the load on the ground (cable
                slack) or hanging taut; record the ground heights and the start pose.
  arming        idle setpoints streamed ≥ ``stream_before_s`` (PX4 wants ≥ 2 Hz for > 1 s
                before OFFBOARD), then ``offboard`` and ``arm`` actions.
  takeoff       vehicle-only (quad-only controller on the vehicle's own position) climbing to
                ℓ + ``takeoff_lift_m`` above the load; the feedforward mass ramps from m_Q to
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
                until the side-step cannot pull the cable taut (`_release_height`).
  sidestep      vehicle-only; moves ``land_offset_m`` aside so it does not land on the load.
  descend       vehicle-only; descends to the ground it took off from; touchdown detected on
                mocap (height and speed) → idle thrust → ``disarm``.
  coast         (from goto_start / track / goto_land) no mocap pose at all: slung-load on the
                running reference, on the observer's model (companion.runtime.mission_outage).
  coast_load    the same with the load marker alone missing (the vehicle's pose corrects the
                model); frames back → the interrupted phase on a C^6 re-join of its reference.
  done          exit ``completed``.

Short outages (issue #9 item 4, companion.runtime.mission_outage): in goto_start, track and
goto_land a blackout up to ``safety.blackout_coast_s``, or the load marker alone missing up to
``safety.occlusion_coast_s``, is flown through (``coast`` / ``coast_load``) and the reference
re-joined from the load's actual state; ``outages`` records each. Longer ones, and any outage
in another phase, take the failsafe below.

Failsafes (DESIGN/issue #4): mocap older than ``mocap_timeout_s`` → ``mocap_lost``: level
attitude at hover thrust; back within ``land_after_s`` → ``recover`` (still level for
``recover_settle_s`` while the estimator re-converges), then the interrupted phase resumes on its
running reference — except a move or track of the load, which ``brake``s to a stop from the
load's current motion and then lands (the observer keeps its state and learned biases);
else the ``autoland`` action (the autopilot's LAND) and ``autoland`` until disarmed. A slack cable in a
slung-load phase → ``slack_hold`` (vehicle-only hold), then land. `request_land` (Ctrl-C,
geofence, limits) starts the landing from the current state; a second request → autoland.
The vehicle leaving offboard by itself (its failsafe) → ``vehicle_failsafe``: stop commanding,
wait for it to disarm. Only `companion kill` disarms in the air (not decided here).
The landing phases' bodies are in companion.runtime.mission_landing.

Exit rules (companion.runtime.exits): ground contact while the load is carried, the geofence,
``safety.max_tilt_deg`` and the load-error bound, judged each step on fresh mocap. The first
breach is the mission's ``exit`` (``crashed: ...`` / ``diverged: ...``) whatever follows: the
director lands — from a slung-load phase by the vehicle-only ``brake`` path of a mocap outage,
else as `request_land` — and how the landing went (``landed early: crashed: ...``,
``autoland: ...``) is ``ended`` and a ``mission_end`` event. With the vehicle link lost the
verdict is recorded, nothing commanded.
"""

from __future__ import annotations

import math

from companion.control.types import VehicleModel
from companion.runtime.exits import ExitJudging, LoadErrorWatch
from companion.runtime.mission_landing import LandingPhases
from companion.runtime.mission_outage import OutagePhases
from companion.runtime.mission_types import (AIRBORNE_PHASES, OUTAGE_PHASES, SLUNG_PHASES, VEHICLE_PHASES,  # noqa: F401
                                             Demand, MissionConfig, Plan, SafetyConfig, VehicleView, as_xyz,
                                             heading_of)
from companion.trajectory.reference import Trajectory
from companion.trajectory.segment import Shifted, make_segment, segment_duration, wrap_toward
from companion.trajectory.timewarp import smoothstep


class FlightDirector(LandingPhases, OutagePhases, ExitJudging):
    """See the module docstring (the landing phases: companion.runtime.mission_landing; short
    outages: companion.runtime.mission_outage). ``events`` collects (t, kind, text); ``exit`` is
    None while flying, else "completed", the first ``crashed: ...`` / ``diverged: ...``
    ``verdict`` of the exit rules, or the reason the mission stopped; ``ended``: how the
    mission itself ended (equal to ``exit`` without a verdict); ``outages``: [start, end] [s] of
    each mocap outage (mission_outage)."""

    def __init__(self, model: VehicleModel, trajectory: Trajectory, cfg: MissionConfig = MissionConfig(),
                 safety: SafetyConfig = SafetyConfig()) -> None:
        self.m, self.cfg, self.safety, self.traj = model, cfg, safety, trajectory
        self.phase = "preflight"
        self.t_phase = 0.0
        self.events: list[tuple[float, str, str]] = []
        self.exit: str | None = None
        self.verdict: str | None = None
        self.ended: str | None = None
        self._carried = False  # the load has been carried to the trajectory and not yet lowered
        self._err_watch = LoadErrorWatch()
        self.track_t0: float | None = None
        self.track_t1: float | None = None
        self._load_plan = Plan()
        self._veh_plan = Plan()
        self._pending: str | None = None  # action requested, result not yet in
        self._done_actions: set[str] = set()
        self._w_taut = 0.0
        self._t_prev: float | None = None
        self._since: dict[str, float] = {}
        self._land_requests = 0
        self._land_reasons: list[str] = []
        self._retry_at = 0.0
        self._link_lost = False
        self._before_lost = ""
        self._yaw0 = 0.0
        self._yaw_ref = 0.0  # heading [rad] at the end of the last planned reference
        self.ground_L_z = self.ground_Q_z = 0.0
        self.p_L0 = self.p_Q0 = (0.0, 0.0, 0.0)
        self.hover_start = False
        self.mocap_lost_t: float | None = None
        self.outages: list[list] = []  # [t_start, t_end or None] [s]
        self._deferred_land = False  # a land request during a coast, acted on at the re-join
        self.ground_z_ned = 0.0  # [m] floor height for an airborne start (else measured)
        self.landing_gear_m = 0.05  # [m] vehicle CoM above the floor when landed

    # ---- inputs from the runtime ------------------------------------------------------------
    def event(self, t: float, kind: str, text: str) -> None:
        self.events.append((t, kind, text))

    def action_result(self, t: float, action: str, ok: bool, message: str = "") -> None:
        """The runtime reports how a requested action ended."""
        self._pending = None
        self.event(t, f"action_{'ok' if ok else 'failed'}", f"{action}: {message}".rstrip(": "))
        if ok:
            self._done_actions.add(action)
        elif action in ("offboard", "arm"):
            self.finish(t, f"refused: {action}: {message}")
        elif action == "autoland":
            self.finish(t, f"autoland failed: {message}")
        elif action == "disarm":
            self._retry_at = t + 1.0  # the autopilot's land detector may need a moment

    def request_land(self, t: float, reason: str) -> None:
        """Land from wherever we are (Ctrl-C, geofence, limits); a second request → autoland."""
        self._land_requests += 1
        self._land_reasons.append(reason)
        self.event(t, "land_request", reason)
        if self.phase in ("preflight", "arming"):
            self.finish(t, f"aborted before take-off: {reason}")
        elif self._land_requests > 1 or self.phase in ("mocap_lost", "recover"):
            self._autoland(t, reason)
        elif self.phase in OUTAGE_PHASES:
            self._deferred_land = True
        elif self.phase in SLUNG_PHASES:
            self._enter(t, "goto_land")
        elif self.phase in ("takeoff", "liftoff", "slack_hold"):
            self._enter(t, "descend_direct")

    # ---- helpers ----------------------------------------------------------------------------
    def finish(self, t: float, reason: str) -> None:
        """End the mission: ``exit`` = the verdict if there is one, else ``reason``."""
        if self.exit is None:
            self._outage_close(t)
            self.ended = reason
            if self.verdict is not None:
                self.event(t, "mission_end", reason)
            self.exit = self.verdict if self.verdict is not None else reason
            self.event(t, "exit", self.exit)
            self.phase = "done"

    def _autoland(self, t: float, reason: str) -> None:
        if self.phase != "autoland":
            self.event(t, "autoland", reason)
            self._enter(t, "autoland")

    def _enter(self, t: float, phase: str) -> None:
        self.event(t, "phase", f"{self.phase} -> {phase}")
        self.phase, self.t_phase = phase, t
        self._since.clear()
        self._carry_update(phase)

    def _held(self, key: str, cond: bool, t: float, dur: float) -> bool:
        """True once ``cond`` has held continuously for ``dur`` [s]."""
        if not cond:
            self._since.pop(key, None)
            return False
        t0 = self._since.setdefault(key, t)
        return t - t0 >= dur

    def _plan(self, plan: _Plan, t: float, p0, p1, speed: float, yaw1: float | None = None) -> None:
        """A rest-to-rest segment p0 → p1 from now; the heading continues from the last reference
        (``_yaw_ref``), turning the short way to ``yaw1`` if given (never a heading step)."""
        y0 = self._yaw_ref
        y1 = y0 if yaw1 is None else wrap_toward(y0, yaw1)
        d = segment_duration(p0, p1, speed)
        if y1 != y0:
            d = max(d, abs(y1 - y0) / 0.8)  # turn at <= 0.8 rad/s mean
        plan.traj, plan.t_end = Shifted(make_segment(p0, p1, d, y0, y1), t), t + d
        self._yaw_ref = y1

    def _mass(self, est, dt: float) -> float:
        """Feedforward mass: m_Q + w m_L, w ramping to 1 while the cable is taut — except once
        the load has been put down (release and after), when it ramps to 0 whatever the cable
        says (the vehicle holding the cable taut must not lift the load again)."""
        put_down = self.phase in ("release", "sidestep", "descend", "descend_direct", "touchdown")
        target = 1.0 if (est is not None and est.taut and not put_down) else 0.0
        r = dt / self.cfg.taut_ramp_s
        self._w_taut = min(target, self._w_taut + r) if target > self._w_taut else max(target, self._w_taut - r)
        return self.m.m_Q + self._w_taut * self.m.m_L

    def _action(self, name: str) -> str | None:
        if self._pending is None and name not in self._done_actions:
            self._pending = name
            return name
        return None

    # ---- the step ---------------------------------------------------------------------------
    def step(self, t: float, est, vehicle: VehicleView, mocap_age_s: float, *, pose_age_s: float | None = None,
             load_now=None) -> Demand:
        """One control step at ``t`` [s]: ``est`` the latest estimate (from the last complete
        frame; None before one), ``mocap_age_s`` [s] the age of that frame, ``pose_age_s`` [s]
        the age of the newest vehicle pose (complete frame or vehicle-only; None = the same),
        ``load_now()`` → (p_L_ned, v_L_ned) of the load at ``t`` (the observer's; None = use
        ``est``), asked for only at a re-join after an outage."""
        dt = 0.0 if self._t_prev is None else max(0.0, t - self._t_prev)
        self._t_prev = t
        c, s = self.cfg, self.safety
        ph = self.phase
        if self.exit is not None:
            return Demand("done", "none")
        fresh = est is not None and mocap_age_s <= s.mocap_timeout_s

        # link lost / back: report it (the vehicle's own failsafe acts; we keep streaming)
        if ph in AIRBORNE_PHASES and vehicle.link_alive == self._link_lost:
            self._link_lost = not vehicle.link_alive
            self.event(t, "link_lost" if self._link_lost else "link_back",
                       "no vehicle heartbeat: its own failsafe is in charge" if self._link_lost else "")
        # vehicle took over (its own failsafe) while we were flying it
        if ph in AIRBORNE_PHASES and self._done_actions >= {"offboard", "arm"}:
            if vehicle.link_alive and (not vehicle.offboard or not vehicle.armed):
                what = f"mode {vehicle.mode}" if vehicle.armed else "disarmed"
                self.event(t, "vehicle_failsafe", f"the vehicle left offboard control ({what})")
                self._enter(t, "vehicle_failsafe")
                ph = self.phase
        if ph == "vehicle_failsafe" or ph == "autoland":
            if vehicle.link_alive and not vehicle.armed:
                self.finish(t, f"{ph}: vehicle landed and disarmed")
                return Demand("done", "none")
            if ph == "autoland":
                return Demand(ph, "none", action=self._action("autoland"))
            return Demand(ph, "none")

        # mocap lost while airborne (companion.runtime.mission_outage)
        dem, ph = self._outage_step(t, ph, est, fresh, mocap_age_s, pose_age_s, load_now, dt)
        if dem is not None:
            return dem

        if fresh and ph in AIRBORNE_PHASES:
            dem = self._judge(t, est, vehicle)
            if dem is not None:
                return dem
            ph = self.phase

        if ph == "preflight":
            if fresh and vehicle.link_alive:
                d = math.dist(as_xyz(est.p_L_ned), as_xyz(est.p_Q_ned))
                R = est.R_ned_frd.tolist()
                self._yaw0 = self._yaw_ref = heading_of(R)
                self.p_L0, self.p_Q0 = as_xyz(est.p_L_ned), as_xyz(est.p_Q_ned)
                if est.taut and vehicle.armed:
                    self.hover_start = True
                    self.ground_L_z = self.ground_z_ned  # the arena floor (config), not measured
                    self.ground_Q_z = self.ground_z_ned - self.landing_gear_m
                    self.event(t, "preflight", "airborne start: cable taut, vehicle armed")
                elif d < self.m.cable_length - 0.02 and self.p_L0[2] > self.p_Q0[2]:
                    self.ground_L_z, self.ground_Q_z = self.p_L0[2], self.p_Q0[2]
                    self.event(t, "preflight", f"on the ground: load {d:.2f} m from the vehicle, cable slack")
                else:
                    if self._held("preflight_bad", True, t, 5.0):
                        self.finish(t, f"preflight failed: load neither resting (cable slack) nor hanging "
                                        f"taut (distance {d:.3f} m, cable {self.m.cable_length:.3f} m)")
                    return Demand(ph, "idle")
                self._enter(t, "arming")
            return Demand("preflight", "idle")

        if ph == "arming":
            if t - self.t_phase < c.stream_before_s:
                return Demand(ph, "idle")
            if "offboard" not in self._done_actions:
                return Demand(ph, "idle", action=self._action("offboard"))
            if "arm" not in self._done_actions and not vehicle.armed:
                return Demand(ph, "idle", action=self._action("arm"))
            if self._pending is not None:
                return Demand(ph, "idle")
            self._done_actions.add("arm")
            if self.hover_start:
                self._enter(t, "liftoff")
                self._w_taut = 1.0
                self._plan(self._veh_plan, t, self.p_Q0, self.p_Q0, c.climb_speed)
            else:
                self._enter(t, "takeoff")
                p = as_xyz(est.p_Q_ned)
                top = (p[0], p[1], self.ground_L_z - self.m.cable_length - c.takeoff_lift_m)
                self._plan(self._veh_plan, t, p, top, c.climb_speed)
            ph = self.phase

        if ph in SLUNG_PHASES and ph != "lower" and not est.taut:  # lowering ends in slack
            if self._held("slack", True, t, c.slack_timeout_s):
                self.event(t, "slack_cable", f"cable slack in {ph}: vehicle-only hold")
                self._enter(t, "slack_hold")
                p = as_xyz(est.p_Q_ned)
                self._plan(self._veh_plan, t, p, p, c.climb_speed)
                return self._vehicle(t, est, dt, seed="vehicle")
        else:
            self._since.pop("slack", None)

        if ph == "takeoff":
            off_ground = est.p_L_ned[2] < self.ground_L_z - 0.5 * c.takeoff_lift_m
            if t >= self._veh_plan.t_end and self._held("lift", off_ground and est.taut, t, c.liftoff_settle_s):
                return self._start_handover(t, est)
            if t > self._veh_plan.t_end + c.phase_timeout_s:
                self.request_land(t, "take-off: the load did not lift off")
            return self._vehicle(t, est, dt)
        if ph == "liftoff":
            if self._held("lift", est.taut, t, c.liftoff_settle_s):
                return self._start_handover(t, est)
            return self._vehicle(t, est, dt)
        if ph == "slack_hold":
            if t - self.t_phase > 3.0:
                self.request_land(t, "cable slack for 3 s")
                return self._vehicle(t, est, dt)
            if self._held("retaut", est.taut, t, 0.5):
                self.event(t, "land_request", "cable slack in flight")
                self._land_requests += 1
                self._land_reasons.append("cable slack in flight")
                return self._start_handover(t, est, then="goto_land")
            return self._vehicle(t, est, dt)
        if ph == "handover":
            if t - self.t_phase >= c.handover_s:
                nxt = getattr(self, "_after_handover", "goto_start")
                self._enter(t, nxt)
                p = as_xyz(est.p_L_ned)
                if nxt == "goto_start":
                    r0 = self.traj.sample(0.0)
                    self._plan(self._load_plan, t, p, as_xyz(r0.p_ned_derivs[0]), c.move_speed, yaw1=float(r0.yaw_derivs[0]))
                else:
                    self._plan_land(t, p)
                return self._slung(t)
            b = smoothstep(min(1.0, (t - self.t_phase) / c.handover_s))
            return self._blend(t, est, dt, b)
        if ph == "goto_start":
            if t >= self._load_plan.t_end:
                self._enter(t, "track")
                self.track_t0 = t
                # the segment ended on the start heading mod 2π; continue on the trajectory's own
                self._yaw_ref = float(self.traj.sample(0.0).yaw_derivs[0])
                self._load_plan = Plan(Shifted(self.traj, t), t + self.traj.duration)
                self.event(t, "track_start", f"{getattr(self.traj, 'kind', '')} for {self.traj.duration:.1f} s")
            return self._slung(t)
        if ph == "track":
            if t >= self._load_plan.t_end:
                self.track_t1 = t
                self._yaw_ref = float(self._load_plan.traj.sample(t).yaw_derivs[0])
                self.event(t, "track_end", "")
                self._enter(t, "goto_land")
                self._plan_land(t, as_xyz(self._load_plan.traj.sample(t).p_ned_derivs[0]))
            return self._slung(t)
        d = self._landing_step(ph, t, est, vehicle, dt)
        if d is None:
            raise AssertionError(f"unhandled phase {ph!r}")
        return d

    # ---- phase bodies -----------------------------------------------------------------------
    def _level(self, phase: str) -> Demand:
        """Level at hover thrust; the heading follows the interrupted reference (so that a
        tangent-heading trajectory has no yaw error to recover from afterwards)."""
        ref = self._load_plan.traj if self._before_lost in SLUNG_PHASES else None
        return Demand(phase, "level", ref_load=ref, mass_ff=self._level_mass())

    def _level_mass(self) -> float:
        return self.m.m_T if self._before_lost in SLUNG_PHASES else self.m.m_Q + self._w_taut * self.m.m_L

    def _start_handover(self, t: float, est, then: str = "goto_start") -> Demand:
        self._after_handover = then
        self._enter(t, "handover")
        p = as_xyz(est.p_L_ned)
        self._plan(self._load_plan, t, p, p, self.cfg.move_speed)
        return self._blend(t, est, 0.0, 0.0, seed="slungload")

    def _slung(self, t: float, seed: str | None = None) -> Demand:
        return Demand(self.phase, "slungload", ref_load=self._load_plan.traj, mass_ff=self.m.m_T,
                      seed=seed)

    def _vehicle(self, t: float, est, dt: float, seed: str | None = None) -> Demand:
        return Demand(self.phase, "vehicle", ref_vehicle=self._veh_plan.traj, mass_ff=self._mass(est, dt),
                      seed=seed)

    def _blend(self, t: float, est, dt: float, b: float, seed: str | None = None) -> Demand:
        return Demand(self.phase, "blend", ref_load=self._load_plan.traj,
                      ref_vehicle=self._veh_plan.traj, blend=b, mass_ff=self._mass(est, dt), seed=seed)
