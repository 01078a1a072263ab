"""PX4 (v1.14/v1.15 multicopter) personality of the emulated autopilot.

Modelled on PX4's Commander (`handle_command`, `arm`, `disarm`), failsafe framework
(`failsafe.cpp`: COM_OBL_RC_ACT, COM_FAIL_ACT_T hold delay) and land detector:

* custom_mode = main << 16 | sub << 24 (px4_custom_mode.h); boots in AUTO.LOITER (Hold).
* DO_SET_MODE (176) with MAV_MODE_FLAG_CUSTOM_MODE_ENABLED: p2 main, p3 sub mode; without
  it the base-mode bits select Mission / Position / Stabilized / Manual as PX4 does. A mode
  that cannot run is TEMPORARILY_REJECTED with "Switching to <mode> is currently not
  available"; OFFBOARD can run only after setpoints at >= 2 Hz for > 1 s.
* No RC is connected: POSCTL / ALTCTL behave as with centred sticks (hold position / hold
  altitude); MANUAL, STABILIZED and ACRO are refused (they need manual control), as are
  Mission (no mission), Return, Follow Target and Precision Land (not emulated).
* Arming (400): checks always run for external commands (PX4 ignores the force value when
  arming from MAVLink); failures print "Preflight Fail: <check>" and "Arming denied: Resolve
  system health failures first" and ack TEMPORARILY_REJECTED. Disarming in the air needs
  param2 = 21196, else "Disarming denied: not landed" (TEMPORARILY_REJECTED).
* Offboard loss (no valid setpoint for COM_OF_LOSS_T in OFFBOARD, armed): COM_OBL_RC_ACT
  0-2 (Position/Altitude/Stabilized fallbacks, which need RC) -> Hold for COM_FAIL_ACT_T
  ("Failsafe activated, entering Hold for N seconds") then Land ("Failsafe activated");
  3 (Return, not emulated) and 4 -> Land; 5 -> Hold; 6 -> Terminate; 7 -> Disarm. When the
  stream comes back the vehicle returns to OFFBOARD (the user's intended mode), as PX4's
  fallback clears when its condition clears.
* Auto-disarm: COM_DISARM_LAND s after landing, COM_DISARM_PRFLT s after arming without a
  takeoff ("Disarmed by landing", "Disarmed by auto preflight disarming").
Deviation: the Position/Altitude fallbacks hold-then-land instead of PX4's RC-loss chain,
and Return lands at the current position.
"""

from __future__ import annotations

import math

from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot.params import INT32, REAL32, ParamDef
from sim_bridge.autopilot.types import (
    ALT_HOLD,
    EXTERNAL,
    HOLD,
    LAND,
    MOTORS_OFF,
    TAKEOFF,
    ZERO_RATES,
    ActuatorDemand,
    ModeSpec,
)

F = mav
_AUTO = F.MAV_MODE_FLAG_AUTO_ENABLED | F.MAV_MODE_FLAG_GUIDED_ENABLED | F.MAV_MODE_FLAG_STABILIZE_ENABLED
_MANUAL = F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | F.MAV_MODE_FLAG_STABILIZE_ENABLED


def _m(name, main, sub, behaviour, flags, display, armable=True):
    return ModeSpec(name, (main << 16) | (sub << 24), behaviour, flags, display, armable)


MODES = {m.name: m for m in (
    _m("MANUAL", 1, 0, "", _MANUAL, "Manual"),
    _m("ALTCTL", 2, 0, ALT_HOLD, _MANUAL, "Altitude"),
    _m("POSCTL", 3, 0, HOLD, _MANUAL | F.MAV_MODE_FLAG_GUIDED_ENABLED, "Position"),
    _m("AUTO.TAKEOFF", 4, 2, TAKEOFF, _AUTO, "Takeoff"),
    _m("AUTO.LOITER", 4, 3, HOLD, _AUTO, "Hold"),
    _m("AUTO.MISSION", 4, 4, "", _AUTO, "Mission"),
    _m("AUTO.RTL", 4, 5, "", _AUTO, "Return", armable=False),
    _m("AUTO.LAND", 4, 6, LAND, _AUTO, "Land", armable=False),
    _m("AUTO.FOLLOW_TARGET", 4, 8, "", _AUTO, "Follow Target"),
    _m("AUTO.PRECLAND", 4, 9, "", _AUTO, "Precision Land", armable=False),
    _m("ACRO", 5, 0, "", F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED, "Acro"),
    _m("OFFBOARD", 6, 0, EXTERNAL, _AUTO, "Offboard"),
    _m("STABILIZED", 7, 0, "", _MANUAL, "Stabilized"),
)}
_BY_MAIN = {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED"}
_BY_AUTO_SUB = {2: "AUTO.TAKEOFF", 3: "AUTO.LOITER", 4: "AUTO.MISSION", 5: "AUTO.RTL",
                6: "AUTO.LAND", 8: "AUTO.FOLLOW_TARGET", 9: "AUTO.PRECLAND"}
FORCE_MAGIC = 21196
CRIT, INFO = F.MAV_SEVERITY_CRITICAL, F.MAV_SEVERITY_INFO


def _defs(sysid: int, hover_u: float) -> list[ParamDef]:
    P = ParamDef
    return [
        P("MAV_SYS_ID", INT32, sysid, 1, 250, "MAVLink system id"),
        P("MAV_COMP_ID", INT32, 1, 1, 250, "MAVLink component id"),
        P("MAV_TYPE", INT32, 2, 0, 40, "MAV_TYPE (2 = quadrotor)"),
        P("SYS_AUTOSTART", INT32, 4001, 0, 9999999, "airframe (SITL quadrotor x)"),
        P("COM_OF_LOSS_T", REAL32, 1.0, 0.0, 60.0, "[s] offboard setpoint timeout"),
        P("COM_OBL_RC_ACT", INT32, 0, 0, 7, "offboard loss action: 0 Position, 1 Altitude, "
          "2 Stabilized, 3 Return, 4 Land, 5 Hold, 6 Terminate, 7 Disarm"),
        P("COM_FAIL_ACT_T", REAL32, 5.0, 0.0, 25.0, "[s] hold before a failsafe action"),
        P("COM_DISARM_LAND", REAL32, 2.0, -1.0, 20.0, "[s] auto-disarm after landing (<=0 off)"),
        P("COM_DISARM_PRFLT", REAL32, 10.0, -1.0, 20.0, "[s] auto-disarm without takeoff"),
        P("MIS_TAKEOFF_ALT", REAL32, 2.5, 0.0, 80.0, "[m] takeoff altitude above home"),
        P("MPC_TKO_SPEED", REAL32, 1.5, 1.0, 5.0, "[m/s] takeoff climb speed"),
        P("MPC_LAND_SPEED", REAL32, 0.7, 0.1, 5.0, "[m/s] landing descent speed"),
        P("MPC_Z_VEL_MAX_UP", REAL32, 3.0, 0.5, 8.0, "[m/s] max climb speed (hold modes)"),
        P("MPC_Z_VEL_MAX_DN", REAL32, 1.5, 0.5, 4.0, "[m/s] max descent speed (hold modes)"),
        P("MPC_TILTMAX_AIR", REAL32, 45.0, 20.0, 89.0, "[deg] max tilt (hold modes)"),
        P("MPC_THR_HOVER", REAL32, round(hover_u, 4), 0.1, 0.9, "[-] hover throttle"),
        P("MC_ROLL_P", REAL32, 6.5, 0.0, 12.0, "[1/s] roll attitude gain"),
        P("MC_PITCH_P", REAL32, 6.5, 0.0, 12.0, "[1/s] pitch attitude gain"),
        P("MC_YAW_P", REAL32, 2.8, 0.0, 5.0, "[1/s] yaw attitude gain"),
        P("MC_ROLLRATE_MAX", REAL32, 220.0, 0.0, 1800.0, "[deg/s] max roll rate"),
        P("MC_PITCHRATE_MAX", REAL32, 220.0, 0.0, 1800.0, "[deg/s] max pitch rate"),
        P("MC_YAWRATE_MAX", REAL32, 200.0, 0.0, 1800.0, "[deg/s] max yaw rate"),
        P("FD_FAIL_R", INT32, 60, 60, 180, "[deg] roll failure (arming check)"),
        P("FD_FAIL_P", INT32, 60, 60, 180, "[deg] pitch failure (arming check)"),
        P("LNDMC_Z_VEL_MAX", REAL32, 0.5, 0.1, 2.0, "[m/s] land detector vertical speed"),
        P("LNDMC_XY_VEL_MAX", REAL32, 1.5, 0.1, 5.0, "[m/s] land detector horizontal speed"),
        P("LNDMC_ROT_MAX", REAL32, 20.0, 5.0, 90.0, "[deg/s] land detector rotation"),
        P("BAT1_N_CELLS", INT32, 2, 1, 16, "cells in series"),
        P("BAT1_CAPACITY", REAL32, 800.0, 50.0, 100000.0, "[mAh] battery capacity"),
        P("BAT_LOW_THR", REAL32, 0.15, 0.12, 0.5, "[-] low battery level"),
        P("BAT_CRIT_THR", REAL32, 0.07, 0.05, 0.5, "[-] critical level (arming refused)"),
    ]


class PX4:
    """PX4 rules (module docstring); stateless apart from the pending failsafe action."""

    name = "px4"
    mav_autopilot = F.MAV_AUTOPILOT_PX4
    bytewise_params = True
    modes = MODES
    boot_mode = "AUTO.LOITER"
    airborne_mode = "AUTO.LOITER"
    p_cells, p_capacity = "BAT1_N_CELLS", "BAT1_CAPACITY"
    flight_sw_version = (1 << 24) | (15 << 16) | (0 << 8) | 255      # v1.15.0 release
    capabilities = (F.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | F.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                    | F.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
                    | F.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
                    | F.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)

    def __init__(self) -> None:
        self._fs_due = math.inf               # [s] when the delayed failsafe action starts
        self.commands = {400: self.cmd_arm, 176: self.cmd_set_mode, 21: self.cmd_land,
                         22: self.cmd_takeoff, 20: self.cmd_rtl, 185: self.cmd_terminate,
                         179: cmd_set_home}

    # ------------------------------------------------------------------ parameters

    def param_defs(self, sysid: int, hover_u: float) -> list[ParamDef]:
        return _defs(sysid, hover_u)

    def apply_params(self, ap) -> None:
        g, fc = ap.params.get, ap.fc
        fc.att_p = (g("MC_ROLL_P"), g("MC_PITCH_P"), g("MC_YAW_P"))
        fc.rate_max = tuple(math.radians(g(n)) for n in
                            ("MC_ROLLRATE_MAX", "MC_PITCHRATE_MAX", "MC_YAWRATE_MAX"))
        fc.tilt_max = math.radians(g("MPC_TILTMAX_AIR"))
        fc.vz_up, fc.vz_dn = g("MPC_Z_VEL_MAX_UP"), g("MPC_Z_VEL_MAX_DN")
        fc.hover_u = g("MPC_THR_HOVER")

    def land_thresholds(self, ap) -> tuple[float, float, float]:
        g = ap.params.get
        return g("LNDMC_Z_VEL_MAX"), g("LNDMC_XY_VEL_MAX"), math.radians(g("LNDMC_ROT_MAX"))

    def land_speed(self, ap) -> float:
        return ap.params.get("MPC_LAND_SPEED")

    def takeoff_speed(self, ap) -> float:
        return ap.params.get("MPC_TKO_SPEED")

    def takeoff_target_z(self, ap) -> float:
        if ap.takeoff_request_z is not None:
            return ap.takeoff_request_z
        return ap.home[2] - ap.params.get("MIS_TAKEOFF_ALT")

    def takeoff_done(self, ap, t: float) -> None:
        ap.takeoff_request_z = None
        ap.enter_mode(t, MODES["AUTO.LOITER"], "takeoff complete")

    # ------------------------------------------------------------------ modes

    def _request(self, ap, t: float, name: str | None) -> int:
        if name is None:
            ap.text(CRIT, "Unsupported auto mode")
            return F.MAV_RESULT_TEMPORARILY_REJECTED
        spec = MODES[name]
        if not spec.behaviour or (spec.behaviour == EXTERNAL and not ap.setpoint_stream_ok(t)):
            ap.text(CRIT, f"Switching to {spec.display} is currently not available")
            ap.event(t, "mode_denied", spec.name)
            return F.MAV_RESULT_TEMPORARILY_REJECTED
        ap.enter_mode(t, spec, "command")
        return F.MAV_RESULT_ACCEPTED

    def _decode(self, base: int, main: int, sub: int) -> str | None | int:
        """Mode name, None (unsupported auto sub mode) or -1 (nothing selected)."""
        if base & F.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            if main == 4:
                return _BY_AUTO_SUB.get(sub) if sub else "AUTO.MISSION"
            return _BY_MAIN.get(main, -1)
        if base & F.MAV_MODE_FLAG_AUTO_ENABLED:
            return "AUTO.MISSION"
        if base & F.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED:
            if base & F.MAV_MODE_FLAG_GUIDED_ENABLED:
                return "POSCTL"
            return "STABILIZED" if base & F.MAV_MODE_FLAG_STABILIZE_ENABLED else "MANUAL"
        return -1

    def cmd_set_mode(self, ap, t: float, p: tuple) -> int:
        try:
            base, main, sub = int(p[0]), int(p[1]), int(p[2])
        except (ValueError, OverflowError):
            return F.MAV_RESULT_DENIED
        name = self._decode(base & 0xFF, main & 0xFF, sub & 0xFF)
        if isinstance(name, int):  # -1, the only int _decode returns
            # Deviation: PX4 acks an unknown main mode ACCEPTED and does nothing; truthful here.
            return F.MAV_RESULT_DENIED
        return self._request(ap, t, name)

    def set_mode_message(self, ap, t: float, base: int, custom: int) -> tuple[int, int]:
        """SET_MODE: PX4 turns it into DO_SET_MODE and acks that command."""
        return 176, self.cmd_set_mode(ap, t, (base, (custom >> 16) & 0xFF, (custom >> 24) & 0xFF))

    def cmd_land(self, ap, t: float, p: tuple) -> int:
        result = self._request(ap, t, "AUTO.LAND")
        if result == F.MAV_RESULT_ACCEPTED:
            ap.text(INFO, "Landing at current position")
        return result

    def cmd_takeoff(self, ap, t: float, p: tuple) -> int:
        alt = p[6]
        ap.takeoff_request_z = (ap.origin_lla[2] - alt) if math.isfinite(alt) else None
        return self._request(ap, t, "AUTO.TAKEOFF")

    def cmd_rtl(self, ap, t: float, p: tuple) -> int:
        return self._request(ap, t, "AUTO.RTL")

    def cmd_terminate(self, ap, t: float, p: tuple) -> int:
        if not p[0] > 0.5 or not ap.armed:
            return F.MAV_RESULT_DENIED
        ap.terminated = True
        ap.event(t, "failsafe", "flight termination")
        ap.do_disarm(t, "Flight termination active", severity=F.MAV_SEVERITY_EMERGENCY)
        return F.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ arming

    def _arm_failures(self, ap, t: float) -> list[str]:
        out = []
        if ap.terminated:
            out.append("Flight termination active")
        if not ap.mode.armable:
            out.append("Mode not suitable for arming")
        if ap.mode.behaviour == EXTERNAL and not ap.setpoint_stream_ok(t):
            out.append("No offboard signal")
        w, x, y, z = ap.q
        roll = math.degrees(math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y)))
        pitch = math.degrees(math.asin(max(-1.0, min(1.0, 2.0 * (w * y - z * x)))))
        if abs(roll) > ap.params.get("FD_FAIL_R"):
            out.append("Attitude failure (roll)")
        if abs(pitch) > ap.params.get("FD_FAIL_P"):
            out.append("Attitude failure (pitch)")
        if ap.battery.soc < ap.params.get("BAT_CRIT_THR"):
            out.append("low battery")
        return out

    def cmd_arm(self, ap, t: float, p: tuple) -> int:
        action = round(p[0]) if math.isfinite(p[0]) else -1
        forced = math.isfinite(p[1]) and round(p[1]) == FORCE_MAGIC
        if action not in (0, 1):
            ap.text(CRIT, f"Unsupported ARM_DISARM param: {p[0]:.3f}")
            return F.MAV_RESULT_UNSUPPORTED
        if action == 1:
            if ap.armed:
                return F.MAV_RESULT_ACCEPTED
            failures = self._arm_failures(ap, t)        # checks run even if forced (external)
            if failures:
                for f in failures:
                    ap.text(CRIT, "Preflight Fail: " + f)
                ap.text(CRIT, "Arming denied: Resolve system health failures first")
                ap.event(t, "arm_denied", "; ".join(failures))
                return F.MAV_RESULT_TEMPORARILY_REJECTED
            ap.do_arm(t, "Armed by external command")
            return F.MAV_RESULT_ACCEPTED
        if not ap.armed:
            return F.MAV_RESULT_ACCEPTED
        if not forced and not (ap.landed or ap.maybe_landed):
            ap.text(CRIT, "Disarming denied: not landed")
            ap.event(t, "disarm_denied", "not landed")
            return F.MAV_RESULT_TEMPORARILY_REJECTED
        ap.do_disarm(t, "Disarmed by external command")
        return F.MAV_RESULT_ACCEPTED

    # ------------------------------------------------------------------ setpoints

    def takes_setpoints(self, ap, kind: str) -> bool:
        return True                            # stored in any mode (needed before OFFBOARD)

    def on_setpoint(self, ap, t: float) -> None:
        """Body rates + thrust go straight to the rate loop (no wait for the tick)."""
        sp = ap.sp_att
        if ap.sp_kind == "att" and sp.q is None and ap.armed and not ap.terminated \
                and ap.mode.behaviour == EXTERNAL:
            ap.set_demand(ActuatorDemand(True, sp.rates, sp.thrust))

    def on_bad_setpoint(self, ap, t: float) -> None:
        pass

    def external_demand(self, ap, t: float, dt: float) -> ActuatorDemand:
        if ap.sp_kind == "att":
            sp = ap.sp_att
            rates = sp.rates if sp.q is None else ap.fc.attitude(ap.q, sp.q, sp.rates)
            return ActuatorDemand(True, rates, sp.thrust)
        if ap.sp_kind == "pos":
            sp = ap.sp_pos
            if ap.landed and (sp.p is None or sp.p[2] > ap.p[2] - 0.2) and sp.v[2] >= 0.0:
                return ActuatorDemand(True, ZERO_RATES, 0.0)
            yaw = ap.hold_yaw if sp.yaw is None else sp.yaw
            rates, u = ap.fc.position(dt, ap.p, ap.v, ap.q, yaw, p_sp=sp.p, v_ff=sp.v)
            return ActuatorDemand(True, rates, u)
        return MOTORS_OFF if not ap.armed else ActuatorDemand(True, ZERO_RATES, 0.0)

    # ------------------------------------------------------------------ supervision

    def supervise(self, ap, t: float) -> None:
        if not ap.armed:
            self._fs_due = math.inf
            return
        g = ap.params.get
        if ap.user_mode.name == "OFFBOARD":
            lost = t - ap.sp_last_t > g("COM_OF_LOSS_T")
            if not ap.failsafe and ap.mode.name == "OFFBOARD" and lost:
                self._offboard_lost(ap, t, int(g("COM_OBL_RC_ACT")), g("COM_FAIL_ACT_T"))
            elif ap.failsafe == "offboard_loss":
                # regained: setpoints newer than the loss (the stream's own gap tolerance
                # can outlast a short COM_OF_LOSS_T: without this it flaps back and forth)
                if ap.sp_last_t > ap.failsafe_t0 and ap.setpoint_stream_ok(t):
                    ap.event(t, "failsafe", "offboard signal regained: back to OFFBOARD")
                    ap.enter_mode(t, MODES["OFFBOARD"], "offboard regained")
                    self._fs_due = math.inf
                elif t >= self._fs_due:
                    self._fs_due = math.inf
                    ap.text(CRIT, "Failsafe activated")
                    ap.event(t, "failsafe", "offboard loss: Land")
                    ap.enter_mode(t, MODES["AUTO.LAND"], "failsafe", user=False)
        if ap.armed and ap.landed:
            since = max(ap.landed_since, ap.armed_t)
            if ap.taken_off:
                delay, why = g("COM_DISARM_LAND"), "Disarmed by landing"
            else:
                delay, why = g("COM_DISARM_PRFLT"), "Disarmed by auto preflight disarming"
            if delay > 0.0 and t - since >= delay:
                ap.do_disarm(t, why)

    def _offboard_lost(self, ap, t: float, action: int, hold_s: float) -> None:
        ap.failsafe = "offboard_loss"
        ap.failsafe_t0 = t
        ap.count("failsafe_offboard_loss")
        if action in (0, 1, 2) and hold_s > 0.1:
            ap.text(CRIT, f"Failsafe activated, entering Hold for {int(hold_s + 0.5)} seconds")
            ap.event(t, "failsafe", f"offboard loss: Hold for {hold_s:g} s, then Land")
            ap.enter_mode(t, MODES["AUTO.LOITER"], "failsafe", user=False)
            self._fs_due = t + hold_s
            return
        ap.text(CRIT, "Failsafe activated")
        if action == 5:
            ap.event(t, "failsafe", "offboard loss: Hold")
            ap.enter_mode(t, MODES["AUTO.LOITER"], "failsafe", user=False)
        elif action == 6:
            ap.terminated = True
            ap.event(t, "failsafe", "offboard loss: Terminate")
            ap.do_disarm(t, "Flight termination active", severity=F.MAV_SEVERITY_EMERGENCY)
        elif action == 7:
            ap.event(t, "failsafe", "offboard loss: Disarm")
            ap.do_disarm(t, "Disarmed by failsafe")
        else:                                       # 0-2 without hold delay, 3 (Return), 4
            ap.event(t, "failsafe", "offboard loss: Land")
            ap.enter_mode(t, MODES["AUTO.LAND"], "failsafe", user=False)


HOME_ALT_MAX_M = 1e5  # [m] from the origin's altitude: int32 mm fields hold ±2147 km


def cmd_set_home(ap, t: float, p: tuple) -> int:
    """DO_SET_HOME (179): p1 = 1 current position, else p5/p6/p7 lat/lon [deg], alt AMSL [m];
    DENIED unless finite, |lat| <= 90, |lon| <= 180 and alt within `HOME_ALT_MAX_M` of the
    origin's (a home 1e38 m up made HOME_POSITION / GLOBAL_POSITION_INT unencodable)."""
    if p[0] > 0.5:
        ap.set_home(t, ap.p)
        return F.MAV_RESULT_ACCEPTED
    lat, lon, alt = p[4], p[5], p[6]
    if not all(math.isfinite(x) for x in (lat, lon, alt)) or abs(lat) > 90.0 or abs(lon) > 180.0 \
            or abs(alt - ap.origin_lla[2]) > HOME_ALT_MAX_M:
        return F.MAV_RESULT_DENIED
    lat0, lon0, alt0 = ap.origin_lla
    r = 6378137.0
    x = math.radians(lat - lat0) * r
    y = math.radians(lon - lon0) * r * math.cos(math.radians(lat0))
    ap.set_home(t, (x, y, alt0 - alt))
    return F.MAV_RESULT_ACCEPTED
