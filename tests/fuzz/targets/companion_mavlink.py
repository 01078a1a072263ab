"""Fuzz target: the companion link's receive path (issue #13 item 3).

One input = the bytes of one UDP datagram from the vehicle's address, fed as the receiver
thread does (`companion.link.transport.receive`: the undecoded skip of unused ids, pymavlink's
MAVLink 2 parser with robust parsing, `VehicleState.on_message`), without sockets, to a state
that already follows a PX4 vehicle (sysid 1, compid 1). A PARAM_VALUE named GUID_OPTIONS is
also judged by `guid_options_problem` (the preflight's words).

Inputs (`strategy`): valid frames of every message the link reads (and ATTITUDE, which it does
not), from the vehicle's or another system, with fields drawn from their full wire range and
mutated (NaN, inf, huge, negative, values outside the enums, arbitrary bytes in strings);
then a frame may get payload bytes mutated with the CRC made valid again, its CRC broken, be
truncated, doubled or followed by junk; plus random bytes.

Outcomes: "accepted" (used, or ignored as intended, or skipped undecoded); "rejected: <why>"
with why from the link ("bad data" = bad CRC / framing, "foreign", "not finite", "out of
range", "bad enum", "autopilot changed", ...) or "incomplete" (no whole frame). After every
input the state must hold: the same target and autopilot, a finite status (battery fraction in
[0, 1]); otherwise check() raises (a crash).
"""

from __future__ import annotations

import math
import struct

from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2
from pymavlink.generator.mavcrc import x25crc

from companion.link.pymavlink_link import guid_options_problem
from companion.link.transport import receive
from companion.link.vehicle_state import VehicleState

NAME = "companion_mavlink"
VEHICLE = (1, 1)
MESSAGES = [mav2.MAVLink_heartbeat_message, mav2.MAVLink_sys_status_message,
            mav2.MAVLink_param_value_message, mav2.MAVLink_local_position_ned_message,
            mav2.MAVLink_global_position_int_message, mav2.MAVLink_command_ack_message,
            mav2.MAVLink_battery_status_message, mav2.MAVLink_autopilot_version_message,
            mav2.MAVLink_extended_sys_state_message, mav2.MAVLink_statustext_message,
            mav2.MAVLink_attitude_message]
_F32_MAX = 3.4028234663852886e38
_FLOATS = [math.nan, -math.nan, math.inf, -math.inf, _F32_MAX, -_F32_MAX, 1e30, -1e30, 1e-45, 0.0, -0.0, 8.0]
_INT_RANGE = {"B": (0, 2**8 - 1), "b": (-2**7, 2**7 - 1), "H": (0, 2**16 - 1), "h": (-2**15, 2**15 - 1),
              "I": (0, 2**32 - 1), "i": (-2**31, 2**31 - 1), "Q": (0, 2**64 - 1), "q": (-2**63, 2**63 - 1)}
_INTS = {c: sorted(x for x in {lo, hi, -1, 0, 1, 2, 3, 4, 5, 6, 8, 12, 99, 100, 101, 127, 250, 255, 512, 65535}
                   if lo <= x <= hi) for c, (lo, hi) in _INT_RANGE.items()}
_STRINGS = [b"GUID_OPTIONS", b"COM_OF_LOSS_T", b"COM_OBL_RC_ACT", b"sentinel", b"\xff\xfe\x80", b"", b"\x00" * 16]
_state: VehicleState | None = None


def _codes(fmt: str) -> list[str]:
    """The struct code of each item a format (un)packs ("12s" is one item, "4H" four)."""
    out, count = [], ""
    for ch in fmt.lstrip("<"):
        if ch.isdigit():
            count += ch
            continue
        out.extend([count + ch] if ch == "s" else [ch] * int(count or 1))
        count = ""
    return out


def _template(cls) -> bytes:
    """A sane payload of cls, as a PX4 vehicle would send it."""
    v = mav2.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
    sane = {
        "HEARTBEAT": v.heartbeat_encode(2, 12, 129, 6 << 16, 4),
        "SYS_STATUS": v.sys_status_encode(0, 0, 0, 500, 12000, -1, 50, 0, 0, 0, 0, 0, 0),
        "PARAM_VALUE": v.param_value_encode(b"GUID_OPTIONS", 8.0, 9, 1000, 3),
        "LOCAL_POSITION_NED": v.local_position_ned_encode(10, 0.5, -0.5, -1.5, 0.1, 0.0, 0.0),
        "GLOBAL_POSITION_INT": v.global_position_int_encode(10, 473977418, 85455940, 490000, 1500, 0, 0, 0, 0),
        "COMMAND_ACK": v.command_ack_encode(400, 0),
        "BATTERY_STATUS": v.battery_status_encode(0, 0, 0, 2500, [4000] * 10, -1, -1, -1, 70),
        "AUTOPILOT_VERSION": v.autopilot_version_encode(0, 0x010F0000, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0),
        "EXTENDED_SYS_STATE": v.extended_sys_state_encode(0, 2),
        "STATUSTEXT": v.statustext_encode(6, b"Takeoff detected"),
        "ATTITUDE": v.attitude_encode(10, 0.01, -0.02, 1.0, 0.0, 0.0, 0.0),
    }[cls.msgname]
    payload = bytes(sane.pack(v))[10:-2]            # MAVLink 2 trims trailing zeros: pad them back
    return payload + bytes(cls.unpacker.size - len(payload))


_LAYOUT = [(cls, _codes(cls.unpacker.format), _template(cls)) for cls in MESSAGES]


def _special(code: str, k: int):
    """The k-th special value for a field of struct code ``code``."""
    if code in ("f", "d"):
        return _FLOATS[k % len(_FLOATS)]
    if code.endswith("s"):
        return _STRINGS[k % len(_STRINGS)]
    ints = _INTS[code]
    return ints[k % len(ints)]


def _frame(payload: bytes, cls, sysid: int, compid: int, seq: int, trim: bool) -> bytearray:
    """A MAVLink 2 frame of payload with a valid CRC (trailing zeros trimmed as pymavlink does)."""
    if trim:
        payload = payload.rstrip(b"\x00") or payload[:1]
    msgid = cls.id
    head = bytes((0xFD, len(payload), 0, 0, seq, sysid, compid, msgid & 0xFF, msgid >> 8 & 0xFF, msgid >> 16))
    frame = bytearray(head + payload + b"\x00\x00")
    _recrc(frame)
    return frame


_IDS = [VEHICLE, VEHICLE, VEHICLE, (1, 190), (2, 1), (255, 190)]


def _message_frame(c: bytes, raw: bytes) -> bytearray:
    """One frame from 12 choice bytes ``c`` and random bytes ``raw``: a message the link reads
    (sane, or its payload from raw), up to 3 fields set to special values, its ids and seq."""
    cls, codes, template = _LAYOUT[c[0] % len(_LAYOUT)]
    size = cls.unpacker.size
    payload = (raw + bytes(size))[:size] if c[1] & 1 else template
    vals = list(cls.unpacker.unpack(payload))
    for j in range(c[2] % 4):                        # field mutations: NaN, inf, huge, bad enums, bad bytes
        i = c[3 + 2 * j] % len(vals)
        vals[i] = _special(codes[i], c[4 + 2 * j])
    try:
        payload = cls.unpacker.pack(*vals)
    except (struct.error, OverflowError):             # a double that float32 cannot hold
        payload = template
    sysid, compid = _IDS[c[9] % len(_IDS)]
    return _frame(payload, cls, sysid, compid, c[10], bool(c[1] & 2))


def _recrc(frame: bytearray) -> None:
    """Make a MAVLink 2 frame's CRC valid again (after its header or payload was mutated)."""
    if len(frame) < 12 or frame[0] != 0xFD:
        return
    n = frame[1]
    if len(frame) < 12 + n:
        return
    cls = mav2.mavlink_map.get(frame[7] | frame[8] << 8 | frame[9] << 16)
    if cls is None:
        return
    crc = x25crc(bytes(frame[1:10 + n]))
    crc.accumulate(bytes((cls.crc_extra,)))
    frame[10 + n:12 + n] = crc.crc.to_bytes(2, "little")


_HOW = ["none", "none", "none", "bytes", "bytes", "crc", "truncate", "double", "junk", "len"]


def _mutated(args: tuple[bytes, bytes, bytes]) -> bytes:
    """A frame (`_message_frame`) then mutated as choice byte c[11] says, with raw bytes r."""
    c, raw, r = args
    frame = _message_frame(c, raw)
    how = _HOW[c[11] % len(_HOW)]
    if how == "bytes" and len(frame) > 12:           # payload bytes mutated, CRC valid again
        for j in range(0, min(len(r), 8), 2):
            frame[10 + r[j] % (len(frame) - 12)] = r[j + 1] if j + 1 < len(r) else 0
        _recrc(frame)
    elif how == "crc":
        frame[-1] ^= (r[0] if r else 0) | 1
    elif how == "truncate":
        frame = frame[:(r[0] if r else 0) % len(frame)]
    elif how == "double":
        frame += _message_frame(r.ljust(12, b"\x01")[:12], r[12:])
    elif how == "junk":
        frame += r[:40] or b"\x00"
    elif how == "len":
        frame[1] = r[0] if r else 0
        _recrc(frame)
    return bytes(frame)


def strategy():
    frames = st.tuples(st.binary(min_size=12, max_size=12), st.binary(max_size=80),
                       st.binary(max_size=48)).map(_mutated)
    return st.one_of(frames, frames, frames, frames, st.binary(max_size=300),
                     st.binary(max_size=20).map(lambda b: b"\xfd" + b))


def setup() -> None:
    """A state following a PX4 vehicle (its heartbeat and a position), as after connect."""
    global _state
    _state = VehicleState(lambda: 0.0, 0, 1.5)
    veh = mav2.MAVLink(None, srcSystem=VEHICLE[0], srcComponent=VEHICLE[1])
    parser = _parser()
    for msg in (veh.heartbeat_encode(2, 12, 1, 0, 4), veh.local_position_ned_encode(0, 1.0, 2.0, -3.0, 0, 0, 0)):
        receive(parser, _state, bytes(msg.pack(veh)))
    assert _state.target == VEHICLE and _state.autopilot == "px4" and _state.lpos is not None


def _parser() -> mav2.MAVLink:
    p = mav2.MAVLink(None, srcSystem=255, srcComponent=191)
    p.robust_parsing = True
    return p


def _check_state(s: VehicleState) -> None:
    """The invariants of the vehicle's state after any input (AssertionError = a crash)."""
    if s.target != VEHICLE or s.autopilot != "px4":
        raise AssertionError(f"target changed: {s.target} {s.autopilot}")
    v = s.status()
    for name in ("battery_v", "battery_remaining", "altitude_m"):
        x = getattr(v, name)
        if x is not None and not math.isfinite(x):
            raise AssertionError(f"status.{name} = {x!r}")
    if v.p_ned is None or not all(math.isfinite(x) for x in v.p_ned):
        raise AssertionError(f"status.p_ned = {v.p_ned!r}")
    if v.battery_remaining is not None and not 0.0 <= v.battery_remaining <= 1.0:
        raise AssertionError(f"status.battery_remaining = {v.battery_remaining!r}")
    if not isinstance(v.mode, str) or not isinstance(v.landed_state, str):
        raise AssertionError(f"status mode / landed_state: {v.mode!r} {v.landed_state!r}")
    _ = s.firmware


def check(data: bytes) -> str:
    if _state is None:
        setup()
    s = _state
    assert s is not None
    out = receive(_parser(), s, data)                 # a fresh parser: one datagram, no carry-over
    for name in ("GUID_OPTIONS",):
        got = s.params.pop(name, None)                # judged as preflight would, then forgotten
        if got is not None:
            problem = guid_options_problem(got[0])
            if not isinstance(problem, str) or (not math.isfinite(got[0]) and not problem):
                raise AssertionError(f"GUID_OPTIONS {got[0]!r}: {problem!r}")
    _check_state(s)
    if out is None:
        return "accepted"                             # skipped undecoded: an id the link does not use
    if not out:
        return "rejected: incomplete"
    bad = [r for r in out if r]
    return f"rejected: {bad[0]}" if bad else "accepted"
