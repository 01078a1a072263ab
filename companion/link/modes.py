"""Flight-mode numbers of PX4 and ArduPilot Copter and the normalized names the link uses.

PX4 (px4_custom_mode.h): heartbeat custom_mode = main << 16 | sub << 24; DO_SET_MODE (176)
takes p1 = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED (1), p2 = main, p3 = sub.
ArduPilot Copter: custom_mode = mode number; DO_SET_MODE p1 = 1, p2 = number.

Normalized names are lower case. The ones the runtime uses:
  "offboard"      PX4 OFFBOARD (6)                 | "guided_nogps" ArduPilot (20)
  "hold"          PX4 AUTO.LOITER (4/3)            | ArduPilot LOITER (5)
  "land"          PX4 AUTO.LAND (4/6)              | ArduPilot LAND (9)
and for `set_mode` the external-control alias "external" (offboard / guided_nogps). Any other
name of the vehicle's own table works too ("posctl", "altctl", "alt_hold", "stabilize", ...).
ArduPilot's LOITER needs a position estimate; an arena vehicle without one (the companion
does not feed mocap to the autopilot) should use "alt_hold" for holding.
"""

from __future__ import annotations

PX4_MAIN = {1: "manual", 2: "altctl", 3: "posctl", 4: "auto", 5: "acro", 6: "offboard",
            7: "stabilized", 8: "rattitude"}
PX4_AUTO_SUB = {1: "ready", 2: "takeoff", 3: "hold", 4: "mission", 5: "rtl", 6: "land",
                7: "rtgs", 8: "follow_target", 9: "precland"}
ARDUPILOT = {0: "stabilize", 1: "acro", 2: "alt_hold", 3: "auto", 4: "guided", 5: "loiter",
             6: "rtl", 7: "circle", 9: "land", 11: "drift", 13: "sport", 14: "flip",
             15: "autotune", 16: "poshold", 17: "brake", 18: "throw", 19: "avoid_adsb",
             20: "guided_nogps", 21: "smart_rtl", 22: "flowhold", 23: "follow", 24: "zigzag",
             25: "systemid", 26: "autorotate", 27: "auto_rtl"}
LANDED_STATES = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}
AUTOPILOTS = {12: "px4", 3: "ardupilot"}           # MAV_AUTOPILOT_PX4, _ARDUPILOTMEGA
EXTERNAL = {"px4": "offboard", "ardupilot": "guided_nogps"}
_HOLD = {"px4": "hold", "ardupilot": "loiter"}


def px4_custom_mode(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


def mode_name(autopilot: str, custom_mode: int) -> str:
    """Normalized name of a heartbeat custom_mode ("unknown_<n>" if not in the table).
    PX4 auto sub modes are named without the "auto." prefix ("hold", "land", "mission")."""
    if autopilot == "px4":
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        if main == 4:
            return PX4_AUTO_SUB.get(sub, f"auto_{sub}")
        return PX4_MAIN.get(main, f"unknown_{custom_mode}")
    if autopilot == "ardupilot":
        name = ARDUPILOT.get(custom_mode, f"unknown_{custom_mode}")
        return "hold" if name == "loiter" else name
    return f"unknown_{custom_mode}"


def mode_command(autopilot: str, name: str) -> tuple[tuple[float, float, float], int]:
    """DO_SET_MODE params (p1, p2, p3) and the heartbeat custom_mode that confirms the switch,
    for a normalized name (module docstring). ValueError names the known modes."""
    n = name.strip().lower()
    if n == "external":
        n = EXTERNAL.get(autopilot, n)
    if autopilot == "px4":
        if n in ("hold", "loiter"):
            n = "hold"
        for main, m in PX4_MAIN.items():
            if m == n and main != 4:
                return (1.0, float(main), 0.0), px4_custom_mode(main)
        for sub, m in PX4_AUTO_SUB.items():
            if m == n:
                return (1.0, 4.0, float(sub)), px4_custom_mode(4, sub)
        known = sorted(set(PX4_MAIN.values()) - {"auto"} | set(PX4_AUTO_SUB.values()))
    elif autopilot == "ardupilot":
        if n == "hold":
            n = _HOLD["ardupilot"]
        for num, m in ARDUPILOT.items():
            if m == n:
                return (1.0, float(num), 0.0), num
        known = sorted(ARDUPILOT.values())
    else:
        raise ValueError(f"mode: autopilot expected 'px4' or 'ardupilot', got {autopilot!r}")
    raise ValueError(f"mode: {name!r} is not a {autopilot} mode; known: {', '.join(known)}, "
                     f"hold, external")
