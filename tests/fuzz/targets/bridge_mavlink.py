"""Fuzz target: the sim bridge's MAVLink receiver (issue #13 item 3).

One input = (vehicle, bytes of one UDP datagram), fed as `VehicleEndpoint._receive` feeds a
datagram (`VehicleEndpoint._datagram`: `mavlink_frames.split_frames`, the dialect's decode with
CRC / signature checks, target checks, the per-peer request limits, the handlers and the
emulated autopilot), without the socket and without `_receive`'s catch-all, so that any
exception in the parse and dispatch is a crash. Then, as the bridge loop does next, the
autopilot steps (`EmulatedAutopilot.step`, whose `ActuatorDemand` refuses non-finite rates and
a throttle outside [0, 1]) and the endpoint sends what is due (`send_telemetry`; streams at
1 Hz unless a message changed them), when a frame was decoded. Three vehicles:
PX4 (common), ArduPilot (ardupilotmega) and PX4 with MAVLink 2 signing; each is rebuilt every
1000 inputs so that a terminated or disarmed vehicle does not stop the coverage. Loop time
advances 50 ms per input (below the request limits: those are the unit tests' business).

Inputs (`strategy`): valid MAVLink 2 (and v1 where the id fits) frames of every message the
bridge handles (HEARTBEAT, COMMAND_LONG / COMMAND_INT with every command the personalities
know and others, SET_MODE, SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED,
PARAM_REQUEST_LIST / _READ, PARAM_SET with real and odd names and NaN / inf / huge values,
REQUEST_DATA_STREAM, TIMESYNC) and one it ignores (MISSION_REQUEST_LIST), for this system,
another or broadcast, signed with the right key, a wrong one or not; fields from their full
wire range plus NaN, inf, float32 max, 0, -1; then a frame may have payload bytes mutated with
the CRC made valid again, its CRC broken, be truncated, doubled or followed by junk; plus
random bytes.

Outcomes: "accepted" (decoded and acted on, no counter of refusal moved); "rejected: <counter>"
with the endpoint's or the autopilot's counter that moved ("rx_bad_crc", "rx_wrong_target",
"rx_ignored", "cmd_refused", "cmd_unsupported", "param_unknown", "param_rejected",
"sp_reject_<reason>", ...; command numbers stripped) or "rejected: no frame". After every input
each vehicle's parameters are finite numbers, else check() raises.
"""

from __future__ import annotations

import itertools
import math
import random
import re
import socket
import struct

from hypothesis import strategies as st
from pymavlink.dialects.v10 import ardupilotmega as apm1
from pymavlink.dialects.v20 import ardupilotmega as apm2
from pymavlink.generator.mavcrc import x25crc

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.autopilot.telemetry import DEFAULT_RATES
from sim_bridge.mavlink_endpoint import VehicleEndpoint
from sim_bridge.plant import Plant, PlantParams

NAME = "bridge_mavlink"
KEY = bytes(range(32))
WRONG_KEY = bytes(32)
VEHICLES = ("px4", "ardupilot", "px4_signed")
RESET_EVERY = 1000
DT = 0.05                     # [s] of loop time per input
COMMANDS = [400, 176, 21, 22, 20, 185, 179, 512, 520, 511, 410, 246, 0, 16, 300, 65535]
PARAM_NAMES = [b"MPC_TILTMAX_AIR", b"COM_OF_LOSS_T", b"MAV_SYS_ID", b"BAT1_N_CELLS", b"SYS_AUTOSTART",
               b"ANGLE_MAX", b"GUID_OPTIONS", b"GUID_TIMEOUT", b"SYSID_THISMAV", b"FS_GCS_ENABLE",
               b"WPNAV_SPEED", b"nosuch", b"", b"\xff\xfe", b"MPC_TILTMAX_AIR\x00junk", b"A" * 16]
MESSAGES = [apm2.MAVLink_heartbeat_message, apm2.MAVLink_command_long_message,
            apm2.MAVLink_command_int_message, apm2.MAVLink_set_mode_message,
            apm2.MAVLink_set_attitude_target_message, apm2.MAVLink_set_position_target_local_ned_message,
            apm2.MAVLink_param_request_list_message, apm2.MAVLink_param_request_read_message,
            apm2.MAVLink_param_set_message, apm2.MAVLink_request_data_stream_message,
            apm2.MAVLink_timesync_message, apm2.MAVLink_mission_request_list_message]
_INT_RANGE = {"uint8_t": (0, 2**8 - 1), "int8_t": (-2**7, 2**7 - 1), "uint16_t": (0, 2**16 - 1),
              "int16_t": (-2**15, 2**15 - 1), "uint32_t": (0, 2**32 - 1), "int32_t": (-2**31, 2**31 - 1),
              "uint64_t": (0, 2**64 - 1), "int64_t": (-2**63, 2**63 - 1)}
_F32_MAX = 3.4028234663852886e38
_REFUSALS = ("rx_bad_", "rx_wrong_target", "rx_ignored", "rx_rate_limited", "cmd_unsupported",
             "param_unknown", "param_rejected", "sp_reject_", "tx_encode_error")
_ACK = re.compile(r"cmd_\d+_result_(\d+)")
_serial = itertools.count()     # mixed into each seed: a run is still a function of --seed
_t = 0.0
_n = 0
_vehicles: dict[str, tuple] = {}
_port: dict[str, int] = {}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _build(name: str) -> tuple:
    old = _vehicles.get(name)
    if old is not None:
        old[0].close()
    pp = PlantParams()
    plant = Plant(pp, Plant.hover_state(pp, [0.0, 0.0, -1.0]), integrator="rk2")
    ap = EmulatedAutopilot("ardupilot" if name == "ardupilot" else "px4", pp, airborne=True)
    if name not in _port:
        _port[name] = _free_port()
    ep = VehicleEndpoint(ap, bind=f"127.0.0.1:{_port[name]}", remote="", rates=dict.fromkeys(DEFAULT_RATES, 1.0),
                         signing_key=KEY if name == "px4_signed" else None)
    _vehicles[name] = (ep, ap, plant)
    return _vehicles[name]


def setup() -> None:
    global _t, _n
    _t, _n = 0.0, 0
    for name in VEHICLES:
        _build(name)


def teardown() -> None:
    for ep, _, _ in _vehicles.values():
        ep.close()
    _vehicles.clear()


# --------------------------------------------------------------------------- strategy
# Hypothesis draws a seed and the frame is built from it with random.Random: drawing every field
# through hypothesis cost ~9 ms an input (87/s); the mutations are the same, the input passed to
# check() is the datagram itself (a crash's repr reproduces it).

_SPECIAL_F = [math.nan, math.inf, -math.inf, _F32_MAX, -_F32_MAX, 1e-45, 0.0, -0.0, 1.0, -1.0, 0.5]


def _float(r) -> float:
    k = r.random()
    if k < 0.3:
        return r.choice(_SPECIAL_F)
    if k < 0.6:
        return struct.unpack("<f", r.randbytes(4))[0]
    return r.uniform(-10.0, 10.0)


def _int(r, typ: str, name: str) -> int:
    lo, hi = _INT_RANGE[typ]
    if name == "command" and r.random() < 0.8:
        return r.choice(COMMANDS)
    if name in ("target_system", "target_component"):
        return r.choice([1, 1, 1, 1, 1, 1, 1, 0, 2, 255])
    if r.random() < 0.5:
        return r.choice([x for x in (lo, hi, 0, 1, 2, 3, 4, 6, 10, 12, 20, 30, 127, 255, -1) if lo <= x <= hi])
    return r.randint(lo, hi)


def _field(r, typ: str, length: int, name: str):
    if typ == "char":
        return r.choice(PARAM_NAMES) if r.random() < 0.7 else r.randbytes(r.randint(0, length))
    if typ in ("float", "double"):
        if name in ("param1", "param2", "param3") and r.random() < 0.3:
            one = lambda: r.choice([1.0, 0.0, 21196.0, 4.0, 6.0, 1e9, -1.0])  # noqa: E731
        else:
            one = lambda: _float(r)  # noqa: E731
    else:
        one = lambda: _int(r, typ, name)  # noqa: E731
    return [one() for _ in range(length)] if length else one()


def _frame(r) -> bytes:
    cls = r.choice(MESSAGES)
    # fieldtypes follow fieldnames (declaration order), array_lengths ordered_fieldnames (wire order)
    args = {f: _field(r, t, cls.array_lengths[cls.ordered_fieldnames.index(f)], f)
            for t, f in zip(cls.fieldtypes, cls.fieldnames, strict=True)}
    sysid, compid = r.choice([(255, 190), (255, 190), (1, 1), (2, 1), (0, 0)])
    v1 = r.random() < 0.15
    dialect = apm1 if v1 else apm2
    mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = r.randint(0, 255)
    sign = "none" if v1 else r.choice(["none", "none", "none", "none", "key", "key", "wrong"])
    if sign != "none":
        mav.signing.secret_key = KEY if sign == "key" else WRONG_KEY
        mav.signing.sign_outgoing = True
        mav.signing.link_id = r.randint(0, 3)
        mav.signing.timestamp = r.choice([1, 10**12, 2**48 - 1])
    try:
        msg = getattr(dialect, cls.__name__)(*[args[f] for f in cls.fieldnames])
        return bytes(msg.pack(mav))
    except (struct.error, OverflowError, TypeError, ValueError, AttributeError):
        return bytes(apm2.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3).pack(mav))


def _recrc(frame: bytearray) -> None:
    """Make a frame's CRC valid again after its payload was mutated (v1 or v2)."""
    if len(frame) < 8:
        return
    n = frame[1]
    if frame[0] == 0xFD and len(frame) >= 12 + n:
        msgid, end = frame[7] | frame[8] << 8 | frame[9] << 16, 10 + n
    elif frame[0] == 0xFE and len(frame) >= 8 + n:
        msgid, end = frame[5], 6 + n
    else:
        return
    cls = apm2.mavlink_map.get(msgid)
    if cls is None:
        return
    crc = x25crc(bytes(frame[1:end]))
    crc.accumulate(bytes((cls.crc_extra,)))
    frame[end:end + 2] = crc.crc.to_bytes(2, "little")


def _mutated(seed_value: int) -> bytes:
    r = random.Random(f"{seed_value}/{next(_serial)}")   # hypothesis draws seed 0 ~18 % of the time
    frame = bytearray(_frame(r))
    how = r.choice(["none", "none", "none", "payload", "payload", "crc", "truncate", "double", "junk",
                    "len", "flags"])
    if how == "payload" and len(frame) > 12:
        for _ in range(r.randint(1, 4)):
            frame[r.randint(6, len(frame) - 3)] = r.randint(0, 255)
        _recrc(frame)
    elif how == "crc":
        frame[-1] ^= r.randint(1, 255)
    elif how == "truncate":
        frame = frame[:r.randint(0, len(frame) - 1)]
    elif how == "double":
        frame += _frame(r)
    elif how == "junk":
        frame += r.randbytes(r.randint(1, 40))
    elif how == "len" and len(frame) > 2:
        frame[1] = r.randint(0, 255)
        _recrc(frame)
    elif how == "flags" and frame[:1] == b"\xfd":
        frame[2] = r.randint(0, 255)
    return bytes(frame)


def _datagram(choice: tuple[int, int, bytes]) -> bytes:
    k, seed_value, raw = choice
    if k < 85:                                  # 85 %: (mutated) frames
        return _mutated(seed_value)
    return raw if k < 93 else b"\xfd" + raw[:40]  # random bytes, random bytes after a v2 magic


def strategy():
    data = st.tuples(st.integers(0, 99), st.integers(0, 2**63), st.binary(max_size=300)).map(_datagram)
    return st.tuples(st.sampled_from(VEHICLES), data)


# --------------------------------------------------------------------------- check

def _moved(before: dict, after: dict) -> list[str]:
    return [k for k, v in after.items() if v != before.get(k, 0)]


def _reason(keys: list[str]) -> str | None:
    for k in keys:
        m = _ACK.fullmatch(k)
        if m is not None and m.group(1) != "0":
            return "cmd_unsupported" if m.group(1) == "3" else "cmd_refused"
    for k in keys:
        if k.startswith(_REFUSALS):
            return k
    return None


def check(data) -> str:
    global _t, _n
    name, datagram = data
    _n += 1
    if _n % RESET_EVERY == 0:
        for n in VEHICLES:
            _build(n)
    ep, ap, plant = _vehicles[name]
    _t += DT
    before, ap_before = dict(ep.counters), dict(getattr(ap, "counters", {}))
    ep._now = _t
    ep._datagram(_t, datagram)                  # the dispatch _receive runs (its catch-all left out)
    if ep.counters["rx_msgs"] != before["rx_msgs"]:   # something was decoded: what the loop does next
        ap.step(_t, 1e-3, plant)                # raises if a setpoint made the demand non-finite
        ep.send_telemetry(_t, plant)
    ps = ap.params
    for i in range(len(ps)):
        d = ps.definition(i)
        v = ps.get(d.name)
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise AssertionError(f"parameter {d.name} = {v!r} after {datagram!r}")
    moved = _moved(before, ep.counters) + [k for k in _moved(ap_before, getattr(ap, "counters", {}))]
    reason = _reason(moved)
    if reason is not None:
        return f"rejected: {reason}"
    if ep.counters["rx_msgs"] == before["rx_msgs"]:
        return "rejected: no frame"
    return "accepted"
