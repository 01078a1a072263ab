"""Fuzz target "trajectory_files": the user's trajectory files as `companion run|sim` read them
(issue #13 item 3).

Two kinds of input, each through the real path:

- a CSV path file (``trajectory.csv_file``, kind "csv"): the bytes are written to one file
  (the same path every time) and `companion.runtime.trajectory_config.trajectory_from_config`
  reads it (UTF-8), `companion.trajectory.csvpath.parse_csv` parses it and
  `make_csv_trajectory` fits, checks and times it, with one of a few fixed settings (frame,
  heading, smoothness, blend_time, duration, limits: `SETTINGS`);
- a waypoint list (``trajectory.waypoints``, kind "waypoints"): a TOML overlay through the
  config loader (`parse_toml`, `load_config_layers`: the rows' schema) and then
  `trajectory_from_config` (`companion.trajectory.waypoints.make_waypoint_trajectory`).

Inputs (`gen_input`, from one hypothesis-drawn seed): valid files (CSV: a header in any column
order and case, optional yaw, 4..24 rows of a slow smooth path; waypoints: 2..7 rows of 3..5
values) with 0..3 mutations: non-finite and huge numbers, Python float spellings ("1_0",
"infinity", " 1e999"), a wrong number of cells, empty cells, a repeated or decreasing t, a
jump (too fast or too sharp for the fit), a header fault, comments, blank lines, CRLF, a BOM,
non-UTF-8 bytes, truncation, t spanning up to 1e300 s; waypoints repeated, a negative dwell, a
row of 2 or 6 values, strings, NaN, tiny or huge limits and durations; plus raw bytes.

Outcome: "accepted" (a trajectory was built), or "rejected: <category>" from the module's own
error (a ConfigError naming the key: `category`).  Anything else is a crash.
"""

from __future__ import annotations

import math
import random
import re
import tempfile
from pathlib import Path

from hypothesis import strategies as st

from companion.runtime.trajectory_config import trajectory_from_config
from slungload_core.config import ConfigError, load_config, load_config_layers, parse_toml, trajectory_path

NAME = "trajectory_files"
SOURCE = "<fuzz>/waypoints.toml"

SETTINGS = [  # kind "csv": frame, heading, smoothness, blend_time [s], duration [s], max_speed, max_accel
    {"frame": "enu", "heading": "tangent", "smoothness": "snap", "blend_time": 1.0, "duration": 40.0},
    {"frame": "ned", "heading": 0.0, "smoothness": "crackle", "blend_time": 1.5, "duration": 40.0},
    {"frame": "enu", "heading": 90.0, "smoothness": "snap", "blend_time": 0.5, "duration": 12.0,
     "max_speed": 2.0, "max_accel": 2.0},
    {"frame": "ned", "heading": "tangent", "smoothness": "snap", "blend_time": 2.5, "duration": 100.0,
     "max_speed": 0.2, "max_accel": 0.2},
]
HOSTILE = ["nan", "inf", "-inf", "1e999", "-1e999", "1e308", "5e-324", "1_0", "infinity", "-nan", " 1e3",
           "", " ", "0x10", "1,5", "1.0.0", "\u0661", "1e-300", "--1", "+1", "1e400", "9" * 400]


class _State:
    path: Path | None = None
    cfgs: list = []


def setup() -> None:
    d = Path(tempfile.mkdtemp(prefix="fuzz-trajectory-"))
    _State.path = d / "path.csv"
    _State.path.write_text("t,x,y,z\n", encoding="utf-8")
    base = [trajectory_path("csv")]
    _State.cfgs = [load_config(base, overrides={"trajectory": {**s, "csv_file": str(_State.path)}})
                   for s in SETTINGS]


def teardown() -> None:
    if _State.path is not None:
        _State.path.unlink(missing_ok=True)
        _State.path.parent.rmdir()


# --------------------------------------------------------------------------- inputs
def _csv(r: random.Random) -> bytes:
    cols = ["t", "x", "y", "z"] + (["yaw"] if r.random() < 0.4 else [])
    r.shuffle(cols)
    header = [c.upper() if r.random() < 0.2 else c for c in cols]
    n = r.choice([4, 5, 6, 8, 12, 24])
    dt = min(r.choice([0.25, 0.5, 1.0, 2.0]), 3.0 / n)  # spans <= 3 s: the speed check samples every 10 ms
    amp = r.choice([0.05, 0.2, 0.5])
    rows = []
    for i in range(n):
        t = i * dt
        vals = {"t": t, "x": amp * math.cos(0.3 * t), "y": amp * math.sin(0.3 * t), "z": 1.0 + 0.1 * amp * i / n,
                "yaw": 10.0 * math.sin(0.1 * t)}
        rows.append([repr(round(vals[c], 6)) for c in cols])
    lines = [", ".join(header)] + [",".join(row) for row in rows]
    for _ in range(r.choice([0, 1, 1, 1, 2, 2, 3])):  # few files left valid: a valid one costs ~20 ms
        if not lines:  # all deleted
            break
        u = r.random()
        i = r.randrange(1, len(lines)) if len(lines) > 1 else 0
        cells = lines[i].split(",")
        j = r.randrange(len(cells))
        if u < 0.25:
            cells[j] = r.choice(HOSTILE)
            lines[i] = ",".join(cells)
        elif u < 0.35:
            lines[i] = ",".join(cells + ["0"]) if r.random() < 0.5 else ",".join(cells[:-1])
        elif u < 0.45:  # time order: repeat or swap
            lines[i] = lines[i - 1] if i > 1 else lines[i]
            if r.random() < 0.5 and i + 1 < len(lines):
                lines[i], lines[i + 1] = lines[i + 1], lines[i]
        elif u < 0.55 and len(cells) == len(cols):  # a jump in space
            cells[cols.index("x")] = repr(r.choice([0.3, 1.0, 5.0, 1e3]))
            lines[i] = ",".join(cells)
        elif u < 0.62 and len(cells) == len(cols):  # t spanning far
            cells[cols.index("t")] = repr(r.choice([1e3, 1e5, 1e7, 1e300]) * (i + 1))
            lines[i] = ",".join(cells)
        elif u < 0.70:
            lines[0] = r.choice(["t,x,y", "t,x,y,z,z", "time,x,y,z", "t,x,y,z,roll", "", "t;x;y;z", "# t,x,y,z"])
        elif u < 0.78:
            lines.insert(i, r.choice(["# a comment", "", "   ", "#", ",,,"]))
        elif u < 0.84:
            del lines[i:]
        elif u < 0.88:
            lines = lines[:1] + lines[1:] * r.choice([2, 20])  # repeated: t decreases
        else:
            pass
    sep = "\r\n" if r.random() < 0.1 else "\n"
    raw = (sep.join(lines) + sep).encode("utf-8")
    if r.random() < 0.05:
        raw = b"\xef\xbb\xbf" + raw
    if r.random() < 0.1:
        b = bytearray(raw)
        for _ in range(r.choice([1, 2, 4])):
            k = r.randrange(len(b) + 1)
            b[k:k] = r.choice([b"\xff", b"\xc3", b"\x00", b",", b"\n", b"e", b"-", b"."])
        raw = bytes(b)
    return raw


def _waypoints(r: random.Random) -> bytes:
    n = r.choice([0, 1, 2, 3, 4, 5, 7])
    rows: list[list[str]] = []
    for i in range(n):
        row = [repr(round(0.4 * math.cos(1.3 * i), 3)), repr(round(0.4 * math.sin(1.3 * i), 3)), "-1.0"]
        if r.random() < 0.3:
            row.append(repr(r.choice([0.0, 45.0, -90.0, 720.0])))
            if r.random() < 0.5:
                row.append(repr(r.choice([0.0, 1.0, 2.0])))
        rows.append(row)
    settings = {"frame": r.choice(['"ned"', '"enu"']), "heading": r.choice(['"tangent"', "0.0", "45.0"]),
                "max_speed": "1.0", "max_accel": "1.0", "duration": r.choice(["20.0", "60.0", "200.0"]),
                "smoothness": r.choice(['"snap"', '"crackle"'])}
    for _ in range(r.choice([0, 0, 1, 1, 2, 3])):
        u = r.random()
        if u < 0.3 and rows:
            row = r.choice(rows)
            row[r.randrange(len(row))] = r.choice(["nan", "inf", "1e308", "-1e308", '"x"', "true", "9" * 400,
                                                   "1e-300", "[1.0]", "{a = 1}"])
        elif u < 0.45 and rows:
            i = r.randrange(len(rows))
            rows.insert(i, list(rows[i]))  # repeated waypoint
        elif u < 0.55 and rows:
            row = r.choice(rows)
            del row[3:]
            row += ["0.0", r.choice(["-1.0", "-1e-9", "1e9"])]  # dwell
        elif u < 0.65 and rows:
            row = r.choice(rows)
            if r.random() < 0.5:
                del row[2:]
            else:
                row += ["0.0"] * (6 - len(row))
        elif u < 0.85:
            key = r.choice(list(settings))
            settings[key] = r.choice(["1e-9", "1e-300", "1e300", "0.0", "-1.0", "nan", '"tangent"', "5.0", "0.01"])
        else:
            rows.append([repr(r.choice([1e3, 1e6, 1e150])), "0.0", "-1.0"])
    text = "[trajectory]\nkind = \"waypoints\"\n" + "".join(f"{k} = {v}\n" for k, v in settings.items())
    text += "waypoints = [" + ", ".join("[" + ", ".join(row) + "]" for row in rows) + "]\n"
    return text.encode("utf-8")


def gen_input(seed: int) -> tuple[str, int, bytes]:
    r = random.Random(seed)
    u = r.random()
    if u < 0.05:
        return ("csv", r.randrange(len(SETTINGS)), bytes(r.randrange(256) for _ in range(r.randrange(200))))
    if u < 0.6:
        return ("csv", r.randrange(len(SETTINGS)), _csv(r))
    return ("waypoints", 0, _waypoints(r))


def strategy():
    return st.integers(0, 2**64 - 1).map(gen_input)


# --------------------------------------------------------------------------- outcome
_CATEGORIES = [
    ("not UTF-8", "encoding"),
    ("expected a header", "header"),
    (r"expected \d+ values", "row length"),
    ("expected numbers", "not a number"),
    ("expected finite", "not finite"),
    ("empty file", "empty file"),
    (r"at least \d+ (data )?rows", "too few rows"),
    ("does not increase|strictly increasing", "time order"),
    (r"within [0-9.e-]+ s of the previous row|s apart in t", "rows too close in t"),
    ("misses row", "too sharp for the fit"),
    ("expected every coordinate within", "beyond the arena"),
    ("cannot be followed", "speed or acceleration limit"),
    ("trajectory.duration", "duration"),
    ("trajectory.blend_time", "blend time"),
    ("repeats waypoint", "repeated waypoint"),
    ("dwell_s expected", "negative dwell"),
    (r"trajectory\.waypoints.*expected a list of rows|row \[\d+\]", "waypoint row"),
    (r"trajectory\.(max_speed|max_accel|heading|frame|smoothness)", "setting"),
    ("invalid TOML", "toml"),
]


def category(msg: str) -> str:
    for pattern, name in _CATEGORIES:
        if re.search(pattern, msg):
            return name
    return "other"


def check(data: tuple[str, int, bytes]) -> str:
    kind, i, raw = data
    try:
        if kind == "csv":
            assert _State.path is not None, "setup() not run"
            _State.path.write_bytes(raw)
            traj = trajectory_from_config(_State.cfgs[i])
        else:
            cfg = load_config_layers([(SOURCE, parse_toml(raw, SOURCE))])
            traj = trajectory_from_config(cfg)
    except ConfigError as exc:
        return f"rejected: {category(str(exc))}"
    d = float(traj.duration)
    if not math.isfinite(d) or d <= 0.0:
        raise AssertionError(f"accepted a trajectory of duration {d!r}")
    return "accepted"
