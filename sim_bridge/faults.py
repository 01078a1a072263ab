"""Fault injection for SITL tests: what can go wrong in an arena, on a schedule or on demand.

Spec (CLI ``--fault`` and the zenoh key ``<namespace>/sim/fault``): ``KIND[=VALUE]@T[:DURATION]``

  mocap_blackout@T:D     no mocap frame is published for D s (both bodies)
  load_occlusion@T:D     the load marker is not seen for D s (the vehicle still is)
  link_loss@T:D          MAVLink traffic is dropped both ways for D s
  thrust_loss=F@T:D      the motors lose a fraction F (0..1) of their thrust for D s
  gust=FX,FY,FZ@T:D      an extra force [N, NED] on the vehicle's CoM for D s (the plant's
                         external-force input, `Plant.set_external_force`)

T is the sim time [s] the fault starts; DURATION defaults to forever. On the zenoh key the
same fields arrive as JSON: {"kind": ..., "value": ..., "start": T or null (= now),
"duration": D or null}; a gust may also say {"force": N, "direction": [x, y, z] (NED, any
length)} instead of "value". Optional "vehicle": i targets one vehicle (default all).
`fault_from_message` checks every field (no other keys; finite numbers, not booleans;
0 <= start <= 1e7 s, 0 < duration <= 1e7 s; gust components within ±1000 N; the vehicle
index exists) and raises `FaultSpecError` with a ``reason`` the bridge counts rejects by.
Faults are pure data here; the bridge loop applies them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

EDGE_S = 1e-7  # [s] a fault's edges are this much early (`Fault.active`): far below the 1 ms step
KINDS = ("mocap_blackout", "load_occlusion", "link_loss", "thrust_loss", "gust")


MESSAGE_KEYS = ("kind", "value", "start", "duration", "force", "direction", "vehicle")
MAX_TIME_S = 1e7   # [s] latest start and longest duration a fault message may give (~116 days)
GUST_MAX_N = 1e3   # [N] largest gust force component (the vehicles weigh ~10-30 N)
REJECT_REASONS = ("not_object", "kind", "unknown_key", "vehicle", "start", "duration", "value",
                  "direction")


class FaultSpecError(ValueError):
    """A fault specification that cannot be understood (says what was expected); ``reason``
    (one of `REJECT_REASONS`) is the category a rejected fault message is counted under."""

    def __init__(self, message: str, reason: str = "value") -> None:
        super().__init__(message)
        self.reason = reason


@dataclass(frozen=True, slots=True)
class Fault:
    kind: str
    start: float
    duration: float = math.inf
    value: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise FaultSpecError(f"fault kind: expected one of {', '.join(KINDS)}, got {self.kind!r}")
        if not (math.isfinite(self.start) and self.start >= 0.0):
            raise FaultSpecError(f"fault {self.kind}: start must be a time >= 0 s, got {self.start!r}")
        if not self.duration > 0.0:
            raise FaultSpecError(f"fault {self.kind}: duration must be > 0 s, got {self.duration!r}")
        if self.kind == "thrust_loss":
            if len(self.value) != 1 or not 0.0 <= self.value[0] <= 1.0:
                raise FaultSpecError(f"thrust_loss: expected a fraction in [0, 1] (thrust_loss=0.3@T), got {self.value}")
        elif self.kind == "gust":
            if len(self.value) != 3 or not all(math.isfinite(v) for v in self.value):
                raise FaultSpecError(f"gust: expected a force FX,FY,FZ [N, NED] (gust=1,0,0@T), got {self.value}")
        elif self.value:
            raise FaultSpecError(f"{self.kind}: takes no value, got {self.value}")

    def active(self, t: float) -> bool:
        """start <= t < start + duration, each edge within EDGE_S: the bridge's t is steps x dt
        (0.3 comes out 0.30000000000000004) and a start from a message was rounded elsewhere
        (a stamp + 1.0), so a frame exactly on an edge fell either side: a 0.5 s blackout
        withheld 50 or 51 frames of 100 Hz mocap (test_bridge_faults, 1 fresh-clone CI in ~10)."""
        return self.start - EDGE_S <= t < self.start + self.duration - EDGE_S


def parse_fault(spec: str) -> Fault:
    """``KIND[=VALUE]@T[:DURATION]`` → Fault (module docstring)."""
    head, at, when = spec.partition("@")
    if not at:
        raise FaultSpecError(f"fault {spec!r}: expected KIND[=VALUE]@T[:DURATION], e.g. mocap_blackout@10:0.3")
    kind, eq, val = head.partition("=")
    try:
        value = tuple(float(v) for v in val.split(",")) if eq else ()
        start_s, colon, dur_s = when.partition(":")
        start = float(start_s)
        duration = float(dur_s) if colon else math.inf
    except ValueError as exc:
        raise FaultSpecError(f"fault {spec!r}: numbers expected in VALUE, T and DURATION ({exc})") from None
    return Fault(kind.strip(), start, duration, value)


def _number(msg: dict, key: str, lo: float, hi: float, reason: str, default: float) -> float:
    """msg[key] as a float in [lo, hi] (null or absent: `default`); a bool, a string, an int too
    big for a float, NaN/inf or a value outside the range is a `FaultSpecError` with `reason`."""
    x = msg.get(key)
    if x is None:
        return default
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise FaultSpecError(f"fault message: '{key}' expected a number in [{lo:g}, {hi:g}], got "
                             f"{type(x).__name__}", reason)
    try:
        v = float(x)
    except OverflowError:
        v = math.inf if x > 0 else -math.inf
    if not (math.isfinite(v) and lo <= v <= hi):
        raise FaultSpecError(f"fault message: '{key}' expected a number in [{lo:g}, {hi:g}], got "
                             f"{_short(x)}", reason)
    return v


def _short(x) -> str:
    r = repr(x)
    return r if len(r) <= 40 else r[:37] + "..."


def _vector(x, n: int | None, reason: str = "value") -> tuple[float, ...]:
    """A JSON number or list of numbers (n of them if given) → finite floats."""
    items = [x] if isinstance(x, (int, float)) else x
    if not isinstance(items, list) or (n is not None and len(items) != n) or len(items) > 3:
        raise FaultSpecError(f"fault message: '{reason}' expected {n if n is not None else 'up to 3'} "
                             f"number(s), got {_short(x)}", reason)
    out = []
    for c in items:
        if isinstance(c, bool) or not isinstance(c, (int, float)):
            raise FaultSpecError(f"fault message: '{reason}' expected numbers, got {_short(x)}", reason)
        try:
            f = float(c)
        except OverflowError:
            f = math.inf
        if not math.isfinite(f):
            raise FaultSpecError(f"fault message: '{reason}' expected finite numbers, got {_short(x)}", reason)
        out.append(f)
    return tuple(out)


def fault_from_message(msg: dict, now: float, *, vehicles: int | None = None) -> Fault:
    """The JSON form of the zenoh fault key; ``start`` null or absent means ``now``.

    Every field is checked (`MESSAGE_KEYS`; numbers finite, not bool; ``start`` in [0,
    `MAX_TIME_S`] s, ``duration`` in (0, `MAX_TIME_S`] s or null = forever, a gust's force
    components and ``force`` at most `GUST_MAX_N` N, ``vehicle`` an index < `vehicles` when
    given). Raises `FaultSpecError` whose ``reason`` is one of `REJECT_REASONS`."""
    if not isinstance(msg, dict):
        raise FaultSpecError(f"fault message: expected a JSON object, got {type(msg).__name__}", "not_object")
    kind = msg.get("kind")
    if not isinstance(kind, str) or kind not in KINDS:
        raise FaultSpecError(f"fault message: 'kind' expected one of {', '.join(KINDS)}, got {_short(kind)}",
                             "kind")
    unknown = sorted(str(k) for k in msg if k not in MESSAGE_KEYS)
    if unknown:
        raise FaultSpecError(f"fault message: unknown key(s) {', '.join(unknown)[:60]} (expected "
                             f"{', '.join(MESSAGE_KEYS)})", "unknown_key")
    if "vehicle" in msg and msg["vehicle"] is not None:
        i = msg["vehicle"]
        if isinstance(i, bool) or not isinstance(i, int) or i < 0 or (vehicles is not None and i >= vehicles):
            raise FaultSpecError(f"fault message: 'vehicle' expected an index in 0..{(vehicles or 1000) - 1}, "
                                 f"got {_short(i)}", "vehicle")
    start = _number(msg, "start", 0.0, MAX_TIME_S, "start", now)
    duration = _number(msg, "duration", 0.0, MAX_TIME_S, "duration", math.inf)
    if not duration > 0.0:
        raise FaultSpecError("fault message: 'duration' expected > 0 s (null = forever)", "duration")
    if kind == "gust" and "force" in msg and "value" not in msg:
        (force,) = _vector(msg["force"], 1)
        d = _vector(msg.get("direction"), 3, "direction")
        n = math.sqrt(sum(c * c for c in d))
        if not (n > 0.0 and math.isfinite(n)):
            raise FaultSpecError(f"gust: expected 'direction' 3 numbers not all 0 [NED] with 'force' [N], "
                                 f"got {_short(msg.get('direction'))}", "direction")
        value = tuple(force * c / n for c in d)
    elif "value" in msg and msg["value"] is not None:
        value = _vector(msg["value"], None)
    else:
        value = ()
    if "force" in msg and kind != "gust" or "direction" in msg and "force" not in msg:
        raise FaultSpecError(f"fault message: 'force'/'direction' belong to a gust (both), got kind {kind}",
                             "value")
    if kind == "gust" and any(abs(c) > GUST_MAX_N for c in value):
        raise FaultSpecError(f"gust: force components expected within ±{GUST_MAX_N:g} N", "value")
    try:
        return Fault(kind, start, duration, value)
    except FaultSpecError as exc:
        raise FaultSpecError(str(exc), "value") from None


class FaultSchedule:
    """The faults of one vehicle; ``at(t)`` gives the combined effect now."""

    def __init__(self, faults=()) -> None:
        self.faults: list[Fault] = list(faults)

    def add(self, fault: Fault) -> None:
        self.faults.append(fault)

    def at(self, t: float) -> "FaultState":
        """The combined effect at sim time ``t`` [s]. The bridge's ``t`` only grows, so a fault
        that has ended is dropped here: a bridge that runs for hours with faults put on its key
        (the soak) keeps a short list instead of scanning every fault it ever had."""
        if any(t >= f.start + f.duration - EDGE_S for f in self.faults):
            self.faults = [f for f in self.faults if t < f.start + f.duration - EDGE_S]
        s = FaultState()
        for f in self.faults:
            if not f.active(t):
                continue
            if f.kind == "mocap_blackout":
                s.mocap_blackout = True
            elif f.kind == "load_occlusion":
                s.load_occluded = True
            elif f.kind == "link_loss":
                s.link_lost = True
            elif f.kind == "thrust_loss":
                s.thrust_scale *= 1.0 - f.value[0]
            elif f.kind == "gust":
                (gx, gy, gz), (fx, fy, fz) = s.gust_ned, f.value  # gust: a 3-vector (Fault checks it)
                s.gust_ned = (gx + fx, gy + fy, gz + fz)
        return s


@dataclass(slots=True)
class FaultState:
    mocap_blackout: bool = False
    load_occluded: bool = False
    link_lost: bool = False
    thrust_scale: float = 1.0
    gust_ned: tuple[float, float, float] = (0.0, 0.0, 0.0)
