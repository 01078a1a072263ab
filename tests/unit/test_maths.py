"""slungload_core.maths: the float quaternion maths against numpy references, round trips,
both quaternion signs, associativity, proper orthogonality."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from slungload_core import maths
from slungload_core.geometry import so3
from slungload_core.maths import (
    quat_angle,
    quat_conj,
    quat_exp,
    quat_from_rows,
    quat_log,
    quat_mul,
    quat_to_R,
    quat_to_R9,
    quat_unit,
)

finite = st.floats(-1.0, 1.0, allow_nan=False)
quats = st.tuples(finite, finite, finite, finite).filter(
    lambda q: sum(c * c for c in q) > 1e-3).map(
    lambda q: tuple(c / math.sqrt(sum(x * x for x in q)) for c in q))
rotvecs = st.tuples(*(st.floats(-3.0, 3.0, allow_nan=False),) * 3).filter(
    lambda r: math.sqrt(sum(c * c for c in r)) < math.pi - 1e-3)


def R(q) -> np.ndarray:
    return np.array(quat_to_R9(q)).reshape(3, 3)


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


def _np_hamilton(a, b) -> np.ndarray:
    """Reference product from the scalar/vector form (w_a w_b − a·b, w_a b + w_b a + a × b)."""
    aw, av = a[0], np.array(a[1:])
    bw, bv = b[0], np.array(b[1:])
    return np.concatenate([[aw * bw - av @ bv], aw * bv + bw * av + np.cross(av, bv)])


@settings(max_examples=200, deadline=None)
@given(quats, quats, quats)
def test_that_the_product_is_associative(a, b, c):
    np.testing.assert_allclose(quat_mul(quat_mul(a, b), c), quat_mul(a, quat_mul(b, c)),
                               rtol=0, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(quats, quats)
def test_that_the_product_matches_the_numpy_reference(a, b):
    np.testing.assert_allclose(quat_mul(a, b), _np_hamilton(a, b), rtol=0, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(quats)
def test_that_the_matrix_matches_the_rodrigues_form_of_the_quaternion(q):
    w, v = q[0], np.array(q[1:])
    expected = np.eye(3) + 2.0 * w * hat(v) + 2.0 * hat(v) @ hat(v)
    np.testing.assert_allclose(R(q), expected, rtol=0, atol=1e-15)
    assert quat_to_R(q) == (quat_to_R9(q)[0:3], quat_to_R9(q)[3:6], quat_to_R9(q)[6:9])


@settings(max_examples=200, deadline=None)
@given(quats)
def test_that_rows_round_trip_to_the_same_rotation_with_w_nonnegative(q):
    q2 = quat_from_rows(*quat_to_R9(q))
    assert q2[0] >= 0.0
    assert abs(sum(c * c for c in q2) - 1.0) < 1e-15
    sign = 1.0 if q[0] >= 0.0 else -1.0
    if abs(q[0]) > 1e-6:  # off a half turn the representative is unique
        np.testing.assert_allclose(q2, [sign * c for c in q], rtol=0, atol=1e-12)
    np.testing.assert_allclose(R(q2), R(q), rtol=0, atol=1e-14)
    assert quat_angle(q, q2) < 1e-7


@pytest.mark.parametrize("q", [(1.0, 0.0, 0.0, 0.0), (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0),
                               (0.0, 0.0, 0.0, 1.0), (0.0, 0.6, 0.8, 0.0)])
def test_that_rows_round_trip_at_each_branch_of_shepperds_method(q):
    np.testing.assert_allclose(quat_from_rows(*quat_to_R9(q)), q, rtol=0, atol=1e-15)


@settings(max_examples=100, deadline=None)
@given(quats, quats)
def test_that_the_component_array_form_gives_the_float_results(a, b):
    A, B = np.array([a, b]).T, np.array([b, a]).T  # components first, two quaternions each
    prod = np.stack(quat_mul(A, B), axis=-1)
    np.testing.assert_array_equal(prod[0], quat_mul(a, b))
    np.testing.assert_array_equal(prod[1], quat_mul(b, a))
    mats = np.stack(quat_to_R9(A), axis=-1)
    np.testing.assert_array_equal(mats[1], quat_to_R9(b))


@settings(max_examples=100, deadline=None)
@given(quats, quats)
def test_that_the_numpy_wrappers_of_so3_agree_with_the_float_path(a, b):
    np.testing.assert_array_equal(so3.quat_mul(a, b), quat_mul(a, b))
    np.testing.assert_allclose(so3.quat_to_R(a), np.array(quat_to_R(quat_unit(a))), rtol=0, atol=1e-15)
    np.testing.assert_array_equal(so3.R_to_quat(R(a)), quat_from_rows(*quat_to_R9(a)))


def test_that_quat_angle_ignores_the_sign_and_measures_the_rotation():
    q = quat_exp(0.0, 0.3, 0.0)
    assert quat_angle((1.0, 0.0, 0.0, 0.0), q) == pytest.approx(0.3, abs=1e-12)
    assert quat_angle((1.0, 0.0, 0.0, 0.0), tuple(-c for c in q)) == pytest.approx(0.3, abs=1e-12)


def test_that_gravity_is_the_one_constant():
    assert maths.G == 9.81
