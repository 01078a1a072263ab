"""Issue #9's acceptance flights in-process (paper-lab): a world that differs from the model.

Drag and wind the controller is not told of (its own drag keys at 0), and one model error at
a time ([plant.*] tables: the true plant; the controller keeps the unprefixed model). RMS
windows as everywhere (t >= 30 s Lissajous, t >= 20 s circle). The drag flights run all
three seeds; the model errors seed 0 (``python3 dev.py robustness`` runs every seed).
"""

from __future__ import annotations

import functools
import os

import pytest

from slungload_core.config import load_config, profile_path, trajectory_path
from slungload_tools.sim import run_sim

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
MODEL_SEEDS = [int(s) for s in os.environ.get("ROBUSTNESS_SEEDS", "0").split(",")]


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
    print(f"drag and wind / {trajectory} / seed {seed}: load RMSE {m['load_rmse_m'] * 100:.2f} cm, {m['exit']}")
    assert m["exit"] == "completed"
    assert m["load_rmse_m"] <= DRAG_BARS[trajectory]


@pytest.mark.slow
@pytest.mark.parametrize("seed", MODEL_SEEDS)
@pytest.mark.parametrize("world", list(MODEL_ERRORS))
@pytest.mark.parametrize("trajectory", ["circle", "lissajous"])
def test_that_one_model_error_at_a_time_keeps_centimetre_tracking(trajectory, world, seed):
    m = _fly(trajectory, world, seed)
    print(f"{world} / {trajectory} / seed {seed}: load RMSE {m['load_rmse_m'] * 100:.2f} cm, {m['exit']}")
    assert m["exit"] == "completed"
    assert m["load_rmse_m"] <= MODEL_BARS[trajectory]


def _large_error_start(offset_m: float, saturated: bool):
    """ideal hover, the load started ``offset_m`` from its reference (3 m up, so the offset's
    downward part stays in the air), at rest; the saturated PD (9) on or off."""
    sat = {"e_x_max": 0.5, "e_v_max": 1.0} if saturated else {"e_x_max": 0.0, "e_v_max": 0.0}
    ov = {"sim": {"start": "offset", "start_load_offset": offset_m, "start_tilt_deg": 0.0, "start_cable_deg": 0.0},
          "trajectory": {"duration": 15.0, "altitude": 3.0}, "gains": sat,
          "safety": {"fence_min_ned": [-5.0, -5.0, -5.5], "fence_max_ned": [5.0, 5.0, 0.5], "max_tilt_deg": 89.0}}
    return run_sim(load_config([profile_path("ideal"), trajectory_path("hover")], ov), profile="ideal").metrics


def test_that_the_saturated_pd_bounds_the_tilt_a_large_error_asks_for():
    """Measured: linear (9) tilts 9.3 deg for a 1 m error and 16.2 deg for 3 m; saturated
    (s = 0.5 m, 1 m/s) 6.5 and 6.7 deg; all converge (load RMSE from 10 s on < 2 mm)."""
    lin = [_large_error_start(d, False) for d in (1.0, 3.0)]
    sat = [_large_error_start(d, True) for d in (1.0, 3.0)]
    for m in lin + sat:
        assert m["exit"] == "completed" and m["load_rmse_m"] <= 0.002
    assert lin[1]["max_tilt_deg"] > 1.5 * lin[0]["max_tilt_deg"]  # the linear law asks for more, the more off
    assert sat[1]["max_tilt_deg"] <= 1.1 * sat[0]["max_tilt_deg"] <= 8.0  # bounded, whatever the error
