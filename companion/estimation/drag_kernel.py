"""Compiled `drag.DragIdentifier.update` (numba through `slungload_core.jit`; bit-identical).

`update` is the identifier's predict (random walk of θ = (c, w)) and its two sequential
scalar measurement updates across the cable (along `drag._across`, which stays in Python:
CPython's ``x ** 2`` is libm's pow, not always bit-equal to x·x), the NIS gate and the
projection onto c ∈ [0, c_max], ‖w‖ ≤ w_max — the same operations in the same order as the
Python method (tests/unit/test_jit_equivalence.py compares whole flights). `DragIdentifier`
calls it when ``jit.ENABLED`` and warms it when constructed.
"""

from __future__ import annotations

import math

import numpy as np

from slungload_core.jit import njit


@njit
def update(P, Q, th, dt, v0, v1, v2, B, f0, f1, f2, r_var, eps, gate_nis, c_max, wind_max):
    """One measurement into the 4 × 4 covariance P (16, row-major) and θ (4), in place:
    v [m/s, NED] the load's velocity, B (2, 3) the two unit vectors across the cable
    (`drag._across`, computed by the caller: its ``x ** 2`` is libm's pow, which is not
    always x·x, and numba would compile it to x·x), f [N, NED] the force across the cable.
    Returns False if the NIS gate rejected it (P predicted, θ kept)."""
    for i in range(4):
        P[5 * i] += Q[i] * dt
    c = th[0]
    u0, u1, u2 = v0 - th[1], v1 - th[2], v2 - th[3]
    n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2 + eps * eps)
    H = np.empty((2, 4))
    R = np.empty(2)
    PH = np.empty(4)
    nis = 0.0
    for m in range(2):
        b0, b1, b2 = B[m, 0], B[m, 1], B[m, 2]
        bu = b0 * u0 + b1 * u1 + b2 * u2
        k = c * bu / n
        H[m, 0] = -n * bu
        H[m, 1] = c * n * b0 + k * u0
        H[m, 2] = c * n * b1 + k * u1
        H[m, 3] = c * n * b2 + k * u2
        R[m] = b0 * f0 + b1 * f1 + b2 * f2 + c * n * bu
        for i in range(4):
            PH[i] = P[4 * i] * H[m, 0] + P[4 * i + 1] * H[m, 1] + P[4 * i + 2] * H[m, 2] + P[4 * i + 3] * H[m, 3]
        s = H[m, 0] * PH[0] + H[m, 1] * PH[1] + H[m, 2] * PH[2] + H[m, 3] * PH[3] + r_var
        nis += R[m] * R[m] / s
    if nis > gate_nis:
        return False
    th0 = th.copy()
    for m in range(2):
        acc = 0.0                                       # sum(...) from 0 (an int) adds as 0.0 does
        for j in range(4):
            acc += H[m, j] * (th[j] - th0[j])
        r = R[m] - acc
        for i in range(4):
            PH[i] = P[4 * i] * H[m, 0] + P[4 * i + 1] * H[m, 1] + P[4 * i + 2] * H[m, 2] + P[4 * i + 3] * H[m, 3]
        s = H[m, 0] * PH[0] + H[m, 1] * PH[1] + H[m, 2] * PH[2] + H[m, 3] * PH[3] + r_var
        for i in range(4):
            Ki = PH[i] / s
            th[i] += Ki * r
            for j in range(4):
                P[4 * i + j] -= Ki * PH[j]
    c = th[0]
    c = 0.0 if 0.0 > c else c                           # max(c, 0.0)
    th[0] = c_max if c_max < c else c                   # min(., c_max)
    wn = math.sqrt(th[1] * th[1] + th[2] * th[2] + th[3] * th[3])
    if wn > wind_max:
        sc = wind_max / wn
        th[1], th[2], th[3] = th[1] * sc, th[2] * sc, th[3] * sc
    return True


def warm() -> None:
    """Load (or compile) `update` now."""
    P = np.eye(4).ravel()
    update(P, np.zeros(4), np.zeros(4), 0.01, 1.0, 0.0, 0.0, np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]),
           0.0, 0.0, 0.0, 1e-4, 1e-3, 16.0, 0.2, 10.0)
