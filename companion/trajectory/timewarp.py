"""C^6 start/stop time warp ``tau(t)`` for trajectory blends.

A path ``p(tau)`` is flown as ``p(tau(t))``.  The path speed ``tau_dot(t)`` ramps from 0 to 1
over the start blend ``[0, T_b]``, stays 1 in cruise and ramps back to 0 over the stop blend
``[T - T_b, T]`` (``T`` = duration, ``T_b`` = blend time):

    tau_dot(t) = sigma(t / T_b)            on [0, T_b]
               = 1                         on [T_b, T - T_b]
               = sigma((T - t) / T_b)      on [T - T_b, T]

with ``sigma`` the degree-13 smoothstep whose derivatives 1..6 vanish at 0 and 1.  Hence
every derivative of order 1..7 of ``tau`` is zero at ``t = 0`` and ``t = T``, and ``tau`` is
C^7 across the blend boundaries, so ``p(tau(t))`` starts and ends in hover with derivatives
1..6 exactly zero and no jump in any of them.

``tau`` is the integral of ``tau_dot`` in closed form.  With ``S(s) = int_0^s sigma`` (degree
14, ``S(1) = 1/2`` by the symmetry ``sigma(s) + sigma(1 - s) = 1``):

    tau(t) = T_b S(t / T_b)                              start blend
           = t - T_b / 2                                 cruise
           = (T - T_b) - T_b S((T - t) / T_b)            stop blend, tau(T) = T - T_b

and ``tau^(k)(t) = T_b^(1-k) S^(k)(s)`` in the start blend,
``(-1)^(k+1) T_b^(1-k) S^(k)(u)`` in the stop blend (k >= 1).
"""

from __future__ import annotations

import math
from fractions import Fraction

SMOOTHSTEP_ORDER = 6
"""Derivatives 1..SMOOTHSTEP_ORDER of sigma vanish at both ends."""


def _sigma_coefficients(order: int) -> list[Fraction]:
    """Coefficients of ``s^(order+1+k)``, k = 0..order, of the C^order smoothstep.

    ``sigma(s) = sum_k (-1)^k C(order+k, k) C(2 order+1, order-k) s^(order+1+k)``.
    """
    return [
        Fraction((-1) ** k * math.comb(order + k, k) * math.comb(2 * order + 1, order - k))
        for k in range(order + 1)
    ]


def _s_derivative_coefficients(order: int) -> tuple[tuple[float, ...], ...]:
    """Coefficients of ``S^(k)`` for k = 0..order+1 as ``s^(order+2-k) * poly(s)``.

    Row k lists the coefficients of ``s^(order+2-k+i)``, i = 0..order (exact, then float).
    """
    lowest = order + 2  # S has terms s^(order+2) .. s^(2 order + 2)
    rows: list[tuple[float, ...]] = []
    current = [c / (lowest + i) for i, c in enumerate(_sigma_coefficients(order))]
    for k in range(order + 2):
        rows.append(tuple(float(c) for c in current))
        current = [c * (lowest - k + i) for i, c in enumerate(current)]
    return tuple(rows)


_S_ROWS = _s_derivative_coefficients(SMOOTHSTEP_ORDER)  # 8 rows: S, S' = sigma, ..., S^(7)


def _s_jet_low(s: float) -> list[float]:
    """``[S(s), S'(s), ..., S^(6)(s)]`` from the monomial coefficients (use for s <= 1/2)."""
    s2 = s * s
    s4 = s2 * s2
    powers = (s4 * s4, s4 * s2 * s, s4 * s2, s4 * s, s4, s2 * s, s2)  # s^8 .. s^2
    out = []
    for k in range(7):
        c0, c1, c2, c3, c4, c5, c6 = _S_ROWS[k]
        poly = c0 + s * (c1 + s * (c2 + s * (c3 + s * (c4 + s * (c5 + s * c6)))))
        out.append(poly * powers[k])
    return out


def _s_jet(s: float) -> tuple[float, ...]:
    """``(S(s), S'(s), ..., S^(6)(s))`` for s in [0, 1], where ``S' = sigma``.

    The monomial form has large alternating coefficients (up to ~2e4 in sigma) and loses
    digits near s = 1, so for s > 1/2 the symmetry ``sigma(s) = 1 - sigma(1 - s)`` is used:
    ``S(s) = s - 1/2 + S(1 - s)``, ``S'(s) = 1 - S'(1 - s)``,
    ``S^(k)(s) = (-1)^k S^(k)(1 - s)`` for k >= 2.  This also makes sigma(1) = 1 and the
    derivatives at s = 1 exactly zero, so the blends meet cruise without rounding steps.
    """
    if s <= 0.5:
        return tuple(_s_jet_low(s))
    r = 1.0 - s
    m = _s_jet_low(r)
    return (s - 0.5 + m[0], 1.0 - m[1], m[2], -m[3], m[4], -m[5], m[6])


def smoothstep(s: float) -> float:
    """``sigma(s)`` for s in [0, 1]: 0 -> 1 with derivatives 1..6 zero at both ends."""
    return _s_jet(s)[1]


def sigma_jet(s: float) -> tuple[float, ...]:
    """``(sigma(s), sigma'(s), ..., sigma^(6)(s))`` (derivatives w.r.t. s), s clamped to [0, 1].

    ``sigma^(k) = S^(k+1)``: rows 1..7 of the monomial table for s <= 1/2; for s > 1/2 the
    symmetry ``sigma(s) = 1 - sigma(1 - s)``, ``sigma^(k)(s) = (-1)^(k+1) sigma^(k)(1 - s)``.
    Outside [0, 1] the ends hold: (0, 0, ...) before, (1, 0, ...) after.
    """
    if s <= 0.0:
        return (0.0,) * 7
    if s >= 1.0:
        return (1.0,) + (0.0,) * 6
    r = s if s <= 0.5 else 1.0 - s
    low = SMOOTHSTEP_ORDER + 2
    out = []
    for k in range(1, 8):  # S^(k) = s^(low - k) * poly(s)
        poly = 0.0
        for c in reversed(_S_ROWS[k]):
            poly = poly * r + c
        out.append(poly * r ** (low - k))
    if s <= 0.5:
        return tuple(out)
    return (1.0 - out[0],) + tuple(v if k % 2 == 1 else -v for k, v in enumerate(out[1:], start=1))


class TimeWarp:
    """The warp ``tau(t)`` for a trajectory of ``duration`` [s] with ``blend_time`` [s].

    Requires ``duration > 0``, ``duration >= 2 * blend_time >= 0`` (checked by the factory
    and again here).  ``tau_end = duration - blend_time`` is the path parameter reached at
    ``t = duration``.  ``blend_time = 0`` means no blends: ``tau = t`` on (0, duration), so
    the reference starts and stops abruptly (derivatives jump at 0 and at duration).
    """

    __slots__ = ("duration", "blend_time", "tau_end", "_stop_begin", "_inv_tb", "_tb_pow")

    def __init__(self, duration: float, blend_time: float) -> None:
        if not (
            blend_time >= 0.0 and duration > 0.0 and duration >= 2.0 * blend_time
            and math.isfinite(duration)
        ):
            raise ValueError(
                "duration, blend_time: expected finite duration > 0 and >= 2 * blend_time, "
                f"blend_time >= 0, got duration={duration!r}, blend_time={blend_time!r}"
            )
        self.duration = float(duration)
        self.blend_time = float(blend_time)
        self.tau_end = self.duration - self.blend_time
        self._stop_begin = self.duration - self.blend_time
        if self.blend_time > 0.0:
            self._inv_tb = 1.0 / self.blend_time
            self._tb_pow = tuple(self.blend_time ** (1 - k) for k in range(7))  # T_b^(1-k)
        else:  # no blends: the blend branches of jet() are unreachable
            self._inv_tb = 0.0
            self._tb_pow = (0.0,) * 7

    def jet(self, t: float) -> tuple[bool, tuple[float, ...]]:
        """``(cruise, (tau, tau', ..., tau^(6)))`` at time t [s].

        ``cruise`` is True when ``tau' == 1`` and higher derivatives are zero, so a caller
        may skip the composition.  t <= 0 gives the start ``(0, 0, ..., 0)`` and
        t >= duration the end ``(tau_end, 0, ..., 0)`` (the held hovers).
        """
        if t <= 0.0:
            return False, (0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if t >= self.duration:
            return False, (self.tau_end, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        tb = self.blend_time
        if t < tb:
            sj = _s_jet(t * self._inv_tb)
            w = self._tb_pow
            return False, (w[0] * sj[0], sj[1], w[2] * sj[2], w[3] * sj[3],
                           w[4] * sj[4], w[5] * sj[5], w[6] * sj[6])
        if t <= self._stop_begin:
            return True, (t - 0.5 * tb, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        sj = _s_jet((self.duration - t) * self._inv_tb)
        w = self._tb_pow
        return False, (self.tau_end - w[0] * sj[0], sj[1], -w[2] * sj[2], w[3] * sj[3],
                       -w[4] * sj[4], w[5] * sj[5], -w[6] * sj[6])
