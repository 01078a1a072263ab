"""Quaternion and rotation maths on plain floats: the project's one implementation, and g.

Conventions (DESIGN.md §3): quaternions are Hamilton ``(w, x, y, z)``, scalar first, and
``q = q_a_b`` is the rotation ``R_a_b`` (``v_a = R(q) @ v_b``; ``q`` and ``-q`` give the same
``R``). Rotation vectors ``r = angle * axis`` [rad]. Matrices are row-major: ``R9`` a flat
9-tuple ``(r00, r01, r02, r10, ..., r22)``, ``Mat3`` a tuple of three row tuples (as in
``slungload_core.geometry.vec3``).

Why floats: these run in the 100 Hz estimator, observer and autopilot paths, where a numpy
call on a 4-vector costs more than the arithmetic. The numpy helpers of
``slungload_core.geometry.so3`` (shape checks, batches) are thin wrappers around these.

``quat_mul`` and ``quat_to_R9`` only add and multiply their inputs' components, so they also
accept the four components as numpy arrays (``w, x, y, z = np.moveaxis(Q, -1, 0)``) and then
work elementwise with broadcasting; ``so3`` uses that for batches. The rest is scalar.

Hamilton product, with ``a = (a_w, a_v)``, ``b = (b_w, b_v)``:
``a ⊗ b = (a_w b_w − a_v·b_v, a_w b_v + b_w a_v + a_v × b_v)`` and ``R(a ⊗ b) = R(a) R(b)``.
Rotation matrix of a unit quaternion: ``R = I + 2 w [v]^ + 2 [v]^²``, written out in
`quat_to_R9`.
"""

from __future__ import annotations

import math

G = 9.81  # [m/s²] gravity; NED world, so the weight is +m G e3

Quat = tuple[float, float, float, float]
Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]
R9 = tuple[float, float, float, float, float, float, float, float, float]

# Below this rotation angle [rad] the exp/log maps use their Taylor series (error < 1e-18).
_SMALL_ANGLE_RAD = 1e-6


def quat_mul(a, b) -> Quat:
    """Hamilton product ``a ⊗ b`` (so ``R(a ⊗ b) = R(a) R(b)``); floats or component arrays."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conj(a) -> Quat:
    """Conjugate ``(w, −x, −y, −z)``, the inverse of a unit quaternion."""
    return (a[0], -a[1], -a[2], -a[3])


def quat_unit(q) -> Quat:
    """``q / |q|``; ZeroDivisionError for a zero quaternion."""
    w, x, y, z = q
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    return (w * n, x * n, y * n, z * n)


def quat_exp(rx: float, ry: float, rz: float) -> Quat:
    """Unit quaternion ``Exp(r) = (cos(θ/2), sin(θ/2) r/θ)``, ``θ = |r|``, of the rotation vector
    ``r = (rx, ry, rz)`` [rad] (the SO(3) exponential map)."""
    theta = math.sqrt(rx * rx + ry * ry + rz * rz)
    if theta < _SMALL_ANGLE_RAD:
        s = 0.5 - theta * theta / 48.0  # sin(theta/2)/theta
        w = 1.0 - theta * theta / 8.0  # cos(theta/2)
    else:
        half = 0.5 * theta
        s = math.sin(half) / theta
        w = math.cos(half)
    return (w, s * rx, s * ry, s * rz)


def quat_log(q) -> Vec3:
    """Rotation vector [rad] of the unit quaternion ``q``, angle in [0, π] (sign-invariant):
    ``2 atan2(|v|, w) v/|v|`` after flipping ``q`` to ``w ≥ 0``, so ``q`` and ``−q`` (the same
    rotation) give the same, shortest, rotation vector."""
    w, x, y, z = q
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < _SMALL_ANGLE_RAD:
        scale = 2.0 / w  # 2 atan2(n, w) / n -> 2/w (1 - n^2/(3 w^2)); relative error < 1e-12
    else:
        scale = 2.0 * math.atan2(n, w) / n
    return (scale * x, scale * y, scale * z)


def quat_to_R9(q) -> R9:
    """Row-major entries of ``R(q) = I + 2 w [v]^ + 2 [v]^²`` for a unit quaternion ``q``
    (``q_ned_frd`` → ``R_ned_frd``); floats or component arrays. Not normalised here."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return (
        1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy),
        2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx),
        2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy),
    )


def quat_to_R(q) -> Mat3:
    """`quat_to_R9` as three row tuples."""
    r = quat_to_R9(q)
    return (r[0:3], r[3:6], r[6:9])


def quat_from_rows(r00: float, r01: float, r02: float, r10: float, r11: float, r12: float,
                   r20: float, r21: float, r22: float) -> Quat:
    """Unit quaternion, ``w ≥ 0``, of the rotation matrix given row by row (Shepperd's method).

    Of ``4w² = 1 + tr R``, ``4x² = 1 + r00 − r11 − r22`` (and y, z alike) the largest is taken
    first (the first of equals), the other three from the off-diagonal sums and differences,
    so no division is by less than ½: stable for every rotation. The result is normalised, so
    a slightly non-orthogonal matrix gives a unit quaternion.
    """
    tr = r00 + r11 + r22
    if tr >= r00 and tr >= r11 and tr >= r22:
        s = 2.0 * math.sqrt(max(1.0 + tr, 0.0))
        q = (0.25 * s, (r21 - r12) / s, (r02 - r20) / s, (r10 - r01) / s)
    elif r00 >= r11 and r00 >= r22:
        s = 2.0 * math.sqrt(max(1.0 + r00 - r11 - r22, 0.0))
        q = ((r21 - r12) / s, 0.25 * s, (r01 + r10) / s, (r02 + r20) / s)
    elif r11 >= r22:
        s = 2.0 * math.sqrt(max(1.0 - r00 + r11 - r22, 0.0))
        q = ((r02 - r20) / s, (r01 + r10) / s, 0.25 * s, (r12 + r21) / s)
    else:
        s = 2.0 * math.sqrt(max(1.0 - r00 - r11 + r22, 0.0))
        q = ((r10 - r01) / s, (r02 + r20) / s, (r12 + r21) / s, 0.25 * s)
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    if q[0] < 0.0:
        n = -n
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def quat_angle(a, b) -> float:
    """[rad] angle of the rotation between unit quaternions ``a`` and ``b`` (either sign)."""
    d = abs(a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3])
    return 2.0 * math.acos(min(1.0, d))
