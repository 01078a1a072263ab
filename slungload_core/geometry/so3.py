"""SO(3) helpers: hat/vee, exponential and logarithm maps, Hamilton quaternions (w, x, y, z).

Conventions (DESIGN.md §3): ``[x]^ y = x × y``; a rotation ``R_a_b`` maps b-frame coordinates
to a-frame coordinates (``v_a = R_a_b @ v_b``); quaternions are Hamilton, scalar first, and
``quat_to_R(q)`` is the same rotation as ``R`` (``q`` and ``-q`` give the same ``R``).
``R_to_quat`` returns the representative with ``w >= 0``.

Shapes: hat/vee/quat_to_R/quat_normalize/quat_mul accept batches (leading dims); exp_map,
log_map, R_to_quat, orthonormalize work on a single rotation.  These are numpy helpers for
module boundaries, checking shapes; the quaternion formulas are those of
``slungload_core.maths``, and per-step hot loops use that module and
``slungload_core.geometry.vec3`` on tuples directly.
"""

import math

import numpy as np

from slungload_core import maths
from slungload_core.geometry._validate import as_float_array, unit_rows

_SMALL_ANGLE = 1e-4  # [rad] below it, exp/log use Taylor series (error < 1e-17)


def hat(x: object) -> np.ndarray:
    """Skew matrix [x]^ with hat(x) @ y == cross(x, y).  x: shape (..., 3) -> (..., 3, 3)."""
    v = as_float_array(x, "x", (3,), batch=True)
    out = np.zeros(v.shape + (3,))
    out[..., 0, 1], out[..., 0, 2] = -v[..., 2], v[..., 1]
    out[..., 1, 0], out[..., 1, 2] = v[..., 2], -v[..., 0]
    out[..., 2, 0], out[..., 2, 1] = -v[..., 1], v[..., 0]
    return out


def vee(S: object) -> np.ndarray:
    """Inverse of hat: (S32, S13, S21) of a skew matrix.  S: (..., 3, 3) -> (..., 3).

    The skew part is taken as given; no check that S is skew (use vee((S - S.T) / 2)).
    """
    M = as_float_array(S, "S", (3, 3), batch=True)
    return np.stack([M[..., 2, 1], M[..., 0, 2], M[..., 1, 0]], axis=-1)


def exp_map(omega: object) -> np.ndarray:
    """Rotation exp([omega]^) (Rodrigues), omega = angle * axis [rad], shape (3,) -> (3, 3)."""
    w = as_float_array(omega, "omega", (3,))
    th2 = float(w @ w)
    th = math.sqrt(th2)
    if th < _SMALL_ANGLE:
        a = 1.0 - th2 / 6.0 + th2 * th2 / 120.0
        b = 0.5 - th2 / 24.0 + th2 * th2 / 720.0
    else:
        a = math.sin(th) / th
        b = (1.0 - math.cos(th)) / th2
    K = hat(w)
    out: np.ndarray = np.eye(3) + a * K + b * (K @ K)
    return out


def log_map(R: object) -> np.ndarray:
    """Rotation vector omega (|omega| in [0, pi]) with exp_map(omega) == R.  (3, 3) -> (3,).

    Accurate near 0 and pi: the angle comes from atan2 of the skew and trace parts; near pi the
    axis comes from the symmetric part, its sign from the skew part.  R should be a rotation
    (see is_rotation); other matrices give the log of an ill-defined nearby rotation.
    """
    M = as_float_array(R, "R", (3, 3))
    skew = 0.5 * np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    s = float(np.linalg.norm(skew))  # sin(theta)
    c = 0.5 * (M[0, 0] + M[1, 1] + M[2, 2] - 1.0)  # cos(theta)
    th = math.atan2(s, c)
    if th < _SMALL_ANGLE:
        return skew * (1.0 + th * th / 6.0)  # theta / sin(theta)
    if c > -0.5:  # theta < 120 deg: skew part well conditioned
        return skew * (th / s)
    # near pi: R + R^T = 2 cos(th) I + 2 (1 - cos(th)) a a^T
    B = (0.5 * (M + M.T) - c * np.eye(3)) / (1.0 - c)
    i = int(np.argmax(np.diag(B)))
    axis = B[:, i] / math.sqrt(max(B[i, i], 1e-300))
    axis /= np.linalg.norm(axis)
    if float(axis @ skew) < 0.0:
        axis = -axis
    out: np.ndarray = th * axis
    return out


def quat_normalize(q: object) -> np.ndarray:
    """q / |q| for shape (..., 4); ValueError on a zero-norm quaternion."""
    return unit_rows(q, "q", 4, "quaternion")


def quat_to_R(q_wxyz: object) -> np.ndarray:
    """Rotation matrix of Hamilton quaternion(s) (w, x, y, z), normalized first.

    Shape (..., 4) -> (..., 3, 3).  q and -q give the same matrix.  The formula is
    ``slungload_core.maths.quat_to_R9`` (floats for one quaternion, elementwise for a batch).
    """
    Q = quat_normalize(q_wxyz)
    if Q.ndim == 1:
        return np.array(maths.quat_to_R(Q.tolist()))
    return np.stack(maths.quat_to_R9(np.moveaxis(Q, -1, 0)), axis=-1).reshape(Q.shape[:-1] + (3, 3))


def R_to_quat(R: object) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix; shape (3, 3) -> (4,).

    Shepperd's method (``slungload_core.maths.quat_from_rows``): stable for every rotation.
    """
    return np.array(maths.quat_from_rows(*as_float_array(R, "R", (3, 3)).ravel().tolist()))


def quat_mul(p_wxyz: object, q_wxyz: object) -> np.ndarray:
    """Hamilton product p ⊗ q (quat_to_R(p ⊗ q) == quat_to_R(p) @ quat_to_R(q)); (..., 4),
    broadcast.  The formula is ``slungload_core.maths.quat_mul``."""
    P = as_float_array(p_wxyz, "p", (4,), batch=True)
    Q = as_float_array(q_wxyz, "q", (4,), batch=True)
    if P.ndim == 1 and Q.ndim == 1:
        return np.array(maths.quat_mul(P.tolist(), Q.tolist()))
    return np.stack(maths.quat_mul(np.moveaxis(P, -1, 0), np.moveaxis(Q, -1, 0)), axis=-1)


def quat_conj(q_wxyz: object) -> np.ndarray:
    """Conjugate (w, -x, -y, -z): the inverse rotation of a unit quaternion; (..., 4)."""
    Q = as_float_array(q_wxyz, "q", (4,), batch=True)
    out: np.ndarray = Q * np.array([1.0, -1.0, -1.0, -1.0])
    return out


def is_rotation(R: object, tol: float = 1e-9) -> bool:
    """True if R is a finite 3x3 matrix with |R^T R - I|_max <= tol and det(R) > 0."""
    M = np.asarray(R, dtype=float)
    if M.shape != (3, 3) or not np.all(np.isfinite(M)):
        return False
    return bool(np.max(np.abs(M.T @ M - np.eye(3))) <= tol and np.linalg.det(M) > 0.0)


def orthonormalize(R: object) -> np.ndarray:
    """Nearest rotation matrix (Frobenius norm) via SVD, det fixed to +1; (3, 3) -> (3, 3).

    For re-projecting an integrated attitude onto SO(3).
    """
    M = as_float_array(R, "R", (3, 3))
    U, _, Vt = np.linalg.svd(M)
    D = np.diag([1.0, 1.0, float(np.sign(np.linalg.det(U @ Vt))) or 1.0])
    out: np.ndarray = U @ D @ Vt
    return out
