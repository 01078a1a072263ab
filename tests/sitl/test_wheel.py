"""The wheel installs and runs without the source tree (issue #10): built from a copy of the
files pyproject.toml packages, installed into a fresh venv (its dependencies from the package
index), run from a directory that holds nothing of the project.

The plain install is the flight computer's: ``companion --help`` and ``companion status``
work (the configs come from the wheel's package data), the simulator's extras are absent and
``companion sim`` says to install ``[sim]``; with ``[sim]`` a 5 s ``companion sim`` flies,
prints its metrics and writes its plots.

Suite time: the venv is made ``--without-pip`` and this interpreter's pip installs into it
(``pip --python``), with ``--no-compile`` (the .pyc files are written on first import instead):
what is installed, and from where, is the same; ensurepip and byte-compiling numpy, matplotlib,
numba & co. were most of the test's time (venv 9 -> 0.3 s, the two installs 56 + 47 -> 22 + 29 s
under load)."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = [pytest.mark.slow, pytest.mark.sitl, pytest.mark.timeout(900)]

REPO = Path(__file__).resolve().parents[2]
SOURCES = ("pyproject.toml", "README.md", "configs", "slungload_core", "companion", "sim_bridge", "slungload_tools")


def run(cmd, cwd, timeout=600, env=None):
    r = subprocess.run([str(c) for c in cmd], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=env)
    return r


def pip_install(bin_dir: Path, requirement, cwd):
    """``pip install requirement`` into the venv of ``bin_dir`` (made without pip), by this
    interpreter's pip, without byte-compiling (module docstring)."""
    return run([sys.executable, "-m", "pip", "--python", bin_dir / "python", "install", "--quiet",
                "--disable-pip-version-check", "--no-compile", requirement], cwd=cwd)


@pytest.fixture(scope="module")
def venv(tmp_path_factory):
    """(venv bin dir, wheel path, an empty working directory)."""
    root = tmp_path_factory.mktemp("wheel")
    src = root / "src"
    src.mkdir()
    for name in SOURCES:
        s = REPO / name
        if s.is_dir():
            shutil.copytree(s, src / name, ignore=shutil.ignore_patterns("__pycache__", "*.egg-info"))
        else:
            shutil.copy(s, src / name)
    dist = root / "dist"
    r = run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet",
             "--disable-pip-version-check", "-w", dist, src], cwd=root)
    assert r.returncode == 0, r.stdout + r.stderr
    wheels = list(dist.glob("slungload_companion-*.whl"))
    assert len(wheels) == 1, wheels
    r = run([sys.executable, "-m", "venv", "--without-pip", root / "venv"], cwd=root)
    assert r.returncode == 0, r.stderr
    bin_dir = root / "venv" / "bin"
    r = pip_install(bin_dir, wheels[0], cwd=root)
    assert r.returncode == 0, r.stdout + r.stderr
    work = root / "work"
    work.mkdir()
    return bin_dir, wheels[0], work


def clean_env():
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return env


def test_that_the_wheel_carries_the_configs_and_every_package(venv):
    import zipfile

    _, wheel, _ = venv
    names = zipfile.ZipFile(wheel).namelist()
    for need in ("slungload_core/configs/default.toml", "slungload_core/configs/sim/paper-lab.toml",
                 "slungload_core/configs/trajectory/lissajous.toml", "companion/runtime/app.py",
                 "sim_bridge/plant/plant.py", "slungload_tools/sim.py"):
        assert need in names, need
    assert not [n for n in names if n.startswith(("tests/", "configs/"))]


def test_that_the_plain_install_runs_the_flight_commands_from_its_package_data(venv):
    bin_dir, _, work = venv
    r = run([bin_dir / "companion", "--help"], cwd=work, env=clean_env())
    assert r.returncode == 0, r.stderr
    for cmd in ("run", "track", "arm", "kill", "status", "sim", "sitl", "bench"):
        assert cmd in r.stdout
    r = run([bin_dir / "companion", "status", "--help"], cwd=work, env=clean_env())
    assert r.returncode == 0 and "--timeout" in r.stdout, r.stderr
    # the config loads from site-packages: status reaches the link (no vehicle: exit 3), not a config error
    r = run([bin_dir / "companion", "status", "--url", "udpin:127.0.0.1:14977", "--timeout", "0.5"],
            cwd=work, env=clean_env(), timeout=60)
    assert r.returncode == 3 and "no vehicle" in r.stderr and "config error" not in r.stderr, r.stderr
    code = ("import json, sys, importlib.util as u; import companion.runtime.app, slungload_core.config as c; "
            "print(json.dumps({'configs': str(c.CONFIG_DIR), 'modules': sorted(sys.modules), "
            "'have': {m: u.find_spec(m) is not None for m in ('matplotlib', 'mavsdk', 'rosbags', 'pytest')}}))")
    r = run([bin_dir / "python", "-c", code], cwd=work, env=clean_env())
    assert r.returncode == 0, r.stderr
    got = json.loads(r.stdout)
    assert "site-packages" in got["configs"] and got["configs"].endswith("slungload_core/configs")
    assert got["have"] == {"matplotlib": False, "mavsdk": False, "rosbags": False, "pytest": False}
    assert not [m for m in got["modules"] if m.split(".")[0] in ("sim_bridge", "slungload_tools")]


def test_that_the_tools_say_what_to_install_then_fly_with_the_sim_extra(venv, tmp_path):
    bin_dir, wheel, work = venv
    short = tmp_path / "short.toml"
    short.write_text("[trajectory]\nblend_time = 1.0\n")
    sim = [bin_dir / "companion", "sim", "--profile", "paper-lab", "--trajectory", "hover", "--duration", "5",
           "--config", short, "--json", "--out", tmp_path / "plots"]
    r = run(sim, cwd=work, env=clean_env())
    assert r.returncode == 2 and "pip install 'slungload-companion[sim]'" in r.stderr, r.stderr
    r = pip_install(bin_dir, f"{wheel}[sim]", cwd=work)
    assert r.returncode == 0, r.stdout + r.stderr
    r = run(sim, cwd=work, env=clean_env())
    assert r.returncode == 0, r.stderr
    m = json.loads(r.stdout)
    assert m["exit"] == "completed" and m["duration_s"] == pytest.approx(5.0, abs=0.02)
    assert 0.0 < m["load_rmse_m"] < 0.3 and m["window_start_s"] < 0.1  # the whole 5 s: shorter than the window
    assert sorted(Path(p).name for p in m["plots"]) == sorted(p.name for p in (tmp_path / "plots").glob("*.png"))
    assert len(m["plots"]) >= 5
    r = run([bin_dir / "sim-bridge", "--help"], cwd=work, env=clean_env())
    assert r.returncode == 0 and "run" in r.stdout, r.stderr
