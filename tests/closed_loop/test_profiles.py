"""The acceptance figures of issue #2, measured on full closed-loop flights (DESIGN.md §7, §8).

theory: 1 kHz torque law (8) on a torque-level plant; ideal: 100 Hz rate law on the emulated
rate loop; paper-lab: the seed's arena (mocap noise/latency/drops, 45 Hz lossy link, 30 ms
motors, weak thrust with sag, body-frame Δ, off-CoM attachment) with the controller fed by
the estimator, never by the plant's state.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

TRAJECTORIES = ("lissajous", "circle")


def _start_errors(res):
    log = res.log
    e0 = float(np.linalg.norm(log["p_L"][0] - log["p_L_ref"][0]))
    tilt0 = math.degrees(math.acos(float(log["R_ned_frd"][0][2, 2])))
    cable0 = math.degrees(math.acos(float(log["q"][0][2])))
    return e0, tilt0, cable0


@pytest.mark.slow
@pytest.mark.parametrize("trajectory", TRAJECTORIES)
def test_that_theory_converges_from_off_the_reference_to_sub_millimetre_tracking(flight, trajectory):
    res = flight("theory", trajectory)
    m = res.metrics
    e0, tilt0, cable0 = _start_errors(res)
    assert e0 == pytest.approx(0.2, abs=1e-6)
    assert tilt0 == pytest.approx(20.0, abs=0.01)
    assert cable0 == pytest.approx(15.0, abs=0.01)
    assert m["exit"] == "completed"
    assert m["load_rmse_m"] <= 1e-3


@pytest.mark.slow
@pytest.mark.parametrize("trajectory", TRAJECTORIES)
def test_that_theory_disturbance_estimate_converges_to_the_true_body_frame_force(flight, trajectory):
    m = flight("theory", trajectory).metrics
    true = np.array(m["disturbance_true_n"])
    est = np.array(m["disturbance_est_n"])
    assert np.linalg.norm(est - true) <= 0.02 * np.linalg.norm(true)


@pytest.mark.slow
@pytest.mark.parametrize("trajectory", TRAJECTORIES)
def test_that_theory_attitude_error_is_below_1e_6_from_2_s_on(flight, trajectory):
    log = flight("theory", trajectory).log
    t, psi = log["t"], log["psi_att"]
    assert psi[0] > 0.1  # it starts far off
    assert float(np.max(psi[t >= 2.0])) <= 1e-6


@pytest.mark.parametrize("trajectory", TRAJECTORIES)
def test_that_ideal_converges_from_off_the_reference_to_5_mm(flight, trajectory):
    res = flight("ideal", trajectory)
    e0, _, _ = _start_errors(res)
    assert e0 == pytest.approx(0.2, abs=1e-6)
    assert res.metrics["exit"] == "completed"
    assert res.metrics["load_rmse_m"] <= 5e-3


@pytest.mark.parametrize("trajectory,bar", [("lissajous", 0.015), ("circle", 0.025)])
def test_that_paper_lab_tracks_within_the_bar_and_completes(flight, trajectory, bar):
    m = flight("paper-lab", trajectory).metrics
    assert m["exit"] == "completed"
    assert m["load_rmse_m"] <= bar


@pytest.mark.parametrize("trajectory", TRAJECTORIES)
def test_that_paper_lab_controller_is_fed_by_mocap_frames_not_the_plant(flight, trajectory):
    res = flight("paper-lab", trajectory)
    c = res.metrics["counters"]
    duration = res.metrics["duration_s"]
    assert c["frames"] == pytest.approx(100.0 * duration * (1 - 0.005), rel=0.01)
    assert c["mocap_dropped"] > 0
    # mocap-triggered: one control step per delivered frame
    assert c["control_steps"] == c["frames"]
    assert c["link_lost"] > 0 and c["link_sent"] == pytest.approx(45.0 * duration, rel=0.01)


@pytest.mark.parametrize("trajectory", TRAJECTORIES)
def test_that_the_quad_only_baseline_is_worse_than_the_slung_load_controller(flight, trajectory):
    ours = flight("paper-lab", trajectory).metrics
    base = flight("paper-lab", trajectory, "quad-only").metrics
    assert base["exit"] == "completed"
    assert base["load_rmse_m"] > 2.0 * ours["load_rmse_m"]


def test_that_paper_lab_is_deterministic_for_a_seed_and_differs_across_seeds(flight):
    from tests.closed_loop.conftest import fly

    a = flight("paper-lab", "lissajous", seed=0).metrics["load_rmse_m"]
    b = fly.__wrapped__("paper-lab", "lissajous", seed=0).metrics["load_rmse_m"]
    c = flight("paper-lab", "lissajous", seed=1).metrics["load_rmse_m"]
    assert a == b
    assert a != c
    assert c <= 0.015
