"""Issue #13, the config loader: everything that can be known from a config is refused by
`load_config` with one ConfigError naming the file and the key, never a traceback, and never
accepted to fail later at run time (the runtime parses the same values with the same parsers,
slungload_core.endpoints)."""

from __future__ import annotations

import dataclasses
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from slungload_core.config import SECTIONS, ConfigError, load_config
from slungload_core.config_plant import PLANT_SECTIONS
from slungload_core.config_spec import _SPEC, _key

REPO = Path(__file__).resolve().parents[2]
HUGE = int("9" * 400)
KEY_HEX = "00112233445566778899aabbccddeeff00112233445566778899aabbccddeeff"


def _write(tmp_path: Path, text: str | bytes, name: str = "bad.toml") -> Path:
    p = tmp_path / name
    if isinstance(text, bytes):
        p.write_bytes(text)
    else:
        p.write_text(text, encoding="utf-8")
    return p


def _refused(path_or_over, *, key: str, file: Path | None = None) -> str:
    """The ConfigError message of loading it; asserts it names the key (and the file)."""
    with pytest.raises(ConfigError) as info:
        if isinstance(path_or_over, Path):
            load_config([path_or_over])
        else:
            load_config(overrides=path_or_over)
    msg = str(info.value)
    assert key in msg, msg
    if file is not None:
        assert str(file) in msg, msg
    assert "\n" not in msg and len(msg) < 600, msg
    return msg


# --------------------------------------------------------------------------- huge numbers
def _numeric_keys():
    """(section, key, kind) of every numeric key of the schema."""
    for section, cls in SECTIONS.items():
        for f in dataclasses.fields(cls):
            spec = f.metadata[_SPEC]
            if spec.kind in ("float", "int", "vec", "rows", "table", "float_or_enum"):
                yield section, _key(f), spec


def _with_huge(spec, default):
    if spec.kind == "vec":
        return [HUGE, 0.0, 0.0][:spec.length] + [1.0] * (spec.length - 3)
    if spec.kind == "rows":
        return [[HUGE] * spec.length]
    if spec.kind == "table":
        return {"NAME": HUGE}
    return HUGE


def test_that_a_400_digit_integer_is_refused_for_every_numeric_key():
    base = load_config().to_dict()
    keys = list(_numeric_keys())
    assert len(keys) > 130 and {s.kind for _, _, s in keys} >= {"float", "int", "vec", "rows", "table"}
    for section, key, spec in keys:
        value = _with_huge(spec, base[section][key])
        _refused({section: {key: value}}, key=f"{section}.{key}")
    for name in PLANT_SECTIONS:  # the plant tables coerce through the same specs
        k = next(k for k in base[name] if isinstance(base[name][k], float))
        _refused({f"plant.{name}": {k: HUGE}}, key=f"plant.{name}.{k}")


@pytest.mark.parametrize(("toml", "key"), [
    ("[vehicle]\nmass = {}\n", "vehicle.mass"),                       # float
    ("[sim]\nseed = {}\n", "sim.seed"),                               # int
    ("[vehicle]\ninertia = [0.01, {}, 0.02]\n", "vehicle.inertia"),  # vector
    ("[trajectory]\nwaypoints = [[0, 0, 1], [1, {}, 1]]\n", "trajectory.waypoints"),  # rows
    ("[bridge.params]\nMPC_THR_HOVER = {}\n", "bridge.params.MPC_THR_HOVER"),      # table
    ("[trajectory]\nheading = {}\n", "trajectory.heading"),           # float or enum
    ("[plant.load]\nmass = {}\n", "plant.load.mass"),                 # plant table
])
def test_that_a_400_digit_integer_in_a_file_names_the_file_and_key(tmp_path, toml, key):
    p = _write(tmp_path, toml.replace("{}", "9" * 400))
    _refused(p, key=key, file=p)


# --------------------------------------------------------------------------- malformed files
def test_that_a_non_utf8_file_is_a_config_error_naming_the_file(tmp_path):
    p = _write(tmp_path, b"[vehicle]\nmass = 1.0 # \xff\xfe caf\xe9\n")
    msg = _refused(p, key="UTF-8", file=p)
    assert "byte" in msg


@pytest.mark.parametrize("toml", [
    "[mocap]\nconnect = " + "[" * 3000 + "]" * 3000 + "\n",
    "x = " + "{a = " * 3000 + "1" + "}" * 3000 + "\n",
    "[" + ".".join(["a"] * 3000) + "]\n",
])
def test_that_deep_nesting_is_a_config_error_naming_the_file(tmp_path, toml):
    p = _write(tmp_path, toml)
    _refused(p, key="nest", file=p)


def test_that_an_integer_literal_over_pythons_digit_limit_is_a_config_error(tmp_path):
    p = _write(tmp_path, "[vehicle]\nmass = " + "9" * 5000 + "\n")  # tomllib: a plain ValueError
    _refused(p, key="4300 digits", file=p)


def test_that_a_non_utf8_csv_path_is_a_config_error_naming_the_key(tmp_path):
    from companion.runtime.trajectory_config import trajectory_from_config
    from slungload_core.config import trajectory_path
    csv = tmp_path / "p.csv"
    csv.write_bytes(b"t,x,y,z\n0,0,0,1\xff\n")
    cfg = load_config([trajectory_path("csv")], overrides={"trajectory": {"csv_file": str(csv)}})
    with pytest.raises(ConfigError, match="trajectory.csv_file.*not UTF-8"):
        trajectory_from_config(cfg)


def test_that_a_csv_path_spanning_1e7_s_is_refused_at_once_by_its_duration(tmp_path):
    # the speed check samples the whole plan every 10 ms: 1e9 samples (hours) before the
    # duration was checked; now the duration is checked first
    from companion.runtime.trajectory_config import trajectory_from_config
    from slungload_core.config import trajectory_path
    csv = tmp_path / "p.csv"
    csv.write_text("t,x,y,z\n0,0,0,1\n1,0,0,1\n2,0,0,1\n1e7,0,0,1\n", encoding="utf-8")
    cfg = load_config([trajectory_path("csv")], overrides={"trajectory": {"csv_file": str(csv)}})
    t0 = time.process_time()
    with pytest.raises(ConfigError, match="trajectory.duration"):
        trajectory_from_config(cfg)
    assert time.process_time() - t0 < 2.0


@pytest.mark.parametrize(("over", "key"), [  # found by the trajectory_files fuzz target: OverflowError
    ({"waypoints": [[0.4, 0.0, -1.0], [1e150, 0.0, -1.0]]}, "trajectory.waypoints"),  # in polyspline h**r
    ({"max_speed": 1e-300}, "trajectory.max_speed"),
    ({"max_accel": 1e-300}, "trajectory.max_accel"),
    ({"duration": 1e300}, "trajectory.duration"),  # with a CSV spanning 1e300 s: the fit's mean(h)**8
])
def test_that_trajectory_settings_that_overflow_the_plan_are_refused(over, key):
    _refused({"trajectory": {"kind": "waypoints", **over}}, key=key)


def test_that_a_deep_but_parseable_value_gives_a_short_message_naming_the_key(tmp_path):
    p = _write(tmp_path, "[mocap]\nconnect = " + "[" * 400 + "]" * 400 + "\n")
    _refused(p, key="mocap.connect", file=p)


# --------------------------------------------------------------------------- the link
def _link_runtime(cfg):
    from companion.runtime.app import link_config
    return link_config(cfg, time.monotonic)


@pytest.mark.parametrize("url", [
    "udpin:nonsense", "udpin:127.0.0.1:99999", "udpin:127.0.0.1:0", "udpout:127.0.0.1:",
    "tcp:127.0.0.1:65536", "udp:127.0.0.1:14540", "tcpin:127.0.0.1:5760", "serial:/dev/ttyUSB0",
    "udpin:127.0.0.1:14540:1", "udpout:no_such_host!:14550", "udpin://127.0.0.1:99999",
    "udpin:0.0.0.0:14540", "udpout:10.0.0.5:14550", "udpin::14540",
])
def test_that_bad_or_remote_link_urls_are_refused_by_the_loader(url):
    msg = _refused({"link": {"url": url}}, key="link.url")
    if url in ("udpin:0.0.0.0:14540", "udpout:10.0.0.5:14550", "udpin::14540"):
        assert "link.allow_remote" in msg


def test_that_a_mavsdk_url_needs_the_mavsdk_backend():
    _refused({"link": {"url": "udpin://127.0.0.1:14540"}}, key="link.url")
    cfg = load_config(overrides={"link": {"backend": "mavsdk", "url": "udpin://127.0.0.1:14540"}})
    assert _link_runtime(cfg).url == "udpin://127.0.0.1:14540"


@pytest.mark.parametrize(("url", "remote"), [
    ("udpin:127.0.0.1:14540", False), ("tcp:localhost:5760", False), ("/dev/ttyUSB0", False),
    ("udpin:0.0.0.0:14540", True), ("udpout:10.0.0.5:14550", True), ("udpout:radio.local:14550", True),
    ("COM3", False),
])
def test_that_what_the_loader_accepts_the_runtime_accepts(url, remote):
    cfg = load_config(overrides={"link": {"url": url, "allow_remote": remote}})
    lc = _link_runtime(cfg)
    assert (lc.url, lc.allow_remote) == (url, remote)


def test_that_the_runtime_parses_urls_with_the_loaders_parser():
    from companion.link.config import parse_url
    from slungload_core import endpoints
    for url in ("udpin:127.0.0.1:99999", "udpin:nonsense", "serial:/dev/x"):
        with pytest.raises(ValueError) as core:
            endpoints.parse_mavlink_url(url)
        with pytest.raises(ValueError, match="LinkConfig.url") as rt:
            parse_url(url)
        assert str(core.value) in str(rt.value)


# --------------------------------------------------------------------------- signing key
@pytest.mark.parametrize(("content", "what"), [
    (None, "no such file"), (b"", "64 hex digits"), (b"zz" * 32, "64 hex digits"),
    (KEY_HEX[:-1].encode(), "64 hex digits"), (b"\xff" * 64, "64 hex digits"),
    ((KEY_HEX * 200).encode(), "64 hex digits"), ("dir", "directory"), ("fifo", "not a regular file"),
    ("long", "cannot read"), ("~no_such_user_13/key.hex", "no_such_user_13"),
])
def test_that_a_missing_or_bad_signing_key_file_is_refused_naming_the_key(tmp_path, content, what):
    p = tmp_path / "key.hex"
    if content == "dir":
        p.mkdir()
    elif content == "fifo":  # reading it would block the loader
        os.mkfifo(p)
    elif content == "long":  # ENAMETOOLONG from stat (found by the config_toml fuzz target)
        p = tmp_path / ("x" * 300)
    elif isinstance(content, str):
        p = Path(content)
    elif content is not None:
        p.write_bytes(content)
    layer = _write(tmp_path, f'[link]\nsigning_key_file = "{p}"\n')
    msg = _refused(layer, key="link.signing_key_file", file=layer)
    assert what in msg


def test_that_a_good_signing_key_file_loads_and_reaches_the_link(tmp_path):
    from companion.runtime.app import signing_key
    p = tmp_path / "key.hex"
    p.write_text(f"  {KEY_HEX.upper()}\n", encoding="ascii")
    cfg = load_config(overrides={"link": {"signing_key_file": str(p)}})
    assert signing_key(cfg) == bytes.fromhex(KEY_HEX)
    assert _link_runtime(cfg).signing_key == bytes.fromhex(KEY_HEX)
    _refused({"link": {"signing_key_file": str(p), "backend": "mavsdk",
                       "url": "udpin://127.0.0.1:14540"}}, key="link.signing_key_file")


# --------------------------------------------------------------------------- mocap
@pytest.mark.parametrize("connect", [
    "tcp/mocap.local:7447", "tcp/localhost:7447", "tcp/127.0.0.1:99999", "tcp/127.0.0.1:0",
    "tcp/127.0.0.1:7447,tcp/127.0.0.1:70000", "quic/127.0.0.1:7447", "tcp/192.168.1.20:7447",
])
def test_that_bad_or_remote_mocap_endpoints_are_refused(connect):
    msg = _refused({"mocap": {"connect": connect}}, key="mocap.connect")
    if "192.168" in connect:
        assert "mocap.allow_remote" in msg


def test_that_accepted_mocap_endpoints_reach_the_runtime():
    from companion.runtime.app import mocap_config
    cfg = load_config(overrides={"mocap": {"connect": "tcp/192.168.1.20:7447,udp/[::1]:7448",
                                           "allow_remote": True}})
    assert mocap_config(cfg).connect == ("tcp/192.168.1.20:7447", "udp/[::1]:7448")


def test_that_the_mocap_bridge_listen_address_is_checked():
    _refused({"mocap_bridge": {"listen": "tcp/127.0.0.1:99999"}}, key="mocap_bridge.listen")
    msg = _refused({"mocap_bridge": {"listen": "tcp/0.0.0.0:7447"}}, key="mocap_bridge.listen")
    assert "mocap.allow_remote" in msg
    cfg = load_config(overrides={"mocap_bridge": {"listen": "tcp/0.0.0.0:7447"}, "mocap": {"allow_remote": True}})
    assert cfg.mocap_bridge.listen == "tcp/0.0.0.0:7447"


def test_that_the_same_body_for_vehicle_and_load_is_refused():
    _refused({"mocap": {"quad_body": "cf1", "load_body": "cf1"}}, key="mocap.load_body")


@pytest.mark.parametrize("latency_min", [0.05, 0.3])
def test_that_a_latency_floor_at_or_above_max_age_is_refused(latency_min):
    msg = _refused({"mocap": {"latency_min": latency_min, "max_age": 0.05}}, key="mocap.latency_min")
    assert "mocap.max_age" in msg


# --------------------------------------------------------------------------- cross-key
@pytest.mark.parametrize("axis", [0, 1, 2])
def test_that_an_inverted_or_empty_fence_is_refused(tmp_path, axis):
    lo, hi = [-3.0, -3.0, -3.0], [3.0, 3.0, 0.5]
    lo[axis], hi[axis] = 1.0, -1.0
    p = _write(tmp_path, f"[safety]\nfence_min_ned = {lo}\nfence_max_ned = {hi}\n")
    msg = _refused(p, key="safety.fence_min_ned", file=p)
    assert f"[{axis}]" in msg


def test_that_thrust_min_above_thrust_max_is_refused(tmp_path):
    p = _write(tmp_path, "[safety]\nthrust_min_n = 6.0\nthrust_max_n = 5.0\n")
    _refused(p, key="safety.thrust_min_n", file=p)


def test_that_a_landed_start_needs_a_ground_it_can_stand_on(tmp_path):
    p = _write(tmp_path, '[bridge]\nstart = "landed"\n[world]\nground = false\n')
    msg = _refused(p, key="bridge.start", file=p)
    assert "world.ground" in msg
    p2 = _write(tmp_path, '[bridge]\nstart = "landed"\n[world]\nground = true\nlanding_gear_height = 5.0\n',
                "tall.toml")
    _refused(p2, key="world.landing_gear_height", file=p2)
    assert load_config(overrides={"bridge": {"start": "landed"}}).bridge.start == "landed"


@pytest.mark.parametrize(("over", "key"), [
    ({"bridge": {"mavlink_bind": "127.0.0.1:99999"}}, "bridge.mavlink_bind"),
    ({"bridge": {"mavlink_remote": "127.0.0.1:0"}}, "bridge.mavlink_remote"),
    ({"bridge": {"zenoh_listen": "tcp/127.0.0.1:70000"}}, "bridge.zenoh_listen"),
    ({"bridge": {"mavlink_bind": "127.0.0.1:65530", "vehicles": 10}}, "bridge.vehicles"),
])
def test_that_bridge_ports_are_in_range(over, key):
    _refused(over, key=key)


# --------------------------------------------------------------------------- the README
def _readme_keys() -> set[tuple[str | None, str]]:
    """(section or None, key) of every config key the README names: ``section.key``,
    ``[section] key key``, and bare ``key = value`` in backticks or TOML blocks."""
    txt = (REPO / "README.md").read_text(encoding="utf-8")
    names = set(SECTIONS) | {f"plant.{s}" for s in PLANT_SECTIONS}
    found: set[tuple[str | None, str]] = set()
    for code in re.findall(r"`([^`\n]+)`", txt):
        if code.startswith("unknown key"):  # an error message quoted, with its typo
            continue
        for sec, key in re.findall(r"(?<![\w/.])([a-z_]+(?:\.[a-z_]+)?)\.([A-Za-z_]\w*\*?)", code):
            if sec in names and key not in ("py", "toml", "md", "json", "csv", "mcap", "params", "parm"):
                found.add((sec, key))
        head = re.fullmatch(r"\[([a-z_.]+)\]((?:\s+[A-Za-z_]\w*)+)", code.strip())
        if head and head.group(1) in names:
            found |= {(head.group(1), k) for k in head.group(2).split()}
        bare = re.fullmatch(r"([a-z_]\w*)\s*=\s*(true|false|-?[0-9.]+|\"[^\"]*\")", code.strip())
        if bare:
            found.add((None, bare.group(1)))
    return found


def _known(section: str | None, key: str) -> bool:
    """key (``prefix*``: some key starting so) is a key of section (None: of any section)."""
    def keys(s: str) -> set[str]:
        return {_key(f) for f in dataclasses.fields(SECTIONS[s.removeprefix("plant.")])}
    have = set().union(*(keys(s) for s in SECTIONS)) if section is None else keys(section)
    return any(k.startswith(key[:-1]) for k in have) if key.endswith("*") else key in have


def test_that_every_config_key_the_readme_names_is_known_to_the_loader():
    found = _readme_keys()
    assert len(found) > 30, found  # the extraction works
    assert not [k for k in found if not _known(*k)]


def test_that_the_remote_option_the_readme_names_exists_for_the_link():
    # README (the arena's mocap and link): "A host other than this computer needs
    # `allow_remote = true`" and "[link] url: ... udpin:/tcp: for a telemetry bridge".
    cfg = load_config(overrides={"link": {"allow_remote": True, "url": "udpin:0.0.0.0:14540"}})
    assert _link_runtime(cfg).allow_remote is True


# --------------------------------------------------------------------------- the process
@pytest.mark.slow
def test_that_companion_run_refuses_bad_configs_in_one_line_with_exit_2(tmp_path):
    bad = {
        "url.toml": ('[link]\nurl = "udpin:nonsense"\n', "link.url"),
        "key.toml": (f'[link]\nsigning_key_file = "{tmp_path / "missing.hex"}"\n', "link.signing_key_file"),
        "huge.toml": ("[safety]\nthrust_max_n = " + "9" * 400 + "\n", "safety.thrust_max_n"),
    }
    exe = Path(sys.executable).parent / "companion"
    for name, (text, key) in bad.items():
        p = _write(tmp_path, text, name)
        r = subprocess.run([str(exe), "run", "--config", str(p)], capture_output=True, text=True,
                           timeout=60, cwd=tmp_path)
        lines = r.stderr.strip().splitlines()
        assert (r.returncode, len(lines)) == (2, 1), (name, r.returncode, r.stderr)
        assert key in lines[0] and str(p) in lines[0] and "Traceback" not in r.stderr + r.stdout
