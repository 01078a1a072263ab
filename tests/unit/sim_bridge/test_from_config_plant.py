"""`sim_bridge.from_config.plant_params` builds the *true* plant from `cfg.plant` (the model
sections with the [plant.vehicle] / [plant.load] / [plant.cable] overrides, DESIGN.md §9), while
the companion's model (`slungload_tools.sim.vehicle_model`) keeps the unprefixed sections; and
`sim-bridge run --config FILE` hands that plant to its Bridge."""

from __future__ import annotations

import signal

import numpy as np
import pytest

from companion.runtime.controller_setup import vehicle_model
from sim_bridge import cli
from sim_bridge.from_config import plant_params
from slungload_core.config import load_config

# Every plant quantity overridden, each to a value its default does not have.
PLANT_FILE = """
[plant.vehicle]
mass = 0.252
inertia = [3.9e-4, 4.1e-4, 7.2e-4]
arm_length = 0.125
max_thrust = 6.6
thrust_curve = "linear"
motor_time_constant = 0.045
yaw_moment_coeff = 0.02
drag_coeff = 0.012

[plant.load]
mass = 0.065
drag_coeff = 0.01

[plant.cable]
length = 0.55
"""
EXPECTED = {"m_Q": 0.252, "J": np.diag([3.9e-4, 4.1e-4, 7.2e-4]), "arm_length": 0.125, "max_thrust": 6.6,
            "thrust_curve": "linear", "motor_time_constant": 0.045, "yaw_moment_coeff": 0.02,
            "drag_quad": 0.012, "m_L": 0.065, "drag_load": 0.01, "cable_length": 0.55}


def assert_params(p, expected: dict) -> None:
    for name, want in expected.items():
        got = getattr(p, name)
        if isinstance(want, np.ndarray):
            np.testing.assert_array_equal(got, want, err_msg=name)
        else:
            assert got == want, name


def test_that_without_plant_tables_the_plant_is_built_from_the_model_sections():
    cfg = load_config()
    v = cfg.vehicle
    assert_params(plant_params(cfg), {
        "m_Q": v.mass, "J": np.diag(v.inertia), "arm_length": v.arm_length, "max_thrust": v.max_thrust,
        "thrust_curve": v.thrust_curve, "motor_time_constant": v.motor_time_constant,
        "yaw_moment_coeff": v.yaw_moment_coeff, "drag_quad": v.drag_coeff, "m_L": cfg.load.mass,
        "drag_load": cfg.load.drag_coeff, "cable_length": cfg.cable.length})


def test_that_a_plant_vehicle_mass_changes_the_plant_and_not_the_controller_model():
    cfg = load_config(overrides={"plant": {"vehicle": {"mass": 0.252}}})
    p, model = plant_params(cfg), vehicle_model(cfg)
    assert p.m_Q == 0.252 and p.m_T == pytest.approx(0.302)
    assert model.m_Q == 0.21 and model.m_L == 0.05
    assert_params(p, {"m_L": 0.05, "cable_length": 0.5, "max_thrust": 6.0})     # the rest is the model's


def test_that_plant_load_drag_reaches_the_plant():
    cfg = load_config(overrides={"plant": {"load": {"drag_coeff": 0.01}}})
    assert plant_params(cfg).drag_load == 0.01
    assert plant_params(cfg).drag_quad == 0.0 and cfg.load.drag_coeff == 0.0


def test_that_every_plant_quantity_comes_from_the_plant_tables(tmp_path):
    path = tmp_path / "plant.toml"
    path.write_text(PLANT_FILE)
    cfg = load_config([path])
    assert_params(plant_params(cfg), EXPECTED)
    model = vehicle_model(cfg)
    assert (model.m_Q, model.m_L, model.cable_length, model.inertia_diag) == (0.21, 0.05, 0.5, (3e-4, 3e-4, 5.5e-4))


class _CapturingBridge:
    """Stands in for sim_bridge.bridge.Bridge: records what `sim-bridge run` builds, opens nothing."""
    built: list = []

    def __init__(self, params, impairments, opts, *, altitude: float = 1.0) -> None:
        _CapturingBridge.built.append((params, impairments, opts, altitude))

    def status_line(self) -> str:
        return "capturing bridge"

    def stop(self) -> None:
        pass

    def run(self) -> dict:
        return {"sim_time_s": 0.0, "wall_s": 0.0, "behind_max_s": 0.0, "vehicles": []}


def test_that_sim_bridge_run_builds_its_plant_from_the_plant_tables_of_a_config_file(tmp_path, monkeypatch, capsys):
    import sim_bridge.bridge

    path = tmp_path / "plant.toml"
    path.write_text(PLANT_FILE + "\n[vehicle]\nmass = 0.2\n")
    monkeypatch.setattr(sim_bridge.bridge, "Bridge", _CapturingBridge)
    monkeypatch.setattr(signal, "signal", lambda *_: None)        # leave pytest's handlers alone
    _CapturingBridge.built.clear()
    assert cli.main(["run", "--profile", "paper-lab", "--config", str(path), "--duration", "1"]) == 0
    (params, imp, _, _), = _CapturingBridge.built
    assert_params(params, EXPECTED)
    assert params.thrust_gain == 0.9 and imp.thrust_gain == 0.9            # the profile still applies
    _CapturingBridge.built.clear()
    path.write_text("[plant.vehicle]\nmas = 0.25\n")
    capsys.readouterr()
    assert cli.main(["run", "--config", str(path)]) == 2                  # refused before anything starts
    assert "unknown key plant.vehicle.mas; did you mean 'mass'?" in capsys.readouterr().err
    assert not _CapturingBridge.built
