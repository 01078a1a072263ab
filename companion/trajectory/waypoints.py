"""User waypoints: a minimum-snap / minimum-crackle reference through ``trajectory.waypoints``.

Rows ``[x, y, z]``, ``[x, y, z, yaw_deg]`` or ``[x, y, z, yaw_deg, dwell_s]`` in
``trajectory.frame`` (``"ned"``; or ``"enu"`` = x East, y North, z up, converted with
``slungload_core.frames``; an ENU yaw is the FLU x axis from East toward North, converted
through ``R_ned_frd_from_R_enu_flu`` to the NED heading from North toward East).

Rest points and legs.  The first and last waypoints and every waypoint with ``dwell_s > 0`` are
rest points: every derivative 1..6 of the reference is exactly zero there.  The plan is a
sequence of rest-to-rest *legs* (with the dwells held in between).

Why clamped splines flown through the time warp (and not clamped higher-degree end segments).
Within a leg the positions (and headings) through its waypoints are the minimiser of
``int |p^(k)|^2 dtau`` (k = 4 snap, k = 5 crackle) with the leg's ends at rest to order k-1
(``p^(1..k-1) = 0``): a degree 2k-1 polynomial per segment, C^(2k-2) at every pass-through
waypoint (``polyspline.py`` derives it; at least C^6 for both choices) and unique for any
number of waypoints (natural ends are not: a two-point leg has a free cubic).  That leaves
derivatives k..6 nonzero at the rest points, so the leg is flown as ``p(tau(t))`` through the
C^6 :class:`TimeWarp` of ``timewarp.py`` with ``blend_time = min(h_first, h_last)``: the warp's
derivatives 1..7 vanish at both ends, so by Faa di Bruno every time derivative 1..6 of the
composition is exactly zero at the rest points, and a C^6 spline composed with a C^7 warp is
C^6 everywhere.  Raising the end segments to degree 13 to clamp derivatives 1..6 directly would
need a second polynomial family and worse-conditioned rows; the warp reuses tested code.  The
blends cover only ``tau in [0, T_b/2]`` and ``[tau_end - T_b/2, tau_end]``, inside the first
and last segments, so every interior knot is in cruise (``t = tau + T_b/2``, ``knot_times``)
where the reference is exactly the minimum-snap spline.

Time allocation.  Segment lengths start as ``h_i = max(d_i / max_speed, 2 sqrt(d_i / max_accel))``
(d_i the chord length [m]); the leg is sampled on a grid (``ALLOC_SAMPLES`` per segment) and
all its times scaled by
``alpha = (1 + ALLOC_MARGIN) * max(v_peak / max_speed, sqrt(a_peak / max_accel), r_peak / MAX_YAW_RATE)``:
scaling every segment and the blend by alpha gives ``p(t / alpha)`` exactly (the minimum-snap
solution and the warp are both time-scale invariant), so speed scales by ``1 / alpha``,
acceleration by ``1 / alpha^2``, and the scaled leg meets both limits with the binding one
reached (``peak_speed``, ``peak_accel``, ``peak_yaw_rate`` record what the plan reaches).

Heading.  The waypoint's yaw where the row gives one, else ``trajectory.heading``: a constant
(degrees from North toward East) or ``"tangent"``, here the direction of the horizontal chords
(the bisector of the incoming and outgoing chords at a pass-through waypoint, the outgoing one
at the first, the incoming one at the last; a vertical chord keeps the neighbour's).  The
per-waypoint headings are unwrapped toward the nearest equivalent of the previous one (turn the
short way) and splined on the same knots and warp as the positions (a fourth channel).

Duration.  ``duration`` [s] must be >= the plan's length (``plan_duration``); from the plan's
end to ``duration`` the reference holds the last waypoint.  A shorter duration is a
ValueError that names the length needed.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence

import numpy as np

from companion.trajectory.polyspline import PiecewisePoly, interpolating_spline
from companion.trajectory.reference import RefJet
from companion.trajectory.timewarp import TimeWarp
from companion.trajectory.warped import WarpedTrajectory
from slungload_core.frames import R_ned_frd_from_R_enu_flu, p_ned_from_enu

SMOOTHNESS_K = {"snap": 4, "crackle": 5}
"""``trajectory.smoothness`` -> the order k of the minimised derivative (degree 2k - 1)."""
MAX_YAW_RATE = 1.0
"""[rad/s] heading-rate limit of the time allocation (a yaw turn on a short leg slows it)."""
ALLOC_SAMPLES = 120
"""Grid points per segment where the allocation measures the peaks."""
ALLOC_MARGIN = 0.01
"""Relative margin on the scale factor for peaks falling between grid points."""
MIN_CHORD_M = 1e-3
"""[m] consecutive waypoints closer than this are a repeated point."""
MAX_COORD_M = 1e4
"""[m] a path coordinate beyond this is not an arena's (the fence decides within it): the spline
solves square a coordinate, and 1e200 m overflowed to inf in numpy (the fuzz run's warnings)."""


def check_coordinates(name: str, p: np.ndarray) -> None:
    """Every coordinate within ±MAX_COORD_M, else a ValueError naming the first row."""
    bad = np.flatnonzero(np.any(np.abs(p) > MAX_COORD_M, axis=1))
    if len(bad):
        i = int(bad[0])
        raise ValueError(f"{name}: row {i + 1} {np.asarray(p[i]).tolist()} m: expected every coordinate within "
                         f"±{MAX_COORD_M:g} m (an arena; the geofence checks the path)")


class SplinePath:
    """A :class:`PiecewisePoly` with channels N, E, D [m] and heading [rad] as a warp path.

    ``jet(tau)`` clamps tau to ``[0, end]`` (the warp never leaves it but for rounding).
    """

    __slots__ = ("poly", "end")

    def __init__(self, poly: PiecewisePoly) -> None:
        self.poly = poly
        self.end = poly.end

    def jet(self, tau: float) -> tuple[tuple[float, ...], ...]:
        tau = min(max(tau, 0.0), self.end)
        n, e, d, y = self.poly.jet(tau)
        return tuple(n), tuple(e), tuple(d), tuple(y)


class PlanTrajectory:
    """Rest-to-rest legs (each a :class:`WarpedTrajectory`) started at ``starts`` [s].

    Attributes: ``kind``; ``duration`` [s] (>= ``plan_duration``; the last point is held from
    the plan's end); ``plan_duration`` [s]; ``blend_time`` = 0.0 (each leg has its own);
    ``rest_times`` [s] (starts and ends of the legs); ``knot_times`` [s] (pass-through
    waypoints); ``peak_speed`` [m/s], ``peak_accel`` [m/s^2], ``peak_yaw_rate`` [rad/s].
    """

    def __init__(self, kind: str, legs: Sequence[tuple[float, WarpedTrajectory]], duration: float,
                 plan_duration: float) -> None:
        self.kind = kind
        self.duration = float(duration)
        self.plan_duration = float(plan_duration)
        self.blend_time = 0.0
        self.legs = list(legs)
        self._starts = [t0 for t0, _ in self.legs]
        self.rest_times: list[float] = []
        self.knot_times: list[float] = []
        self.peak_speed = self.peak_accel = self.peak_yaw_rate = 0.0

    def sample(self, t: float) -> RefJet:
        """Reference jet at t [s]; before 0 the start, after the plan the last point, held."""
        t = float(t)
        i = max(bisect.bisect_right(self._starts, t) - 1, 0)
        t0, leg = self.legs[i]
        return leg.sample(t - t0).retimed(t)


def _yaw_from_enu(yaw_enu_deg: float) -> float:
    """NED heading [rad] of an ENU yaw [deg] (FLU x axis from East toward North)."""
    c, s = math.cos(math.radians(yaw_enu_deg)), math.sin(math.radians(yaw_enu_deg))
    r = R_ned_frd_from_R_enu_flu(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]))
    return math.atan2(float(r[1, 0]), float(r[0, 0]))


def to_ned(p: np.ndarray, frame: str) -> np.ndarray:
    """Positions (N, 3) [m] in ``frame`` ("ned" | "enu") as NED."""
    if frame == "ned":
        return np.array(p, dtype=np.float64)
    if frame == "enu":
        return np.asarray(p_ned_from_enu(p), dtype=np.float64).reshape(-1, 3)
    raise ValueError(f"trajectory.frame: expected 'ned' or 'enu', got {frame!r}")


def yaw_to_ned(yaw_deg: float, frame: str) -> float:
    """A yaw [deg] given in ``frame`` as the NED heading [rad]."""
    return math.radians(yaw_deg) if frame == "ned" else _yaw_from_enu(yaw_deg)


def chord_headings(p_ned: np.ndarray) -> list[float]:
    """Per-point "tangent" heading [rad]: bisector of the horizontal chords (module doc)."""
    d = np.diff(p_ned[:, :2], axis=0)
    dirs: list[float | None] = [math.atan2(float(v[1]), float(v[0])) if math.hypot(*v) > MIN_CHORD_M
                                else None for v in d]
    known = [a for a in dirs if a is not None]
    fill = known[0] if known else 0.0
    filled: list[float] = []
    for a in dirs:
        fill = fill if a is None else a
        filled.append(fill)
    out = [filled[0]]
    for i in range(1, len(p_ned) - 1):
        a, b = filled[i - 1], filled[i]
        out.append(a + 0.5 * math.remainder(b - a, 2.0 * math.pi))
    out.append(filled[-1])
    return out


def unwrap_toward(yaws: Sequence[float]) -> list[float]:
    """Each heading shifted by 2 pi k to within pi of the previous one (turn the short way)."""
    out = [float(yaws[0])]
    for y in yaws[1:]:
        out.append(out[-1] + math.remainder(float(y) - out[-1], 2.0 * math.pi))
    return out


def peaks(traj: WarpedTrajectory, n: int) -> tuple[float, float, float, float, float]:
    """``(peak speed, peak accel, peak yaw rate, t at peak speed, t at peak accel)`` of a
    warped leg on n + 1 grid points over its duration."""
    vmax = amax = rmax = tv = ta = 0.0
    for i in range(n + 1):
        t = traj.duration * i / n
        j = traj.sample(t)
        p = j.p_ned_derivs
        v = math.sqrt(float(p[1, 0] ** 2 + p[1, 1] ** 2 + p[1, 2] ** 2))
        a = math.sqrt(float(p[2, 0] ** 2 + p[2, 1] ** 2 + p[2, 2] ** 2))
        r = abs(float(j.yaw_derivs[1]))
        if v > vmax:
            vmax, tv = v, t
        if a > amax:
            amax, ta = a, t
        rmax = max(rmax, r)
    return vmax, amax, rmax, tv, ta


def _leg(kind: str, values: np.ndarray, h: np.ndarray, k: int) -> WarpedTrajectory:
    """One rest-to-rest leg: the spline through ``values`` (N, E, D, yaw rows) with segment
    lengths ``h`` [s], flown through the warp with blend ``min(h[0], h[-1])``."""
    path = SplinePath(interpolating_spline(h, values, k))
    tb = float(min(h[0], h[-1]))
    return WarpedTrajectory(kind, path, TimeWarp(path.end + tb, tb))


def _finite(key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ValueError(f"{key}: expected a finite number, got {value!r}")
    return float(value)


def _heading_rad(heading: object) -> float | None:
    if heading == "tangent":
        return None
    return math.radians(_finite("trajectory.heading", heading))


def _check_limits(max_speed: object, max_accel: object) -> tuple[float, float]:
    vmax = _finite("trajectory.max_speed", max_speed)
    amax = _finite("trajectory.max_accel", max_accel)
    if vmax <= 0.0:
        raise ValueError(f"trajectory.max_speed: expected > 0 m/s, got {vmax!r}")
    if amax <= 0.0:
        raise ValueError(f"trajectory.max_accel: expected > 0 m/s^2, got {amax!r}")
    return vmax, amax


def _check_duration(duration: object, plan: float, what: str) -> float:
    d = _finite("trajectory.duration", duration)
    if d < plan - 1e-9:
        need = math.ceil(plan * 10.0) / 10.0 if plan < 1e15 else plan  # ceil(inf): OverflowError
        raise ValueError(
            f"trajectory.duration: {d:g} s is shorter than the {what} ({plan:.2f} s at the "
            f"max_speed/max_accel limits); set duration >= {need:g} s "
            "(the reference holds the last point until duration)")
    return d


def make_waypoint_trajectory(
    waypoints: Sequence[Sequence[float]], *, frame: str = "ned", heading: str | float = "tangent",
    max_speed: float = 0.5, max_accel: float = 0.5, smoothness: str = "snap", duration: float,
) -> PlanTrajectory:
    """The waypoint plan (module doc); ValueError naming ``trajectory.<key>[row]`` on bad input.

    waypoints: rows of 3..5 finite numbers ``x, y, z [m], yaw [deg], dwell [s] (>= 0)``;
    frame: "ned" | "enu"; heading: "tangent" or a constant [deg] for rows without a yaw;
    max_speed [m/s], max_accel [m/s^2] (> 0): limits of the load; smoothness: "snap" |
    "crackle"; duration [s] >= the plan's length.
    """
    if smoothness not in SMOOTHNESS_K:
        raise ValueError(f"trajectory.smoothness: expected 'snap' or 'crackle', got {smoothness!r}")
    k = SMOOTHNESS_K[smoothness]
    vmax, amax = _check_limits(max_speed, max_accel)
    yaw_const = _heading_rad(heading)
    rows = list(waypoints)
    if len(rows) < 2:
        raise ValueError(f"trajectory.waypoints: expected at least 2 rows [x, y, z(, yaw_deg, dwell_s)], "
                         f"got {len(rows)}")
    pos, yaw_in, dwell = [], [], []
    for i, row in enumerate(rows):
        key = f"trajectory.waypoints[{i}]"
        if isinstance(row, (str, bytes)) or not isinstance(row, Sequence) or not 3 <= len(row) <= 5:
            raise ValueError(f"{key}: expected [x, y, z], [x, y, z, yaw_deg] or [x, y, z, yaw_deg, dwell_s], "
                             f"got {row!r}")
        vals = [_finite(key, v) for v in row]
        pos.append(vals[:3])
        yaw_in.append(yaw_to_ned(vals[3], frame) if len(vals) >= 4 else None)
        if len(vals) == 5 and vals[4] < 0.0:
            raise ValueError(f"{key}: dwell_s expected >= 0 s, got {vals[4]!r}")
        dwell.append(vals[4] if len(vals) == 5 else 0.0)
    check_coordinates("trajectory.waypoints", np.array(pos))
    p = to_ned(np.array(pos), frame)
    for i in range(1, len(p)):
        if float(np.linalg.norm(p[i] - p[i - 1])) < MIN_CHORD_M:
            raise ValueError(
                f"trajectory.waypoints[{i}]: repeats waypoint {i - 1} ({rows[i]!r}); a point is "
                "flown through once: to stop there, give the earlier row a dwell_s (5th entry)")
    tangent = chord_headings(p)
    yaw = unwrap_toward([y if y is not None else (tangent[i] if yaw_const is None else yaw_const)
                         for i, y in enumerate(yaw_in)])
    values = np.column_stack([p, yaw])
    rest = [0] + [i for i in range(1, len(p) - 1) if dwell[i] > 0.0] + [len(p) - 1]

    traj_legs: list[tuple[float, WarpedTrajectory]] = []
    t = dwell[0]
    rest_times, knot_times = [], []
    vp = ap = rp = 0.0
    for a, b in zip(rest[:-1], rest[1:], strict=True):
        chords = np.linalg.norm(np.diff(p[a:b + 1], axis=0), axis=1)
        h = np.maximum(chords / vmax, 2.0 * np.sqrt(chords / amax))
        leg = _leg("waypoints", values[a:b + 1], h, k)
        v1, a1, r1, _, _ = peaks(leg, ALLOC_SAMPLES * (len(h) + 1))
        alpha = (1.0 + ALLOC_MARGIN) * max(v1 / vmax, math.sqrt(a1 / amax), r1 / MAX_YAW_RATE)
        h = h * alpha
        leg = _leg("waypoints", values[a:b + 1], h, k)
        vp, ap, rp = max(vp, v1 / alpha), max(ap, a1 / alpha**2), max(rp, r1 / alpha)
        traj_legs.append((t, leg))
        tb = leg.blend_time
        rest_times.append(t)
        knot_times.extend((t + tb / 2.0 + np.cumsum(h)[:-1]).tolist())
        t += leg.duration
        rest_times.append(t)
        t += dwell[b]
    plan = t
    d = _check_duration(duration, plan, "waypoint plan")
    out = PlanTrajectory("waypoints", traj_legs, d, plan)
    out.rest_times, out.knot_times = rest_times, knot_times
    out.peak_speed, out.peak_accel, out.peak_yaw_rate = vp, ap, rp
    return out
