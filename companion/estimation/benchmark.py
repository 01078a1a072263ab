"""Accuracy and speed measurements of the estimator (a benchmark, not a test).

``filter_comparison`` runs each filter over the same synthetic stream
(``synthetic.slung_lissajous_truth`` + ``sample_frames``) and scores RMS errors and lags;
``time_update`` measures ``StateEstimator.update``; ``time_kalman_variants`` compares the
pure-float 6-axis Kalman step with the same step as numpy array ops (why the filter is
written on floats). ``python -m companion.estimation.benchmark`` prints a report; the lead can
wire ``report()`` into ``companion bench``.
"""

from __future__ import annotations

import platform
import sys
import time
from dataclasses import dataclass

import numpy as np

from companion.estimation.estimator import StateEstimator
from companion.estimation.synthetic import MotionTruth, sample_frames, slung_lissajous_truth
from companion.estimation.translation import ConstantAccelerationKalman
from companion.estimation.types import EstimatedState, MocapFrame
from slungload_core.geometry.so3 import quat_to_R

MOCAP_RATE_HZ = 100.0
LAG_GRID_S = np.arange(0.0, 0.0605, 0.0005)


@dataclass(frozen=True, slots=True)
class EstimateTrace:
    """Estimator outputs stacked over a run: ``t`` (N,), vectors (N, 3), quaternions (N, 4)."""

    t: np.ndarray
    p_L_ned: np.ndarray
    v_L_ned: np.ndarray
    a_L_ned: np.ndarray
    p_Q_ned: np.ndarray
    v_Q_ned: np.ndarray
    a_Q_ned: np.ndarray
    R_ned_frd: np.ndarray
    omega_frd: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray


_STATE_FIELD = {"q": "q_ned", "q_dot": "q_dot_ned"}  # trace column -> EstimatedState field


def run_estimator(estimator: StateEstimator, frames: list[MocapFrame]) -> EstimateTrace:
    """Feed ``frames`` in order; stack the outputs."""
    states: list[EstimatedState] = [estimator.update(f) for f in frames]

    def stack(name: str) -> np.ndarray:
        return np.array([getattr(s, _STATE_FIELD.get(name, name)) for s in states])

    return EstimateTrace(t=np.array([s.t for s in states]),
                         **{name: stack(name) for name in EstimateTrace.__slots__ if name != "t"})


def rms_norm(err: np.ndarray) -> float:
    """RMS of the Euclidean norm of rows of ``err`` (N, 3)."""
    return float(np.sqrt(np.mean(np.sum(err * err, axis=-1))))


def best_lag(t: np.ndarray, estimate: np.ndarray, truth_at, field: str) -> tuple[float, float]:
    """``(lag [s], rms)`` minimizing ``rms(estimate(t) - truth(t - lag))`` over ``LAG_GRID_S``."""
    scores = [rms_norm(estimate - getattr(truth_at(t - lag), field)) for lag in LAG_GRID_S]
    k = int(np.argmin(scores))
    return float(LAG_GRID_S[k]), float(scores[k])


def attitude_error_rms_deg(R_est: np.ndarray, quat_true: np.ndarray) -> float:
    """RMS rotation angle [deg] between estimated R (N, 3, 3) and true quaternions (N, 4)."""
    R_true = quat_to_R(quat_true)
    cos = (np.einsum("nij,nij->n", R_est, R_true) - 1.0) / 2.0
    return float(np.degrees(np.sqrt(np.mean(np.arccos(np.clip(cos, -1.0, 1.0)) ** 2))))


@dataclass(frozen=True, slots=True)
class FilterScore:
    """Errors of one filter configuration over the scoring window (RMS of 3-vector norms)."""

    label: str
    p_L_rms: float       # [m] position output error (raw for lowpass, posterior for kalman)
    v_L_rms: float       # [m/s]
    v_Q_rms: float       # [m/s]
    v_lag_s: float       # [s] shift best aligning v_L, v_Q with the truth
    a_L_rms: float       # [m/s^2]
    a_Q_rms: float       # [m/s^2]
    omega_rms: float     # [rad/s]
    omega_lag_s: float   # [s]
    att_rms_deg: float   # [deg] attitude output error
    q_dot_rms: float     # [1/s]


def score(label: str, trace: EstimateTrace, truth_at, t_start: float = 2.0) -> FilterScore:
    """Score ``trace`` against the analytic ``truth_at(t) -> MotionTruth`` for t >= t_start."""
    m = trace.t >= t_start
    t = trace.t[m]
    tr = truth_at(t)

    def vel(t_shifted: np.ndarray) -> np.ndarray:
        shifted = truth_at(t_shifted)
        return np.concatenate([shifted.v_L_ned, shifted.v_Q_ned], axis=1)

    v_est = np.concatenate([trace.v_L_ned[m], trace.v_Q_ned[m]], axis=1)
    lags = [rms_norm(v_est - vel(t - lag)) for lag in LAG_GRID_S]
    v_lag = float(LAG_GRID_S[int(np.argmin(lags))])
    omega_lag, _ = best_lag(t, trace.omega_frd[m], truth_at, "omega_frd")
    return FilterScore(
        label=label,
        p_L_rms=rms_norm(trace.p_L_ned[m] - tr.p_L_ned),
        v_L_rms=rms_norm(trace.v_L_ned[m] - tr.v_L_ned),
        v_Q_rms=rms_norm(trace.v_Q_ned[m] - tr.v_Q_ned),
        v_lag_s=v_lag,
        a_L_rms=rms_norm(trace.a_L_ned[m] - tr.a_L_ned),
        a_Q_rms=rms_norm(trace.a_Q_ned[m] - tr.a_Q_ned),
        omega_rms=rms_norm(trace.omega_frd[m] - tr.omega_frd),
        omega_lag_s=omega_lag,
        att_rms_deg=attitude_error_rms_deg(trace.R_ned_frd[m], tr.quat_ned_frd),
        q_dot_rms=rms_norm(trace.q_dot[m] - tr.q_dot),
    )


DEFAULT_CONFIGS: tuple[tuple[str, dict], ...] = (
    ("lowpass 20 Hz", {"vel_filter": "lowpass", "lowpass_cutoff_hz": 20.0}),
    ("lowpass 10 Hz", {"vel_filter": "lowpass", "lowpass_cutoff_hz": 10.0}),
    ("lowpass 5 Hz", {"vel_filter": "lowpass", "lowpass_cutoff_hz": 5.0}),
    ("kalman 5 / 20 (default)", {"vel_filter": "kalman"}),
    ("kalman 2 / 10", {"vel_filter": "kalman", "accel_sigma": 2.0, "ang_accel_sigma": 10.0}),
    ("kalman 20 / 80", {"vel_filter": "kalman", "accel_sigma": 20.0, "ang_accel_sigma": 80.0}),
)


def lissajous_stream(duration_s: float = 60.0, seed: int = 1, cable_length: float = 1.0,
                     drop_fraction: float = 0.005) -> tuple[list[MocapFrame], object]:
    """Frames of the synthetic Lissajous motion at 100 Hz, and its ``truth_at(t)``."""
    t = np.arange(int(round(duration_s * MOCAP_RATE_HZ))) / MOCAP_RATE_HZ

    def truth_at(tt: np.ndarray) -> MotionTruth:
        return slung_lissajous_truth(tt, cable_length=cable_length)

    frames, _ = sample_frames(truth_at(t), drop_fraction=drop_fraction, seed=seed)
    return frames, truth_at


def filter_comparison(configs=DEFAULT_CONFIGS, duration_s: float = 60.0,
                      seed: int = 1) -> list[FilterScore]:
    """Score every ``(label, StateEstimator kwargs)`` in ``configs`` on the same stream."""
    frames, truth_at = lissajous_stream(duration_s, seed)
    return [score(label, run_estimator(StateEstimator(cable_length=1.0, **kw), frames), truth_at)
            for label, kw in configs]


def time_update(vel_filter: str, n: int = 20000) -> tuple[float, float]:
    """``(median, p99)`` [us] of ``StateEstimator.update`` over ``n`` Lissajous frames."""
    frames, _ = lissajous_stream(duration_s=n / MOCAP_RATE_HZ, drop_fraction=0.005)
    est = StateEstimator(cable_length=1.0, vel_filter=vel_filter)
    dts = np.empty(len(frames))
    clock = time.perf_counter
    for i, f in enumerate(frames):
        t0 = clock()
        est.update(f)
        dts[i] = clock() - t0
    return float(np.median(dts) * 1e6), float(np.percentile(dts, 99) * 1e6)


class NumpyKalmanBank:
    """Reference: the same filter as ``ConstantAccelerationKalman`` with a (3, 6) numpy state.

    Kept only to measure the numpy alternative (and to cross-check the float version in the
    tests); ``ConstantAccelerationKalman`` is what the estimator uses.
    """

    def __init__(self, accel_sigma: float, pos_sigma: float) -> None:
        self._cov = ConstantAccelerationKalman(accel_sigma, pos_sigma)  # covariance/gain
        self.x: np.ndarray | None = None

    def update(self, dt: float, z: np.ndarray) -> np.ndarray:
        """Advance with positions ``z`` (6,); returns the (3, 6) state [p; v; a]."""
        if self.x is None:
            self._cov.update(dt, [0.0] * 6)
            self.x = np.vstack([z, np.zeros(6), np.zeros(6)])
            return self.x
        P_prior = self._cov.covariance
        self._cov.update(dt, [0.0] * 6)
        k = self._gain(P_prior, dt)
        h = 0.5 * dt * dt
        F = np.array([[1.0, dt, h], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        x = F @ self.x
        self.x = x + np.outer(k, z - x[0])
        return self.x

    def _gain(self, P: tuple, dt: float) -> np.ndarray:
        P_full = np.array([[P[0], P[1], P[2]], [P[1], P[3], P[4]], [P[2], P[4], P[5]]])
        h = 0.5 * dt * dt
        F = np.array([[1.0, dt, h], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        s2 = self._cov.accel_sigma ** 2
        Q = s2 * np.array([[dt ** 5 / 20, dt ** 4 / 8, dt ** 3 / 6],
                           [dt ** 4 / 8, dt ** 3 / 3, dt ** 2 / 2],
                           [dt ** 3 / 6, dt ** 2 / 2, dt]])
        M = F @ P_full @ F.T + Q
        return M[:, 0] / (M[0, 0] + self._cov.pos_sigma ** 2)


def time_kalman_variants(n: int = 20000) -> dict[str, float]:
    """Median [us] of one 6-axis state predict+update step: floats vs numpy (3, 6) arrays."""
    rng = np.random.default_rng(0)
    z_arr = rng.normal(size=(n, 6))
    z_lists = z_arr.tolist()
    k0, k1, k2, dt = 0.5, 10.0, 300.0, 0.01
    state = [[0.0] * 6, [0.0] * 6, [0.0] * 6]

    def floats(z: list[float]) -> None:
        h = 0.5 * dt * dt
        ps, vs, as_ = state
        for i in range(6):
            ai = as_[i]
            vi = vs[i] + dt * ai
            pi = ps[i] + dt * vs[i] + h * ai
            y = z[i] - pi
            ps[i] = pi + k0 * y
            vs[i] = vi + k1 * y
            as_[i] = ai + k2 * y

    x = np.zeros((3, 6))
    k = np.array([k0, k1, k2])

    def arrays(z: np.ndarray) -> np.ndarray:
        h = 0.5 * dt * dt
        F = np.array([[1.0, dt, h], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        xp = F @ x
        return xp + np.outer(k, z - xp[0])

    out = {}
    for name, fn, data in (("floats", floats, z_lists), ("numpy", arrays, z_arr)):
        dts = np.empty(n)
        for i in range(n):
            t0 = time.perf_counter()
            fn(data[i])
            dts[i] = time.perf_counter() - t0
        out[name] = float(np.median(dts) * 1e6)
    return out


def report() -> str:
    """Human-readable benchmark report (accuracy table, timings, machine)."""
    lines = [f"machine: {platform.processor() or platform.machine()}, "
             f"python {platform.python_version()}, numpy {np.__version__}",
             f"{'filter':24s} {'v_L':>7s} {'v_Q':>7s} {'lag':>5s} {'a_L':>7s} {'a_Q':>7s} "
             f"{'omega':>6s} {'lag':>5s} {'att':>6s} {'q_dot':>6s}",
             f"{'':24s} {'[m/s]':>7s} {'[m/s]':>7s} {'[ms]':>5s} {'[m/s2]':>7s} {'[m/s2]':>7s} "
             f"{'[r/s]':>6s} {'[ms]':>5s} {'[deg]':>6s} {'[1/s]':>6s}"]
    for s in filter_comparison():
        lines.append(f"{s.label:24s} {s.v_L_rms:7.4f} {s.v_Q_rms:7.4f} {1e3 * s.v_lag_s:5.1f} "
                     f"{s.a_L_rms:7.3f} {s.a_Q_rms:7.3f} {s.omega_rms:6.3f} "
                     f"{1e3 * s.omega_lag_s:5.1f} {s.att_rms_deg:6.3f} {s.q_dot_rms:6.4f}")
    for vf in ("kalman", "lowpass"):
        med, p99 = time_update(vf)
        lines.append(f"update() {vf:8s} median {med:6.1f} us  p99 {p99:6.1f} us")
    kv = time_kalman_variants()
    lines.append(f"6-axis Kalman state step: floats {kv['floats']:.2f} us, "
                 f"numpy {kv['numpy']:.2f} us (median)")
    return "\n".join(lines)


if __name__ == "__main__":
    sys.stdout.write(report() + "\n")
