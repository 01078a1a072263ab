"""Autopilot parameter files, as the ground stations write them, read into ``{NAME: value}``.

Two formats, told apart line by line:

* QGroundControl (PX4's ``.params``): ``Vehicle-Id <TAB> Component-Id <TAB> Name <TAB> Value
  <TAB> Type`` (five whitespace-separated columns; Type is the MAV_PARAM_TYPE, 9 = REAL32,
  6 = INT32);
* Mission Planner / MAVProxy (ArduPilot's ``.parm``): ``NAME,VALUE`` or ``NAME VALUE`` (two
  columns), the format pymavlink's ``mavparm`` loads.

``#`` starts a comment (whole line or trailing); blank lines are skipped. Values are decimal
numbers or ``0x`` hex. A malformed line, a non-finite value or a name given twice with two
values is a ``ParamFileError`` naming the file and the line: a typo in a safety parameter
must not be skipped silently.

``sim-bridge run --params-file FILE`` applies the parameters the emulated autopilot has (its
table: sim_bridge.autopilot.core.param_table) over ``bridge.params`` and lists the others,
which a real vehicle's full dump has by the hundred, as not emulated.
"""

from __future__ import annotations

import math
import re
from pathlib import Path

_NAME = re.compile(r"[A-Za-z][A-Za-z0-9_]{0,15}")


class ParamFileError(ValueError):
    """A parameter file that cannot be read or has a malformed line."""


def _number(text: str) -> float:
    v = float(int(text, 16)) if text.lower().startswith(("0x", "-0x")) else float(text)
    if not math.isfinite(v):
        raise ValueError(text)
    return v


def parse_param_text(text: str, source: str = "<text>") -> dict[str, float]:
    """``{NAME: value}`` of a QGroundControl or Mission Planner parameter file's text."""
    out: dict[str, float] = {}
    for lineno, raw in enumerate(text.splitlines(), start=1):
        line = raw.split("#", 1)[0].strip()
        if not line:
            continue
        cols = line.replace(",", " ").split()
        if len(cols) == 5:                       # QGC: sysid compid name value type
            name, value = cols[2], cols[3]
        elif len(cols) == 2:                     # Mission Planner / MAVProxy: name value
            name, value = cols
        else:
            raise ParamFileError(f"{source}:{lineno}: expected 'NAME,VALUE' or the five QGroundControl "
                                 f"columns 'sysid compid NAME VALUE type', got {raw.strip()!r}")
        if not _NAME.fullmatch(name):
            raise ParamFileError(f"{source}:{lineno}: expected a parameter name (1-16 of A-Z 0-9 _), got {name!r}")
        try:
            v = _number(value)
        except ValueError:
            raise ParamFileError(f"{source}:{lineno}: {name}: expected a finite number, got {value!r}") from None
        name = name.upper()
        if name in out and out[name] != v:
            raise ParamFileError(f"{source}:{lineno}: {name} set twice ({out[name]:g}, then {v:g})")
        out[name] = v
    return out


def read_param_file(path: Path | str) -> dict[str, float]:
    """``parse_param_text`` of a file; ParamFileError when it cannot be read."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ParamFileError(f"{p}: cannot read the parameter file ({exc})") from None
    return parse_param_text(text, str(p))


def split_known(params: dict[str, float], known: set[str] | dict) -> tuple[dict[str, float], list[str]]:
    """(the entries whose name the emulation has, the sorted names it has not)."""
    have = {k: v for k, v in params.items() if k in known}
    return have, sorted(k for k in params if k not in known)
