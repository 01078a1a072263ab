"""Fuzz target: the payload parser of the zenoh fault key ``<ns>/sim/fault`` (issue #13 item 3).

One input = the bytes of one payload, taken as the bridge takes it: the subscriber's form check
(`sim_bridge.zenoh_session._parse_fault`, what `FaultListener._on_sample` runs on zenoh's
thread: size, UTF-8, JSON without NaN/inf, an object with a 'kind', a finite 'duration'), then
the loop's `sim_bridge.faults.fault_from_message` (every field: kinds, keys, finite numbers,
ranges, vehicle index; 3 vehicles here), then what the loop does with a fault (a
`FaultSchedule` evaluated before, during and after it), whose state must stay finite.

Inputs (`strategy`): JSON objects of every fault kind with every key, values drawn from valid
ones and mutated (huge floats and 400-digit integers, -0, negative, NaN / Infinity literals,
booleans, strings, lists, nested objects, unknown keys and kinds), serialised as JSON (or with
a byte flipped, truncated, re-encoded as UTF-16, padded past the size limit); plus arbitrary
bytes and nested junk.

Outcomes: "accepted" (a fault the loop applies) or "rejected: <reason>" with the listener's
reason (`FAULT_REJECT_REASONS`: too_large, utf8, json, not_object, kind, duration, non_finite)
or the bridge's (`sim_bridge.faults.REJECT_REASONS`). A `FaultSpecError` without a known reason,
any other exception, or a non-finite fault state is a crash.
"""

from __future__ import annotations

import itertools
import json
import math
import random

from hypothesis import strategies as st

from sim_bridge.faults import KINDS, REJECT_REASONS, FaultSchedule, FaultSpecError, fault_from_message
from sim_bridge.zenoh_session import FAULT_REJECT_REASONS, MalformedFaultError, _parse_fault

NAME = "fault_json"
VEHICLES = 3
NOW = 12.5                      # [s] loop time the message arrives at
_serial = itertools.count()     # mixed into each seed: a run is still a function of --seed
KEYS = ("kind", "value", "start", "duration", "force", "direction", "vehicle")


# Hypothesis draws a seed and the payload is built from it with random.Random (drawing each
# field through hypothesis' recursive strategies ran at 16 inputs/s on a loaded machine); the
# input passed to check() is the payload itself (a crash's repr reproduces it).

_ODD_NUMBERS = [0, 0.0, -0.0, 1, 0.5, 1e-300, 1e7, 1e7 + 1, 1e308, -1e308, 2**53 + 1, 10**400,
                -(10**400), 10**4000, 1000.0, 1000.5, -1000.5]


def _number(r):
    k = r.random()
    if k < 0.25:
        return r.choice(_ODD_NUMBERS)
    if k < 0.4:
        return r.randint(-10, 10)
    if k < 0.5:
        return r.uniform(-1e300, 1e300)
    return round(r.uniform(-100.0, 100.0), r.randint(0, 6))


def _junk(r, depth: int = 0):
    k = r.random()
    if depth < 3 and k < 0.2:
        return [_junk(r, depth + 1) for _ in range(r.randint(0, 4))]
    if depth < 3 and k < 0.35:
        return {r.choice(["a", "kind", "value", "", "x" * 5]): _junk(r, depth + 1) for _ in range(r.randint(0, 3))}
    return r.choice([None, True, False, "", "3", "gust", "\u00e9\u0000", _number(r)])


def _good(r, kind: str, key: str):
    """A value that is valid for `key` of `kind` (most of the time the message stays valid)."""
    if key == "value":
        if kind == "thrust_loss":
            return r.choice([r.random(), [r.random()]])
        if kind == "gust":
            return [round(r.uniform(-5, 5), 3) for _ in range(3)]
        return None
    if key in ("start", "duration"):
        return r.choice([None, round(r.uniform(0.0, 100.0), 3), r.randint(1, 50)])
    if key == "force":
        return round(r.uniform(-10, 10), 3)
    if key == "direction":
        return [r.randint(-2, 2) for _ in range(3)]
    return r.choice([None, 0, 1, 2])                  # vehicle


def _bad(r, key: str):
    k = r.random()
    if k < 0.45:
        return _number(r)
    if k < 0.65 and key in ("value", "direction"):
        return [_number(r) for _ in range(r.randint(0, 4))]
    if k < 0.8 and key == "vehicle":
        return r.choice([-1, 3, 4, 10**400, True, 1.0, [0]])
    return _junk(r)


def _fault_obj(r) -> dict:
    k = r.random()
    kind = r.choice(KINDS) if k < 0.85 else (r.choice(["", "GUST", "meteor", " gust"]) if k < 0.95 else _junk(r))
    obj: dict = {"kind": kind}
    mutate = r.random() < 0.6                          # 40 %: every field valid
    for key in KEYS[1:]:
        if key in ("force", "direction") and (kind != "gust" or r.random() < 0.5) and not (mutate and r.random() < 0.2):
            continue
        if r.random() < 0.4:
            continue
        obj[key] = _bad(r, key) if mutate and r.random() < 0.35 else _good(r, str(kind), key)
    if "force" in obj or "direction" in obj:
        if not mutate:
            obj.pop("value", None)
            obj.setdefault("force", _good(r, "gust", "force"))
            obj.setdefault("direction", [1, 0, 0])
    if mutate and r.random() < 0.1:
        obj[r.choice(["colour", "Kind", "", "values", "x" * 30])] = _junk(r)
    return obj


def _payload(seed_value: int) -> bytes:
    r = random.Random(f"{seed_value}/{next(_serial)}")   # hypothesis draws seed 0 ~18 % of the time
    obj = _fault_obj(r)
    text = json.dumps(obj)                           # 10**400 goes out as its digits, floats as repr
    how = r.choice(["none"] * 8 + ["nan", "flip", "truncate", "utf16", "pad", "wrap", "deep"])
    if how == "nan":
        text = text.replace("0.5", r.choice(["NaN", "Infinity", "-Infinity", "1e400", "-0"]), 1)
    elif how == "wrap":
        text = r.choice(["[%s]", '{"kind": %s}', "%s %s", '"%s"']).replace("%s", text)
    elif how == "deep":
        n = r.choice([10, 100, 3000])
        text = text[:-1] + ', "value": ' + "[" * n + "]" * n + "}"
    data = text.encode()
    if how == "flip" and data:
        i = r.randint(0, len(data) - 1)
        data = data[:i] + bytes([r.randint(0, 255)]) + data[i + 1:]
    elif how == "truncate":
        data = data[:r.randint(0, len(data))]
    elif how == "utf16":
        data = text.encode("utf-16")
    elif how == "pad":
        data = data[:-1] + b" " * r.choice([100, 4096]) + data[-1:]
    return data


def _input(choice: tuple[int, int, bytes]) -> bytes:
    k, seed_value, raw = choice
    if k < 85:                                       # 85 %: (mutated) fault objects
        return _payload(seed_value)
    if k < 93:
        return raw                                   # arbitrary bytes
    return json.dumps(_junk(random.Random(f"{seed_value}/{next(_serial)}"))).encode()   # nested junk, valid JSON


def strategy():
    return st.tuples(st.integers(0, 99), st.integers(0, 2**63), st.binary(max_size=200)).map(_input)


def check(data: bytes) -> str:
    try:
        msg = _parse_fault(data)                     # the subscriber's form check
    except MalformedFaultError as exc:
        if exc.reason not in FAULT_REJECT_REASONS:
            raise AssertionError(f"listener reason {exc.reason!r} not in FAULT_REJECT_REASONS") from None
        return f"rejected: {exc.reason}"
    try:
        fault = fault_from_message(msg, NOW, vehicles=VEHICLES)   # the loop's
    except FaultSpecError as exc:
        if exc.reason not in REJECT_REASONS:
            raise AssertionError(f"bridge reason {exc.reason!r} not in REJECT_REASONS") from None
        return f"rejected: {exc.reason}"
    sched = FaultSchedule([fault])
    end = fault.start + fault.duration
    for t in (0.0, fault.start, fault.start + min(fault.duration, 1.0) / 2, end if math.isfinite(end) else 1e9):
        s = sched.at(t)
        if not (math.isfinite(s.thrust_scale) and 0.0 <= s.thrust_scale <= 1.0
                and all(math.isfinite(g) for g in s.gust_ned)):
            raise AssertionError(f"fault state not finite: {s}")
    return "accepted"
