"""`VehicleState`: what the pymavlink link has heard from its vehicle (telemetry cache,
COMMAND_ACK and PARAM_VALUE mailboxes, STATUSTEXT history) and the waits on them.

Written by the receiver thread only (`on_message`); read by any thread. Waiters block on one
condition variable, notified on every heartbeat, ack, parameter and AUTOPILOT_VERSION. Times
are on the companion clock; waits are wall-clock timeouts.

Before the vehicle is chosen (`target` None), only heartbeats are looked at: the first from
an autopilot (MAV_AUTOPILOT_PX4 or _ARDUPILOTMEGA, optionally of a given sysid) becomes the
target. After that only messages from the target's system are used (heartbeats only from
its component), everything else is counted in `foreign`.

Hostile or broken frames (CRC-valid, so pymavlink decodes them) never become the vehicle's
state and never stop the receiver: a LOCAL_POSITION_NED with a non-finite field, a battery
percentage outside [-1, 100], a landed state outside MAV_LANDED_STATE, a heartbeat of the
target whose autopilot changed, a new parameter name beyond MAX_PARAMS, and anything a
handler cannot take are dropped and counted by reason in `dropped`. A PARAM_VALUE is kept as
sent (NaN too): the reader judges it (`PymavlinkLink.read_param`).
"""

from __future__ import annotations

import logging
import math
import struct
import threading
import time
from collections import deque
from typing import Any, Callable

from companion.link import modes
from companion.link.types import StatusText, VehicleStatus

log = logging.getLogger("companion.link")
MAX_TEXTS = 32
MAX_PARAMS = 4096                 # parameter names kept (a vehicle has ~1,000-1,500)
_ARMED = 128                      # MAV_MODE_FLAG_SAFETY_ARMED
_FAILSAFE_STATES = (5, 6)         # MAV_STATE_CRITICAL, MAV_STATE_EMERGENCY
_INT_TYPES = {1: "<B", 2: "<b", 3: "<H", 4: "<h", 5: "<I", 6: "<i"}


def param_value(value: float, param_type: int, autopilot: str) -> float:
    """A PARAM_VALUE's value: PX4 encodes integers bytewise in the float, ArduPilot casts."""
    if autopilot == "px4" and param_type in _INT_TYPES:
        raw = struct.pack("<f", value)
        fmt = _INT_TYPES[param_type]
        return float(struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0])
    return float(value)


class VehicleState:
    """Telemetry cache and mailboxes (module docstring).

    Args:
        clock: companion clock [s].
        target_system: 0 = first autopilot heard, else that sysid.
        heartbeat_timeout_s: link_alive threshold [s].
    """

    def __init__(self, clock: Callable[[], float], target_system: int,
                 heartbeat_timeout_s: float) -> None:
        self.clock = clock
        self.want_sysid = target_system
        self.hb_timeout = heartbeat_timeout_s
        self.cond = threading.Condition()
        self.target: tuple[int, int] | None = None     # (sysid, compid)
        self.autopilot = ""
        self.mav_type = 0
        self.hb = None
        self.hb_t = -float("inf")
        self.heartbeats = 0
        self.foreign = 0
        self.bad = 0
        self.dropped: dict[str, int] = {}                      # reason -> messages dropped
        self.wanted_params: set[str] = set()                   # kept even beyond MAX_PARAMS
        self.sys_status = None
        self.ext_state = None
        self.battery = None
        self.lpos = None
        self.gpos = None
        self.version = None
        self.texts: deque[StatusText] = deque(maxlen=MAX_TEXTS)
        self.text_seq = 0
        self.acks: deque[tuple[int, Any]] = deque(maxlen=64)   # (seq, COMMAND_ACK: pymavlink, untyped)
        self.ack_seq = 0
        self.params: dict[str, tuple[float, int, float, int]] = {}  # name -> (value, type, t, seq)
        self.param_seq = 0
        self._handlers = {
            "HEARTBEAT": self._on_heartbeat, "COMMAND_ACK": self._on_ack,
            "PARAM_VALUE": self._on_param, "STATUSTEXT": self._on_text,
            "SYS_STATUS": self._on_sys_status, "EXTENDED_SYS_STATE": self._on_ext_state,
            "BATTERY_STATUS": self._on_battery, "LOCAL_POSITION_NED": self._on_lpos,
            "GLOBAL_POSITION_INT": self._set("gpos"), "AUTOPILOT_VERSION": self._on_version,
        }

    # ------------------------------------------------------------------ receive (rx thread)

    def _set(self, attr: str):
        def handler(msg) -> None:
            setattr(self, attr, msg)
        return handler

    def on_message(self, msg) -> str:
        """Dispatch one decoded message (receiver thread). Returns "" if it was used or ignored
        as intended, else why not: "bad data" (pymavlink's BAD_DATA, in `bad`), "foreign"
        (another system, in `foreign`) or a reason counted in `dropped` (module docstring)."""
        typ = msg.get_type()
        if typ == "BAD_DATA":
            self.bad += 1
            return "bad data"
        if self.target is None:
            if typ == "HEARTBEAT":
                self._discover(msg)
            return ""
        if msg.get_srcSystem() != self.target[0]:
            self.foreign += 1
            return "foreign"
        h = self._handlers.get(typ)
        if h is None:
            return ""
        try:
            why = h(msg)
        except Exception as e:  # noqa: BLE001 - a field no handler expected: dropped, the receiver goes on
            log.debug("link rx: %s dropped: %r", typ, e)
            why = "handler error"
        if why:
            self.dropped[why] = self.dropped.get(why, 0) + 1
            return why
        return ""

    def _on_lpos(self, msg) -> str | None:
        if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz)):
            return "not finite"
        self.lpos = msg
        return None

    def _on_sys_status(self, msg) -> str | None:
        if not -1 <= msg.battery_remaining <= 100:
            return "out of range"
        self.sys_status = msg
        return None

    def _on_battery(self, msg) -> str | None:
        if not -1 <= msg.battery_remaining <= 100:
            return "out of range"
        self.battery = msg
        return None

    def _on_ext_state(self, msg) -> str | None:
        if msg.landed_state not in modes.LANDED_STATES:
            return "bad enum"
        self.ext_state = msg
        return None

    def _discover(self, msg) -> None:
        ap = modes.AUTOPILOTS.get(msg.autopilot)
        if ap is None or (self.want_sysid and msg.get_srcSystem() != self.want_sysid):
            return
        with self.cond:
            self.target = (msg.get_srcSystem(), msg.get_srcComponent())
            self.autopilot = ap
            self.mav_type = msg.type
        self._on_heartbeat(msg)

    def _on_heartbeat(self, msg) -> str | None:
        target = self.target  # set: heartbeats are handled from the first (_discover) on
        if target is None or msg.get_srcComponent() != target[1]:
            return None
        if modes.AUTOPILOTS.get(msg.autopilot) != self.autopilot:
            return "autopilot changed"
        with self.cond:
            self.hb = msg
            self.hb_t = self.clock()
            self.heartbeats += 1
            self.cond.notify_all()
        return None

    def _on_ack(self, msg) -> None:
        with self.cond:
            self.ack_seq += 1
            self.acks.append((self.ack_seq, msg))
            self.cond.notify_all()

    def _on_param(self, msg) -> str | None:
        name = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
        name = name.rstrip("\x00")
        if name not in self.params and len(self.params) >= MAX_PARAMS and name not in self.wanted_params:
            return "too many parameters"
        with self.cond:
            self.param_seq += 1
            self.params[name] = (param_value(msg.param_value, msg.param_type, self.autopilot),
                                 msg.param_type, self.clock(), self.param_seq)
            self.cond.notify_all()
        return None

    def _on_text(self, msg) -> None:
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        self.texts.append(StatusText(self.clock(), int(msg.severity), text.rstrip("\x00")))
        self.text_seq += 1

    def _on_version(self, msg) -> None:
        with self.cond:
            self.version = msg
            self.cond.notify_all()

    # ------------------------------------------------------------------ waits (any thread)

    def wait(self, predicate: Callable[[], object], timeout_s: float):
        """Wait (wall clock) until predicate() is truthy; returns its last value."""
        end = time.monotonic() + timeout_s
        with self.cond:
            while True:
                v = predicate()
                left = end - time.monotonic()
                if v or left <= 0.0:
                    return v
                self.cond.wait(min(left, 0.05))

    def texts_since(self, seq: int) -> list[StatusText]:
        n = self.text_seq - seq
        return list(self.texts)[-n:] if n > 0 else []

    # ------------------------------------------------------------------ snapshot

    @property
    def firmware(self) -> str | None:
        v = self.version
        if v is None:
            return None
        x = int(v.flight_sw_version)
        return f"{x >> 24 & 0xFF}.{x >> 16 & 0xFF}.{x >> 8 & 0xFF}"

    def status(self) -> VehicleStatus:
        hb, now = self.hb, self.clock()
        age = now - self.hb_t
        cm = int(hb.custom_mode) if hb is not None else 0
        bm = int(hb.base_mode) if hb is not None else 0
        ss, bat, ext, lp, gp = self.sys_status, self.battery, self.ext_state, self.lpos, self.gpos
        volt = rem = None
        if ss is not None and ss.voltage_battery != 0xFFFF:
            volt = ss.voltage_battery * 1e-3
        if ss is not None and ss.battery_remaining >= 0:
            rem = ss.battery_remaining / 100.0
        if bat is not None and bat.battery_remaining >= 0:
            rem = bat.battery_remaining / 100.0
        alt = gp.relative_alt * 1e-3 if gp is not None else (-float(lp.z) if lp is not None else None)
        return VehicleStatus(
            armed=bool(bm & _ARMED), mode=modes.mode_name(self.autopilot, cm) if hb else "unknown",
            custom_mode=cm, base_mode=bm,
            landed_state=modes.LANDED_STATES.get(ext.landed_state, "undefined") if ext else "undefined",
            battery_v=volt, battery_remaining=rem, heartbeat_age_s=age,
            link_alive=age <= self.hb_timeout,
            failsafe=(hb.system_status in _FAILSAFE_STATES) if hb is not None else None,
            altitude_m=alt, p_ned=(float(lp.x), float(lp.y), float(lp.z)) if lp is not None else None,
            statustexts=tuple(self.texts))
