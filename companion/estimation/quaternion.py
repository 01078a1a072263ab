"""Hamilton quaternion helpers on plain Python floats, for the estimator's hot path.

Quaternions are 4-tuples ``(w, x, y, z)`` (Hamilton, scalar first, DESIGN.md §3) and map body
FRD vectors to world NED: ``v_ned = R(q) @ v_frd``. Rotation vectors are 3-tuples ``[rad]``.
Everything here works on floats, not numpy arrays: a numpy call on a 3-vector costs ~1 us,
these cost a few hundred ns (STYLE.md, hot paths).

``companion/geometry/`` is the project's general home for SO(3) helpers; these private
float-tuple versions exist because the estimator runs inside the closed-loop sim at 100 Hz
and must not pay numpy overhead per call.
"""

from __future__ import annotations

import math

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]

# Below this rotation angle [rad] the exp/log maps use their Taylor series (error < 1e-18).
_SMALL_ANGLE_RAD = 1e-6


def quat_mul(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a ⊗ b`` (so ``R(a ⊗ b) = R(a) R(b)``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(a: Quat) -> Quat:
    """Conjugate, the inverse of a unit quaternion."""
    return (a[0], -a[1], -a[2], -a[3])


def quat_exp(rx: float, ry: float, rz: float) -> Quat:
    """Unit quaternion of the rotation vector ``r = (rx, ry, rz)`` [rad] (SO(3) exponential map)."""
    theta = math.sqrt(rx * rx + ry * ry + rz * rz)
    if theta < _SMALL_ANGLE_RAD:
        s = 0.5 - theta * theta / 48.0  # sin(theta/2)/theta
        w = 1.0 - theta * theta / 8.0  # cos(theta/2)
    else:
        half = 0.5 * theta
        s = math.sin(half) / theta
        w = math.cos(half)
    return (w, s * rx, s * ry, s * rz)


def quat_log(q: Quat) -> Vec3:
    """Rotation vector [rad] of the unit quaternion ``q``, angle in [0, pi] (sign-invariant).

    ``q`` and ``-q`` are the same rotation; the shortest rotation vector is returned for both.
    """
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < _SMALL_ANGLE_RAD:
        scale = 2.0 / w  # 2 atan2(n, w) / n -> 2/w (1 - n^2/(3 w^2)); relative error < 1e-12
    else:
        scale = 2.0 * math.atan2(n, w) / n
    return (scale * x, scale * y, scale * z)


def quat_to_rotation(q: Quat) -> tuple[float, ...]:
    """Row-major 9-tuple of ``R_ned_frd`` for the unit quaternion ``q = q_ned_frd``."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )
