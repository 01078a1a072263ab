"""Compiled `ModelObserver._propagate` (numba through `slungload_core.jit`; bit-identical).

`propagate` is `observer._steps` and the loop of `ModelObserver._propagate` in one function:
the same step grid (n = ⌈(t_end − t)/substep⌉ equal steps, split where a command switches),
the input model (`observer._lag_gain`), the taut-cable rates (`observer._taut_cable_rates`,
DESIGN.md §4 (3), (5), with `maths.quat_to_R9` inlined) and the semi-implicit Euler step with
the re-projection onto S² and the quaternion update (6) (`maths.quat_mul` inlined) — the same
operations in the same order, so the results equal the Python path's exactly
(tests/unit/test_jit_equivalence.py). `ModelObserver` calls it when ``jit.ENABLED`` and warms
it (loads it from the cache, or compiles it, a few seconds the first time after an install)
when it is constructed, never in the control loop.
"""

from __future__ import annotations

import math

import numpy as np

from slungload_core.jit import njit
from slungload_core.maths import quat_to_R9

_quat_to_R9 = njit(quat_to_R9)  # the one R(q) (slungload_core.maths), compiled


@njit
def _lag_gain(h: float, tau: float) -> float:
    """`observer._lag_gain`: 1 − e^(−h/τ), 1 for τ = 0."""
    return 1.0 - math.exp(-h / tau) if tau > 0 else 1.0


@njit
def propagate(s, t_end, substep, cmds, m_T, mql, tau_f, tau_w, d0, d1, d2, g):
    """The observer state s (27 floats, `ModelObserver` layout, at s[0]) integrated to
    t_end [s] in place. cmds: (m, 5) rows (t_effective [s], f_cmd [N], ω_cmd [rad/s, FRD])
    in increasing t, from the one in force at s[0] on (`observer._steps` reads no earlier
    row); (d0, d1, d2): Δ̄ [N, FRD]; g [m/s²]."""
    t = s[0]
    x0, x1, x2, v0, v1, v2 = s[1], s[2], s[3], s[4], s[5], s[6]
    q0, q1, q2, l0, l1, l2 = s[7], s[8], s[9], s[10], s[11], s[12]
    qa, qb, qc, qd = s[13], s[14], s[15], s[16]
    w0, w1, w2, f = s[17], s[18], s[19], s[20]
    b0, b1, b2, c0, c1, c2 = s[21], s[22], s[23], s[24], s[25], s[26]
    # observer._steps
    t0 = t
    n = max(1, int(math.ceil((t_end - t) / substep - 1e-9)))
    h0 = (t_end - t) / n
    nc = cmds.shape[0]
    ci = 0
    cur = -1
    while ci < nc and cmds[ci, 0] <= t + 1e-12:
        cur = ci
        ci += 1
    lag_h = -1.0
    af = 1.0
    aw = 1.0
    k = 0
    while k < n:
        t_next = t_end if k == n - 1 else t0 + (k + 1) * h0
        if ci < nc and cmds[ci, 0] < t_next - 1e-9:
            t_next = cmds[ci, 0]
        else:
            k += 1
        h = t_next - t
        # ModelObserver._propagate, one step
        if h != lag_h:
            lag_h = h
            af = _lag_gain(h, tau_f)
            aw = _lag_gain(h, tau_w)
        if cur >= 0:
            f += (cmds[cur, 1] - f) * af
            w0 += (cmds[cur, 2] - w0) * aw
            w1 += (cmds[cur, 3] - w1) * aw
            w2 += (cmds[cur, 4] - w2) * aw
        # _taut_cable_rates
        r00, r01, r02, r10, r11, r12, r20, r21, r22 = _quat_to_R9((qa, qb, qc, qd))
        Fx = -f * r02 + r00 * d0 + r01 * d1 + r02 * d2
        Fy = -f * r12 + r10 * d0 + r11 * d1 + r12 * d2
        Fz = -f * r22 + r20 * d0 + r21 * d1 + r22 * d2
        sc = ((q0 * Fx + q1 * Fy + q2 * Fz) - mql * (l0 * l0 + l1 * l1 + l2 * l2)) / m_T
        a0, a1, a2 = sc * q0, sc * q1, g + sc * q2
        e0 = -(q1 * Fz - q2 * Fy) / mql
        e1 = -(q2 * Fx - q0 * Fz) / mql
        e2 = -(q0 * Fy - q1 * Fx) / mql
        v0 += h * (a0 + b0)
        v1 += h * (a1 + b1)
        v2 += h * (a2 + b2)
        x0 += h * v0
        x1 += h * v1
        x2 += h * v2
        l0 += h * (c0 + e0)
        l1 += h * (c1 + e1)
        l2 += h * (c2 + e2)
        q0, q1, q2 = q0 + h * (l1 * q2 - l2 * q1), q1 + h * (l2 * q0 - l0 * q2), q2 + h * (l0 * q1 - l1 * q0)
        nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
        q0 *= nq
        q1 *= nq
        q2 *= nq
        c = l0 * q0 + l1 * q1 + l2 * q2
        l0 -= c * q0
        l1 -= c * q1
        l2 -= c * q2
        # quat_mul(quat, (1, ½hω)), renormalised
        bw, bx, by, bz = 1.0, 0.5 * h * w0, 0.5 * h * w1, 0.5 * h * w2
        nw = qa * bw - qb * bx - qc * by - qd * bz
        nx = qa * bx + qb * bw + qc * bz - qd * by
        ny = qa * by - qb * bz + qc * bw + qd * bx
        nz = qa * bz + qb * by - qc * bx + qd * bw
        nn = 1.0 / math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
        qa, qb, qc, qd = nw * nn, nx * nn, ny * nn, nz * nn
        t = t_next
        while ci < nc and cmds[ci, 0] <= t + 1e-12:
            cur = ci
            ci += 1
    s[0] = t_end
    s[1], s[2], s[3], s[4], s[5], s[6] = x0, x1, x2, v0, v1, v2
    s[7], s[8], s[9], s[10], s[11], s[12] = q0, q1, q2, l0, l1, l2
    s[13], s[14], s[15], s[16] = qa, qb, qc, qd
    s[17], s[18], s[19], s[20] = w0, w1, w2, f


def warm() -> None:
    """Load (or compile) `propagate` now: one call on a hanging-load state."""
    s = np.zeros(27)
    s[9] = 1.0
    s[13] = 1.0
    propagate(s, 0.004, 0.002, np.array([[0.0, 1.0, 0.0, 0.0, 0.0]]), 2.0, 1.0, 0.03, 0.03,
              0.0, 0.0, 0.0, 9.81)
