"""Issue #9's acceptance flights in-process (paper-lab): a world that differs from the model.

Drag and wind the controller is not told of (its own drag keys at 0), and one model error at
a time ([plant.*] tables: the true plant; the controller keeps the unprefixed model). RMS
windows as everywhere (t >= 30 s Lissajous, t >= 20 s circle). The drag flights run all
three seeds; the model errors seed 0 (``python3 dev.py robustness`` runs every seed).
"""

from __future__ import annotations

import functools

import pytest

from companion.cli import trajectory_path
from companion.config import load_config, profile_path
from companion.runtime.sim import run_sim

DRAG_WIND = {"plant.load": {"drag_coeff": 0.01}, "plant.vehicle": {"drag_coeff": 0.01},
             "impairments": {"wind": [1.5, -0.8, 0.0]}}
DRAG_BARS = {"circle": 0.03, "lissajous": 0.02}

MODEL_ERRORS = {
    "vehicle mass +20 %": {"plant.vehicle": {"mass": 0.252}},
    "vehicle mass -10 %": {"plant.vehicle": {"mass": 0.189}},
    "load mass +30 %": {"plant.load": {"mass": 0.065}},
    "load mass -30 %": {"plant.load": {"mass": 0.035}},
    "cable +10 %": {"plant.cable": {"length": 0.55}},
    "cable -10 %": {"plant.cable": {"length": 0.45}},
    "inertia +30 %": {"plant.vehicle": {"inertia": [3.9e-4, 3.9e-4, 7.15e-4]}},
    "inertia -30 %": {"plant.vehicle": {"inertia": [2.1e-4, 2.1e-4, 3.85e-4]}},
    "thrust gain 0.8": {"impairments": {"thrust_gain": 0.8}},
}
MODEL_BARS = {"circle": 0.025, "lissajous": 0.015}


@functools.lru_cache(maxsize=None)
def _fly(trajectory: str, world: str, seed: int):
    overrides = {**{"sim": {"seed": seed}}, **_WORLDS[world]}
    cfg = load_config([profile_path("paper-lab"), trajectory_path(trajectory)], overrides)
    return run_sim(cfg, profile="paper-lab").metrics


_WORLDS = {"drag and wind": DRAG_WIND, **MODEL_ERRORS}


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("trajectory", ["circle", "lissajous"])
def test_that_drag_and_wind_the_controller_does_not_know_are_flown_through(trajectory, seed):
    m = _fly(trajectory, "drag and wind", seed)
    assert m["exit"] == "completed"
    assert m["load_rmse_m"] <= DRAG_BARS[trajectory]


@pytest.mark.slow
@pytest.mark.parametrize("world", list(MODEL_ERRORS))
@pytest.mark.parametrize("trajectory", ["circle", "lissajous"])
def test_that_one_model_error_at_a_time_keeps_centimetre_tracking(trajectory, world):
    m = _fly(trajectory, world, 0)
    assert m["exit"] == "completed"
    assert m["load_rmse_m"] <= MODEL_BARS[trajectory]
