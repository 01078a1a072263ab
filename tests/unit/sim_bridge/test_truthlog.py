"""Ground-truth log: written as the flight goes, flushed, read back exactly."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant
from sim_bridge.truthlog import TruthLog, read_truth


def test_that_the_truth_log_round_trips_and_is_readable_before_close(tmp_path):
    p = PlantParams()
    plant = Plant(p, Plant.hover_state(p, np.array([0.0, 0.0, -1.0])), integrator="rk2")
    log = TruthLog(tmp_path / "truth0.csv", meta={"disturbance_frd": [0.02, -0.015, 0.0]}, flush_every_s=0.05)
    for i in range(200):
        plant.step_rates(1e-3, (0.0, 0.0, 0.0), p.throttle_for(p.m_T * 9.81) * 1.01)
        if i % 10 == 0:
            last = plant.state()
            log.write(plant.t, last, plant.thrust_applied_n, True, "OFFBOARD")
    log.event(0.1, "fault", "link_loss")
    meta, cols = read_truth(tmp_path / "truth0.csv")  # flushed while still open
    assert cols["t"].size >= 10
    log.close()
    meta, cols = read_truth(tmp_path / "truth0.csv")
    assert meta["disturbance_frd"] == [0.02, -0.015, 0.0]
    assert cols["t"].size == 20
    assert np.allclose([cols["p_L_n"][-1], cols["p_L_e"][-1], cols["p_L_d"][-1]], last.p_L_ned, atol=1e-8)
    assert cols["t"][-1] == pytest.approx(last.t, abs=1e-9)
    assert set(cols["mode"]) == {"OFFBOARD"} and np.all(cols["armed"] == 1)
    assert "link_loss" in (tmp_path / "truth0.events.csv").read_text()
