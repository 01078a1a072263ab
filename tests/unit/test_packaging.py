"""pyproject.toml lists every package and ships every config (the wheel test,
tests/sitl/test_wheel.py, installs the result; these checks fail fast, without building)."""

from __future__ import annotations

import tomllib
from fnmatch import fnmatch
from pathlib import Path

from slungload_core import config

REPO = Path(__file__).resolve().parents[2]
PYPROJECT = tomllib.loads((REPO / "pyproject.toml").read_text())
SETUPTOOLS = PYPROJECT["tool"]["setuptools"]


def test_that_every_package_of_the_tree_is_listed_and_nothing_else():
    found = {".".join(p.parent.relative_to(REPO).parts)
             for top in ("slungload_core", "companion", "sim_bridge", "slungload_tools")
             for p in (REPO / top).rglob("__init__.py") if "__pycache__" not in p.parts}
    assert len(found) >= 13
    assert set(SETUPTOOLS["packages"]) == found | {"slungload_core.configs"}


def test_that_the_package_data_covers_every_shipped_config():
    assert SETUPTOOLS["package-dir"] == {"slungload_core.configs": "configs"}
    globs = SETUPTOOLS["package-data"]["slungload_core.configs"]
    files = [p.relative_to(REPO / "configs").as_posix() for p in (REPO / "configs").rglob("*") if p.is_file()]
    assert {"default.toml", "sim/paper-lab.toml", "trajectory/lissajous.toml"} <= set(files)
    assert [f for f in files if not any(fnmatch(f, g) for g in globs)] == []


def test_that_the_loader_reads_the_configs_of_this_checkout():
    assert config.DEFAULT_CONFIG_PATH == REPO / "configs" / "default.toml"
    assert config.available_profiles() == ["ideal", "paper-lab", "theory"]
    assert config.available_trajectories() == ["circle", "csv", "hover", "lissajous", "square"]
    assert config.trajectory_path("circle") == REPO / "configs" / "trajectory" / "circle.toml"


def test_that_the_flight_install_carries_only_what_the_flight_needs():
    deps = {d.split(">")[0].split("=")[0].split("[")[0].strip() for d in PYPROJECT["project"]["dependencies"]}
    assert deps == {"numpy", "pymavlink", "eclipse-zenoh", "mcap", "pyserial", "foxglove-sdk"}
    extras = PYPROJECT["project"]["optional-dependencies"]
    assert any(d.startswith("matplotlib") for d in extras["sim"])
    assert any(d.startswith("mavsdk") for d in extras["mavsdk"])
    assert any(d.startswith("motioncapture") for d in extras["mocap"])
    assert any(d.startswith("rosbags") for d in extras["test"])
