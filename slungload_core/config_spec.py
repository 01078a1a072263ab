"""The config schema machinery: `Spec` (type, unit, range of one key), the field helpers
(`_num`, `_vec`, `_enum`, `_str`, `_table`), value coercion with errors that name the key, and
the `_Section` base of the section dataclasses (slungload_core.config_sections). Used by
slungload_core.config, which loads and layers the TOML files."""

import dataclasses
import difflib
import math
import numbers
import re
import reprlib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, TypeGuard, TypeVar

import numpy as np

_SPEC = "config_spec"
_OVERRIDES = "<overrides>"


class ConfigError(ValueError):
    """A config file, overlay or override is missing, malformed or out of range."""


# --------------------------------------------------------------------------- schema
@dataclass(frozen=True, slots=True)
class Spec:
    """Schema of one config key.

    kind: "float" | "int" | "bool" | "enum" | "vec" | "float_or_enum" | "str" | "table" | "rows".
    lo/hi bound numbers, vector elements and table values (None = unbounded, ``*_open`` =
    strict); choices are the allowed strings; length is the vector length; distinct
    requires pairwise-distinct elements; key is the TOML name when it differs from the
    field name. "str": a string matching the regular expression ``pattern`` (described by
    ``what``). "table": a TOML table of entries NAME = number, NAME matching ``pattern``;
    stored as a read-only mapping, merged per entry across layers. "rows": a list (may be
    empty) of rows of ``length`` to ``max_length`` finite numbers each (e.g. waypoints
    ``[x, y, z]`` or ``[x, y, z, yaw, dwell]``); stored as a tuple of tuples of floats, a
    later layer replaces the whole list. check ("str" only): a parser of the string from
    slungload_core.endpoints (a URL, endpoints, a key file), whose ValueError refuses it (the
    runtime calls the same parser on the same value).
    """

    kind: str
    unit: str = ""
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = True
    hi_open: bool = True
    choices: tuple[str, ...] = ()
    length: int = 0
    distinct: bool = False
    key: str | None = None
    pattern: str = ""
    what: str = ""
    max_length: int = 0
    check: Callable[[str], object] | None = None

    def interval(self) -> str:
        lo = "-inf" if self.lo is None else f"{self.lo:g}"
        hi = "inf" if self.hi is None else f"{self.hi:g}"
        return f"{'(' if self.lo_open else '['}{lo}, {hi}{')' if self.hi_open else ']'}"

    def expected(self) -> str:
        unit = f" [{self.unit}]" if self.unit else ""
        number = f"a finite number in {self.interval()}{unit}"
        strings = ", ".join(repr(c) for c in self.choices)
        return {
            "float": number,
            "int": f"an integer in {self.interval()}",
            "bool": "true or false",
            "enum": f"one of {strings}",
            "float_or_enum": f"{strings} or {number}",
            "vec": f"a list of {self.length} finite numbers in {self.interval()}{unit}"
                   + (", pairwise distinct" if self.distinct else ""),
            "str": f"a string, {self.what}",
            "table": f"a table of {self.what} = {number}",
            "rows": f"a list of rows of {self.length} to {max(self.length, self.max_length)} finite numbers"
                    f" ({self.what}){unit}",
        }[self.kind]


def _spec(kind: str, unit: str = "", rng: str = "(-inf, inf)", **kw: Any) -> Any:
    """A dataclass field carrying its Spec; rng is interval notation, e.g. "[0, 1)"."""
    left, right = rng.strip()[0], rng.strip()[-1]
    lo_txt, hi_txt = (t.strip() for t in rng.strip()[1:-1].split(","))
    lo = None if lo_txt == "-inf" else float(lo_txt)
    hi = None if hi_txt == "inf" else float(hi_txt)
    spec = Spec(kind, unit, lo, hi, left == "(", right == ")", **kw)
    return field(metadata={_SPEC: spec})


def _num(unit: str, rng: str) -> Any:
    return _spec("float", unit, rng)


def _vec(unit: str, rng: str = "(-inf, inf)", **kw: Any) -> Any:
    return _spec("vec", unit, rng, length=3, **kw)


def _enum(*choices: str) -> Any:
    return _spec("enum", choices=choices)


def _str(pattern: str, what: str, check: Callable[[str], object] | None = None) -> Any:
    return _spec("str", pattern=pattern, what=what, check=check)


def _table(unit: str, rng: str, pattern: str, what: str) -> Any:
    return _spec("table", unit, rng, pattern=pattern, what=what)


def _rows(unit: str, length: int, max_length: int, what: str, rng: str = "(-inf, inf)") -> Any:
    return _spec("rows", unit, rng, length=length, max_length=max_length, what=what)


_POS, _NONNEG, _FRAC = "(0, inf)", "[0, inf)", "[0, 1)"


class _Invalid(Exception):
    """Internal: value does not match its Spec; args[0] describes what arrived, ``entry``
    the table entry at fault (None: the whole value)."""

    def __init__(self, got: str, entry: str | None = None) -> None:
        super().__init__(got)
        self.entry = entry


def _is_real(x: object) -> TypeGuard[numbers.Real]:
    if type(x) is float or type(x) is int:  # the common case, without the ABC check
        return True
    return isinstance(x, numbers.Real) and not isinstance(x, (bool, np.bool_))


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict = 3, 8, 8, 8
_REPR.maxstring, _REPR.maxother, _REPR.maxlong = 120, 120, 40


def _short(x: object) -> str:
    """repr(x) bounded in length and depth (a value can be a 900-deep TOML array or a
    400-digit integer: the message stays one short line)."""
    return _REPR.repr(x)


def _got(x: object) -> str:
    return f"{_short(x)} ({type(x).__name__})"


def _check_number(spec: Spec, x: object, what: str = "") -> float:
    if not _is_real(x):
        raise _Invalid(f"{what}{_got(x)}")
    try:
        v = float(x)
    except OverflowError:  # an integer beyond float range (about 1.8e308)
        # str() of it may be refused (over 4300 digits): its size from the bit length
        size = f" of about {int(x.bit_length() * 0.30103) + 1} digits" if isinstance(x, int) else ""
        raise _Invalid(f"{what}a number{size}, beyond any float (1.8e308)") from None
    if (not math.isfinite(v)
            or (spec.lo is not None and (v < spec.lo or (spec.lo_open and v == spec.lo)))
            or (spec.hi is not None and (v > spec.hi or (spec.hi_open and v == spec.hi)))):
        raise _Invalid(f"{what}{v!r}")
    return v


def _coerce(spec: Spec, x: object) -> object:
    """Validate x against spec and return the stored form; raise _Invalid(what arrived)."""
    kind = spec.kind
    if kind == "float":
        return _check_number(spec, x)
    if kind == "int":
        if not isinstance(x, numbers.Integral) or isinstance(x, (bool, np.bool_)):
            raise _Invalid(_got(x))
        _check_number(spec, int(x))
        return int(x)
    if kind == "bool":
        if not isinstance(x, (bool, np.bool_)):
            raise _Invalid(_got(x))
        return bool(x)
    if kind in ("enum", "float_or_enum") and isinstance(x, str):
        if x not in spec.choices:
            raise _Invalid(_got(x))
        return x
    if kind == "enum":
        raise _Invalid(_got(x))
    if kind == "float_or_enum":
        return _check_number(spec, x)
    if kind == "str":
        if not isinstance(x, str) or not re.fullmatch(spec.pattern, x):
            raise _Invalid(_got(x))
        if spec.check is not None:
            try:
                spec.check(x)
            except ValueError as exc:
                raise _Invalid(f"{_got(x)}: {exc}") from None
        return x
    if kind == "table":
        if not isinstance(x, Mapping):
            raise _Invalid(_got(x))
        out = {}
        for name, v in x.items():
            if not isinstance(name, str) or not re.fullmatch(spec.pattern, name):
                raise _Invalid(f"the name {_got(name)}", entry=str(name))
            try:
                out[name] = _check_number(spec, v)
            except _Invalid as exc:
                raise _Invalid(str(exc), entry=name) from None
        return MappingProxyType(out)
    if kind == "rows":
        return _coerce_rows(spec, x)
    if isinstance(x, np.ndarray) and x.shape != (spec.length,):
        raise _Invalid(f"an array of shape {x.shape}")
    if not isinstance(x, (list, tuple, np.ndarray)):
        raise _Invalid(_got(x))
    items = x.tolist() if isinstance(x, np.ndarray) else list(x)
    if len(items) != spec.length:
        raise _Invalid(f"a list of length {len(items)}: {_short(items)}")
    values = [_check_number(spec, v, f"element [{i}] = ") for i, v in enumerate(items)]
    if spec.distinct and len(set(values)) != len(values):
        raise _Invalid(f"repeated elements {_short(values)}")
    arr = np.array(values, dtype=float)
    arr.flags.writeable = False
    return arr


def _coerce_rows(spec: Spec, x: object) -> tuple[tuple[float, ...], ...]:
    if isinstance(x, np.ndarray):
        x = x.tolist()
    if not isinstance(x, (list, tuple)):
        raise _Invalid(_got(x))
    rows = []
    top = max(spec.length, spec.max_length)
    for i, row in enumerate(x):
        if isinstance(row, np.ndarray):
            row = row.tolist()
        if not isinstance(row, (list, tuple)) or not spec.length <= len(row) <= top:
            raise _Invalid(f"row [{i}] = {_got(row)}")
        rows.append(tuple(_check_number(spec, v, f"row [{i}] element [{j}] = ") for j, v in enumerate(row)))
    return tuple(rows)


def _key(f: dataclasses.Field) -> str:
    return f.metadata[_SPEC].key or f.name


def _fmt(source: str | None, section: str, key: str, expected: str, got: str) -> str:
    where = f"{source}: " if source else ""
    return f"{where}{section}.{key}: expected {expected}, got {got}"


def _to_plain(v: object) -> object:
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, tuple) and all(isinstance(r, tuple) for r in v):
        return [list(r) for r in v]
    return dict(v) if isinstance(v, Mapping) else v


def _suggest(name: str, known: Sequence[str]) -> str:
    close = difflib.get_close_matches(name, list(known), n=1)
    return f"; did you mean {close[0]!r}?" if close else ""


def _entry_key(key: str, exc: "_Invalid") -> str:
    return key if exc.entry is None else f"{key}.{exc.entry}"


class _Section:
    """Base of the per-section dataclasses: validates every field against its Spec."""

    __slots__ = ()
    SECTION: ClassVar[str] = ""
    # set on each section by _section's @dataclass; declared so that mypy takes sections for
    # dataclasses (dataclasses.fields / replace accept them)
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def __post_init__(self) -> None:
        for f in dataclasses.fields(self):
            spec = f.metadata[_SPEC]
            try:
                value = _coerce(spec, getattr(self, f.name))
            except _Invalid as exc:
                raise ConfigError(_fmt(None, self.SECTION, _entry_key(_key(f), exc),
                                       spec.expected(), str(exc))) from None
            object.__setattr__(self, f.name, value)

    def to_dict(self) -> dict[str, object]:
        """Plain {toml_key: value} with vectors as lists (JSON/TOML friendly)."""
        return {_key(f): _to_plain(getattr(self, f.name))
                for f in dataclasses.fields(self)}

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, _Section) or type(other) is not type(self):
            return NotImplemented
        return self.to_dict() == other.to_dict()

    __hash__ = None  # type: ignore[assignment]


_S = TypeVar("_S", bound=_Section)


def _section(name: str) -> Callable[[type[_S]], type[_S]]:
    """Class decorator: the frozen, slotted dataclass of the TOML section ``[name]``."""
    def wrap(cls: type[_S]) -> type[_S]:
        cls.SECTION = name
        return dataclass(frozen=True, slots=True, eq=False)(cls)
    return wrap
