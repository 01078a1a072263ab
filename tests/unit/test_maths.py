"""Float-tuple quaternion helpers: round trips, both signs, agreement with matrices."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.estimation.quaternion import (quat_conj, quat_exp, quat_log, quat_mul,
                                             quat_to_rotation)

finite = st.floats(-1.0, 1.0, allow_nan=False)
quats = st.tuples(finite, finite, finite, finite).filter(
    lambda q: sum(c * c for c in q) > 1e-3).map(
    lambda q: tuple(c / math.sqrt(sum(x * x for x in q)) for c in q))
rotvecs = st.tuples(*(st.floats(-3.0, 3.0, allow_nan=False),) * 3).filter(
    lambda r: math.sqrt(sum(c * c for c in r)) < math.pi - 1e-3)


def R(q) -> np.ndarray:
    return np.array(quat_to_rotation(q)).reshape(3, 3)


def hat(r) -> np.ndarray:
    x, y, z = r
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


@settings(max_examples=200, deadline=None)
@given(rotvecs)
def test_that_log_inverts_exp(r):
    np.testing.assert_allclose(quat_log(quat_exp(*r)), r, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(quats)
def test_that_log_is_the_same_for_both_quaternion_signs(q):
    neg = tuple(-c for c in q)
    assert np.linalg.norm(quat_log(q)) <= math.pi + 1e-12
    if abs(q[0]) > 1e-9:
        np.testing.assert_allclose(quat_log(q), quat_log(neg), atol=1e-12)
    else:  # a half turn: +pi and -pi about the axis are the same rotation
        np.testing.assert_allclose(R(quat_exp(*quat_log(q))), R(quat_exp(*quat_log(neg))),
                                   atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(quats, quats)
def test_that_product_composes_rotation_matrices(a, b):
    np.testing.assert_allclose(R(quat_mul(a, b)), R(a) @ R(b), atol=1e-12)
    np.testing.assert_allclose(R(quat_conj(a)), R(a).T, atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(quats)
def test_that_rotation_matrix_is_proper_orthogonal(q):
    m = R(q)
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(m) - 1.0) < 1e-12


@settings(max_examples=100, deadline=None)
@given(rotvecs)
def test_that_exp_matches_the_rodrigues_matrix_exponential(r):
    theta = np.linalg.norm(r)
    K = hat(r)
    if theta < 1e-9:
        expected = np.eye(3) + K
    else:
        expected = (np.eye(3) + math.sin(theta) / theta * K
                    + (1 - math.cos(theta)) / theta ** 2 * K @ K)
    np.testing.assert_allclose(R(quat_exp(*r)), expected, atol=1e-12)


def test_that_small_angle_branches_are_continuous_with_the_general_formula():
    axis = np.array([0.3, -0.5, 0.81])
    axis /= np.linalg.norm(axis)
    for theta in (0.5e-6, 0.99e-6, 1.01e-6, 2e-6):
        r = tuple(theta * axis)
        q = quat_exp(*r)
        assert abs(sum(c * c for c in q) - 1.0) < 1e-15
        np.testing.assert_allclose(quat_log(q), r, rtol=1e-9, atol=1e-20)


def test_that_hamilton_convention_rotates_body_x_to_ned_y_for_positive_yaw():
    q = quat_exp(0.0, 0.0, math.pi / 2)  # +90 deg about NED down: nose from north to east
    np.testing.assert_allclose(R(q) @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
