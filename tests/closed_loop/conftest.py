"""Closed-loop flights shared by the tests of this folder: each flight runs once per session."""

from __future__ import annotations

import functools

import pytest

from slungload_core.config import load_config, profile_path, trajectory_path
from slungload_tools.sim import SimResult, run_sim


@functools.lru_cache(maxsize=None)
def fly(profile: str, trajectory: str, controller: str = "slungload", seed: int = 0) -> SimResult:
    cfg = load_config([profile_path(profile), trajectory_path(trajectory)], {"sim": {"seed": seed}})
    return run_sim(cfg, controller=controller, profile=profile)


@pytest.fixture(scope="session")
def flight():
    return fly
