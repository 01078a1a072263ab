"""ArduPilot Copter (4.5) personality of the emulated autopilot.

Modelled on ArduCopter's GCS_MAVLINK (`_set_mode_common`, `handle_command_component_arm_
disarm`, SET_ATTITUDE_TARGET handling), AP_Arming_Copter and ModeGuided angle control:

* custom_mode = mode number (STABILIZE 0, ALT_HOLD 2, GUIDED 4, LOITER 5, LAND 9,
  GUIDED_NOGPS 20; the other Copter modes are known but not emulated and refused with
  FAILED "Mode change to <MODE> failed: not emulated"); boots in STABILIZE. Mode changes
  (176 or SET_MODE) ack ACCEPTED or FAILED; SET_MODE is acked with command = 11 as
  ArduPilot does.
* No RC: STABILIZE flies with the throttle stick at minimum (idle on the ground, no lift);
  ALT_HOLD and LOITER hold with centred sticks.
* Arming (400 p1 = 1): "Arm: Mode not armable" (LAND and the non-emulated auto modes) even
  when forced (2989); with ARMING_CHECK != 0 and not forced, "PreArm: Battery 1 below
  minimum arming voltage" (BATT_ARM_VOLT) and "Arm: Leaning" (tilt > ANGLE_MAX). Failure
  acks FAILED. Disarm needs land_complete unless param2 = 21196 (FAILED, no text).
  "Arming motors" / "Disarming motors" are the SITL texts.
* GUIDED / GUIDED_NOGPS take SET_ATTITUDE_TARGET (other modes ignore it). Thrust is thrust
  [0, 1] only with GUID_OPTIONS bit 3 (8); otherwise it is a climb rate: 0.5 = hold,
  1 = +WPNAV_SPEED_UP, 0 = -WPNAV_SPEED_DN, flown by an internal climb-rate loop. No valid
  setpoint for GUID_TIMEOUT s: level attitude, zero rates, zero climb rate (no mode
  change, no text), thrust semantics back to climb rate. A setpoint with the thrust
  ignored (bit 64) or a non-unit quaternion re-initialises guided (level, hold), as
  `mode_guided.init(true)` does. GUIDED also takes SET_POSITION_TARGET_LOCAL_NED, and
  holds position when it has no setpoint; takeoff (22) is accepted there and in LOITER /
  ALT_HOLD when armed and landed (p7 = altitude above home [m]).
* Auto-disarm: in LAND right after landing; otherwise after DISARM_DELAY s landed.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot import control
from sim_bridge.autopilot.params import INT8, INT16, INT32, REAL32, ParamDef
from sim_bridge.autopilot.px4 import cmd_set_home
from sim_bridge.autopilot.types import (
    ALT_HOLD,
    EXTERNAL,
    HOLD,
    LAND,
    MANUAL_ZERO,
    TAKEOFF,
    ZERO_RATES,
    ActuatorDemand,
    ModeSpec,
)

F = mav
_GUIDED_FLAG = F.MAV_MODE_FLAG_GUIDED_ENABLED
_BASE = F.MAV_MODE_FLAG_STABILIZE_ENABLED | F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
_NAMES = {0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER",
          6: "RTL", 7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP",
          15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
          20: "GUIDED_NOGPS", 21: "SMART_RTL", 22: "FLOWHOLD", 23: "FOLLOW", 24: "ZIGZAG",
          25: "SYSTEMID", 26: "AUTOROTATE", 27: "AUTO_RTL"}
_BEHAVIOUR = {0: MANUAL_ZERO, 2: ALT_HOLD, 4: EXTERNAL, 5: HOLD, 9: LAND, 20: EXTERNAL}
_GUIDED_FLAGGED = {3, 4, 5, 6, 7, 16, 17, 19, 21, 23}
_ARMABLE = {0, 1, 2, 4, 5, 11, 13, 16, 17, 18, 20, 22, 24}


def _spec(num: int, behaviour: str | None = None) -> ModeSpec:
    flags = _BASE | (_GUIDED_FLAG if num in _GUIDED_FLAGGED else 0)
    b = _BEHAVIOUR.get(num, "") if behaviour is None else behaviour
    return ModeSpec(_NAMES[num], num, b, flags, _NAMES[num], num in _ARMABLE)


MODES = {n: _spec(k) for k, n in _NAMES.items()}
_BY_NUMBER = {m.custom_mode: m for m in MODES.values()}
# Takeoff runs inside GUIDED / LOITER / ALT_HOLD: same name and number, takeoff behaviour.
_TAKEOFF_IN = {k: _spec(MODES[k].custom_mode, TAKEOFF) for k in ("GUIDED", "LOITER", "ALT_HOLD")}
FORCE_DISARM, FORCE_ARM = 21196, 2989
CRIT, INFO = F.MAV_SEVERITY_CRITICAL, F.MAV_SEVERITY_INFO
THRUST_IS_THRUST = 8                 # GUID_OPTIONS bit 3: SetAttitudeTarget_ThrustAsThrust


def _defs(sysid: int, hover_u: float) -> list[ParamDef]:
    P = ParamDef
    return [
        P("SYSID_THISMAV", INT16, sysid, 1, 255, "MAVLink system id"),
        P("SYSID_MYGCS", INT16, 255, 1, 255, "ground station system id"),
        P("FRAME_CLASS", INT8, 1, 0, 15, "frame class (1 = quad)"),
        P("FRAME_TYPE", INT8, 1, 0, 18, "frame type (1 = X)"),
        P("ARMING_CHECK", INT32, 1, 0, 2 ** 20, "arming checks bitmask (1 = all, 0 = none)"),
        P("GUID_OPTIONS", INT32, 0, 0, 255, "guided options bitmask (8 = thrust as thrust)"),
        P("GUID_TIMEOUT", REAL32, 3.0, 0.1, 5.0, "[s] guided attitude-target timeout"),
        P("DISARM_DELAY", INT8, 10, 0, 127, "[s] auto-disarm delay when landed (0 off)"),
        P("LAND_SPEED", INT16, 50, 30, 200, "[cm/s] final descent speed"),
        P("WPNAV_SPEED_UP", REAL32, 250.0, 10.0, 1000.0, "[cm/s] climb speed"),
        P("WPNAV_SPEED_DN", REAL32, 150.0, 10.0, 500.0, "[cm/s] descent speed"),
        P("ANGLE_MAX", INT16, 3000, 1000, 8000, "[cdeg] max lean angle (and arming check)"),
        P("MOT_THST_HOVER", REAL32, round(hover_u, 4), 0.125, 0.6875, "[-] hover throttle"),
        P("ATC_ANG_RLL_P", REAL32, 4.5, 0.0, 12.0, "[1/s] roll angle gain"),
        P("ATC_ANG_PIT_P", REAL32, 4.5, 0.0, 12.0, "[1/s] pitch angle gain"),
        P("ATC_ANG_YAW_P", REAL32, 4.5, 0.0, 12.0, "[1/s] yaw angle gain"),
        P("BATT_MONITOR", INT8, 4, 0, 30, "battery monitor (4 = analog V and I)"),
        P("BATT_CAPACITY", INT32, 800, 0, 1000000, "[mAh] battery capacity"),
        P("BATT_ARM_VOLT", REAL32, 7.2, 0.0, 100.0, "[V] minimum voltage to arm"),
        P("SERIAL_CELLS", INT8, 2, 1, 16, "cells in series (emulation only)"),
    ]


def _climb_rate(ap, thrust: float) -> float:
    """ArduPilot's thrust -> climb rate [m/s, up positive]: 0.5 = hold."""
    g = ap.params.get
    if thrust > 0.5:
        return (thrust - 0.5) * 2.0 * g("WPNAV_SPEED_UP") / 100.0
    return (thrust - 0.5) * 2.0 * abs(g("WPNAV_SPEED_DN")) / 100.0


class ArduPilotCopter:
    """ArduPilot rules (module docstring)."""

    name = "ardupilot"
    mav_autopilot = F.MAV_AUTOPILOT_ARDUPILOTMEGA
    bytewise_params = False
    modes = MODES
    boot_mode = "STABILIZE"
    airborne_mode = "LOITER"
    p_cells, p_capacity = "SERIAL_CELLS", "BATT_CAPACITY"
    flight_sw_version = (4 << 24) | (5 << 16) | (7 << 8) | 255        # Copter 4.5.7 official
    capabilities = (F.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | F.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                    | F.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)

    def __init__(self) -> None:
        self._climb_loop = False          # the climb-rate loop (not thrust-as-thrust) is flying
        self.commands = {400: self.cmd_arm, 176: self.cmd_set_mode, 21: self.cmd_land,
                         22: self.cmd_takeoff, 20: self.cmd_rtl, 185: self.cmd_terminate,
                         179: cmd_set_home}

    # ------------------------------------------------------------------ parameters

    def param_defs(self, sysid: int, hover_u: float) -> list[ParamDef]:
        return _defs(sysid, hover_u)

    def apply_params(self, ap) -> None:
        g, fc = ap.params.get, ap.fc
        fc.att_p = (g("ATC_ANG_RLL_P"), g("ATC_ANG_PIT_P"), g("ATC_ANG_YAW_P"))
        fc.tilt_max = math.radians(g("ANGLE_MAX") / 100.0)
        fc.vz_up, fc.vz_dn = g("WPNAV_SPEED_UP") / 100.0, g("WPNAV_SPEED_DN") / 100.0
        fc.hover_u = g("MOT_THST_HOVER")

    def land_thresholds(self, ap) -> tuple[float, float, float]:
        return 0.5, 1.5, math.radians(20.0)

    def land_speed(self, ap) -> float:
        return ap.params.get("LAND_SPEED") / 100.0

    def takeoff_speed(self, ap) -> float:
        return ap.params.get("WPNAV_SPEED_UP") / 100.0

    def takeoff_target_z(self, ap) -> float:
        return ap.takeoff_request_z if ap.takeoff_request_z is not None else ap.p[2]

    def takeoff_done(self, ap, t: float) -> None:
        ap.takeoff_request_z = None
        ap.enter_mode(t, MODES[ap.mode.name], "takeoff complete")

    # ------------------------------------------------------------------ modes

    def _set_mode(self, ap, t: float, number: int) -> int:
        spec = _BY_NUMBER.get(number)
        if spec is None:
            ap.text(F.MAV_SEVERITY_WARNING, f"No such mode {number}")
            return F.MAV_RESULT_FAILED
        if not spec.behaviour:
            ap.text(F.MAV_SEVERITY_WARNING, f"Mode change to {spec.name} failed: not emulated")
            ap.event(t, "mode_denied", spec.name)
            return F.MAV_RESULT_FAILED
        if spec is not ap.mode:
            ap.sp_kind = ""                      # a guided mode starts without a setpoint
        ap.enter_mode(t, spec, "command")
        return F.MAV_RESULT_ACCEPTED

    def cmd_set_mode(self, ap, t: float, p: tuple) -> int:
        if not (math.isfinite(p[0]) and math.isfinite(p[1])):
            return F.MAV_RESULT_DENIED
        if int(p[0]) & F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return self._set_mode(ap, t, int(p[1]))
        return F.MAV_RESULT_DENIED

    def set_mode_message(self, ap, t: float, base: int, custom: int) -> tuple[int, int]:
        if base & F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return 11, self._set_mode(ap, t, custom)
        return 11, F.MAV_RESULT_DENIED

    def cmd_land(self, ap, t: float, p: tuple) -> int:
        return self._set_mode(ap, t, 9)

    def cmd_rtl(self, ap, t: float, p: tuple) -> int:
        return self._set_mode(ap, t, 6)

    def cmd_takeoff(self, ap, t: float, p: tuple) -> int:
        alt = p[6]
        if (ap.mode.name not in _TAKEOFF_IN or not ap.armed or not ap.landed
                or not math.isfinite(alt) or alt <= 0.0):
            return F.MAV_RESULT_FAILED
        ap.takeoff_request_z = ap.home[2] - alt
        ap.enter_mode(t, _TAKEOFF_IN[ap.mode.name], "takeoff")
        return F.MAV_RESULT_ACCEPTED

    def cmd_terminate(self, ap, t: float, p: tuple) -> int:
        if not p[0] > 0.5:
            return F.MAV_RESULT_FAILED
        if ap.armed:
            ap.event(t, "failsafe", "flight termination")
            ap.do_disarm(t, "Disarming motors")
        return F.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ arming

    def cmd_arm(self, ap, t: float, p: tuple) -> int:
        if p[0] == 1.0:
            if ap.armed:
                return F.MAV_RESULT_ACCEPTED
            failures = []
            if not ap.mode.armable:
                failures.append("Arm: Mode not armable")
            elif ap.params.get("ARMING_CHECK") != 0 and p[1] != FORCE_ARM:
                if ap.battery.resting_voltage_v < ap.params.get("BATT_ARM_VOLT"):
                    failures.append("PreArm: Battery 1 below minimum arming voltage")
                if math.degrees(math.acos(max(-1.0, min(1.0, control.tilt_cos(ap.q))))) \
                        > ap.params.get("ANGLE_MAX") / 100.0:
                    failures.append("Arm: Leaning")
            if failures:
                for f in failures:
                    ap.text(CRIT, f)
                ap.event(t, "arm_denied", "; ".join(failures))
                return F.MAV_RESULT_FAILED
            ap.do_arm(t, "Arming motors")
            return F.MAV_RESULT_ACCEPTED
        if p[0] == 0.0:
            if not ap.armed:
                return F.MAV_RESULT_ACCEPTED
            if p[1] != FORCE_DISARM and not ap.landed:
                ap.event(t, "disarm_denied", "not landed")
                return F.MAV_RESULT_FAILED
            ap.do_disarm(t, "Disarming motors")
            return F.MAV_RESULT_ACCEPTED
        return F.MAV_RESULT_UNSUPPORTED

    # ------------------------------------------------------------------ setpoints

    def takes_setpoints(self, ap, kind: str) -> bool:
        if kind == "pos":
            return ap.mode.name == "GUIDED" and ap.mode.behaviour == EXTERNAL
        return ap.mode.name in ("GUIDED", "GUIDED_NOGPS") and ap.mode.behaviour == EXTERNAL

    def on_setpoint(self, ap, t: float) -> None:
        pass                                   # flown at the next control tick

    def on_bad_setpoint(self, ap, t: float) -> None:
        if ap.mode.behaviour == EXTERNAL:      # mode_guided.init(true): level / hold
            ap.sp_kind = ""
            ap.enter_mode(t, ap.mode, "guided re-init (bad setpoint)")

    def external_demand(self, ap, t: float, dt: float) -> ActuatorDemand:
        fc, g = ap.fc, ap.params.get
        timed_out = t - ap.sp_last_t > g("GUID_TIMEOUT")
        kind = "" if timed_out and ap.sp_kind == "att" else ap.sp_kind
        if kind == "att":
            sp = ap.sp_att
            if g("GUID_OPTIONS") & THRUST_IS_THRUST:
                self._climb_loop = False
                rates = sp.rates if sp.q is None else fc.attitude(ap.q, sp.q, sp.rates)
                return ActuatorDemand(True, rates, sp.thrust)
            climb = _climb_rate(ap, sp.thrust)
            if ap.landed and climb <= 0.0:
                return ActuatorDemand(True, ZERO_RATES, 0.0)
            self._enter_climb_loop(ap)
            if sp.q is None:
                _, u = fc.climb(dt, ap.v, ap.q, ap.q, -climb)
                return ActuatorDemand(True, sp.rates, ap.limit_on_ground(u, dt))
            rates, u = fc.climb(dt, ap.v, ap.q, sp.q, -climb, sp.rates)
            return ActuatorDemand(True, rates, ap.limit_on_ground(u, dt))
        if ap.landed:
            return ActuatorDemand(True, ZERO_RATES, 0.0)
        if ap.mode.name == "GUIDED":               # position control: target or hold point
            sp = ap.sp_pos if kind == "pos" else None
            yaw = ap.hold_yaw if sp is None or sp.yaw is None else sp.yaw
            rates, u = fc.position(dt, ap.p, ap.v, ap.q, yaw,
                                   p_sp=ap.hold_p if sp is None else sp.p,
                                   v_ff=(0.0, 0.0, 0.0) if sp is None else sp.v)
            return ActuatorDemand(True, rates, ap.limit_on_ground(u, dt))
        self._enter_climb_loop(ap)                 # no (or timed-out) target: level, climb 0
        level = control.quat_from_b3_yaw(0.0, 0.0, 1.0, ap.hold_yaw)
        rates, u = fc.climb(dt, ap.v, ap.q, level, 0.0)
        return ActuatorDemand(True, rates, ap.limit_on_ground(u, dt))

    def _enter_climb_loop(self, ap) -> None:
        if not self._climb_loop:               # from thrust-as-thrust / idle: hold this yaw
            self._climb_loop = True
            ap.hold_yaw = control.yaw_of(ap.q)

    # ------------------------------------------------------------------ supervision

    def supervise(self, ap, t: float) -> None:
        if ap.mode.behaviour != EXTERNAL:
            self._climb_loop = False
        if not (ap.armed and ap.landed):
            return
        if ap.mode.behaviour == LAND:
            ap.do_disarm(t, "Disarming motors")
            return
        delay = ap.params.get("DISARM_DELAY")
        if delay > 0 and t - max(ap.landed_since, ap.armed_t) >= delay:
            ap.do_disarm(t, "Disarming motors")
