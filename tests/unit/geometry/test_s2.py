"""Properties of slungload_core.geometry.s2 (cable direction projections and checks)."""

import numpy as np
import pytest
from hypothesis import given

from slungload_core.geometry import s2
from tests.unit.geometry.strategies import unit_vec3, vec3


@given(unit_vec3(), vec3)
def test_projections_sum_to_identity(q, x):
    np.testing.assert_allclose(s2.proj_par(q, x) + s2.proj_perp(q, x), x, rtol=0, atol=1e-12)


@given(unit_vec3(), vec3)
def test_perp_part_is_orthogonal_to_q_and_to_par_part(q, x):
    perp = s2.proj_perp(q, x)
    assert abs(float(perp @ q)) <= 1e-12
    assert abs(float(perp @ s2.proj_par(q, x))) <= 1e-10


@given(unit_vec3(), vec3)
def test_projections_are_idempotent(q, x):
    par, perp = s2.proj_par(q, x), s2.proj_perp(q, x)
    np.testing.assert_allclose(s2.proj_par(q, par), par, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s2.proj_perp(q, perp), perp, rtol=0, atol=1e-12)
    np.testing.assert_allclose(s2.proj_par(q, perp), 0.0, rtol=0, atol=1e-12)


def test_projections_match_definitions_for_hanging_load():
    q = np.array([0.0, 0.0, 1.0])  # hanging load, NED
    x = np.array([1.0, 2.0, 3.0])
    np.testing.assert_array_equal(s2.proj_par(q, x), [0.0, 0.0, 3.0])
    np.testing.assert_array_equal(s2.proj_perp(q, x), [1.0, 2.0, 0.0])
    np.testing.assert_array_equal(s2.proj_par(q, x), np.outer(q, q) @ x)


def test_projections_broadcast_over_batches():
    Q = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]])
    X = np.array([[1.0, 2.0, 3.0], [4.0, 5.0, 6.0]])
    np.testing.assert_array_equal(s2.proj_par(Q, X), [[0, 0, 3], [4, 0, 0]])
    np.testing.assert_array_equal(s2.proj_perp(Q, X), [[1, 2, 0], [0, 5, 6]])


@given(unit_vec3(), vec3)
def test_tangent_checks(q, x):
    assert s2.is_unit(q)
    assert s2.is_tangent(q, s2.proj_perp(q, x))
    assert s2.is_tangent(q, np.cross(q, x))
    if np.linalg.norm(s2.proj_par(q, x)) > 1e-6:
        assert not s2.is_tangent(q, s2.proj_par(q, x))


def test_is_unit_rejects_non_unit_and_bad_shapes():
    assert not s2.is_unit([0.0, 0.0, 1.0 + 1e-6])
    assert not s2.is_unit([0.0, 1.0])
    assert not s2.is_unit([np.nan, 0.0, 1.0])


@given(unit_vec3(), unit_vec3())
def test_rotation_between_maps_a_to_b_and_fixes_a_cross_b(a, b):
    R = s2.rotation_between(a, b)
    np.testing.assert_allclose(R @ a, b, rtol=0, atol=1e-9)
    np.testing.assert_allclose(R.T @ R, np.eye(3), rtol=0, atol=1e-12)
    axis = np.cross(a, b)
    if np.linalg.norm(axis) > 1e-6:
        np.testing.assert_allclose(R @ axis, axis, rtol=0, atol=1e-9)


@pytest.mark.parametrize("a", [[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.6, 0.0, 0.8]])
def test_rotation_between_handles_parallel_and_antiparallel(a):
    a = np.array(a)
    np.testing.assert_allclose(s2.rotation_between(a, 3.0 * a), np.eye(3), atol=0)
    R = s2.rotation_between(a, -a)
    np.testing.assert_allclose(R @ a, -a, rtol=0, atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_normalize_rejects_zero_and_shapes_are_checked():
    with pytest.raises(ValueError, match="non-zero norm"):
        s2.normalize([0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"Expected `x` to have shape \(\.\.\., 3\), got \(2,\)"):
        s2.proj_par([0.0, 0.0, 1.0], [1.0, 2.0])
