"""Parameter store of the emulated autopilot (names, MAVLink types, ranges) and the two ways
autopilots put integers into PARAM_VALUE's float field.

PX4 sends integer parameters *bytewise* (the int32's bytes reinterpreted as a float32,
MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE); ArduPilot *casts* them to float
(PARAM_ENCODE_C_CAST). A client that decodes the wrong way reads nonsense, as with the
real autopilots. Int32 values whose bit pattern is a signalling NaN (0x7F800001..0x7FBFFFFF
and -8388607..-4194305) do not survive a trip through a Python float (the quiet bit gets
set), as in any client that keeps param_value in a double; no parameter here comes near.

Deviation: PX4 and ArduPilot accept any value in PARAM_SET (ranges are metadata); the
emulation refuses non-finite and out-of-range values (it replies with the unchanged value),
so that a typo in a test shows.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass

# MAV_PARAM_TYPE
UINT8, INT8, UINT16, INT16, UINT32, INT32 = 1, 2, 3, 4, 5, 6
REAL32 = 9
_INT_TYPES = (UINT8, INT8, UINT16, INT16, UINT32, INT32)
_PACK_I32 = struct.Struct("<i")
_PACK_F32 = struct.Struct("<f")


@dataclass(frozen=True, slots=True)
class ParamDef:
    """One parameter: name (<= 16 chars), MAV_PARAM_TYPE, default, [lo, hi], unit and meaning."""

    name: str
    ptype: int
    default: float
    lo: float
    hi: float
    doc: str

    def __post_init__(self) -> None:
        if not 0 < len(self.name) <= 16:
            raise ValueError(f"ParamDef.name: expected 1..16 chars, got {self.name!r}")
        if not self.lo <= self.default <= self.hi:
            raise ValueError(f"ParamDef {self.name}: default {self.default} outside "
                             f"[{self.lo}, {self.hi}]")

    def accepts(self, value: object) -> bool:
        """True if `value` is a finite number in [lo, hi] (an integer for integer types)."""
        try:
            v = float(value)                        # type: ignore[arg-type]
        except (TypeError, ValueError):
            return False
        if not math.isfinite(v) or not self.lo <= v <= self.hi:
            return False
        return self.ptype not in _INT_TYPES or v == round(v)

    def expected(self) -> str:
        """What `accepts` takes, for error messages."""
        kind = "an integer" if self.ptype in _INT_TYPES else "a finite number"
        return f"{kind} in [{self.lo:g}, {self.hi:g}] ({self.doc})"


class ParamStore:
    """Ordered parameters with typed values; `get` is a dict lookup (cheap)."""

    __slots__ = ("_defs", "_index", "_values", "version")

    def __init__(self, defs: list[ParamDef], overrides: dict | None = None) -> None:
        self._defs = list(defs)
        self._index = {d.name: i for i, d in enumerate(self._defs)}
        self._values = {d.name: self._typed(d, d.default) for d in self._defs}
        self.version = 0                 # bumped on every change (consumers re-read gains)
        for name, value in (overrides or {}).items():
            if name not in self._index:
                raise ValueError(f"autopilot params: unknown parameter {name!r} "
                                 f"(known: {', '.join(sorted(self._index))})")
            if not self.set(name, value):
                d = self._defs[self._index[name]]
                raise ValueError(f"autopilot params: {name} expected a finite number in "
                                 f"[{d.lo}, {d.hi}], got {value!r}")

    @staticmethod
    def _typed(d: ParamDef, value: float) -> float | int:
        return int(round(value)) if d.ptype in _INT_TYPES else float(value)

    def __len__(self) -> int:
        return len(self._defs)

    def __contains__(self, name: str) -> bool:
        return name in self._index

    def get(self, name: str) -> float | int:
        return self._values[name]

    def definition(self, index: int) -> ParamDef:
        return self._defs[index]

    def index_of(self, name: str) -> int:
        """Index of `name`, or -1 if unknown."""
        return self._index.get(name, -1)

    def set(self, name: str, value: float) -> bool:
        """Set `name` (known) to `value`; False (unchanged) if non-finite or out of range."""
        d = self._defs[self._index[name]]
        if not d.accepts(value):
            return False
        self._values[name] = self._typed(d, float(value))
        self.version += 1
        return True

    def names(self) -> list[str]:
        return [d.name for d in self._defs]


def encode_wire(value: float | int, ptype: int, *, bytewise: bool) -> float:
    """PARAM_VALUE.param_value for a parameter value (bytewise: PX4, else C cast)."""
    if ptype in _INT_TYPES and bytewise:
        return _PACK_F32.unpack(_PACK_I32.pack(int(value)))[0]
    return float(value)


def decode_wire(wire: float, ptype: int, *, bytewise: bool) -> float:
    """Inverse of `encode_wire` for PARAM_SET.param_value."""
    if ptype in _INT_TYPES and bytewise:          # every float32 bit pattern is an int32
        return float(_PACK_I32.unpack(_PACK_F32.pack(wire))[0])
    return float(wire)
