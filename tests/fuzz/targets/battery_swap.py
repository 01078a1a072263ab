"""Fuzz target: the payload parser of the zenoh key ``<ns>/sim/battery_swap`` (issue #13 item 3).

One input = the bytes of one payload, taken as the bridge takes it
(`sim_bridge.zenoh_session.parse_battery_swap`, run on zenoh's thread by `Bridge._on_swap`;
3 vehicles here). Inputs: empty payloads, ``{}``, ``{"vehicle": i}`` with good and bad indices
(negative, past the end, floats, booleans, strings, 400-digit integers, NaN literals), unknown
keys, non-objects, nested junk, bytes flipped or truncated, UTF-16, padding past the size limit,
and arbitrary bytes.

Outcomes: "accepted" (a swap of every vehicle or of one index in 0..2) or "rejected: <reason>"
with a reason of `SWAP_REJECT_REASONS`; any other exception or an index out of range is a crash.
"""

from __future__ import annotations

import json
import random

from hypothesis import strategies as st

from sim_bridge.zenoh_session import FAULT_MAX_BYTES, SWAP_REJECT_REASONS, MalformedFaultError, parse_battery_swap

NAME = "battery_swap"
VEHICLES = 3
_VALUES = [None, 0, 1, 2, 3, -1, 2**63, 10**400, 0.0, 1.0, True, False, "0", "", [], {}, [0], {"vehicle": 0}]


def _payload(kind: int, seed: int, raw: bytes) -> bytes:
    r = random.Random(seed)
    if kind < 10:
        return raw
    if kind < 20:
        return r.choice([b"", b" ", b"{}", b"null", b"[]", b"NaN", b'{"vehicle": NaN}', b'{"vehicle": 1e400}',
                         b'{"vehicle": Infinity}', b"\xff\xfe", b"{" * 5000, b"[" * 100000])
    obj: dict = {}
    if r.random() < 0.8:
        obj["vehicle"] = r.choice(_VALUES)
    if r.random() < 0.2:
        obj[r.choice(["soc", "kind", "Vehicle", ""])] = r.choice(_VALUES)
    data = json.dumps(obj).encode() if r.random() < 0.95 else json.dumps(r.choice(_VALUES)).encode()
    k = r.random()
    if k < 0.1 and data:
        i = r.randrange(len(data))
        data = data[:i] + bytes([r.randrange(256)]) + data[i + 1:]
    elif k < 0.15:
        data = data[: r.randrange(len(data) + 1)]
    elif k < 0.2:
        data = data.decode().encode("utf-16")
    elif k < 0.22:
        data = data + b" " * (FAULT_MAX_BYTES + 1)
    return data


def strategy():
    return st.tuples(st.integers(0, 99), st.integers(0, 2**63), st.binary(max_size=64)).map(lambda c: _payload(*c))


def check(data: bytes) -> str:
    try:
        idx = parse_battery_swap(data, VEHICLES)
    except MalformedFaultError as exc:
        if exc.reason not in SWAP_REJECT_REASONS:
            raise AssertionError(f"reason {exc.reason!r} not in SWAP_REJECT_REASONS") from None
        return f"rejected: {exc.reason}"
    if idx is not None and (type(idx) is not int or not 0 <= idx < VEHICLES):
        raise AssertionError(f"index {idx!r} out of range")
    return "accepted"
