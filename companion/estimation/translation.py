"""Position -> velocity/acceleration filters for the 6 translational axes (load xyz, quad xyz).

Both filters take the stamp difference ``dt`` [s] between the current and the previous
*accepted* frame (capture stamps, so a dropped frame simply gives a longer dt) and the six
measured positions ``z`` [m] (NED; load x, y, z then quad x, y, z), and return three
6-lists: position, velocity [m/s] and acceleration [m/s^2]. Plain Python floats throughout:
a 6-axis Kalman step on floats is several times cheaper than the same step as numpy array
ops on a (3, 6) state (``benchmark.time_kalman_variants`` times both).

``BackwardDifferenceLowpass`` is the seed paper's method; ``ConstantAccelerationKalman`` is the
better-measured default (numbers in ``estimator``'s docstring).
"""

from __future__ import annotations

import math

N_AXES = 6

# Initial standard deviations of the Kalman filter's velocity [m/s] and acceleration [m/s^2]:
# wide, so the first few frames (not the prior) set v and a.
_V0_SIGMA = 10.0
_A0_SIGMA = 100.0


def lowpass_gain(cutoff_hz: float, dt: float) -> float:
    """Gain of a first-order low-pass over a step ``dt``: ``1 - exp(-2 pi f_c dt)``.

    Exact for a piecewise-constant input, so it is right for any dt (dropped frames).
    """
    return -math.expm1(-2.0 * math.pi * cutoff_hz * dt)


Cov6 = tuple[float, float, float, float, float, float]  # (Ppp, Ppv, Ppa, Pvv, Pva, Paa)


def ca_riccati_step(P: Cov6, dt: float, s2: float, r: float) -> tuple[Cov6, float, float, float]:
    """One predict + update of the constant-acceleration Kalman covariance, closed form.

    ``P`` is the posterior upper triangle ``(P00, P01, P02, P11, P12, P22)`` of the state
    (x, x', x''); ``s2`` the white-jerk intensity (``Q`` below), ``r`` the measurement variance
    of ``x``. Returns ``(P_posterior, k0, k1, k2)`` with the gain ``K = P- H^T / (H P- H^T + r)``,
    ``H = [1, 0, 0]``, ``P- = F P F^T + Q``, ``P+ = (I - K H) P-``.
    """
    p00, p01, p02, p11, p12, p22 = P
    h = 0.5 * dt * dt
    fp00 = p00 + dt * p01 + h * p02  # rows of F P
    fp01 = p01 + dt * p11 + h * p12
    fp02 = p02 + dt * p12 + h * p22
    fp11 = p11 + dt * p12
    fp12 = p12 + dt * p22
    dt2 = dt * dt
    dt3 = dt2 * dt
    m00 = fp00 + dt * fp01 + h * fp02 + s2 * dt3 * dt2 / 20.0
    m01 = fp01 + dt * fp02 + s2 * dt2 * dt2 / 8.0
    m02 = fp02 + s2 * dt3 / 6.0
    m11 = fp11 + dt * fp12 + s2 * dt3 / 3.0
    m12 = fp12 + s2 * dt2 / 2.0
    m22 = p22 + s2 * dt
    inv_s = 1.0 / (m00 + r)
    k0 = m00 * inv_s
    k1 = m01 * inv_s
    k2 = m02 * inv_s
    return ((m00 - k0 * m00, m01 - k0 * m01, m02 - k0 * m02,
             m11 - k1 * m01, m12 - k1 * m02, m22 - k2 * m02), k0, k1, k2)


class BackwardDifferenceLowpass:
    """Seed paper's estimator: backward differences on capture stamps, then a first-order low-pass.

    ``v_raw = (z_k - z_{k-1}) / dt``, ``v += g (v_raw - v)``; ``a_raw = (v_k - v_{k-1}) / dt``,
    ``a += g (a_raw - a)`` with ``g = lowpass_gain(cutoff_hz, dt)``. The first difference
    initializes each filter (no start-up transient from zero). Position output is the raw
    measurement. Velocity lags by ``dt/2`` (the difference) plus ``dt (1 - g)/g`` (the
    discrete low-pass), 9 ms at 100 Hz and 20 Hz; a constant velocity comes out exact from
    the second frame on.
    """

    __slots__ = ("cutoff_hz", "_n", "_z", "_v", "_a")

    def __init__(self, cutoff_hz: float) -> None:
        self.cutoff_hz = cutoff_hz
        self.reset()

    def reset(self) -> None:
        """Forget all history; the next frame is treated as the first."""
        self._n = 0
        self._z = [0.0] * N_AXES
        self._v = [0.0] * N_AXES
        self._a = [0.0] * N_AXES

    def update(self, dt: float, z: list[float]) -> tuple[list[float], list[float], list[float]]:
        """Advance by ``dt`` [s] > 0 (ignored on the first frame) with positions ``z`` [m]."""
        n = self._n
        if n == 0:
            self._z = list(z)
            self._n = 1
            return list(z), [0.0] * N_AXES, [0.0] * N_AXES
        inv_dt = 1.0 / dt
        g = lowpass_gain(self.cutoff_hz, dt)
        z_prev, v_prev, a_prev = self._z, self._v, self._a
        v = [0.0] * N_AXES
        a = [0.0] * N_AXES
        for i in range(N_AXES):
            v_raw = (z[i] - z_prev[i]) * inv_dt
            vi = v_raw if n == 1 else v_prev[i] + g * (v_raw - v_prev[i])
            v[i] = vi
            if n == 1:
                continue  # a needs two velocities
            a_raw = (vi - v_prev[i]) * inv_dt
            a[i] = a_raw if n == 2 else a_prev[i] + g * (a_raw - a_prev[i])
        self._z = list(z)
        self._v = v
        self._a = a
        self._n = n + 1 if n < 3 else 3
        return list(z), list(v), list(a)


class ConstantAccelerationKalman:
    """Per-axis constant-acceleration Kalman filter (state p, v, a) on capture stamps.

    Model (continuous white jerk, the "Wiener-process acceleration" model of Bar-Shalom, Li
    and Kirubarajan, *Estimation with Applications to Tracking and Navigation*, 2001):
    ``F = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]]``,
    ``Q = s^2 [[dt^5/20, dt^4/8, dt^3/6], [dt^4/8, dt^3/3, dt^2/2], [dt^3/6, dt^2/2, dt]]``,
    measurement ``z = p + n``, ``n ~ N(0, pos_sigma^2)``.

    ``s = accel_sigma`` [m/s^2/sqrt(s)] is the jerk noise intensity's square root: the
    standard deviation of the acceleration's random walk after 1 s. All six axes share dt,
    Q and R, so they share the covariance P and the gain K: one closed-form 3x3 Riccati step
    per frame (``ca_riccati_step``), then a 3-float state update per axis. This is the
    exact Kalman filter for every axis, not an approximation. The filter is unbiased for
    motion up to constant acceleration: a constant velocity or acceleration comes out exact
    (to round-off) once the initial covariance has been forgotten (~0.5 s at the defaults).
    """

    __slots__ = ("accel_sigma", "pos_sigma", "_n", "_P", "_p", "_v", "_a")

    def __init__(self, accel_sigma: float, pos_sigma: float) -> None:
        self.accel_sigma = accel_sigma
        self.pos_sigma = pos_sigma
        self.reset()

    def reset(self) -> None:
        """Forget all history; the next frame initializes p, v = 0, a = 0 with a wide prior."""
        self._n = 0
        self._P = (0.0,) * 6
        self._p = [0.0] * N_AXES
        self._v = [0.0] * N_AXES
        self._a = [0.0] * N_AXES

    @property
    def covariance(self) -> tuple[float, float, float, float, float, float]:
        """Shared posterior covariance upper triangle ``(Ppp, Ppv, Ppa, Pvv, Pva, Paa)``."""
        return self._P

    def update(self, dt: float, z: list[float]) -> tuple[list[float], list[float], list[float]]:
        """Advance by ``dt`` [s] > 0 (ignored on the first frame) with positions ``z`` [m]."""
        r = self.pos_sigma * self.pos_sigma
        if self._n == 0:
            self._n = 1
            self._P = (r, 0.0, 0.0, _V0_SIGMA * _V0_SIGMA, 0.0, _A0_SIGMA * _A0_SIGMA)
            self._p = list(z)
            self._v = [0.0] * N_AXES
            self._a = [0.0] * N_AXES
            return list(z), [0.0] * N_AXES, [0.0] * N_AXES
        self._P, k0, k1, k2 = ca_riccati_step(self._P, dt,
                                              self.accel_sigma * self.accel_sigma, r)
        h = 0.5 * dt * dt
        # State predict + update, axis by axis.
        ps, vs, as_ = self._p, self._v, self._a
        for i in range(N_AXES):
            ai = as_[i]
            vi = vs[i] + dt * ai
            pi = ps[i] + dt * vs[i] + h * ai
            y = z[i] - pi
            ps[i] = pi + k0 * y
            vs[i] = vi + k1 * y
            as_[i] = ai + k2 * y
        self._n = 2
        return list(ps), list(vs), list(as_)
