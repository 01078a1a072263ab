"""Truth vs model in the in-process closed loop (DESIGN.md §9): a [plant.*] override changes the
simulated vehicle the controller flies, not the controller's model. Hover with the `ideal`
profile (thrust as commanded, no lag): in steady state the commanded thrust lifts the *true*
weight and the disturbance estimate Δ̄_z takes the weight the model does not know about."""

from __future__ import annotations

import json

import numpy as np
import pytest

from companion.cli import main as companion_main
from slungload_core.config import load_config, profile_path, trajectory_path
from slungload_tools.sim import run_sim, vehicle_model

G = 9.81
SETTLED_S = 8.0          # hover from the `ideal` offset start: settled well before this


def hover(overrides: dict):
    cfg = load_config([profile_path("ideal"), trajectory_path("hover")],
                      {"trajectory": {"duration": 12.0}, **overrides})
    res = run_sim(cfg, profile="ideal")
    assert res.exit == "completed", res.exit
    w = res.log["t"] >= SETTLED_S
    return cfg, float(np.mean(res.log["thrust_n"][w])), np.mean(res.log["delta_est_frd"][w], axis=0)


@pytest.mark.parametrize("plant, extra_kg", [({"vehicle": {"mass": 0.252}}, 0.042),     # vehicle +20 %
                                             ({"load": {"mass": 0.065}}, 0.015)])       # load +30 %
def test_that_a_heavier_true_plant_is_lifted_while_the_model_stays(plant, extra_kg):
    cfg0, thrust0, delta0 = hover({})
    cfg, thrust, delta = hover({"plant": plant})
    model0, model = vehicle_model(cfg0), vehicle_model(cfg)
    assert (model.m_Q, model.m_L, model.cable_length) == (model0.m_Q, model0.m_L, model0.cable_length) == (0.21, 0.05, 0.5)
    w_true = (cfg.plant.vehicle.mass + cfg.plant.load.mass) * G
    assert thrust == pytest.approx(w_true, abs=0.04)                      # lifts the true weight
    assert thrust - thrust0 == pytest.approx(extra_kg * G, abs=0.03)
    assert delta[2] - delta0[2] == pytest.approx(extra_kg * G, abs=0.04)   # Δ̄_z (FRD, down) holds the rest
    print(f"\n[plant] {plant}: thrust {thrust0:.3f} -> {thrust:.3f} N (true weight {w_true:.3f} N), "
          f"delta_z {delta0[2]:.3f} -> {delta[2]:.3f} N; model m_Q {model.m_Q}, m_L {model.m_L}")


def test_that_companion_sim_flies_the_plant_of_a_config_file(tmp_path, capsys):
    path = tmp_path / "heavy.toml"
    path.write_text("[plant.vehicle]\nmass = 0.252   # a battery swap the companion was not told about\n")
    args = ["sim", "--profile", "ideal", "--trajectory", "hover", "--duration", "12", "--json"]
    runs = []
    for extra in ([], ["--config", str(path)]):
        capsys.readouterr()
        assert companion_main(args + extra) == 0
        runs.append(json.loads(capsys.readouterr().out.strip().splitlines()[-1]))
    nominal, heavy = runs
    assert heavy["exit"] == "completed"
    dz = heavy["disturbance_est_n"][2] - nominal["disturbance_est_n"][2]
    assert dz == pytest.approx(0.042 * G, abs=0.05)
