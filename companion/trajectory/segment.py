"""Point-to-point moves and time-shifted references for the flight sequence.

``make_segment(p0, p1, duration, yaw)``: a straight move from ``p0`` to ``p1`` (NED [m]) that
starts and ends at rest with derivatives 1..6 zero, flown through the same C^6 time warp as the
trajectories (``timewarp.py``) with ``blend_time = duration / 2``: the path speed ramps up over
the first half and down over the second, so tau runs 0 → duration/2 and the line is
``p(tau) = p0 + (p1 − p0) · tau / (duration/2)``. Peak speed ``2‖p1 − p0‖ / duration``.
Used for take-off climbs, moves to the trajectory start, the landing approach and descents.

``Shifted(traj, t0)``: ``traj`` started at time ``t0`` of the caller's clock (its
``sample(t)`` is ``traj.sample(t − t0)`` relabelled with ``t``), so a mission can start a
trajectory at whatever time the previous phase ended.

``Brake``: a stop from motion (the vehicle-only landing after a long outage). ``Rejoin``: a
running reference picked up again from where the load actually is after a short outage, a C^6
blend back onto it.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence

import numpy as np
import numpy.typing as npt

from companion.trajectory.reference import RefJet, Trajectory
from companion.trajectory.timewarp import TimeWarp
from companion.trajectory.warped import WarpedTrajectory
from slungload_core.maths import G

_Z6 = (0.0,) * 6


class LinePath:
    """``p0 + (p1 − p0) tau / L`` and heading ``yaw0 + (yaw1 − yaw0) tau / L`` [rad] (jets in tau)."""

    __slots__ = ("_p0", "_u", "_yaw0", "_w")

    def __init__(self, p0: Iterable[float], p1: Iterable[float], length_tau: float, yaw0: float, yaw1: float) -> None:
        self._p0 = tuple(float(v) for v in p0)
        self._u = tuple((float(b) - float(a)) / length_tau for a, b in zip(p0, p1, strict=True))
        self._yaw0, self._w = float(yaw0), (float(yaw1) - float(yaw0)) / length_tau

    def jet(self, tau: float) -> tuple[tuple[float, ...], ...]:
        p0, u = self._p0, self._u
        yaw = (self._yaw0 + self._w * tau, self._w) + _Z6[:5]
        return tuple((p0[i] + u[i] * tau, u[i], 0.0, 0.0, 0.0, 0.0, 0.0) for i in range(3)) + (yaw,)


def wrap_toward(yaw_from: float, yaw_to: float) -> float:
    """``yaw_to`` shifted by a multiple of 2π to within π of ``yaw_from`` (turn the short way)."""
    return yaw_from + math.remainder(yaw_to - yaw_from, 2.0 * math.pi)


def make_segment(p0: npt.ArrayLike, p1: npt.ArrayLike, duration: float, yaw: float, yaw1: float | None = None) -> WarpedTrajectory:
    """A rest-to-rest move p0 → p1 [m NED] in ``duration`` [s] (> 0), the heading turning from
    ``yaw`` to ``yaw1`` [rad] (None: constant) along the same warp, so it too starts and ends at rest."""
    p0 = np.asarray(p0, float)
    p1 = np.asarray(p1, float)
    if p0.shape != (3,) or p1.shape != (3,) or not (np.isfinite(p0).all() and np.isfinite(p1).all()):
        raise ValueError(f"segment: expected finite 3-vectors p0, p1, got {p0.tolist()}, {p1.tolist()}")
    if not (math.isfinite(duration) and duration > 0.0):
        raise ValueError(f"segment duration: expected > 0 s, got {duration!r}")
    yaw1 = yaw if yaw1 is None else yaw1
    if not (math.isfinite(yaw) and math.isfinite(yaw1)):
        raise ValueError(f"segment yaw: expected finite headings [rad], got {yaw!r}, {yaw1!r}")
    half = 0.5 * duration
    return WarpedTrajectory("segment", LinePath(p0, p1, half, yaw, yaw1), TimeWarp(duration, half))


def segment_duration(p0: npt.ArrayLike, p1: npt.ArrayLike, speed: float, min_duration: float = 0.5) -> float:
    """Duration [s] of a segment whose *mean* speed is ``speed`` [m/s] (peak is twice that)."""
    d = float(np.linalg.norm(np.asarray(p1, float) - np.asarray(p0, float)))
    return max(min_duration, d / speed)


class Shifted:
    """``traj`` started at ``t0`` [s] of the caller's clock."""

    __slots__ = ("traj", "t0", "duration", "kind")

    def __init__(self, traj: Trajectory, t0: float) -> None:
        self.traj, self.t0 = traj, float(t0)
        self.duration = traj.duration
        self.kind = getattr(traj, "kind", "")

    def sample(self, t: float) -> RefJet:
        return self.traj.sample(t - self.t0).retimed(t)

    def end_time(self) -> float:
        return self.t0 + self.duration


class Brake:
    """A stop from motion: starts at ``p0`` [m NED] moving at ``v0`` [m/s] (heading ``yaw0``
    turning at ``yaw_rate0`` [rad/s]) and comes to rest after ``duration`` T [s], having covered
    ``v0 T / 2``. With s = t/T and S = ∫σ the C^6 smoothstep integral (timewarp.py):
    p(t) = p0 + v0 T β(s), β(s) = s − S(s), so ṗ = v0 (1 − σ(s)) — the velocity starts at v0 and
    every higher derivative starts and ends at zero. Used after a mocap outage: the reference
    picks the load up where it is, as it moves, instead of snapping back to a trajectory."""

    __slots__ = ("p0", "v0", "yaw0", "r0", "T", "duration", "kind")

    def __init__(self, p0: Iterable[float], v0: Iterable[float], yaw0: float, yaw_rate0: float,
                 duration: float) -> None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"brake duration: expected > 0 s, got {duration!r}")
        self.p0 = tuple(float(v) for v in p0)
        self.v0 = tuple(float(v) for v in v0)
        self.yaw0, self.r0 = float(yaw0), float(yaw_rate0)
        self.T = self.duration = float(duration)
        self.kind = "brake"

    def _beta(self, t: float) -> tuple[float, ...]:
        """(β T, β', β''/T, ..., β^(6)/T^5): the time-derivative weights of v0."""
        from companion.trajectory.timewarp import _s_jet

        T = self.T
        if t <= 0.0:
            return (0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        if t >= T:
            return (0.5 * T, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        s = t / T
        S = _s_jet(s)  # S, S' = σ, S'' = σ', ..., S^(6)
        return (T * (s - S[0]), 1.0 - S[1]) + tuple(-S[k] * T ** (1 - k) for k in range(2, 7))

    def sample(self, t: float) -> RefJet:
        b = self._beta(t)
        p = [[self.p0[i] + self.v0[i] * b[0] for i in range(3)]]
        p += [[self.v0[i] * b[k] for i in range(3)] for k in range(1, 7)]
        yaw = [self.yaw0 + self.r0 * b[0]] + [self.r0 * b[k] for k in range(1, 7)]
        return RefJet(t, np.array(p), np.array(yaw))


class Rejoin:
    """``base`` re-joined from the load's actual state: a C^6 blend over ``duration`` T [s].

    ``base`` is a reference on the caller's clock (e.g. a `Shifted` trajectory that kept running
    through a mocap outage). At ``t0`` [s] the load is at ``p0`` [m NED] moving at ``v0`` [m/s];
    optionally its acceleration ``a0`` [m/s²] and jerk ``j0`` [m/s³] (`Rejoin.from_load` takes
    them from the cable: for a hanging load they fix the cable direction and rate the law
    wants, so matching them leaves the law no cable error at t0 either). With the offsets
    e_k = (p0, v0, a0, j0)_k − base^(k)(t0) (0 for the orders not given),
    e(t) = Σ_k e_k τ^k / k!, τ = t − t0, s = τ/T and σ the C^6 smoothstep (timewarp.py):

        r(t) = base(t) + (1 − σ(s)) e(t),
        r^(k) = base^(k) + Σ_j C(k, j) (1 − σ)^(j) e^(k−j)   (Leibniz; e^(m) = 0 for m ≥ 4),

    so r^(k)(t0) is the load's own value for the orders given and base^(k)(t0) for the others
    up to 6 (σ^(j)(0) = 0 for j = 1..6: no step in the feedforward), and r ≡ base from t0 + T on
    with every derivative 0..6 continuous there. The heading is the base's (it kept running
    too). Before ``t0`` it is ``base + e`` (not used). ``duration``/``kind`` as the base."""

    __slots__ = ("base", "t0", "T", "e", "duration", "kind")

    def __init__(self, base: Trajectory, t0: float, p0: npt.ArrayLike, v0: npt.ArrayLike, duration: float,
                 a0: npt.ArrayLike | None = None, j0: npt.ArrayLike | None = None) -> None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"rejoin duration: expected > 0 s, got {duration!r}")
        self.base, self.t0, self.T = base, float(t0), float(duration)
        r = base.sample(self.t0).p_ned_derivs
        e: list[tuple[float, ...]] = []
        for k, (name, x) in enumerate((("p0", p0), ("v0", v0), ("a0", a0), ("j0", j0))):
            if x is None:
                e.append((0.0, 0.0, 0.0))
                continue
            xa = np.asarray(x, float)
            if xa.shape != (3,) or not np.isfinite(xa).all():
                raise ValueError(f"rejoin {name}: expected a finite 3-vector [NED], got {xa.tolist()}")
            e.append(tuple((xa - r[k]).tolist()))
        self.e = tuple(e)  # e_0..e_3: the load's state minus the base's at t0, orders 0..3
        self.duration = getattr(base, "duration", 0.0)
        self.kind = getattr(base, "kind", "")

    @classmethod
    def from_load(cls, base: Trajectory, t0: float, p0: npt.ArrayLike, v0: npt.ArrayLike, q: npt.ArrayLike,
                  omega_L: npt.ArrayLike, duration: float, *,
                  max_duration: float | None = None, g: float = G, jerk: bool = False) -> "Rejoin":
        """From the load's position, velocity and cable (unit direction ``q`` vehicle → load and
        rate ``omega_L`` [rad/s], NED): the acceleration a hanging load has with that cable and
        the base's tension, a = g e3 − n q (n = ‖base'' − g e3‖, the tension per unit load mass,
        DESIGN.md §5's flat map: the law's q^d = −(a − g e3)/‖a − g e3‖ then equals q), and with
        ``jerk`` its jerk j = −ṅ q − n (ω_L × q) too (q^d's rate then is q̇).

        The duration is ``duration`` [s] or longer, up to ``max_duration`` (default 2 ×
        ``duration``), so that the blend's snap and crackle (the 4th and 5th derivatives the
        rate law's feedforward needs) stay within `REJOIN_DERIVATIVE_MAX` (bounded by
        `rejoin_bound`); the acceleration (and jerk) offsets are scaled down (λ = 1, 0.9, ..., 0)
        until that holds with the reference's excursion off the base within
        `REJOIN_EXCURSION_MAX`: the law then sees the rest of the cable error.
        Measured (SITL circle, 0.5 s blackout): matching the jerk too, its τ³ term swung the
        reference's acceleration 2 m/s² off the circle's within the blend after a flight whose
        cable was already swinging, and the vehicle tilted past 45°."""
        r = base.sample(float(t0)).p_ned_derivs
        d = r[2] - np.array([0.0, 0.0, g])
        n = float(np.linalg.norm(d))
        q_unit = np.asarray(q, float)
        q_unit = q_unit / np.linalg.norm(q_unit)
        a0 = np.array([0.0, 0.0, g]) - n * q_unit
        j0 = None
        if jerk:
            n_dot = float(d @ r[3]) / n
            j0 = -n_dot * q_unit - n * np.cross(np.asarray(omega_L, float), q_unit)
        T_max = 2.0 * duration if max_duration is None else max(duration, float(max_duration))
        offs = [float(np.linalg.norm(np.asarray(x, float) - r[k])) for k, x in enumerate((p0, v0))]
        hi = [float(np.linalg.norm(a0 - r[2])), float(np.linalg.norm(j0 - r[3])) if j0 is not None else 0.0]
        T, lam = _rejoin_duration(offs, hi, duration, T_max)
        if lam < 1.0:
            a0 = r[2] + lam * (a0 - r[2])
            j0 = None if j0 is None else r[3] + lam * (j0 - r[3])
        return cls(base, t0, p0, v0, T, a0, j0)

    @property
    def e0(self) -> tuple[float, ...]:
        """[m] the load's offset from the base at t0."""
        return self.e[0]

    @property
    def e1(self) -> tuple[float, ...]:
        """[m/s] the load's velocity offset from the base at t0."""
        return self.e[1]

    @property
    def t_end(self) -> float:
        """[s] caller's clock: from here on the reference is the base's."""
        return self.t0 + self.T

    def sample(self, t: float) -> RefJet:
        ref = self.base.sample(t)
        tau = t - self.t0
        if tau >= self.T:
            return ref
        from companion.trajectory.timewarp import sigma_jet

        sj = sigma_jet(tau / self.T)
        inv = 1.0 / self.T
        # w = 1 − σ(s) and its time derivatives w^(j) = −σ^(j) / T^j
        w = [1.0 - sj[0]] + [-sj[j] * inv ** j for j in range(1, 7)]
        e0, e1, e2, e3 = self.e
        tau2, tau3 = 0.5 * tau * tau, tau * tau * tau / 6.0
        p = ref.p_ned_derivs.tolist()
        for i in range(3):
            ed = (e0[i] + e1[i] * tau + e2[i] * tau2 + e3[i] * tau3,  # e and its derivatives
                  e1[i] + e2[i] * tau + e3[i] * tau2, e2[i] + e3[i] * tau, e3[i])
            for k in range(7):
                acc = 0.0
                for j in range(max(0, k - 3), k + 1):  # C(k, j) w^(j) e^(k−j), e^(m) = 0 for m > 3
                    acc += _BINOM[k][j] * w[j] * ed[k - j]
                p[k][i] += acc
        return RefJet(t, np.array(p), ref.yaw_derivs)


_BINOM = tuple(tuple(math.comb(k, j) for j in range(7)) for k in range(7))


# M[i][k] = max over s in [0, 1] of |d^k/ds^k [(1 − σ(s)) s^i / i!]|: with offsets e_i (orders
# 0..3) the re-join's deviation from its base has |r^(k) − base^(k)| ≤ Σ_i ‖e_i‖ T^(i−k) M[i][k]
# (per term exact, the sum by the triangle inequality). Computed by sampling (tests recompute it).
REJOIN_M = (
    (1.0, 2.93262, 13.1767, 140.766, 1341.11, 16891.9, 206714.0),
    (0.309647, 1.18195, 9.21913, 86.3668, 860.349, 11482.0, 158215.0),
    (0.0651992, 0.28, 2.56851, 25.8247, 286.443, 4090.78, 62982.4),
    (0.0104187, 0.0488994, 0.490896, 5.36185, 64.4834, 999.582, 17913.7),
)
# [m/s^4], [m/s^5]: the re-join's snap and crackle bound. A 1.5 s blend of what a 0.5 s blackout
# typically leaves (1 cm, 6 cm/s, 0.2 m/s²) bounds at 44 and 405 and flew well (SITL circle); the
# circle itself has 6.3 and 10.6.
REJOIN_DERIVATIVE_MAX = {4: 50.0, 5: 400.0}
# [m] bound on how far the re-join takes the reference off its base: matching a cable 2° off for
# the whole of a 2 s blend took it 17 cm off the circle (SITL, 0.5 s blackout); the acceleration
# offset is matched only in part beyond this (the law sees the rest as a cable error).
REJOIN_EXCURSION_MAX = 0.10


def rejoin_bound(offsets: Sequence[float], T: float, k: int) -> float:
    """The bound above on ‖r^(k) − base^(k)‖ for offset norms ``offsets`` (orders 0..3) and a
    blend of T [s]."""
    return sum(e * T ** (i - k) * REJOIN_M[i][k] for i, e in enumerate(offsets))


def _rejoin_duration(low: Sequence[float], high: Sequence[float], T_min: float, T_max: float) -> tuple[float, float]:
    """(T, λ) for offsets ``low`` (position, velocity) and λ·``high`` (acceleration, jerk): the
    largest λ of 1, 0.9, ..., 0 for which the shortest T in [T_min, T_max] that keeps the snap
    and crackle bounds within REJOIN_DERIVATIVE_MAX also keeps the excursion bound within
    REJOIN_EXCURSION_MAX (else λ = 0 and that T, or T_max)."""
    def duration(lam: float) -> tuple[float, bool, float]:
        offs = list(low) + [lam * h for h in high]

        def ok(T: float) -> bool:
            return all(rejoin_bound(offs, T, k) <= v for k, v in REJOIN_DERIVATIVE_MAX.items())

        T = T_min
        while T < T_max and not ok(T):
            T = min(T_max, T * 1.1)
        return T, ok(T), rejoin_bound(offs, T, 0)

    for i in range(10, -1, -1):
        lam = i / 10.0
        T, fits, excursion = duration(lam)
        if fits and excursion <= REJOIN_EXCURSION_MAX:
            return T, lam
        if lam == 0.0:
            return T, 0.0
    raise AssertionError("unreachable")
