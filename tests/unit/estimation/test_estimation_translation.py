"""Translational filters: closed-form Riccati vs matrices, exactness on polynomials, variable dt."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.estimation.benchmark import NumpyKalmanBank
from companion.estimation.translation import (
    BackwardDifferenceLowpass,
    ConstantAccelerationKalman,
    ca_riccati_step,
    lowpass_gain,
)


def full(P) -> np.ndarray:
    return np.array([[P[0], P[1], P[2]], [P[1], P[3], P[4]], [P[2], P[4], P[5]]])


@settings(max_examples=100, deadline=None)
@given(st.floats(1e-3, 0.2), st.floats(1e-2, 1e3), st.floats(1e-8, 1e-2),
       st.lists(st.floats(-1.0, 1.0), min_size=9, max_size=9))
def test_that_closed_form_riccati_matches_the_matrix_formulas(dt, s2, r, entries):
    A = np.array(entries).reshape(3, 3)
    P = A @ A.T + 1e-3 * np.eye(3)
    P_tri = (P[0, 0], P[0, 1], P[0, 2], P[1, 1], P[1, 2], P[2, 2])
    F = np.array([[1.0, dt, dt * dt / 2], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
    Q = s2 * np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                       [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                       [dt ** 3 / 6, dt ** 2 / 2, dt]])
    M = F @ P @ F.T + Q
    K = M[:, 0] / (M[0, 0] + r)
    P_post = (np.eye(3) - np.outer(K, [1.0, 0.0, 0.0])) @ M
    P_new, k0, k1, k2 = ca_riccati_step(P_tri, dt, s2, r)
    np.testing.assert_allclose([k0, k1, k2], K, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(full(P_new), P_post, rtol=1e-8, atol=1e-12 * np.abs(P_post).max())


def test_that_float_kalman_matches_the_numpy_reference_on_noisy_data():
    rng = np.random.default_rng(4)
    kf = ConstantAccelerationKalman(5.0, 5e-4)
    ref = NumpyKalmanBank(5.0, 5e-4)
    t = 0.0
    for k in range(300):
        dt = 0.0 if k == 0 else rng.uniform(0.005, 0.03)
        t += dt
        z = np.sin(t + np.arange(6)) + rng.normal(0.0, 5e-4, 6)
        p, v, a = kf.update(dt, z.tolist())
        x = ref.update(dt, z)
        np.testing.assert_allclose(np.array([p, v, a]), x, rtol=1e-9, atol=1e-9)


def test_that_kalman_covariance_stays_positive_definite_and_converges():
    kf = ConstantAccelerationKalman(5.0, 5e-4)
    for _ in range(500):
        kf.update(0.01, [0.0] * 6)
        assert np.all(np.linalg.eigvalsh(full(kf.covariance)) > 0.0)
    before = kf.covariance
    kf.update(0.01, [0.0] * 6)
    np.testing.assert_allclose(kf.covariance, before, rtol=1e-9)  # steady state reached


def run(filt, ts, pos_fn):
    out = []
    for k, t in enumerate(ts):
        out.append(filt.update(0.0 if k == 0 else t - ts[k - 1], pos_fn(t)))
    return out


V = np.array([0.7, -1.3, 0.2, 2.0, 0.1, -0.4])
A = np.array([0.5, -2.0, 1.0, -0.3, 3.0, 0.05])
P0 = np.array([1.0, 2.0, -1.5, 1.1, 2.2, -2.5])


def jittered_stamps(n: int, seed: int) -> np.ndarray:
    """Stamps with dt in [5, 30] ms (jitter + dropped frames)."""
    return np.cumsum(np.random.default_rng(seed).uniform(0.005, 0.03, n))


def test_that_lowpass_velocity_is_exact_for_constant_velocity_with_variable_dt():
    ts = jittered_stamps(200, 1)
    out = run(BackwardDifferenceLowpass(20.0), ts, lambda t: (P0 + V * t).tolist())
    for _, v, _ in out[1:]:
        np.testing.assert_allclose(v, V, atol=1e-9)
    for _, _, a in out[2:]:
        np.testing.assert_allclose(a, 0.0, atol=1e-6)


def test_that_kalman_is_exact_for_constant_velocity_after_convergence():
    ts = 0.01 * np.arange(300)
    out = run(ConstantAccelerationKalman(5.0, 5e-4), ts, lambda t: (P0 + V * t).tolist())
    p, v, a = out[-1]
    np.testing.assert_allclose(v, V, atol=1e-9)
    np.testing.assert_allclose(a, 0.0, atol=1e-7)
    np.testing.assert_allclose(p, P0 + V * ts[-1], atol=1e-12)
    # and it has converged within ~0.5 s
    np.testing.assert_allclose(out[50][1], V, atol=1e-4)


def test_that_kalman_is_exact_for_constant_acceleration_with_variable_dt():
    ts = jittered_stamps(400, 2)
    out = run(ConstantAccelerationKalman(5.0, 5e-4), ts,
              lambda t: (P0 + V * t + 0.5 * A * t * t).tolist())
    p, v, a = out[-1]
    np.testing.assert_allclose(v, V + A * ts[-1], atol=1e-8)
    np.testing.assert_allclose(a, A, atol=1e-6)


def test_that_lowpass_lags_a_ramp_by_half_a_sample_plus_the_filter_delay():
    dt, fc = 0.01, 20.0
    ts = dt * np.arange(300)
    out = run(BackwardDifferenceLowpass(fc), ts, lambda t: (0.5 * A * t * t).tolist())
    g = lowpass_gain(fc, dt)
    lag = dt / 2 + dt * (1 - g) / g  # 8.98 ms
    np.testing.assert_allclose(out[-1][1], A * (ts[-1] - lag), atol=1e-9)
    np.testing.assert_allclose(out[-1][2], A, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(st.floats(1e-3, 0.1), st.floats(1e-3, 0.1), st.floats(0.5, 100.0))
def test_that_lowpass_gain_composes_over_split_steps(dt1, dt2, fc):
    # exact discretization: two steps of a constant input equal one step over dt1 + dt2
    assert math.isclose((1 - lowpass_gain(fc, dt1)) * (1 - lowpass_gain(fc, dt2)),
                        1 - lowpass_gain(fc, dt1 + dt2), rel_tol=1e-9, abs_tol=1e-15)


def test_that_first_frame_gives_measured_position_and_zero_rates():
    for filt in (BackwardDifferenceLowpass(20.0), ConstantAccelerationKalman(5.0, 5e-4)):
        p, v, a = filt.update(0.0, P0.tolist())
        assert p == P0.tolist() and v == [0.0] * 6 and a == [0.0] * 6
