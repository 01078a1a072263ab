"""The tuple fast paths of slungload_core.geometry.vec3 agree with numpy."""

import numpy as np
from hypothesis import given

from slungload_core.geometry import so3
from slungload_core.geometry import vec3 as v3
from tests.unit.geometry.strategies import rotvec, unit_vec3, vec3


@given(vec3, vec3)
def test_cross_dot_norm_match_numpy(a, b):
    ta, tb = tuple(a.tolist()), tuple(b.tolist())
    np.testing.assert_allclose(v3.cross3(ta, tb), np.cross(a, b), rtol=0, atol=1e-12)
    assert abs(v3.dot3(ta, tb) - float(a @ b)) < 1e-12
    assert abs(v3.norm3(ta) - np.linalg.norm(a)) < 1e-12
    assert isinstance(v3.cross3(ta, tb), tuple)


@given(vec3, vec3)
def test_add_sub_scale(a, b):
    np.testing.assert_allclose(v3.add3(a, b), a + b, atol=0)
    np.testing.assert_allclose(v3.sub3(a, b), a - b, atol=0)
    np.testing.assert_allclose(v3.scale3(2.5, a), 2.5 * a, atol=0)


@given(unit_vec3(), vec3)
def test_projections_match_s2(q, x):
    from slungload_core.geometry import s2
    np.testing.assert_allclose(v3.proj_par3(q, x), s2.proj_par(q, x), rtol=0, atol=1e-12)
    np.testing.assert_allclose(v3.proj_perp3(q, x), s2.proj_perp(q, x), rtol=0, atol=1e-12)


@given(rotvec(), rotvec(), vec3)
def test_matrix_helpers_match_numpy(w1, w2, x):
    A, B = so3.exp_map(w1), so3.exp_map(w2)
    tA, tB = tuple(map(tuple, A.tolist())), tuple(map(tuple, B.tolist()))
    np.testing.assert_allclose(v3.matvec3(tA, x), A @ x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v3.mattvec3(tA, x), A.T @ x, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v3.matmul3(tA, tB), A @ B, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v3.hat3(x), so3.hat(x), atol=0)


def test_unit3():
    np.testing.assert_allclose(v3.unit3((3.0, 0.0, 4.0)), (0.6, 0.0, 0.8), atol=1e-16)
