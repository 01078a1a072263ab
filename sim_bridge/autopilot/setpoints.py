"""Setpoint input of the emulated autopilot: validation of SET_ATTITUDE_TARGET and
SET_POSITION_TARGET_LOCAL_NED contents, the latest-wins setpoint hold, and the stream
timing that PX4's OFFBOARD switch and loss failsafe use (mixed into `EmulatedAutopilot`).

Rejected (counted as ``sp_reject_<reason>`` in `counters`, logged at most every 5 s per
reason; a rejected setpoint neither replaces the held one nor keeps the stream alive):

  thrust_ignored  type_mask bit 64 (ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE): no thrust
  nan             a used field is NaN or infinite
  thrust_range    thrust < 0 or > 1
  rate_range      a used body rate beyond ±20 rad/s
  bad_quat        a used attitude quaternion off unit length by more than 1e-3
  bad_frame       a position target not in MAV_FRAME_LOCAL_NED
  bad_mask        a position target with neither position nor velocity, or partial axes
  pos_range       |position| > 1 km or |velocity| > 20 m/s

Deviation: ArduPilot clamps thrust into range instead of rejecting it; both personalities
reject here (the stricter choice surfaces companion bugs in simulation).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from typing import Any

MAX_RATE = 20.0          # [rad/s] larger body-rate setpoints are rejected
STREAM_GAP = 0.55        # [s] a longer gap restarts the stream (>= 2 Hz, 10 % jitter)
STREAM_MIN = 1.0         # [s] PX4: setpoints for longer than this before OFFBOARD
_LOG_EVERY = 5.0         # [s]
log = logging.getLogger("sim_bridge.autopilot")

MASK_ROLL_RATE, MASK_PITCH_RATE, MASK_YAW_RATE = 1, 2, 4
MASK_THRUST = 64
MASK_ATTITUDE = 128
FRAME_LOCAL_NED = 1


class AttitudeSetpoint:
    """A validated attitude target: q_sp (None = body rates only), rates [rad/s, FRD],
    thrust [0, 1] as sent, and t [s] of arrival."""

    __slots__ = ("t", "q", "rates", "thrust")

    def __init__(self, t: float, q: tuple | None, rates: tuple, thrust: float) -> None:
        self.t, self.q, self.rates, self.thrust = t, q, rates, thrust


class PositionSetpoint:
    """A validated local-NED target: p [m] (None = velocity only), v [m/s], yaw [rad] or None."""

    __slots__ = ("t", "p", "v", "yaw")

    def __init__(self, t: float, p: tuple | None, v: tuple, yaw: float | None) -> None:
        self.t, self.p, self.v, self.yaw = t, p, v, yaw


def _finite(*xs: float) -> bool:
    return all(x - x == 0.0 for x in xs)          # False for NaN and ±inf


class SetpointInput:
    """Mixin: the setpoint half of `EmulatedAutopilot` (needs count(), pers, armed, mode)."""

    # what EmulatedAutopilot (core.py) provides
    sysid: int
    counters: dict[str, int]
    pers: Any  # its personality: px4.PX4 or ardupilot.ArduPilotCopter
    count: Callable[[str], None]

    def _init_setpoints(self) -> None:
        self.sp_kind = ""                          # "att", "pos" or "" (none held)
        self.sp_att: AttitudeSetpoint | None = None
        self.sp_pos: PositionSetpoint | None = None
        self.sp_last_t = -math.inf
        self.sp_stream_t0 = math.inf
        self._log_t: dict[str, float] = {}

    def _reject(self, t: float, reason: str) -> bool:
        self.count("sp_reject_" + reason)
        if t - self._log_t.get(reason, -math.inf) >= _LOG_EVERY:
            self._log_t[reason] = t
            log.warning("vehicle %d: setpoint rejected (%s), %d so far", self.sysid, reason,
                        self.counters["sp_reject_" + reason])
        self.pers.on_bad_setpoint(self, t)
        return False

    def _seen(self, t: float) -> None:
        if t - self.sp_last_t > STREAM_GAP:
            self.sp_stream_t0 = t
        self.sp_last_t = t

    def setpoint_stream_ok(self, t: float) -> bool:
        """Setpoints arrive at >= 2 Hz and have done so for more than 1 s (PX4 OFFBOARD)."""
        return t - self.sp_last_t <= STREAM_GAP and t - self.sp_stream_t0 > STREAM_MIN

    def attitude_target(self, t: float, type_mask: int, q: tuple, rates: tuple,
                        thrust: float) -> bool:
        """SET_ATTITUDE_TARGET contents (addressing already checked). True if held."""
        if type_mask & MASK_THRUST:
            return self._reject(t, "thrust_ignored")
        if not _finite(thrust):
            return self._reject(t, "nan")
        if not 0.0 <= thrust <= 1.0:
            return self._reject(t, "thrust_range")
        r = [0.0, 0.0, 0.0]
        for i, bit in enumerate((MASK_ROLL_RATE, MASK_PITCH_RATE, MASK_YAW_RATE)):
            if not type_mask & bit:
                x = float(rates[i])
                if not _finite(x):
                    return self._reject(t, "nan")
                if abs(x) > MAX_RATE:
                    return self._reject(t, "rate_range")
                r[i] = x
        q_sp = None
        if not type_mask & MASK_ATTITUDE:
            w, x, y, z = (float(c) for c in q)
            if not _finite(w, x, y, z):
                return self._reject(t, "nan")
            n = math.sqrt(w * w + x * x + y * y + z * z)
            if abs(n - 1.0) > 1e-3:
                return self._reject(t, "bad_quat")
            q_sp = (w / n, x / n, y / n, z / n)
        self.count("sp_att_ok")
        if not self.pers.takes_setpoints(self, "att"):
            self.count("sp_ignored_mode")
            return False
        self._seen(t)
        self.sp_att = AttitudeSetpoint(t, q_sp, (r[0], r[1], r[2]), float(thrust))
        self.sp_kind = "att"
        self.pers.on_setpoint(self, t)
        return True

    def position_target_local(self, t: float, frame: int, type_mask: int, pos: tuple,
                              vel: tuple, yaw: float) -> bool:
        """SET_POSITION_TARGET_LOCAL_NED contents (addressing already checked). True if held."""
        if frame != FRAME_LOCAL_NED:
            return self._reject(t, "bad_frame")
        pm, vm = type_mask & 0x7, type_mask & 0x38
        if pm not in (0, 0x7) or vm not in (0, 0x38) or (pm and vm):
            return self._reject(t, "bad_mask")
        p = None if pm else tuple(float(c) for c in pos)
        v = (0.0, 0.0, 0.0) if vm else tuple(float(c) for c in vel)
        if (p is not None and not _finite(*p)) or not _finite(*v):
            return self._reject(t, "nan")
        if (p is not None and math.sqrt(sum(c * c for c in p)) > 1000.0) or \
                math.sqrt(sum(c * c for c in v)) > 20.0:
            return self._reject(t, "pos_range")
        y = None if (type_mask & 0x400 or not _finite(yaw)) else float(yaw)
        self.count("sp_pos_ok")
        if not self.pers.takes_setpoints(self, "pos"):
            self.count("sp_ignored_mode")
            return False
        self._seen(t)
        self.sp_pos = PositionSetpoint(t, p, v, y)
        self.sp_kind = "pos"
        self.pers.on_setpoint(self, t)
        return True
