"""SO(3) helpers: hat/vee, exponential and logarithm maps, Hamilton quaternions (w, x, y, z).

Conventions (DESIGN.md §3): ``[x]^ y = x × y``; a rotation ``R_a_b`` maps b-frame coordinates
to a-frame coordinates (``v_a = R_a_b @ v_b``); quaternions are Hamilton, scalar first, and
``quat_to_R(q)`` is the same rotation as ``R`` (``q`` and ``-q`` give the same ``R``).
``R_to_quat`` returns the representative with ``w >= 0``.

Shapes: hat/vee/quat_to_R/quat_normalize/quat_mul accept batches (leading dims); exp_map,
log_map, R_to_quat, orthonormalize work on a single rotation.  These are numpy helpers for
module boundaries; per-step hot loops should use ``slungload_core.geometry.vec3`` on tuples.
"""

import math

import numpy as np

from slungload_core.geometry._validate import as_float_array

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
    return np.eye(3) + a * K + b * (K @ K)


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
    return th * axis


def quat_normalize(q: object) -> np.ndarray:
    """q / |q| for shape (..., 4); ValueError on a zero-norm quaternion."""
    Q = as_float_array(q, "q", (4,), batch=True)
    n = np.linalg.norm(Q, axis=-1, keepdims=True)
    if np.any(n == 0.0):
        raise ValueError("Expected `q` to have non-zero norm, got a zero quaternion.")
    return Q / n


def quat_to_R(q_wxyz: object) -> np.ndarray:
    """Rotation matrix of Hamilton quaternion(s) (w, x, y, z), normalized first.

    Shape (..., 4) -> (..., 3, 3).  q and -q give the same matrix.
    """
    Q = quat_normalize(q_wxyz)
    if Q.ndim == 1:  # fast path: plain floats
        w, x, y, z = Q.tolist()
        return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                         [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                         [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    w, x, y, z = np.moveaxis(Q, -1, 0)
    R = np.empty(w.shape + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def R_to_quat(R: object) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (Shepperd's method).

    Shape (3, 3) -> (4,).  Stable for every rotation (picks the largest of w, x, y, z first).
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = as_float_array(R, "R", (3, 3)).tolist()
    tr = m00 + m11 + m22
    cand = (tr, m00, m11, m22)
    k = cand.index(max(cand))  # first of the largest, as np.argmax
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = (0.25 * s, (m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s)
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        q = ((m21 - m12) / s, 0.25 * s, (m01 + m10) / s, (m02 + m20) / s)
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 - m00 + m11 - m22, 0.0))
        q = ((m02 - m20) / s, (m01 + m10) / s, 0.25 * s, (m12 + m21) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - m00 - m11 + m22, 0.0))
        q = ((m10 - m01) / s, (m02 + m20) / s, (m12 + m21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    return np.array((q[0] / n, q[1] / n, q[2] / n, q[3] / n))


def quat_mul(p_wxyz: object, q_wxyz: object) -> np.ndarray:
    """Hamilton product p ⊗ q (quat_to_R(p ⊗ q) == quat_to_R(p) @ quat_to_R(q)); (..., 4)."""
    P = as_float_array(p_wxyz, "p", (4,), batch=True)
    Q = as_float_array(q_wxyz, "q", (4,), batch=True)
    if P.ndim == 1 and Q.ndim == 1:  # fast path: plain floats
        (pw, px, py, pz), (qw, qx, qy, qz) = P.tolist(), Q.tolist()
        stack = np.array
    else:
        pw, px, py, pz = np.moveaxis(P, -1, 0)
        qw, qx, qy, qz = np.moveaxis(Q, -1, 0)
        stack = lambda parts: np.stack(parts, axis=-1)  # noqa: E731
    return stack([pw * qw - px * qx - py * qy - pz * qz,
                  pw * qx + px * qw + py * qz - pz * qy,
                  pw * qy - px * qz + py * qw + pz * qx,
                  pw * qz + px * qy - py * qx + pz * qw])


def quat_conj(q_wxyz: object) -> np.ndarray:
    """Conjugate (w, -x, -y, -z): the inverse rotation of a unit quaternion; (..., 4)."""
    Q = as_float_array(q_wxyz, "q", (4,), batch=True)
    return Q * np.array([1.0, -1.0, -1.0, -1.0])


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
    return U @ D @ Vt
