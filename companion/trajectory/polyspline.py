"""Piecewise polynomials in a path parameter tau [s]: interpolating and smoothing splines.

A :class:`PiecewisePoly` holds ``n`` segments of degree ``D`` for several channels (here
N, E, D [m] and heading [rad]).  Segment i covers ``tau in [knots[i], knots[i+1]]`` of length
``h_i`` and is stored in the *normalised* time ``s = (tau - knots[i]) / h_i in [0, 1]``:
``p_i(s) = sum_j c_ij s^j``, so ``d^r p / d tau^r = h_i^(-r) d^r p_i / d s^r``.  Working in s
keeps the linear systems well conditioned whatever the segment lengths (raw monomials in tau
would mix tau^0 and tau^9 of a 10 s segment, 9 decades apart).

Interpolation (:func:`interpolating_spline`, the waypoint kind).  The minimiser of
``J = int |p^(k)(tau)|^2 dtau`` over functions through ``P_0..P_n`` at the knots is, by the
Euler-Lagrange equation ``p^(2k) = 0`` on each segment, a polynomial of degree ``2k - 1`` per
segment; the first variation across an interior knot leaves only the jump terms
``[p^(2k-1-r)] p^(r)``, r = 1..k-1, to vanish for arbitrary variations ``p^(r)`` at a
pass-through knot, which with the interpolation gives continuity of derivatives
``1..2k-2`` there: a C^(2k-2) spline.  Free ends give the natural conditions
``p^(r) = 0, r = k..2k-2`` (unique only with at least k knots: below that a polynomial of
degree < k costs nothing); ends at rest fix ``p^(r) = 0, r = 1..k-1`` instead (clamped,
always unique), and the interior conditions are the same.  Minimum snap (k = 4) is therefore degree 7 and C^6, minimum
crackle (k = 5) degree 9 and C^8.  The system is square: per segment 2 positions, per
interior knot 2k-2 continuity rows, per end k-1 end rows: ``2n + (2k-2)(n-1) + 2(k-1) = 2k n``
unknowns ``(D + 1) n``.

Smoothing (:func:`smoothing_spline`, the csv kind).  A degree-7 (or 9) piecewise polynomial,
C^6 at every interior knot by equality constraints, least-squares fitted to samples
``(t_j, P_j)`` with a small penalty ``lam int |p^(k)|^2``: the KKT system

    [ 2 (A^T A + lam Q)   C^T ] [c]   [2 A^T P]
    [ C                   0   ] [mu] = [0      ]

(A: evaluation rows at the samples, Q: the penalty's Gram matrix, C: the continuity rows).
"""

from __future__ import annotations

import bisect
import math

import numpy as np
import numpy.typing as npt

JET = 6
"""Highest derivative returned by :meth:`PiecewisePoly.jet`."""


def _falling(j: int, r: int) -> float:
    """``j! / (j - r)!`` (0 when r > j): the factor of d^r s^j / ds^r."""
    return float(math.perm(j, r)) if r <= j else 0.0


def _deriv_row(degree: int, r: int, s: float) -> np.ndarray:
    """Row of ``d^r/ds^r s^j`` at s, j = 0..degree."""
    return np.array([_falling(j, r) * s ** (j - r) if j >= r else 0.0 for j in range(degree + 1)])


class PiecewisePoly:
    """Channels of a piecewise polynomial in tau; ``jet(tau)`` gives derivatives 0..6 in tau.

    knots: shape (n + 1,), increasing, ``knots[0] = 0`` [s].  coeffs: shape (n, D + 1, m),
    normalised-time coefficients (see module doc) for m channels.  Outside the knots the end
    segments are extended polynomially (callers clamp tau to the knot range).
    """

    __slots__ = ("knots", "coeffs", "degree", "channels", "_tables", "_inner")

    def __init__(self, knots: npt.ArrayLike, coeffs: npt.ArrayLike) -> None:
        self.knots = np.asarray(knots, dtype=np.float64)
        self.coeffs = np.asarray(coeffs, dtype=np.float64)
        n, d1, m = self.coeffs.shape
        self.degree, self.channels = d1 - 1, m
        self._inner = self.knots[1:-1].tolist()
        # Per segment, a (m * 7, D + 1) table: row (ch, r) = d^r/dtau^r coefficients on s^0..s^D,
        # so a jet is one matrix-vector product with the powers of s (the 100 Hz hot path).
        self._tables = []
        for i in range(n):
            h = float(self.knots[i + 1] - self.knots[i])
            rows = np.zeros((m, JET + 1, d1))
            for r in range(JET + 1):
                for j in range(r, d1):
                    rows[:, r, j - r] = self.coeffs[i, j, :] * _falling(j, r) / h**r
            self._tables.append((float(self.knots[i]), 1.0 / h, rows.reshape(m * (JET + 1), d1)))

    @property
    def end(self) -> float:
        """Last knot [s]."""
        return float(self.knots[-1])

    def jet(self, tau: float) -> list[list[float]]:
        """``[[c, c', ..., c^(6)] for each channel]`` (derivatives w.r.t. tau) at tau [s]."""
        i = bisect.bisect_right(self._inner, tau)
        t0, inv_h, table = self._tables[i]
        s = (tau - t0) * inv_h
        powers = [1.0]
        for _ in range(self.degree):
            powers.append(powers[-1] * s)
        flat = (table @ np.array(powers)).tolist()
        w = JET + 1
        return [flat[c * w:(c + 1) * w] for c in range(self.channels)]


def _continuity_rows(h: np.ndarray, degree: int, orders: range) -> np.ndarray:
    """Rows ``h_i^r ... p_i^(r)(1)/h_i^r - p_{i+1}^(r)(0)/h_{i+1}^r = 0`` (scaled by h_i^r, so
    they compare normalised derivatives with the length ratio) for every interior knot and
    every r in ``orders``; unknowns ordered segment-major, ``(D + 1) n`` columns."""
    n, d1 = len(h), degree + 1
    rows = []
    for i in range(n - 1):
        ratio = h[i] / h[i + 1]
        for r in orders:
            row = np.zeros(n * d1)
            row[i * d1:(i + 1) * d1] = _deriv_row(degree, r, 1.0)
            row[(i + 1) * d1:(i + 2) * d1] = -_deriv_row(degree, r, 0.0) * ratio**r
            rows.append(row)
    return np.array(rows).reshape(-1, n * d1)


def interpolating_spline(durations: npt.ArrayLike, values: npt.ArrayLike, k: int, *,
                         clamped: bool = True) -> PiecewisePoly:
    """Minimum-``int |p^(k)|^2`` spline (degree 2k-1, C^(2k-2)) through values.

    durations: (n,) segment lengths [s] > 0; values: (n + 1, m) the channel values at the
    knots.  k = 4: minimum snap; k = 5: minimum crackle.  clamped: ends at rest to order k-1
    (``p^(1..k-1) = 0``, always unique); else natural (``p^(k..2k-2) = 0``, unique only with at
    least k knots).  Solved as one square system shared by the m channels (right-hand sides),
    see the module doc.
    """
    h = np.asarray(durations, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    n, degree = len(h), 2 * k - 1
    d1 = degree + 1
    a_rows: list[np.ndarray] = []
    b_rows: list[np.ndarray] = []
    zero = np.zeros(v.shape[1])
    for i in range(n):
        for s, value in ((0.0, v[i]), (1.0, v[i + 1])):
            row = np.zeros(n * d1)
            row[i * d1:(i + 1) * d1] = _deriv_row(degree, 0, s)
            a_rows.append(row)
            b_rows.append(value)
    cont = _continuity_rows(h, degree, range(1, 2 * k - 1))
    a_rows.extend(cont)
    b_rows.extend([zero] * len(cont))
    ends = range(1, k) if clamped else range(k, 2 * k - 1)
    for r in ends:
        for i, s in ((0, 0.0), (n - 1, 1.0)):
            row = np.zeros(n * d1)
            row[i * d1:(i + 1) * d1] = _deriv_row(degree, r, s)
            a_rows.append(row)
            b_rows.append(zero)
    c = np.linalg.solve(np.array(a_rows), np.array(b_rows))
    knots = np.concatenate(([0.0], np.cumsum(h)))
    return PiecewisePoly(knots, c.reshape(n, d1, -1))


def _penalty_gram(degree: int, order: int) -> np.ndarray:
    """``G_ab = int_0^1 (d^order s^a/ds^order)(d^order s^b/ds^order) ds`` (normalised)."""
    d1 = degree + 1
    g = np.zeros((d1, d1))
    for a in range(order, d1):
        for b in range(order, d1):
            g[a, b] = _falling(a, order) * _falling(b, order) / (a + b - 2 * order + 1)
    return g


def smoothing_spline(knots: npt.ArrayLike, t: npt.ArrayLike, values: npt.ArrayLike, *,
                     degree: int = 7, order: int = 4, smooth: float = 1e-3) -> PiecewisePoly:
    """Least-squares C^(6) piecewise polynomial of ``degree`` on ``knots`` through samples.

    knots: (n + 1,) increasing [s], from 0, covering every t; t: (N,) sample times [s];
    values: (N, m).  The penalty ``lam int |p^(order)|^2`` with
    ``lam = smooth * (N / span) * hbar^(2 order)``
    (hbar the mean knot spacing) damps wiggles shorter than a few knot spacings and makes the
    fit unique where the knots outnumber the samples; the fit is solved by its KKT system (module
    doc).
    """
    kn = np.asarray(knots, dtype=np.float64)
    ts = np.asarray(t, dtype=np.float64)
    v = np.asarray(values, dtype=np.float64)
    h = np.diff(kn)
    n, d1 = len(h), degree + 1
    nu = n * d1
    seg = np.clip(np.searchsorted(kn, ts, side="right") - 1, 0, n - 1)
    s = (ts - kn[seg]) / h[seg]
    a = np.zeros((len(ts), nu))
    for j in range(d1):
        a[np.arange(len(ts)), seg * d1 + j] = s**j
    span = kn[-1] - kn[0]
    lam = smooth * (len(ts) / span) * float(np.mean(h)) ** 8
    g4 = _penalty_gram(degree, 4)
    q = np.zeros((nu, nu))
    for i in range(n):  # int_seg |p''''(tau)|^2 dtau = h^-7 int_0^1 |p_i''''(s)|^2 ds
        q[i * d1:(i + 1) * d1, i * d1:(i + 1) * d1] = g4 / h[i] ** 7
    cont = _continuity_rows(h, degree, range(0, JET + 1))
    nc = len(cont)
    kkt = np.zeros((nu + nc, nu + nc))
    kkt[:nu, :nu] = 2.0 * (a.T @ a + lam * q)
    kkt[:nu, nu:] = cont.T
    kkt[nu:, :nu] = cont
    rhs = np.zeros((nu + nc, v.shape[1]))
    rhs[:nu] = 2.0 * a.T @ v
    sol = np.linalg.solve(kkt, rhs)
    return PiecewisePoly(kn, sol[:nu].reshape(n, d1, -1))
