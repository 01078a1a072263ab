"""What the flight director (companion.runtime.mission) takes and returns: its parameters
(`MissionConfig`, `SafetyConfig`, from the [mission] and [safety] config sections), what the
vehicle reports (`VehicleView`), what flies each step (`Demand`); the names of phases, modes,
actions and exits (`StrEnum`s whose values are the strings of the logs and the JSON output), the
phase groups, and the small types and helpers the director's modules share (`Plan`, `as_xyz`,
`heading_of`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum

from companion.trajectory.reference import Trajectory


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
