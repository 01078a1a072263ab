"""S^2 helpers for the cable direction q (unit vector from the quadrotor to the load).

Projections of DESIGN.md §4: ``Π∥_q x = q qᵀ x`` (component along the cable) and
``Π⊥_q x = −q × (q × x)`` (component normal to it); for unit q they sum to x.  Tangent vectors
at q (q̇, and ω_L when the cable spin about itself is zero) satisfy ``q · v = 0``.

Shapes: q and x are (3,) or broadcastable (..., 3).  For per-step hot loops use the tuple
versions in ``slungload_core.geometry.vec3`` (proj_par3, proj_perp3).
"""

import math

import numpy as np

from slungload_core.geometry._validate import as_float_array, unit_rows
from slungload_core.geometry.so3 import exp_map
from slungload_core.geometry.vec3 import cross3

_UNIT_TOL = 1e-9


def proj_par(q: object, x: object) -> np.ndarray:
    """Π∥_q x = q (q·x): the part of x along the unit vector q.  Shapes (..., 3)."""
    Q = as_float_array(q, "q", (3,), batch=True)
    X = as_float_array(x, "x", (3,), batch=True)
    out: np.ndarray = Q * np.sum(Q * X, axis=-1, keepdims=True)
    return out


def proj_perp(q: object, x: object) -> np.ndarray:
    """Π⊥_q x = −q × (q × x): the part of x normal to the unit vector q.  Shapes (..., 3).

    Evaluated as the identity −q × (q × x) = x (q·q) − q (q·x) (no np.cross: ~10x faster);
    the result is normal to q even when |q| deviates slightly from 1.
    """
    Q = as_float_array(q, "q", (3,), batch=True)
    X = as_float_array(x, "x", (3,), batch=True)
    qq = np.sum(Q * Q, axis=-1, keepdims=True)
    out: np.ndarray = X * qq - Q * np.sum(Q * X, axis=-1, keepdims=True)
    return out


def normalize(x: object) -> np.ndarray:
    """x / |x| for shape (..., 3); ValueError on a zero vector (a point of S^2 needs |x| > 0)."""
    return unit_rows(x, "x", 3, "vector")


def is_unit(q: object, tol: float = _UNIT_TOL) -> bool:
    """True if q has shape (3,), is finite and | |q| - 1 | <= tol."""
    Q = np.asarray(q, dtype=float)
    return Q.shape == (3,) and bool(np.all(np.isfinite(Q))) and bool(abs(np.linalg.norm(Q) - 1.0) <= tol)


def is_tangent(q: object, v: object, tol: float = _UNIT_TOL) -> bool:
    """True if v (shape (3,)) lies in the tangent plane of S^2 at unit q: |q·v| <= tol (1 + |v|)."""
    Q = as_float_array(q, "q", (3,))
    V = as_float_array(v, "v", (3,))
    return bool(abs(float(Q @ V)) <= tol * (1.0 + float(np.linalg.norm(V))))


def rotation_between(a: object, b: object) -> np.ndarray:
    """The minimal rotation R (about a × b) with R @ â = b̂, for nonzero a, b of shape (3,).

    Antiparallel inputs rotate by pi about an axis normal to a (choice documented: the
    unit vector normal to a built from the coordinate axis least aligned with a).
    """
    ua = normalize(a)
    ub = normalize(b)
    axis = np.array(cross3(ua.tolist(), ub.tolist()))
    s = float(np.linalg.norm(axis))
    c = float(ua @ ub)
    angle = math.atan2(s, c)
    if s < 1e-12:
        if c > 0.0:
            return np.eye(3)
        e = np.zeros(3)
        e[int(np.argmin(np.abs(ua)))] = 1.0
        n = np.array(cross3(ua.tolist(), e.tolist()))
        return exp_map(math.pi * n / np.linalg.norm(n))
    return exp_map(axis * (angle / s))
