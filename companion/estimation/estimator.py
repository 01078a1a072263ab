"""Mocap frames -> load, vehicle and cable state (pure: no I/O, no clocks).

``StateEstimator.update(frame)`` consumes one ``MocapFrame`` (NED/FRD, capture stamp) and
returns an ``EstimatedState`` at ``t = frame.t_capture``. Time comes only from capture
stamps: a dropped frame is a longer dt, never an arrival-time artefact.

Cable state (DESIGN.md §5, "Cable state from mocap"), from the output positions:
``q = (p_L - p_Q)/|p_L - p_Q|``, ``q_dot = Pi_perp_q (v_L - v_Q) / l`` with the configured
cable length ``l``, ``omega_L = q x q_dot``. (The exact derivative of the unit vector divides
by the measured length instead; the two agree while the cable is taut, which is when the
model (3)-(5) holds.) ``taut`` is ``|p_L - p_Q|`` within ``taut_tolerance`` of ``l``: both a
slack cable (shorter) and an impossible geometry (longer: wrong ``l`` or a bad marker) are
reported as not taut.

Filters (``vel_filter``; ``rate_filter`` defaults to the same family):
- ``"lowpass"``: the seed paper's backward differences on capture stamps plus a first-order
  low-pass (``lowpass_cutoff_hz``; ``rate_cutoff_hz`` for the body rate), raw positions and
  attitude passed through.
- ``"kalman"``: per-axis constant-acceleration Kalman filter (``accel_sigma``,
  ``pos_sigma``) for positions, error-state constant-angular-acceleration Kalman filter
  (``ang_accel_sigma``, ``att_sigma_rad``) for attitude and body rate; outputs are the
  filters' posteriors.

Measured comparison (``python -m companion.estimation.benchmark``). Stream: 60 s of the
seed's Lissajous load ``(sin 0.5t, sin t, 0.25 cos 0.5t) + (0, 0, -1.5)`` m with the cable
swinging like a pendulum (``l = 1 m``, up to 17 deg; vehicle up to 1.9 m/s, 3.4 m/s^2,
9.6 m/s^3) and a ZYX-Euler vehicle attitude (rates up to 1.45 rad/s, angular accelerations
up to 9.2 rad/s^2); 100 Hz, sigma_pos 0.5 mm per axis on both bodies, sigma_att 0.2 deg per
axis, 0.5 % frame drops, random quaternion sign, seed 1. RMS of the 3-vector error norm over t >= 2 s. "lag" is the time shift that
best aligns the estimate with the truth (0.5 ms grid). Kalman rows are
``accel_sigma / ang_accel_sigma``.

=======================  ======  ======  =====  ======  ======  =====  =====  =====  ======
filter                   p_L     v_L     v_Q    v lag   a_L     a_Q    omega  w lag  att
                         [mm]    [m/s]   [m/s]  [ms]    [m/s2]  [m/s2] [r/s]  [ms]   [deg]
=======================  ======  ======  =====  ======  ======  =====  =====  =====  ======
lowpass 20 Hz            0.863   0.0773  0.0787  9.0    7.76    7.70   0.542  9.0    0.347
lowpass 10 Hz            0.863   0.0475  0.0570  16.5   2.63    2.62   0.334  16.5   0.347
lowpass 5 Hz             0.863   0.0342  0.0707  32.0   0.755   0.853  0.238  31.0   0.347
kalman 5 / 20 (default)  0.637   0.0303  0.0306  0.0    0.727   0.766  0.179  5.0    0.245
kalman 2 / 10            0.571   0.0197  0.0217  0.5    0.343   0.487  0.165  9.5    0.239
kalman 20 / 80           0.729   0.0572  0.0569  0.0    2.27    2.26   0.314  1.0    0.280
=======================  ======  ======  =====  ======  ======  =====  =====  =====  ======

Reading: at its default the Kalman filter has 2.5x less velocity error than the paper's
20 Hz low-pass and no measurable lag (the low-pass: 9 ms = dt/2 + the discrete filter's
delay); cutting the low-pass to 5 Hz still leaves 2.3x the Kalman filter's error on the
vehicle, because its 32 ms lag costs more than the noise it removes. Low-pass accelerations
(differences of differences) are unusable at 20 Hz (7.8 m/s^2 RMS). ``accel_sigma = 2`` is
better still on this smooth path, with 0.5 ms lag; the default 5 keeps headroom for the
larger jerks of closed-loop flight (the lead's call). The body-rate Kalman filter
(constant angular acceleration) gives 3x less rate noise than the 20 Hz low-pass at about
half the lag, and its posterior attitude is 30 % closer to the truth than the raw mocap.

The filters run on Python floats: per call, numpy's overhead on (3, 6) arrays costs more than
the arithmetic (``benchmark`` times both; its figures belong in BENCHMARKS.md).
"""

from __future__ import annotations

import math

from companion.estimation.body_rate import AttitudeKalman, LogMapLowpassRate
from companion.estimation.translation import BackwardDifferenceLowpass, ConstantAccelerationKalman
from companion.estimation.types import QUAT_NORM_TOL, BadSampleError, EstimatedState, MocapFrame
from slungload_core.maths import quat_to_R9

VEL_FILTERS = ("kalman", "lowpass")

# Load and vehicle markers closer than this [m] give no cable direction: a marker swap.
MIN_SEPARATION_M = 1e-3


def _positive(name: str, value: float) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) \
            or not math.isfinite(value) or value <= 0.0:
        raise ValueError(f"StateEstimator: {name} must be a finite number > 0, got {value!r}")
    return float(value)


class StateEstimator:
    """Per-frame state estimator for the slung-load system (see the module docstring).

    Args (keyword-only):
        cable_length: configured cable length ``l`` [m], > 0.
        vel_filter: ``"kalman"`` (default) or ``"lowpass"``, for velocities/accelerations.
        lowpass_cutoff_hz: [Hz] cutoff of the ``"lowpass"`` translational filter.
        accel_sigma: [m/s^2/sqrt(s)] Kalman jerk-noise intensity (acceleration random walk
            sigma after 1 s).
        pos_sigma: [m] Kalman position measurement sigma per axis.
        att_sigma_rad: [rad] Kalman attitude measurement sigma per axis.
        taut_tolerance: [m] ``taut`` iff ``|p_L - p_Q|`` is within this of ``cable_length``.
        rate_filter: ``"kalman"`` or ``"lowpass"`` for the body rate; None -> ``vel_filter``.
        rate_cutoff_hz: [Hz] cutoff of the ``"lowpass"`` body-rate filter; None ->
            ``lowpass_cutoff_hz``.
        ang_accel_sigma: [rad/s^2/sqrt(s)] attitude Kalman angular-jerk noise intensity
            (angular acceleration random-walk sigma after 1 s).

    The first frame returns zero velocities, accelerations and body rate; ``samples_seen``
    tells how many frames have been accepted since construction or ``reset()``.
    """

    __slots__ = ("cable_length", "vel_filter", "rate_filter", "taut_tolerance",
                 "_translation", "_rate", "_t_prev", "_n")

    def __init__(self, *, cable_length: float, vel_filter: str = "kalman",
                 lowpass_cutoff_hz: float = 20.0, accel_sigma: float = 5.0,
                 pos_sigma: float = 5e-4, att_sigma_rad: float = math.radians(0.2),
                 taut_tolerance: float = 0.03, rate_filter: str | None = None,
                 rate_cutoff_hz: float | None = None, ang_accel_sigma: float = 20.0) -> None:
        self.cable_length = _positive("cable_length", cable_length)
        if vel_filter not in VEL_FILTERS:
            raise ValueError(f"StateEstimator: vel_filter must be one of {VEL_FILTERS}, "
                             f"got {vel_filter!r}")
        rate_filter = vel_filter if rate_filter is None else rate_filter
        if rate_filter not in VEL_FILTERS:
            raise ValueError(f"StateEstimator: rate_filter must be one of {VEL_FILTERS}, "
                             f"got {rate_filter!r}")
        self.vel_filter = vel_filter
        self.rate_filter = rate_filter
        cutoff = _positive("lowpass_cutoff_hz", lowpass_cutoff_hz)
        rate_cutoff = cutoff if rate_cutoff_hz is None else _positive("rate_cutoff_hz",
                                                                      rate_cutoff_hz)
        if isinstance(taut_tolerance, bool) or not isinstance(taut_tolerance, (int, float)) \
                or not math.isfinite(taut_tolerance) or taut_tolerance < 0.0:
            raise ValueError("StateEstimator: taut_tolerance must be a finite number >= 0, "
                             f"got {taut_tolerance!r}")
        self.taut_tolerance = float(taut_tolerance)
        self._translation: BackwardDifferenceLowpass | ConstantAccelerationKalman
        if vel_filter == "kalman":
            self._translation = ConstantAccelerationKalman(_positive("accel_sigma", accel_sigma),
                                                           _positive("pos_sigma", pos_sigma))
        else:
            self._translation = BackwardDifferenceLowpass(cutoff)
        self._rate: LogMapLowpassRate | AttitudeKalman
        if rate_filter == "kalman":
            self._rate = AttitudeKalman(_positive("ang_accel_sigma", ang_accel_sigma),
                                            _positive("att_sigma_rad", att_sigma_rad))
        else:
            self._rate = LogMapLowpassRate(rate_cutoff)
        self._t_prev: float | None = None
        self._n = 0

    @property
    def samples_seen(self) -> int:
        """Frames accepted since construction or the last ``reset()``."""
        return self._n

    def reset(self) -> None:
        """Forget all history (e.g. after a long mocap outage); the next frame starts afresh."""
        self._translation.reset()
        self._rate.reset()
        self._t_prev = None
        self._n = 0

    def update(self, frame: MocapFrame) -> EstimatedState:
        """Fold in one frame and return the state at ``frame.t_capture``.

        Raises ``BadSampleError`` (state untouched) if the stamp does not increase, any value
        is non-finite, the quaternion is not unit (tolerance ``QUAT_NORM_TOL``) or the load
        is within ``MIN_SEPARATION_M`` of the vehicle.
        """
        if not isinstance(frame, MocapFrame):
            raise TypeError(f"StateEstimator.update: expected MocapFrame, "
                            f"got {type(frame).__name__}")
        # ---- validate everything before touching any filter state ----
        t = frame.t_capture
        t_prev = self._t_prev
        zl = frame.p_load_ned.tolist()
        zq = frame.p_quad_ned.tolist()
        qw, qx, qy, qz = frame.quat_ned_frd.tolist()
        if not math.isfinite(t + sum(zl) + sum(zq) + qw + qx + qy + qz):
            raise BadSampleError(f"non-finite mocap frame at t={t!r}: p_load_ned={zl}, "
                                 f"p_quad_ned={zq}, quat_ned_frd={[qw, qx, qy, qz]}")
        if t_prev is not None and not t > t_prev:
            raise BadSampleError(f"capture stamp {t:.6f} s is not after the previous "
                                 f"{t_prev:.6f} s (dt {1e3 * (t - t_prev):.3f} ms)")
        norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise BadSampleError(f"quat_ned_frd at t={t:.6f} s: expected unit norm "
                                 f"(tol {QUAT_NORM_TOL:g}), got norm {norm:.9g}")
        dx, dy, dz = zl[0] - zq[0], zl[1] - zq[1], zl[2] - zq[2]
        if dx * dx + dy * dy + dz * dz < MIN_SEPARATION_M * MIN_SEPARATION_M:
            raise BadSampleError(f"load within {MIN_SEPARATION_M} m of the vehicle at "
                                 f"t={t:.6f} s (marker swap?): p_load_ned={zl}, p_quad_ned={zq}")
        inv_norm = 1.0 / norm
        q_meas = (qw * inv_norm, qx * inv_norm, qy * inv_norm, qz * inv_norm)

        # ---- filters ----
        dt = 0.0 if t_prev is None else t - t_prev
        p, v, a = self._translation.update(dt, zl + zq)
        q_est, (wx, wy, wz) = self._rate.update(dt, q_meas)
        self._t_prev = t
        self._n += 1

        # ---- cable (DESIGN §5) ----
        dx, dy, dz = p[0] - p[3], p[1] - p[4], p[2] - p[5]
        length = math.sqrt(dx * dx + dy * dy + dz * dz)
        if length < 0.5 * MIN_SEPARATION_M:  # filtered positions crossed: use the raw ones
            dx, dy, dz = zl[0] - zq[0], zl[1] - zq[1], zl[2] - zq[2]
            length = math.sqrt(dx * dx + dy * dy + dz * dz)
        inv_len = 1.0 / length
        cx, cy, cz = dx * inv_len, dy * inv_len, dz * inv_len
        rvx, rvy, rvz = v[0] - v[3], v[1] - v[4], v[2] - v[5]
        along = cx * rvx + cy * rvy + cz * rvz
        inv_l = 1.0 / self.cable_length
        qdx = (rvx - along * cx) * inv_l  # Pi_perp_q x = x - q (q . x)
        qdy = (rvy - along * cy) * inv_l
        qdz = (rvz - along * cz) * inv_l
        taut = abs(length - self.cable_length) <= self.taut_tolerance

        # ---- pack: one read-only buffer, views per field ----
        return EstimatedState.from_floats(t, p + v + a + list(quat_to_R9(q_est)) + [
            wx, wy, wz, cx, cy, cz, qdx, qdy, qdz,
            cy * qdz - cz * qdy, cz * qdx - cx * qdz, cx * qdy - cy * qdx,  # q x q_dot
        ], length, taut)
