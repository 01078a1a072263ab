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
Faults are pure data here; the bridge loop applies them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

KINDS = ("mocap_blackout", "load_occlusion", "link_loss", "thrust_loss", "gust")


class FaultSpecError(ValueError):
    """A fault specification that cannot be understood (says what was expected)."""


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
        return self.start <= t < self.start + self.duration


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


def fault_from_message(msg: dict, now: float) -> Fault:
    """The JSON form of the zenoh fault key; ``start`` null or absent means ``now``."""
    if not isinstance(msg, dict) or "kind" not in msg:
        raise FaultSpecError(f"fault message: expected an object with a 'kind', got {msg!r}")
    value = msg.get("value", ())
    if isinstance(value, (int, float)):
        value = (float(value),)
    try:
        if msg.get("kind") == "gust" and "force" in msg and "value" not in msg:
            d = [float(c) for c in msg.get("direction", ())]
            n = math.sqrt(sum(c * c for c in d)) if len(d) == 3 else 0.0
            if not n > 0.0 or not math.isfinite(n):
                raise FaultSpecError(f"gust: expected 'direction' 3 numbers not all 0 [NED] with "
                                     f"'force' [N], got {msg.get('direction')!r}")
            value = tuple(float(msg["force"]) * c / n for c in d)
        value = tuple(float(v) for v in value)
        start = now if msg.get("start") is None else float(msg["start"])
        duration = math.inf if msg.get("duration") is None else float(msg["duration"])
    except (TypeError, ValueError) as exc:
        raise FaultSpecError(f"fault message {msg!r}: {exc}") from None
    return Fault(str(msg["kind"]), start, duration, value)


class FaultSchedule:
    """The faults of one vehicle; ``at(t)`` gives the combined effect now."""

    def __init__(self, faults=()) -> None:
        self.faults: list[Fault] = list(faults)

    def add(self, fault: Fault) -> None:
        self.faults.append(fault)

    def at(self, t: float) -> "FaultState":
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
