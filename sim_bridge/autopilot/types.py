"""Interface types of the emulated autopilot: `ActuatorDemand` (what drives the plant for one step),
`AutopilotEvent` (timestamped arming / mode / failsafe events for the truth log) and the
behaviours a flight mode can have.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

# What a flight mode does with the vehicle (the internal controller it runs).
EXTERNAL = "external"          # follow the companion's setpoints (PX4 OFFBOARD, ArduPilot GUIDED*)
HOLD = "hold"                  # hold position (PX4 POSCTL sticks centred / AUTO.LOITER, AP LOITER)
ALT_HOLD = "alt_hold"          # level attitude, hold altitude (PX4 ALTCTL, AP ALT_HOLD)
LAND = "land"                  # descend at the land speed, land, disarm
TAKEOFF = "takeoff"            # climb to the takeoff altitude, then hold
MANUAL_ZERO = "manual_zero"    # manual throttle with no RC: throttle stick at minimum (AP STABILIZE)
BEHAVIOURS = (EXTERNAL, HOLD, ALT_HOLD, LAND, TAKEOFF, MANUAL_ZERO)


@dataclass(frozen=True, slots=True)
class ActuatorDemand:
    """What the autopilot drives the plant with for one plant step.

    Attributes:
        motors_on: False when disarmed (or terminated): the loop stops the motors
            (`Plant.step_motors_off`: they spin down to exactly 0 N); True with thrust 0
            is armed idle (the motors spin at the plant's idle_throttle).
        omega_cmd_frd: body-rate command [rad/s], FRD, 3 floats, into the plant's rate loop.
        thrust_norm: collective throttle [0, 1] through the vehicle's thrust curve.
    """

    motors_on: bool
    omega_cmd_frd: tuple[float, float, float]
    thrust_norm: float

    def __post_init__(self) -> None:
        w = self.omega_cmd_frd
        if not (isinstance(w, tuple) and len(w) == 3 and all(math.isfinite(x) for x in w)):
            raise ValueError(f"ActuatorDemand.omega_cmd_frd: expected 3 finite floats, got {w!r}")
        u = self.thrust_norm
        if not (isinstance(u, float) and 0.0 <= u <= 1.0):
            raise ValueError(f"ActuatorDemand.thrust_norm: expected a float in [0, 1], got {u!r}")


MOTORS_OFF = ActuatorDemand(False, (0.0, 0.0, 0.0), 0.0)
ZERO_RATES = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class AutopilotEvent:
    """One arming / mode / failsafe / landing event.

    Attributes:
        t: loop time [s] of the event.
        kind: "arm", "disarm", "mode", "failsafe", "landed", "takeoff", "param", "home",
            "arm_denied", "disarm_denied", "mode_denied".
        detail: human-readable detail (mode name, reason, STATUSTEXT sent).
    """

    t: float
    kind: str
    detail: str


@dataclass(frozen=True, slots=True)
class ModeSpec:
    """One flight mode of a personality.

    Attributes:
        name: the autopilot's name (PX4 "AUTO.LOITER", ArduPilot "GUIDED_NOGPS").
        custom_mode: HEARTBEAT custom_mode as the autopilot encodes it.
        behaviour: one of `BEHAVIOURS`, or "" for a mode that is known but not emulated
            (requests for it are refused).
        base_flags: HEARTBEAT base_mode bits other than SAFETY_ARMED.
        display: the name the autopilot prints in STATUSTEXT ("Offboard", "LOITER").
        armable: arming allowed in this mode.
    """

    name: str
    custom_mode: int
    behaviour: str
    base_flags: int
    display: str
    armable: bool = True
