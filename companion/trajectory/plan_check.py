"""Preflight plan check: is a load trajectory flyable within the geofence, the thrust limits and
the tilt limit along its whole length? Pure (no I/O, no clock): the runtime calls it before
take-off (companion.runtime.plan), the in-process sim before its flight.

Nominal flight by differential flatness of the quadrotor–cable–load (DESIGN.md §3–4: NED,
gravity +g e3, q the cable direction from the vehicle to the load, x_Q = x_L − ℓ q), from the
load reference and its derivatives a_L, j_L, s_L (rows 2..4 of ``p_ned_derivs``):

  load:            m_L a_L = m_L g e3 − T q          ⇒  T q = m_L (g e3 − a_L) =: m_L n
                   q = n / ‖n‖,  T = m_L ‖n‖  (tension [N]; the cable only pulls: T ≥ 0)
  cable (4):       with r = ‖n‖, ṅ = −j_L, n̈ = −s_L:
                   ṙ = q·ṅ,  q̇ = (ṅ − ṙ q)/r,  r̈ = q̇·ṅ + q·n̈,  q̈ = (n̈ − r̈ q − 2 ṙ q̇)/r
                   (from n = r q, differentiated twice)
  vehicle:         x_Q = x_L − ℓ q,  a_Q = a_L − ℓ q̈
                   m_Q a_Q = m_Q g e3 + F + T q  ⇒  F = m_Q (a_Q − g e3) − T q  (thrust vector)
  thrust, tilt:    f = ‖F‖ (16) with the body z axis along −F/‖F‖ (15); tilt = the angle
                   between body z and world down, acos(−F_z/‖F‖).

Check: a hover (a_L = 0) gives q = e3, T = m_L g, F = −(m_Q + m_L) g e3, f = m_T g, tilt 0.
Substituting F_c = m_T(a_L − g e3) (the controller's (9) on the reference) shows
F = F_c − m_Q ℓ q̈ = F_c + m_Q ℓ(‖ω_L‖² q + q × ω̇_L), the controller's (13) on the nominal
state with q = q^d and Δ̄ = 0 (companion.control.slungload); tests/unit/trajectory/
test_plan_check.py compares the two on a circle.

The path is sampled every ``dt`` [s] (default 10 ms) from 0 to ``duration`` inclusive; each
limit reports its worst sample, the first violating one and its margin. Vectorized over the
samples (numpy): a 60 s Lissajous (6001 samples) checks in ~50 ms, ~95 % of it in ``sample(t)``.
What it does not see: the transients of the controller (a start off the reference, an outage's
re-join), the mission's own moves (to the trajectory's start and back, planned in flight from
where the load is, at ``mission.move_speed``), and the plant's impairments (the model's masses
and the configured limits only).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from companion.trajectory.reference import Trajectory

DEFAULT_DT_S = 0.01
"""[s] sampling step of the check."""

SLACK_TENSION_FRACTION = 0.1
"""A nominal tension below this fraction of the hanging weight m_L g is refused: the cable
would go (nearly) slack, where the model (3)–(5) and the controller do not hold."""

_AXES = "xyz"


@dataclass(frozen=True, slots=True)
class PlanLimits:
    """What the check needs (the controller's *model*, not a plant's truth), SI units.

    m_Q, m_L [kg], cable_length ℓ [m], g [m/s²]; fence_min_ned, fence_max_ned [m] (NED box, both
    bodies, bounds inclusive); thrust_min_n, thrust_max_n [N] the nominal thrust's range, with
    the config keys that set them (``thrust_max_key``: the binding one of safety.thrust_max_n and
    vehicle.max_thrust); max_tilt_deg [deg].
    """

    m_Q: float
    m_L: float
    cable_length: float
    g: float
    fence_min_ned: tuple[float, float, float]
    fence_max_ned: tuple[float, float, float]
    thrust_min_n: float
    thrust_max_n: float
    max_tilt_deg: float
    thrust_min_key: str = "safety.thrust_min_n"
    thrust_max_key: str = "safety.thrust_max_n"

    def __post_init__(self) -> None:
        for name in ("m_Q", "m_L", "cable_length", "g", "max_tilt_deg"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"PlanLimits.{name}: expected a finite number > 0, got {v!r}")
        if not all(lo <= hi for lo, hi in zip(self.fence_min_ned, self.fence_max_ned, strict=True)):
            raise ValueError(f"PlanLimits: fence_min_ned {self.fence_min_ned} must be <= fence_max_ned "
                             f"{self.fence_max_ned} on every axis")
        if not self.thrust_min_n <= self.thrust_max_n:
            raise ValueError(f"PlanLimits: thrust_min_n {self.thrust_min_n} N > thrust_max_n {self.thrust_max_n} N")


@dataclass(frozen=True, slots=True)
class NominalFlight:
    """The nominal flight at sample times ``t`` [s], shape (N,): load and vehicle positions
    ``p_L_ned``, ``p_Q_ned`` [m] (N, 3), cable direction ``q`` (N, 3) and its rate ``q_dot``
    [1/s] (N, 3; the cable's angular velocity is ω_L = q × q̇), tension ``tension_n`` [N]
    (N,), thrust vector ``F_ned`` [N] (N, 3), thrust ``thrust_n`` [N] (N,), tilt ``tilt_deg``
    [deg] (N,)."""

    t: np.ndarray
    p_L_ned: np.ndarray
    p_Q_ned: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray
    tension_n: np.ndarray
    F_ned: np.ndarray
    thrust_n: np.ndarray
    tilt_deg: np.ndarray


@dataclass(frozen=True, slots=True)
class PlanReport:
    """The verdict: ``failures`` (one line per violated limit, the first violating sample; empty:
    the plan is flyable) and ``margins`` (one line per limit, the worst sample and its margin)."""

    duration_s: float
    samples: int
    failures: tuple[str, ...]
    margins: tuple[str, ...] = field(default=())

    @property
    def ok(self) -> bool:
        return not self.failures

    def reason(self) -> str:
        """One line: the failures joined (empty when ok)."""
        return "; ".join(self.failures)

    def summary(self) -> str:
        """One line: ok or refused, and the margins (the failures are `reason`)."""
        head = "plan ok" if self.ok else f"plan refused ({len(self.failures)} limit(s) violated)"
        return f"{head} over {self.duration_s:.1f} s, {self.samples} samples: " + ", ".join(self.margins)


def sample_times(duration: float, dt: float = DEFAULT_DT_S) -> np.ndarray:
    """0, dt, 2 dt, … and ``duration`` itself [s]."""
    if not (math.isfinite(duration) and duration >= 0.0):
        raise ValueError(f"duration: expected a finite number >= 0 s, got {duration!r}")
    if not (math.isfinite(dt) and dt > 0.0):
        raise ValueError(f"dt: expected a finite number > 0 s, got {dt!r}")
    n = int(math.floor(duration / dt + 1e-9))
    t = np.arange(n + 1) * dt
    return t if t[-1] >= duration else np.append(t, duration)


def derivative_rows(traj: Trajectory, t: npt.ArrayLike) -> np.ndarray:
    """``traj.sample(t).p_ned_derivs`` rows 0..4 at each time: shape (N, 5, 3) [m/s^k, NED]."""
    ts = np.asarray(t, dtype=float).ravel()
    out = np.empty((ts.size, 5, 3))
    for i, ti in enumerate(ts.tolist()):
        out[i] = traj.sample(ti).p_ned_derivs[:5]
    return out


def nominal_flight(lim: PlanLimits, t: npt.ArrayLike, rows: npt.ArrayLike) -> NominalFlight:
    """The flatness map of the module docstring on load derivatives ``rows`` (N, ≥5, 3)
    (position, velocity, acceleration, jerk, snap; NED) at times ``t`` [s] (N,)."""
    P = np.asarray(rows, dtype=float)
    if P.ndim != 3 or P.shape[1] < 5 or P.shape[2] != 3:
        raise ValueError(f"rows: expected shape (N, >=5, 3), got {P.shape}")
    ts = np.asarray(t, dtype=float).ravel()
    if ts.shape[0] != P.shape[0]:
        raise ValueError(f"t: expected {P.shape[0]} times, got {ts.shape[0]}")
    e3 = np.array([0.0, 0.0, 1.0])
    g, ell = lim.g, lim.cable_length
    x_L, a_L, j_L, s_L = P[:, 0], P[:, 2], P[:, 3], P[:, 4]
    n = g * e3 - a_L                         # T q / m_L
    nd, ndd = -j_L, -s_L
    r = np.linalg.norm(n, axis=1)
    r_safe = np.where(r > 0.0, r, 1.0)  # r = 0 (free fall): refused by the tension check below
    q = n / r_safe[:, None]
    rd = np.einsum("ij,ij->i", q, nd)
    qd = (nd - rd[:, None] * q) / r_safe[:, None]
    rdd = np.einsum("ij,ij->i", qd, nd) + np.einsum("ij,ij->i", q, ndd)
    qdd = (ndd - rdd[:, None] * q - 2.0 * rd[:, None] * qd) / r_safe[:, None]
    tension = lim.m_L * r
    p_Q = x_L - ell * q                      # x_Q = x_L − ℓ q
    a_Q = a_L - ell * qdd
    F = lim.m_Q * (a_Q - g * e3) - tension[:, None] * q
    f = np.linalg.norm(F, axis=1)
    cos_tilt = np.clip(-F[:, 2] / np.where(f > 0.0, f, 1.0), -1.0, 1.0)
    return NominalFlight(ts, x_L.copy(), p_Q, q, qd, tension, F, f, np.degrees(np.arccos(cos_tilt)))


def check_plan(traj: Trajectory, lim: PlanLimits, *, dt: float = DEFAULT_DT_S) -> PlanReport:
    """Check ``traj`` from 0 to ``traj.duration`` every ``dt`` [s] against ``lim``.

    A trajectory that holds still after a known time (a ``companion goto`` hold of unbounded
    length) says so with an attribute ``plan_horizon_s`` [s]: then it is sampled up to that time
    and at its end only (what is after the horizon is what is at it)."""
    duration = float(traj.duration)
    horizon = min(duration, float(getattr(traj, "plan_horizon_s", duration)))
    t = sample_times(horizon, dt)
    if duration > horizon:
        t = np.append(t, duration)
    nom = nominal_flight(lim, t, derivative_rows(traj, t))
    return judge(nom, lim, duration)


def judge(nom: NominalFlight, lim: PlanLimits, duration_s: float) -> PlanReport:
    """The failures and margins of a nominal flight (`check_plan`)."""
    failures: list[str] = []
    margins: list[str] = []
    t = nom.t

    # geofence, both bodies: the margin of a sample is its distance inside the nearest face
    lo, hi = np.asarray(lim.fence_min_ned), np.asarray(lim.fence_max_ned)
    worst: tuple[float, str, float] | None = None
    for body, p in (("load", nom.p_L_ned), ("vehicle", nom.p_Q_ned)):
        inside = np.minimum(p - lo, hi - p)  # (N, 3) [m], < 0 outside
        m = inside.min(axis=1)
        k = int(np.argmin(m))
        if worst is None or m[k] < worst[0]:
            worst = (float(m[k]), body, float(t[k]))
        bad = np.flatnonzero(m < 0.0)
        if bad.size:
            i = int(bad[0])
            ax = int(np.argmin(inside[i]))
            below = p[i, ax] < lo[ax]
            bound, key = (lo[ax], "fence_min_ned") if below else (hi[ax], "fence_max_ned")
            failures.append(
                f"t = {t[i]:.2f} s: {body} at {_xyz(p[i])} NED leaves the fence: {_AXES[ax]} = {p[i, ax]:.2f} "
                f"{'<' if below else '>'} safety.{key}[{ax}] = {bound:g} m (by {-inside[i, ax]:.2f} m; "
                f"worst {-m[k]:.2f} m at t = {t[k]:.2f} s)")
    assert worst is not None
    margins.append(f"fence margin {worst[0]:.2f} m ({worst[1]} at t = {worst[2]:.2f} s)")

    # thrust, both bounds
    f = nom.thrust_n
    k_hi, k_lo = int(np.argmax(f)), int(np.argmin(f))
    bad = np.flatnonzero(f > lim.thrust_max_n)
    if bad.size:
        i = int(bad[0])
        failures.append(f"t = {t[i]:.2f} s: nominal thrust {f[i]:.2f} N > {lim.thrust_max_key} {lim.thrust_max_n:g} N "
                        f"(by {f[i] - lim.thrust_max_n:.3f} N; peak {f[k_hi]:.2f} N at t = {t[k_hi]:.2f} s)")
    bad = np.flatnonzero(f < lim.thrust_min_n)
    if bad.size:
        i = int(bad[0])
        failures.append(f"t = {t[i]:.2f} s: nominal thrust {f[i]:.2f} N < {lim.thrust_min_key} {lim.thrust_min_n:g} N "
                        f"(by {lim.thrust_min_n - f[i]:.3f} N; lowest {f[k_lo]:.2f} N at t = {t[k_lo]:.2f} s)")
    margins.append(f"thrust {f[k_lo]:.2f}..{f[k_hi]:.2f} N within [{lim.thrust_min_n:g}, {lim.thrust_max_n:g}] N "
                   f"(margin {min(lim.thrust_max_n - f[k_hi], f[k_lo] - lim.thrust_min_n):.2f} N)")

    # tilt
    tilt = nom.tilt_deg
    k = int(np.argmax(tilt))
    bad = np.flatnonzero(tilt > lim.max_tilt_deg)
    if bad.size:
        i = int(bad[0])
        failures.append(f"t = {t[i]:.2f} s: nominal tilt {tilt[i]:.1f}° > safety.max_tilt_deg {lim.max_tilt_deg:g}° "
                        f"(by {tilt[i] - lim.max_tilt_deg:.1f}°; peak {tilt[k]:.1f}° at t = {t[k]:.2f} s)")
    margins.append(f"tilt <= {tilt[k]:.1f}° of {lim.max_tilt_deg:g}° (margin {lim.max_tilt_deg - tilt[k]:.1f}°)")

    # the cable must stay taut
    floor = SLACK_TENSION_FRACTION * lim.m_L * lim.g
    T = nom.tension_n
    k = int(np.argmin(T))
    bad = np.flatnonzero(T < floor)
    if bad.size:
        i = int(bad[0])
        failures.append(f"t = {t[i]:.2f} s: nominal cable tension {T[i]:.3f} N < {floor:.3f} N "
                        f"({SLACK_TENSION_FRACTION:g} m_L g): the load falls faster than the cable can follow "
                        f"(load acceleration {_xyz(nom_accel(nom, lim, i))} m/s² NED)")
    margins.append(f"tension >= {T[k]:.3f} N")
    return PlanReport(duration_s, int(t.size), tuple(failures), tuple(margins))


def nom_accel(nom: NominalFlight, lim: PlanLimits, i: int) -> np.ndarray:
    """The load's acceleration [m/s², NED] at sample ``i``, back from T q = m_L (g e3 − a_L)."""
    a: np.ndarray = np.array([0.0, 0.0, lim.g]) - float(nom.tension_n[i]) / lim.m_L * nom.q[i]
    return a


def _xyz(p: Sequence[float] | np.ndarray) -> str:
    return "(" + ", ".join(f"{float(v):.2f}" for v in p) + ")"
