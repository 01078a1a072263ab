"""Properties of slungload_core.geometry.so3: hat/vee, exp/log, quaternions, rotation checks."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from slungload_core.geometry import so3
from tests.unit.geometry.strategies import rotvec, unit_quat, vec3

TOL = 1e-12


@given(vec3)
def test_vee_inverts_hat(x):
    np.testing.assert_array_equal(so3.vee(so3.hat(x)), x)


@given(vec3, vec3)
def test_hat_times_y_is_cross_product(x, y):
    np.testing.assert_allclose(so3.hat(x) @ y, np.cross(x, y), rtol=0, atol=1e-12)


@given(vec3)
def test_hat_is_skew(x):
    S = so3.hat(x)
    np.testing.assert_array_equal(S, -S.T)


def test_hat_and_vee_accept_batches():
    X = np.arange(12.0).reshape(4, 3)
    S = so3.hat(X)
    assert S.shape == (4, 3, 3)
    np.testing.assert_array_equal(so3.vee(S), X)
    np.testing.assert_array_equal(S[2], so3.hat(X[2]))


@given(rotvec())
def test_exp_map_is_a_rotation(w):
    R = so3.exp_map(w)
    np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-13)
    assert so3.is_rotation(R)


@given(rotvec(max_angle=math.pi - 1e-6))
def test_log_inverts_exp(w):
    np.testing.assert_allclose(so3.log_map(so3.exp_map(w)), w, rtol=0, atol=1e-9)


@given(rotvec())
def test_exp_inverts_log_everywhere_including_pi(w):
    R = so3.exp_map(w)
    np.testing.assert_allclose(so3.exp_map(so3.log_map(R)), R, rtol=0, atol=1e-12)
    assert np.linalg.norm(so3.log_map(R)) <= math.pi + 1e-12


@pytest.mark.parametrize("angle", [0.0, 1e-9, 1e-5, 1e-4, 2e-4, 0.5, 2.0, math.pi - 1e-3,
                                   math.pi - 1e-8])
def test_log_of_exp_is_accurate_at_small_and_near_pi_angles(angle):
    axis = np.array([0.36, -0.48, 0.8])
    w = angle * axis
    np.testing.assert_allclose(so3.log_map(so3.exp_map(w)), w, rtol=1e-10, atol=1e-15)


def test_exp_map_matches_rotation_about_z():
    th = 0.3
    R = so3.exp_map([0.0, 0.0, th])
    expected = np.array([[math.cos(th), -math.sin(th), 0.0], [math.sin(th), math.cos(th), 0.0],
                         [0.0, 0.0, 1.0]])
    np.testing.assert_allclose(R, expected, rtol=0, atol=1e-15)


def test_exp_map_derivative_at_zero_is_hat():
    w = np.array([0.1, -0.2, 0.3])
    h = 1e-6
    dR = (so3.exp_map(h * w) - so3.exp_map(-h * w)) / (2 * h)
    np.testing.assert_allclose(dR, so3.hat(w), rtol=0, atol=1e-9)


@given(unit_quat())
def test_both_quaternion_signs_give_the_same_matrix(q):
    np.testing.assert_array_equal(so3.quat_to_R(q), so3.quat_to_R(-q))


@given(unit_quat())
def test_quat_to_R_is_a_rotation(q):
    assert so3.is_rotation(so3.quat_to_R(q), tol=1e-12)


@given(unit_quat())
def test_R_to_quat_inverts_quat_to_R_up_to_sign(q):
    q2 = so3.R_to_quat(so3.quat_to_R(q))
    assert q2[0] >= 0.0
    sign = 1.0 if q[0] >= 0 else -1.0
    if abs(q[0]) < 1e-9:  # w ~ 0: both representatives have w ~ 0; compare rotations
        np.testing.assert_allclose(so3.quat_to_R(q2), so3.quat_to_R(q), atol=1e-12)
    else:
        np.testing.assert_allclose(q2, sign * q, rtol=0, atol=1e-12)


@given(unit_quat(), unit_quat())
def test_quat_mul_composes_rotations(p, q):
    np.testing.assert_allclose(so3.quat_to_R(so3.quat_mul(p, q)),
                               so3.quat_to_R(p) @ so3.quat_to_R(q), rtol=0, atol=1e-12)


@given(unit_quat())
def test_quat_conj_is_the_inverse(q):
    np.testing.assert_allclose(so3.quat_mul(q, so3.quat_conj(q)), [1, 0, 0, 0], atol=1e-15)


@given(rotvec(max_angle=math.pi - 1e-3))
def test_quaternion_of_exp_is_half_angle(w):
    th = float(np.linalg.norm(w))
    q = so3.R_to_quat(so3.exp_map(w))
    assert q[0] == pytest.approx(math.cos(th / 2), abs=1e-12)
    if th > 1e-6:
        np.testing.assert_allclose(q[1:], math.sin(th / 2) * w / th, atol=1e-12)


def test_quat_to_R_normalizes_and_rejects_zero():
    np.testing.assert_allclose(so3.quat_to_R([2.0, 0, 0, 0]), np.eye(3), atol=0)
    with pytest.raises(ValueError, match="non-zero norm"):
        so3.quat_to_R([0.0, 0, 0, 0])


def test_quat_to_R_is_a_90_degree_yaw_for_the_right_quaternion():
    c = math.sqrt(0.5)
    R = so3.quat_to_R([c, 0.0, 0.0, c])
    np.testing.assert_allclose(R @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)


def test_is_rotation_rejects_reflections_scaling_and_bad_input():
    assert so3.is_rotation(np.eye(3))
    assert not so3.is_rotation(np.diag([1.0, 1.0, -1.0]))
    assert not so3.is_rotation(1.001 * np.eye(3))
    assert not so3.is_rotation(np.eye(4))
    assert not so3.is_rotation(np.full((3, 3), np.nan))


@given(rotvec(), st.floats(min_value=1e-6, max_value=1e-2))
def test_orthonormalize_returns_nearest_rotation(w, eps):
    R = so3.exp_map(w)
    noisy = R + eps * np.array([[0.3, -0.1, 0.2], [0.1, 0.4, -0.3], [-0.2, 0.1, 0.1]])
    P = so3.orthonormalize(noisy)
    assert so3.is_rotation(P, tol=1e-12)
    assert np.linalg.norm(P - R) <= 2 * np.linalg.norm(noisy - R)


@pytest.mark.parametrize("fn, arg, name, want, got", [
    (so3.hat, np.zeros(4), "x", "(..., 3)", "(4,)"),
    (so3.vee, np.zeros((3, 4)), "S", "(..., 3, 3)", "(3, 4)"),
    (so3.exp_map, np.zeros((2, 3)), "omega", "(3,)", "(2, 3)"),
    (so3.log_map, np.zeros(3), "R", "(3, 3)", "(3,)"),
    (so3.quat_to_R, np.zeros(3), "q", "(..., 4)", "(3,)"),
    (so3.R_to_quat, np.zeros((4, 4)), "R", "(3, 3)", "(4, 4)"),
])
def test_wrong_shapes_raise_with_expected_and_got(fn, arg, name, want, got):
    with pytest.raises(ValueError) as info:
        fn(arg)
    assert str(info.value) == f"Expected `{name}` to have shape {want}, got {got}."


def test_quaternion_batches_match_single_calls():
    rng = np.random.default_rng(3)
    Q = rng.normal(size=(5, 4))
    P = rng.normal(size=(5, 4))
    Rb = so3.quat_to_R(Q)
    assert Rb.shape == (5, 3, 3)
    Mb = so3.quat_mul(P, Q)
    for i in range(5):
        np.testing.assert_allclose(Rb[i], so3.quat_to_R(Q[i]), rtol=0, atol=1e-15)
        np.testing.assert_allclose(Mb[i], so3.quat_mul(P[i], Q[i]), rtol=0, atol=1e-15)
    np.testing.assert_allclose(so3.quat_mul(P, Q[0])[2], so3.quat_mul(P[2], Q[0]), atol=1e-15)
