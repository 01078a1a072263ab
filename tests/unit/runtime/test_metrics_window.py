"""A metric says what window it covers: a flight shorter than the trajectory's RMS window is
scored over all of it, and ``window_start_s`` says so (not the window it never reached)."""

from __future__ import annotations

import numpy as np

from companion.runtime.metrics import compute_metrics


def log_of(t: np.ndarray, err_z: np.ndarray) -> dict:
    n = len(t)
    ref = np.tile([0.0, 0.0, -1.0], (n, 1))
    p_L = ref + np.outer(err_z, [0.0, 0.0, 1.0])
    q = np.tile([0.0, 0.0, 1.0], (n, 1))
    return {"t": t, "p_L": p_L, "p_L_ref": ref, "a_L_ref": np.zeros((n, 3)), "p_Q": p_L - q, "q": q, "q_d": q,
            "psi_att": np.zeros(n), "R_ned_frd": np.tile(np.eye(3), (n, 1, 1)), "saturated": np.zeros(n, bool)}


def test_that_a_flight_reaching_its_window_is_scored_over_the_window_only():
    t = np.arange(0.0, 20.0, 0.01)
    m = compute_metrics(log_of(t, np.where(t < 10.0, 0.5, 0.01)), window_start_s=10.0, cable_length=1.0)
    assert m["window_start_s"] == 10.0 and abs(m["load_rmse_m"] - 0.01) < 1e-12


def test_that_a_flight_ending_before_its_window_says_it_was_scored_from_its_start():
    t = np.arange(0.006, 5.0, 0.01)
    m = compute_metrics(log_of(t, np.full(len(t), 0.02)), window_start_s=10.0, cable_length=1.0)
    assert m["window_start_s"] == 0.006 and abs(m["load_rmse_m"] - 0.02) < 1e-12
