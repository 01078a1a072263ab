"""Fuzz target "config_toml": config overlays through the loader, as `load_config([path])` reads
them (issue #13 item 3).

bytes -> `slungload_core.config.parse_toml` (what `read_layer` does with a file's bytes: UTF-8,
tomllib) -> `load_config_layers` (configs/default.toml, parsed once per process, under the
overlay: unknown sections and keys, every key's spec, the cross-key and plant checks).  No
file is written: `read_layer` is `parse_toml` of the file's bytes, so only the open/read differs.

Inputs (`gen_input`, from one hypothesis-drawn seed; building them from a `random.Random` is
~10x faster than composite strategies): a shipped overlay (configs/sim/*.toml,
configs/trajectory/*.toml) or an empty one, with 1..4 mutations: a real schema key (any
section, the [plant.*] tables, table entries such as bridge.params) set to a value of another
type, a huge integer (400 digits; 5000 digits, over tomllib's limit), NaN / inf (as floats and
as strings), a value just outside or at its range, a valid value of another key, a hostile
address (ports 0 / 99999, hostnames, 0.0.0.0, MAVSDK forms), a missing or bad key file, nested
lists, inline tables; unknown keys, sections and plant tables; a section that is not a table.
The document is written as TOML text; then sometimes byte-mutated (flips, inserts, deletions,
truncation, non-UTF-8 bytes), or replaced by deep nesting (arrays, inline tables, dotted table
headers: up to 5000 levels) or by raw random bytes.

Outcome: "accepted", or "rejected: <category>" from the ConfigError's message (`category`):
encoding, toml syntax, toml nesting, toml huge integer, unknown key, not a table, plant key,
wrong type, wrong length, huge number, out of range, bad string, bad address or file,
cross-key.  Any other exception is a crash.
"""

from __future__ import annotations

import dataclasses
import json
import math
import random
import re
import tempfile
from pathlib import Path

from hypothesis import strategies as st

from slungload_core.config import (
    PROFILE_DIR,
    SECTIONS,
    TRAJECTORY_DIR,
    ConfigError,
    load_config_layers,
    parse_toml,
    read_layer,
)
from slungload_core.config_plant import PLANT_SECTIONS, plant_keys
from slungload_core.config_spec import _SPEC, _key

NAME = "config_toml"
SOURCE = "<fuzz>/overlay.toml"

BASES: list[dict] = [{}] + [read_layer(p) for p in sorted(PROFILE_DIR.glob("*.toml"))] \
    + [read_layer(p) for p in sorted(TRAJECTORY_DIR.glob("*.toml"))]
SCHEMA = [(s, _key(f), f.metadata[_SPEC]) for s, cls in SECTIONS.items() for f in dataclasses.fields(cls)]
PLANT = [(f"plant.{s}", k) for s in PLANT_SECTIONS for k in plant_keys(s)]
ENUMS = sorted({c for _, _, spec in SCHEMA for c in spec.choices})
HOSTILE_STR = [
    "", " ", "nan", "inf", "-inf", "1e999", "0x10", "true", "tangent", "landed", "hover",
    "udpin:nonsense", "udpin:127.0.0.1:99999", "udpin:127.0.0.1:0", "udpin:0.0.0.0:14540",
    "udpin::14540", "udpout:10.0.0.5:14550", "udpout:radio.local:14550", "tcp:localhost:5760",
    "udp:127.0.0.1:14540", "serial:/dev/ttyUSB0", "/dev/ttyUSB0", "COM3", "udpin://127.0.0.1:14540",
    "udpin://0.0.0.0:99999", "serial:///dev/ttyACM0:921600", "tcp/127.0.0.1:7447", "tcp/127.0.0.1:99999",
    "tcp/localhost:7447", "tcp/192.168.1.20:7447", "udp/[::1]:7448", "quic/127.0.0.1:7447",
    "tcp/127.0.0.1:7447,tcp/127.0.0.1:0", "127.0.0.1:99999", "127.0.0.1:14540", "[::1]:14540",
    "mocap/quad", "a*b", "quad", "load", "caf\u00e9", "\u0000", "x" * 300, "~/missing.hex",
    "path.csv", "../../etc/passwd", "/nonexistent/key.hex",
]
_KEY_DIR = Path(tempfile.mkdtemp(prefix="fuzz-config-"))
KEY_FILES = {"good": _KEY_DIR / "good.hex", "short": _KEY_DIR / "short.hex", "junk": _KEY_DIR / "junk.hex"}
KEY_FILES["good"].write_text("00112233445566778899aabbccddeeff" * 2 + "\n", encoding="ascii")
KEY_FILES["short"].write_text("0011", encoding="ascii")
KEY_FILES["junk"].write_bytes(b"\xff\xfe" * 40)
HOSTILE_STR += [str(p) for p in KEY_FILES.values()] + [str(_KEY_DIR)]
HUGE = (int("9" * 400), -int("9" * 400), 2**63, -(2**63) - 1, 2**1024)
HOSTILE_NUM = (math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0, 1.0, -1.0, 0.5,
               2.0, 100.0, 1e6, 65535, 65536, 99999, 0, -1, 1)


# --------------------------------------------------------------------------- TOML writer
_BARE = re.compile(r"[A-Za-z0-9_-]+")


def _k(key: object) -> str:
    s = str(key)
    return s if _BARE.fullmatch(s) else json.dumps(s)


def _v(x: object) -> str:
    if isinstance(x, bool):
        return "true" if x else "false"
    if isinstance(x, int):
        return str(x)
    if isinstance(x, float):
        if math.isnan(x):
            return "nan"
        if math.isinf(x):
            return "inf" if x > 0 else "-inf"
        return repr(x)
    if isinstance(x, str):
        return json.dumps(x)  # a TOML basic string (lone surrogates: \ud800, refused by tomllib)
    if isinstance(x, (list, tuple)):
        return "[" + ", ".join(_v(v) for v in x) + "]"
    if isinstance(x, dict):
        return "{" + ", ".join(f"{_k(k)} = {_v(v)}" for k, v in x.items()) + "}"
    return json.dumps(str(x))


def to_toml(doc: dict) -> str:
    """doc {section: {key: value}} as TOML: top-level scalars first, then one [section] each
    (a section that is not a dict stays a top-level key)."""
    head = [f"{_k(s)} = {_v(t)}" for s, t in doc.items() if not isinstance(t, dict)]
    body = []
    for s, t in doc.items():
        if isinstance(t, dict):
            body.append(f"[{'.'.join(_k(p) for p in s.split('.'))}]")
            body += [f"{_k(k)} = {_v(v)}" for k, v in t.items()]
    return "\n".join(head + body) + "\n"


# --------------------------------------------------------------------------- inputs
def _nested(r: random.Random, depth: int) -> object:
    x: object = r.choice([1, "a", 1.5, True])
    for _ in range(depth):
        x = [x] if r.random() < 0.7 else {"a": x}
    return x


def _value(r: random.Random, spec) -> object:
    """A value for a key of this spec: mostly wrong, sometimes right."""
    kind = spec.kind
    u = r.random()
    if u < 0.10:
        return r.choice(HUGE)
    if u < 0.25:
        return r.choice(HOSTILE_NUM)
    if u < 0.38:
        return r.choice(HOSTILE_STR)
    if u < 0.43:
        return r.choice(ENUMS)
    if u < 0.47:
        return r.random() < 0.5
    if u < 0.52:
        return _nested(r, r.choice([1, 2, 3, 10, 50]))
    if u < 0.56:
        return {r.choice(["A", "MPC_THR_HOVER", "x", "1", "GUID_OPTIONS"]): r.choice(HOSTILE_NUM + HUGE[:1])}
    if u < 0.64:  # a list, near the right shape
        n = r.choice([0, 1, 2, 3, 3, 3, 4, 5, 6])
        return [r.choice(HOSTILE_NUM) if r.random() < 0.8 else r.choice(HOSTILE_STR[:6]) for _ in range(n)]
    if u < 0.70:  # rows
        return [[r.choice(HOSTILE_NUM) for _ in range(r.choice([2, 3, 4, 5, 6]))]
                for _ in range(r.choice([0, 1, 2, 5]))]
    # near the range of this spec: at the bounds, just outside, inside
    lo = spec.lo if spec.lo is not None else -1e3
    hi = spec.hi if spec.hi is not None else lo + 10.0
    x = r.choice([lo, hi, lo - 1e-9, hi + 1e-9, (lo + hi) / 2, lo + 1.0, hi * 2.0, -abs(hi)])
    if kind == "int":
        return int(x) if math.isfinite(x) else 0
    if kind == "vec":
        return [x if i == r.randrange(3) else (lo + hi) / 2 for i in range(spec.length)]
    if kind == "rows":
        return [[x, 0.0, -1.0], [1.0, x, -1.0]]
    if kind == "table":
        return {"MPC_THR_HOVER": x}
    if kind in ("enum", "float_or_enum") and r.random() < 0.5:
        return r.choice(spec.choices)
    if kind == "bool":
        return r.random() < 0.5
    return x


def _tab(doc: dict, section: str) -> dict:
    if not isinstance(doc.get(section), dict):
        doc[section] = {}
    return doc[section]


def _mutate_doc(r: random.Random, doc: dict) -> None:
    u = r.random()
    if u < 0.62:
        section, key, spec = r.choice(SCHEMA)
        if spec.kind == "str" and r.random() < 0.5:
            value: object = r.choice(HOSTILE_STR)
        else:
            value = _value(r, spec)
        _tab(doc, section)[key] = value
    elif u < 0.75:
        section, key = r.choice(PLANT)
        spec = next(s for sec, k, s in SCHEMA if sec == section.removeprefix("plant.") and k == key)
        _tab(doc, section)[key] = _value(r, spec)
    elif u < 0.82:
        section, key, _ = r.choice(SCHEMA)
        _tab(doc, section)[key + r.choice(["_", "s", "x"])] = 1.0
    elif u < 0.86:
        doc[r.choice(["vehicles", "plant.quad", "plant", "mocapp", "Link"])] = {"mass": 1.0}
    elif u < 0.90:
        doc[r.choice(list(SECTIONS) + ["plant"])] = r.choice([1, "x", [1, 2], True])
    elif u < 0.95 and doc:
        s = r.choice(list(doc))
        if isinstance(doc[s], dict) and doc[s]:
            del doc[s][r.choice(list(doc[s]))]
    else:  # a consistent but odd pair of keys (cross-key checks)
        doc.update(r.choice([
            {"mocap": {"quad_body": "cf1", "load_body": "cf1"}},
            {"mocap": {"latency_min": 0.2, "max_age": 0.1}},
            {"safety": {"fence_min_ned": [1.0, -3.0, -3.0], "fence_max_ned": [-1.0, 3.0, 0.5]}},
            {"safety": {"thrust_min_n": 6.0, "thrust_max_n": 5.0}},
            {"bridge": {"start": "landed"}, "world": {"ground": r.random() < 0.5}},
            {"link": {"url": "udpin:0.0.0.0:14540", "allow_remote": r.random() < 0.5}},
            {"link": {"backend": "mavsdk", "url": "udpin://127.0.0.1:14540",
                      "signing_key_file": str(KEY_FILES["good"])}},
            {"sim": {"plant_rate": 100.0, "control_rate": 200.0}},
            {"vehicle": {"max_thrust": 1.0}},
        ]))


def _mutate_bytes(r: random.Random, raw: bytes) -> bytes:
    b = bytearray(raw)
    for _ in range(r.choice([1, 1, 2, 4, 8])):
        op = r.random()
        i = r.randrange(len(b) + 1)
        if op < 0.3 and b:
            b[min(i, len(b) - 1)] ^= 1 << r.randrange(8)
        elif op < 0.55:
            b[i:i] = r.choice([b"\xff", b"\xc3", b"\x00", b"[", b"]", b"{", b"=", b'"', b"\n", b"\n[", b"9" * 400,
                               b"\xed\xa0\x80", b"'''", b"#", b".", b","])
        elif op < 0.8 and b:
            del b[i:i + r.randrange(1, 16)]
        else:
            b = b[:i]
    return bytes(b)


def _deep(r: random.Random) -> bytes:
    d = r.choice([5, 50, 300, 900, 1000, 2000, 5000])
    form = r.randrange(4)
    if form == 0:
        return f"[mocap]\nconnect = {'[' * d}{']' * d}\n".encode()
    if form == 1:
        return f"[bridge]\nparams = {'{a = ' * d}1{'}' * d}\n".encode()
    if form == 2:
        return ("[" + ".".join(["plant"] + ["a"] * min(d, 300)) + "]\nx = 1\n").encode()  # 5000: 25 ms in tomllib
    return ("[vehicle]\nmass = " + "9" * r.choice([300, 400, 4300, 4301, 5000]) + "\n").encode()


def gen_input(seed: int) -> bytes:
    r = random.Random(seed)
    u = r.random()
    if u < 0.06:
        return bytes(r.randrange(256) for _ in range(r.randrange(0, 200)))
    if u < 0.12:
        return _deep(r)
    doc = {s: dict(t) if isinstance(t, dict) else t for s, t in r.choice(BASES).items()}
    if "plant" in doc and isinstance(doc["plant"], dict):  # [plant.x] tables as "plant.x" sections
        doc.update({f"plant.{k}": v for k, v in doc.pop("plant").items()})
    if u > 0.2:
        for _ in range(r.choice([1, 1, 1, 2, 3, 4])):
            _mutate_doc(r, doc)
    raw = to_toml(doc).encode("utf-8", errors="surrogatepass")
    if r.random() < 0.25:
        raw = _mutate_bytes(r, raw)
    return raw


def strategy():
    return st.integers(0, 2**64 - 1).map(gen_input)


# --------------------------------------------------------------------------- outcome
_EXPECTED = {spec.expected() for _, _, spec in SCHEMA}
_NUMERIC = ("float", "int", "vec", "rows", "table", "float_or_enum")
_SPEC_OF = {f"{s}.{k}": spec for s, k, spec in SCHEMA}
_SPEC_OF |= {f"plant.{s}.{k}": spec for s, k, spec in SCHEMA if s in PLANT_SECTIONS}


def category(msg: str) -> str:
    """The kind of refusal, from the ConfigError's text (module docstring)."""
    if "not UTF-8" in msg:
        return "encoding"
    if "invalid TOML" in msg:
        if "nested too deeply" in msg:
            return "toml nesting"
        if "integer string conversion" in msg:
            return "toml huge integer"
        return "toml syntax"
    if re.search(r"unknown (key|section|table)", msg):
        return "unknown key"
    if "is not a [section] table" in msg or "[plant] holds only" in msg or "expected a table of [" in msg:
        return "not a table"
    m = re.search(r"expected (.*), got (.*)$", msg)
    if not m:
        return "plant key" if re.search(r"plant\.\w+\.\w+: ", msg) else "other"
    expected, got = m.group(1), m.group(2)
    if expected not in _EXPECTED:
        return "cross-key"
    if "beyond any float" in got:
        return "huge number"
    key = re.search(r"(\w+(?:\.\w+)+): expected", msg)
    path = key.group(1) if key else ""
    spec = _SPEC_OF.get(path) or _SPEC_OF.get(path.rpartition(".")[0])  # a table entry: its table
    kind = spec.kind if spec is not None else ""
    typed = re.search(r"\((\w+)\)(: .*)?$", got)
    if kind == "str":
        return "bad address or file" if typed and typed.group(2) else "bad string"
    if "a list of length" in got or "an array of shape" in got or re.match(r"row \[\d+\] = .*\((list|tuple)\)$", got):
        return "wrong length"
    if typed and typed.group(1) not in ("int", "float"):
        return "wrong type"
    if kind in _NUMERIC or kind == "bool" or kind == "enum":
        return "out of range" if kind in _NUMERIC and not typed else "wrong type"
    return "other"


def check(data: bytes) -> str:
    try:
        load_config_layers([(SOURCE, parse_toml(data, SOURCE))])
    except ConfigError as exc:
        msg = str(exc)
        if "\n" in msg or len(msg) > 2000:
            raise AssertionError(f"a ConfigError of {len(msg)} chars / several lines: {msg[:300]!r}") from None
        return f"rejected: {category(msg)}"
    return "accepted"
