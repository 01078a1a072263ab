"""The synthetic truth's analytic derivatives agree with finite differences (else the
filter scores would be meaningless)."""

from __future__ import annotations

import numpy as np

from companion.estimation.synthetic import constant_rate_truth, sample_frames, slung_lissajous_truth
from slungload_core.maths import quat_conj, quat_log, quat_mul

T = np.linspace(0.0, 20.0, 57)
H = 1e-5


def central(f, name):
    return (getattr(f(T + H), name) - getattr(f(T - H), name)) / (2 * H)


def truth(t):
    return slung_lissajous_truth(t, cable_length=0.8)


def test_that_velocities_and_accelerations_are_derivatives_of_positions():
    tr = truth(T)
    for p, v, a in (("p_L_ned", "v_L_ned", "a_L_ned"), ("p_Q_ned", "v_Q_ned", "a_Q_ned")):
        np.testing.assert_allclose(central(truth, p), getattr(tr, v), atol=1e-8)
        np.testing.assert_allclose(central(truth, v), getattr(tr, a), atol=1e-7)
    np.testing.assert_allclose(central(truth, "q"), tr.q_dot, atol=1e-8)


def test_that_cable_geometry_holds():
    tr = truth(T)
    np.testing.assert_allclose(np.linalg.norm(tr.q, axis=1), 1.0, atol=1e-14)
    np.testing.assert_allclose(tr.p_L_ned - tr.p_Q_ned, 0.8 * tr.q, atol=1e-14)
    assert np.all(tr.q[:, 2] > 0.9)  # load below the vehicle (NED down)


def test_that_body_rate_matches_the_attitude_log_map_derivative():
    for f in (truth, lambda t: constant_rate_truth(t, omega_frd=(0.4, -1.1, 0.3))):
        tr, lo, hi = f(T), f(T - H), f(T + H)
        for k in range(len(T)):
            d = quat_mul(quat_conj(tuple(lo.quat_ned_frd[k])), tuple(hi.quat_ned_frd[k]))
            np.testing.assert_allclose(np.array(quat_log(d)) / (2 * H), tr.omega_frd[k],
                                       atol=1e-7)
    assert np.abs(truth(np.linspace(0, 60, 6001)).omega_frd).max() > 1.0  # not trivially slow


def test_that_sampling_is_deterministic_and_drops_about_half_a_percent():
    t = 0.01 * np.arange(20000)
    tr = truth(t)
    f1, k1 = sample_frames(tr, seed=9)
    f2, k2 = sample_frames(tr, seed=9)
    assert np.array_equal(k1, k2) and f1[123].p_load_ned.tolist() == f2[123].p_load_ned.tolist()
    assert 0.003 < 1 - len(k1) / len(t) < 0.007
    noise = np.array([f.p_load_ned for f in f1]) - tr.p_L_ned[k1]
    assert abs(noise.std() - 5e-4) < 2e-5
