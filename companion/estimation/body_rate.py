"""Vehicle body rate [rad/s, FRD] from successive mocap attitudes.

Both filters take the stamp difference ``dt`` [s] since the previous accepted frame and the
measured unit quaternion ``q_ned_frd`` (w, x, y, z) as a float tuple, and return
``(q_ned_frd_estimate, omega_frd)``. The relative rotation of two frames, in the earlier
body frame, is ``R_prev^T R_cur = R(conj(q_prev) ⊗ q_cur)``; its log map over ``dt`` is the
mean body rate across the interval (exact for a constant body rate, either quaternion sign).

``LogMapLowpassRate``: that difference followed by a first-order low-pass (the paper's
recipe applied to attitude). ``AttitudeKalman``: a small error-state Kalman filter with a
constant-angular-acceleration model, per body axis. Measured numbers are in ``estimator``'s
docstring.
"""

from __future__ import annotations

import math

from companion.estimation.translation import Cov6, ca_riccati_step, lowpass_gain
from slungload_core.maths import Quat, Vec3, quat_conj, quat_exp, quat_log, quat_mul

_ZERO3: Vec3 = (0.0, 0.0, 0.0)

# Initial standard deviations of the Kalman filter's body rate [rad/s] and angular
# acceleration [rad/s^2]: wide, so the first frames (not the prior) set them.
_OMEGA0_SIGMA = 10.0
_ALPHA0_SIGMA = 100.0


class LogMapLowpassRate:
    """``omega_raw = Log(conj(q_prev) ⊗ q) / dt`` then ``omega += g (omega_raw - omega)``.

    ``g = lowpass_gain(cutoff_hz, dt)``; the first difference initializes the filter. The
    attitude output is the measurement itself. Rate lag is ``dt/2 + dt (1 - g)/g``.
    """

    __slots__ = ("cutoff_hz", "_n", "_q", "_omega")

    def __init__(self, cutoff_hz: float) -> None:
        self.cutoff_hz = cutoff_hz
        self.reset()

    def reset(self) -> None:
        """Forget all history; the next frame is treated as the first."""
        self._n = 0
        self._q: Quat = (1.0, 0.0, 0.0, 0.0)
        self._omega: Vec3 = _ZERO3

    def update(self, dt: float, q_meas: Quat) -> tuple[Quat, Vec3]:
        """Advance by ``dt`` [s] > 0 (ignored on the first frame) with the measured attitude."""
        n = self._n
        if n == 0:
            self._q = q_meas
            self._n = 1
            return q_meas, _ZERO3
        rx, ry, rz = quat_log(quat_mul(quat_conj(self._q), q_meas))
        inv_dt = 1.0 / dt
        rx *= inv_dt
        ry *= inv_dt
        rz *= inv_dt
        if n == 1:
            omega = (rx, ry, rz)
            self._n = 2
        else:
            g = lowpass_gain(self.cutoff_hz, dt)
            ox, oy, oz = self._omega
            omega = (ox + g * (rx - ox), oy + g * (ry - oy), oz + g * (rz - oz))
        self._q = q_meas
        self._omega = omega
        return q_meas, omega


class AttitudeKalman:
    """Error-state Kalman filter for attitude, body rate and body angular acceleration.

    Nominal state ``(q_hat, omega_hat, alpha_hat)`` (FRD); error ``(dtheta, domega, dalpha)``
    per body axis with ``q_true = q_hat ⊗ Exp(dtheta)``. Predict (constant angular
    acceleration, white angular jerk): ``q_hat <- q_hat ⊗ Exp(omega_hat dt + alpha_hat
    dt^2/2)``, ``omega_hat <- omega_hat + alpha_hat dt``, covariance as in
    ``translation.ca_riccati_step`` with ``s = ang_accel_sigma`` [rad/s^2/sqrt(s)] (the
    angular acceleration's random-walk sigma after 1 s). Update with the innovation
    ``r = Log(conj(q_hat) ⊗ q_meas)`` and measurement sigma ``att_sigma_rad`` per axis:
    ``q_hat <- q_hat ⊗ Exp(k0 r)``, ``omega_hat += k1 r``, ``alpha_hat += k2 r``.

    Deviation from a full multiplicative EKF: the error dynamics drop the ``-omega x dtheta``
    coupling, so the three axes decouple and share one covariance (same dt, Q, R). This only
    changes the gain in transients; a constant rate or constant angular acceleration about a
    fixed body axis is tracked without bias. A constant-rate model (2 states per axis) was
    measured too and is dominated: at equal noise it lags 4x more (22 ms vs 5 ms).
    """

    __slots__ = ("ang_accel_sigma", "att_sigma_rad", "_n", "_q", "_omega", "_alpha", "_P")

    def __init__(self, ang_accel_sigma: float, att_sigma_rad: float) -> None:
        self.ang_accel_sigma = ang_accel_sigma
        self.att_sigma_rad = att_sigma_rad
        self.reset()

    def reset(self) -> None:
        """Forget all history; the next frame initializes the attitude, with zero rate."""
        self._n = 0
        self._q: Quat = (1.0, 0.0, 0.0, 0.0)
        self._omega: Vec3 = _ZERO3
        self._alpha: Vec3 = _ZERO3
        self._P: Cov6 = (0.0,) * 6

    @property
    def covariance(self) -> tuple[float, ...]:
        """Shared per-axis posterior covariance upper triangle of (theta, omega, alpha)."""
        return self._P

    def update(self, dt: float, q_meas: Quat) -> tuple[Quat, Vec3]:
        """Advance by ``dt`` [s] > 0 (ignored on the first frame) with the measured attitude."""
        r_var = self.att_sigma_rad * self.att_sigma_rad
        if self._n == 0:
            self._n = 1
            self._q = q_meas
            self._omega = _ZERO3
            self._alpha = _ZERO3
            self._P = (r_var, 0.0, 0.0, _OMEGA0_SIGMA ** 2, 0.0, _ALPHA0_SIGMA ** 2)
            return q_meas, _ZERO3
        self._P, k0, k1, k2 = ca_riccati_step(self._P, dt,
                                              self.ang_accel_sigma * self.ang_accel_sigma, r_var)
        ox, oy, oz = self._omega
        ax, ay, az = self._alpha
        h = 0.5 * dt * dt
        q_pred = quat_mul(self._q, quat_exp(ox * dt + h * ax, oy * dt + h * ay, oz * dt + h * az))
        rx, ry, rz = quat_log(quat_mul(quat_conj(q_pred), q_meas))
        w, x, y, z = quat_mul(q_pred, quat_exp(k0 * rx, k0 * ry, k0 * rz))
        inv_norm = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        q_hat = (w * inv_norm, x * inv_norm, y * inv_norm, z * inv_norm)
        omega = (ox + dt * ax + k1 * rx, oy + dt * ay + k1 * ry, oz + dt * az + k1 * rz)
        self._alpha = (ax + k2 * rx, ay + k2 * ry, az + k2 * rz)
        self._q = q_hat
        self._omega = omega
        return q_hat, omega
