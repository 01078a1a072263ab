"""Plain-float 3-vector and 3x3-matrix helpers for hot loops (plant steps, control steps).

numpy's per-call overhead on a 3-vector is several times the arithmetic; these work on tuples
of floats (any length-3 sequence in, tuple out).  Matrices are row-major tuples of three
row tuples.  No validation: callers convert at module boundaries (``arr.tolist()``) where
the numpy helpers of so3/s2 check shapes.

Vec3 = tuple[float, float, float]; Mat3 = tuple[Vec3, Vec3, Vec3].
"""

import math
from collections.abc import Sequence

Vec3 = tuple[float, float, float]
Mat3 = tuple[Vec3, Vec3, Vec3]


def cross3(a: Sequence[float], b: Sequence[float]) -> Vec3:
    """a × b."""
    ax, ay, az = a
    bx, by, bz = b
    return (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx)


def dot3(a: Sequence[float], b: Sequence[float]) -> float:
    """a · b."""
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm3(a: Sequence[float]) -> float:
    """|a|."""
    return math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])


def unit3(a: Sequence[float]) -> Vec3:
    """a / |a|; ZeroDivisionError for a zero vector."""
    n = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    return (a[0] / n, a[1] / n, a[2] / n)


def add3(a: Sequence[float], b: Sequence[float]) -> Vec3:
    """a + b."""
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def sub3(a: Sequence[float], b: Sequence[float]) -> Vec3:
    """a − b."""
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def scale3(s: float, a: Sequence[float]) -> Vec3:
    """s a."""
    return (s * a[0], s * a[1], s * a[2])


def proj_par3(q: Sequence[float], x: Sequence[float]) -> Vec3:
    """Π∥_q x = q (q·x) for unit q."""
    d = q[0] * x[0] + q[1] * x[1] + q[2] * x[2]
    return (d * q[0], d * q[1], d * q[2])


def proj_perp3(q: Sequence[float], x: Sequence[float]) -> Vec3:
    """Π⊥_q x = −q × (q × x) = x (q·q) − q (q·x)."""
    qq = q[0] * q[0] + q[1] * q[1] + q[2] * q[2]
    d = q[0] * x[0] + q[1] * x[1] + q[2] * x[2]
    return (qq * x[0] - d * q[0], qq * x[1] - d * q[1], qq * x[2] - d * q[2])


def matvec3(M: Sequence[Sequence[float]], v: Sequence[float]) -> Vec3:
    """M @ v for a row-major 3x3 M."""
    r0, r1, r2 = M
    x, y, z = v
    return (r0[0] * x + r0[1] * y + r0[2] * z,
            r1[0] * x + r1[1] * y + r1[2] * z,
            r2[0] * x + r2[1] * y + r2[2] * z)


def mattvec3(M: Sequence[Sequence[float]], v: Sequence[float]) -> Vec3:
    """M^T @ v for a row-major 3x3 M."""
    r0, r1, r2 = M
    x, y, z = v
    return (r0[0] * x + r1[0] * y + r2[0] * z,
            r0[1] * x + r1[1] * y + r2[1] * z,
            r0[2] * x + r1[2] * y + r2[2] * z)


def matmul3(A: Sequence[Sequence[float]], B: Sequence[Sequence[float]]) -> Mat3:
    """A @ B for row-major 3x3 matrices."""
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    return ((a00 * b00 + a01 * b10 + a02 * b20, a00 * b01 + a01 * b11 + a02 * b21, a00 * b02 + a01 * b12 + a02 * b22),
            (a10 * b00 + a11 * b10 + a12 * b20, a10 * b01 + a11 * b11 + a12 * b21, a10 * b02 + a11 * b12 + a12 * b22),
            (a20 * b00 + a21 * b10 + a22 * b20, a20 * b01 + a21 * b11 + a22 * b21, a20 * b02 + a21 * b12 + a22 * b22))


def hat3(w: Sequence[float]) -> Mat3:
    """[w]^ as a row-major tuple matrix (hat3(w) @ v == cross3(w, v))."""
    x, y, z = w
    return ((0.0, -z, y), (z, 0.0, -x), (-y, x, 0.0))
