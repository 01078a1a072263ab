"""What the flight director (companion.runtime.mission) takes and returns: its parameters
(`MissionConfig`, `SafetyConfig`, from the [mission] and [safety] config sections), what the
vehicle reports (`VehicleView`), what flies each step (`Demand`); the names of phases, modes,
actions and exits (`StrEnum`s whose values are the strings of the logs and the JSON output), the
phase groups; and the state the director shares with its parts (companion.runtime.mission_landing,
mission_outage, exits): the phase and its timers (`PhaseClock`), the references and the Demands
that fly them (`References`), the one-shot actions (`Actions`), the take-off site (`Site`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING

from companion.control.types import VehicleModel
from companion.trajectory.reference import Trajectory
from companion.trajectory.segment import Shifted, make_segment, segment_duration, wrap_toward

if TYPE_CHECKING:
    from companion.estimation.types import EstimatedState


class Phase(StrEnum):
    """The mission's phases (what each flies: companion.runtime.mission)."""

    PREFLIGHT = "preflight"
    ARMING = "arming"
    TAKEOFF = "takeoff"
    LIFTOFF = "liftoff"
    HANDOVER = "handover"
    GOTO_START = "goto_start"
    TRACK = "track"
    GOTO_LAND = "goto_land"
    LOWER = "lower"
    RELEASE = "release"
    SIDESTEP = "sidestep"
    DESCEND = "descend"
    DESCEND_DIRECT = "descend_direct"
    TOUCHDOWN = "touchdown"
    SLACK_HOLD = "slack_hold"
    BRAKE = "brake"
    LOWER_VEHICLE = "lower_vehicle"
    COAST = "coast"
    COAST_LOAD = "coast_load"
    REACQUIRE = "reacquire"
    MOCAP_LOST = "mocap_lost"
    RECOVER = "recover"
    VEHICLE_FAILSAFE = "vehicle_failsafe"
    AUTOLAND = "autoland"
    DONE = "done"


class Mode(StrEnum):
    """What flies a step (`Demand.mode`); VEHICLE and SLUNGLOAD also name the controller a
    `Demand.seed` asks the runtime to (re)initialise."""

    IDLE = "idle"  # zero rates and thrust
    VEHICLE = "vehicle"  # the vehicle-only (quad-only) controller on the vehicle reference
    SLUNGLOAD = "slungload"  # the slung-load controller on the load reference
    BLEND = "blend"  # both, blended by `Demand.blend` (0 = vehicle, 1 = slung-load)
    LEVEL = "level"  # level attitude at hover thrust
    NONE = "none"  # send nothing


class Action(StrEnum):
    """One-shot requests to the runtime (`Demand.action`)."""

    OFFBOARD = "offboard"
    ARM = "arm"
    DISARM = "disarm"
    AUTOLAND = "autoland"  # the autopilot's LAND


class Exit(StrEnum):
    """The mission's ``exit`` (DESIGN.md §9): ``completed``, or ``<kind>: <why>`` with one of the
    other kinds (and ``<phase>: vehicle landed and disarmed`` after autoland / vehicle_failsafe)."""

    COMPLETED = "completed"
    CRASHED = "crashed"
    DIVERGED = "diverged"
    LANDED_EARLY = "landed early"
    REFUSED = "refused"
    AUTOLAND_FAILED = "autoland failed"
    ABORTED = "aborted before take-off"
    PREFLIGHT_FAILED = "preflight failed"


SLUNG_PHASES = (Phase.HANDOVER, Phase.GOTO_START, Phase.TRACK, Phase.GOTO_LAND, Phase.LOWER)
VEHICLE_PHASES = (Phase.TAKEOFF, Phase.LIFTOFF, Phase.RELEASE, Phase.SIDESTEP, Phase.DESCEND, Phase.SLACK_HOLD, Phase.BRAKE, Phase.LOWER_VEHICLE)
# a short outage in a carried phase, flown through on the model (companion.runtime.mission_outage)
OUTAGE_PHASES = (Phase.COAST, Phase.COAST_LOAD, Phase.REACQUIRE)
AIRBORNE_PHASES = SLUNG_PHASES + VEHICLE_PHASES + (Phase.MOCAP_LOST, Phase.RECOVER) + OUTAGE_PHASES
# the feedforward mass ramps to m_Q whatever the cable says: the load has been put down
PUT_DOWN_PHASES = (Phase.RELEASE, Phase.SIDESTEP, Phase.DESCEND, Phase.DESCEND_DIRECT, Phase.TOUCHDOWN)

# Where the director judges the exit rules (companion.runtime.exits; on fresh mocap only):
# geofence and tilt in every phase it flies before the landing's release (the release, side-step
# and descent put the vehicle down next to the resting load)...
GUARDED_PHASES = (Phase.TAKEOFF, Phase.LIFTOFF) + SLUNG_PHASES + (Phase.SLACK_HOLD, Phase.BRAKE, Phase.LOWER_VEHICLE)
# ... ground contact of either body once the load has been carried to the trajectory, until the
# landing lowers it (in slack_hold / brake / handover only if the flight got there from these;
# the outage phases are entered from these only, and judged on fresh mocap, i.e. never by the
# director itself, but they count in SITL's truth windows) ...
CARRY_PHASES = (Phase.GOTO_START, Phase.TRACK, Phase.GOTO_LAND) + OUTAGE_PHASES
# ... and the load-error bound where the load follows a planned reference.
LOAD_REF_PHASES = CARRY_PHASES


@dataclass(frozen=True, slots=True)
class MissionConfig:
    """Flight-sequence parameters (units in the names' comments; validated)."""

    stream_before_s: float = 1.5  # [s] idle setpoints before the mode switch
    takeoff_lift_m: float = 0.15  # [m] load height above its resting point at hand-over
    climb_speed: float = 0.25  # [m/s] mean speed of vehicle-only climbs and descents
    move_speed: float = 0.3  # [m/s] mean speed of load moves
    taut_ramp_s: float = 0.3  # [s] feedforward mass ramp when the cable takes/loses the load
    liftoff_settle_s: float = 1.0  # [s] taut and off the ground before the hand-over
    handover_s: float = 1.0  # [s] blend vehicle → slung-load
    release_s: float = 0.6  # [s] blend slung-load → vehicle at landing
    land_offset_m: float = 0.3  # [m] the vehicle lands this far north of the load
    touchdown_hold_s: float = 0.5  # [s] on the ground and still before disarming
    recover_settle_s: float = 0.05  # [s] level after mocap returns, then resume the phase
    reacquire_s: float = 0.08  # [s] frames back after a coast: the observer re-converges this long first
    rejoin_s: float = 1.5  # [s] C^6 blend from the load's state back onto its reference after a coast
    slack_timeout_s: float = 0.15  # [s] slack in a slung-load phase → vehicle-only hold
    phase_timeout_s: float = 20.0  # [s] extra time a move may take beyond its plan → land

    def __post_init__(self) -> None:
        for name in self.__slots__:
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ValueError(f"mission.{name}: expected a finite number >= 0, got {v!r}")
        for name in ("climb_speed", "move_speed", "handover_s", "release_s", "rejoin_s"):
            if getattr(self, name) <= 0:
                raise ValueError(f"mission.{name}: expected > 0, got {getattr(self, name)!r}")


@dataclass(frozen=True, slots=True)
class SafetyConfig:
    mocap_timeout_s: float = 0.1  # [s] no complete frame for this long → an outage (coast or mocap_lost)
    land_after_s: float = 1.0  # [s] in mocap_lost before the autopilot lands
    blackout_coast_s: float = 0.6  # [s] no pose of either body: fly on the model up to this long; 0 = never
    occlusion_coast_s: float = 2.1  # [s] the load marker alone unseen: the same, up to this long; 0 = never
    link_timeout_s: float = 1.5  # [s] no vehicle heartbeat → link lost
    vehicle_lost_s: float = 1.0  # [s] link and mocap both lost this long → exit
    fence_min_ned: tuple[float, float, float] = (-3.0, -3.0, -3.0)  # [m] geofence box, NED
    fence_max_ned: tuple[float, float, float] = (3.0, 3.0, 0.5)
    fence_margin_m: float = 0.5  # [m] outside the fence → crashed, land; beyond it by this → autoland
    max_tilt_deg: float = 45.0  # [deg] tilt beyond this → crashed, land (beyond 1.5x → autoland)
    max_rate_rad_s: float = 6.0  # [rad/s] body-rate command norm clamp
    thrust_min_n: float = 0.0  # [N] thrust command clamp
    thrust_max_n: float = 5.5  # [N]
    plan_check: bool = True  # the trajectory checked before take-off (companion.runtime.plan, app.fly)


@dataclass(frozen=True, slots=True)
class VehicleView:
    """What the vehicle reports, as the director needs it."""

    link_alive: bool
    armed: bool
    offboard: bool  # in the mode that obeys our setpoints (PX4 OFFBOARD / ArduPilot GUIDED_NOGPS)
    mode: str = ""


@dataclass(frozen=True, slots=True)
class Demand:
    """What flies this step (`Mode`; ``blend`` 0 = vehicle, 1 = slung-load), with the feedforward
    mass ``mass_ff`` [kg]. ``action``: a one-shot request for the runtime, or None. ``seed``: on
    hand-over/release, the controller the runtime must (re)initialise (`Mode.SLUNGLOAD` /
    `Mode.VEHICLE`), once."""

    phase: Phase
    mode: Mode
    ref_load: Trajectory | None = None  # sample at the time the setpoint takes effect
    ref_vehicle: Trajectory | None = None
    blend: float = 0.0
    mass_ff: float = 0.0
    action: Action | None = None
    seed: Mode | None = None


@dataclass(slots=True)
class Plan:
    """A reference the director follows and when it ends [s, companion clock]."""

    traj: Trajectory | None = None
    t_end: float = 0.0


def as_xyz(v) -> tuple[float, float, float]:
    """A 3-vector (array or sequence) as a tuple of floats."""
    a = v.tolist() if hasattr(v, "tolist") else v
    return (float(a[0]), float(a[1]), float(a[2]))


def heading_of(R) -> float:
    """Heading ψ [rad] of R_ned_frd (rows): the body x axis from North toward East."""
    return math.atan2(float(R[1][0]), float(R[0][0]))


@dataclass(frozen=True, slots=True)
class StepInput:
    """One control step's inputs, as the director's phase handlers read them: the companion time
    ``t`` [s], the latest estimate ``est`` (None before the first complete frame), what the vehicle
    reports, ``dt`` [s] since the last step, ``fresh`` (an estimate no older than
    ``safety.mocap_timeout_s``), ``mocap_age_s`` [s] of its frame, ``pose_age_s`` [s] of the newest
    vehicle pose (at most ``mocap_age_s``), ``load_now()`` → (p_L_ned, v_L_ned, q_ned,
    omega_L_ned) of the load at ``t`` (the observer's) or None."""

    t: float
    est: EstimatedState | None
    vehicle: VehicleView
    dt: float
    fresh: bool
    mocap_age_s: float
    pose_age_s: float
    load_now: Callable | None

    @property
    def state(self) -> EstimatedState:
        """``est``, in a phase that is only flown with one (preflight waits for fresh mocap; in
        the air, a missing estimate starts an outage first)."""
        if self.est is None:
            raise ValueError(f"t={self.t:.3f} s: expected a state estimate, got None")
        return self.est


Handler = Callable[[StepInput], "Demand | None"]  # a phase's step: the Demand, or None once it entered
# another phase whose handler runs next in the same step


@dataclass(slots=True)
class Site:
    """Where the mission started, recorded in preflight: the resting heights [m, NED z] of the load
    and of the vehicle's CoM (measured; the configured floor for an airborne start), the start
    positions [m, NED], and whether the mission started in the air (cable taut, vehicle armed)."""

    ground_L_z: float = 0.0
    ground_Q_z: float = 0.0
    p_L0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    p_Q0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    hover_start: bool = False


class PhaseClock:
    """The current phase, when it was entered (``t_phase`` [s]), the events (t, kind, text) and the
    hold timers (`held`), which every phase change clears; ``on_enter(phase)`` hears of each."""

    __slots__ = ("phase", "t_phase", "events", "_since", "_on_enter")

    def __init__(self, on_enter: Callable[[Phase], None] | None = None) -> None:
        self.phase = Phase.PREFLIGHT
        self.t_phase = 0.0
        self.events: list[tuple[float, str, str]] = []
        self._since: dict[str, float] = {}
        self._on_enter = on_enter

    def event(self, t: float, kind: str, text: str) -> None:
        self.events.append((t, kind, text))

    def enter(self, t: float, phase: Phase) -> None:
        self.event(t, "phase", f"{self.phase} -> {phase}")
        self.phase, self.t_phase = phase, t
        self._since.clear()
        if self._on_enter is not None:
            self._on_enter(phase)

    def autoland(self, t: float, reason: str) -> None:
        """Hand the landing to the autopilot (phase autoland; its `Action.AUTOLAND` is asked for there)."""
        if self.phase != Phase.AUTOLAND:
            self.event(t, "autoland", reason)
            self.enter(t, Phase.AUTOLAND)

    def held(self, key: str, cond: bool, t: float, dur: float) -> bool:
        """True once ``cond`` has held continuously for ``dur`` [s] (in this phase)."""
        if not cond:
            self._since.pop(key, None)
            return False
        t0 = self._since.setdefault(key, t)
        return t - t0 >= dur

    def forget(self, key: str) -> None:
        """Restart the hold timer ``key``."""
        self._since.pop(key, None)


class Actions:
    """The one-shot actions: at most one ``pending`` (asked for, result not yet in); one that
    succeeded (``done``) is not asked for again; a failed disarm is retried from ``retry_at`` [s]."""

    __slots__ = ("pending", "done", "retry_at")

    def __init__(self) -> None:
        self.pending: Action | None = None
        self.done: set[Action] = set()
        self.retry_at = 0.0

    def request(self, name: Action) -> Action | None:
        """``name`` if it may be asked for now (the Demand's ``action``), else None."""
        if self.pending is None and name not in self.done:
            self.pending = name
            return name
        return None

    def result(self, t: float, action: Action, ok: bool) -> None:
        self.pending = None
        if ok:
            self.done.add(action)
        elif action == Action.DISARM:
            self.retry_at = t + 1.0  # the autopilot's land detector may need a moment


class References:
    """The load's and the vehicle's planned references (``load_plan``, ``veh_plan``), the heading
    ``yaw_ref`` [rad] the last planned one ends on, the weight ``w_taut`` of the load in the
    feedforward mass; and the Demands flying them in the current phase of ``clock``."""

    __slots__ = ("m", "taut_ramp_s", "clock", "load_plan", "veh_plan", "yaw_ref", "w_taut")

    def __init__(self, model: VehicleModel, taut_ramp_s: float, clock: PhaseClock) -> None:
        self.m, self.taut_ramp_s, self.clock = model, taut_ramp_s, clock
        self.load_plan = Plan()
        self.veh_plan = Plan()
        self.yaw_ref = 0.0
        self.w_taut = 0.0

    def plan(self, plan: Plan, t: float, p0, p1, speed: float, yaw1: float | None = None) -> None:
        """A rest-to-rest segment p0 → p1 [m, NED] at mean ``speed`` [m/s] from now into ``plan``;
        the heading continues from ``yaw_ref``, turning the short way to ``yaw1`` if given (never
        a heading step) at <= 0.8 rad/s mean."""
        y0 = self.yaw_ref
        y1 = y0 if yaw1 is None else wrap_toward(y0, yaw1)
        d = segment_duration(p0, p1, speed)
        if y1 != y0:
            d = max(d, abs(y1 - y0) / 0.8)
        plan.traj, plan.t_end = Shifted(make_segment(p0, p1, d, y0, y1), t), t + d
        self.yaw_ref = y1

    def mass(self, est, dt: float) -> float:
        """Feedforward mass [kg]: m_Q + w m_L, w ramping to 1 over ``taut_ramp_s`` while the cable is
        taut — except once the load has been put down (release and after), when it ramps to 0
        whatever the cable says (the vehicle holding the cable taut must not lift the load again)."""
        put_down = self.clock.phase in PUT_DOWN_PHASES
        target = 1.0 if (est is not None and est.taut and not put_down) else 0.0
        r = dt / self.taut_ramp_s
        self.w_taut = min(target, self.w_taut + r) if target > self.w_taut else max(target, self.w_taut - r)
        return self.m.m_Q + self.w_taut * self.m.m_L

    def fly_slung(self, seed: Mode | None = None) -> Demand:
        """The slung-load law on the load's reference, with the total mass."""
        return Demand(self.clock.phase, Mode.SLUNGLOAD, ref_load=self.load_plan.traj, mass_ff=self.m.m_T, seed=seed)

    def fly_vehicle(self, est, dt: float, seed: Mode | None = None) -> Demand:
        """The vehicle-only law on the vehicle's reference, with the ramped mass."""
        return Demand(self.clock.phase, Mode.VEHICLE, ref_vehicle=self.veh_plan.traj, mass_ff=self.mass(est, dt),
                      seed=seed)

    def fly_blend(self, est, dt: float, b: float, seed: Mode | None = None) -> Demand:
        """Both laws, blended by ``b`` (0 = vehicle, 1 = slung-load), with the ramped mass."""
        return Demand(self.clock.phase, Mode.BLEND, ref_load=self.load_plan.traj, ref_vehicle=self.veh_plan.traj,
                      blend=b, mass_ff=self.mass(est, dt), seed=seed)
