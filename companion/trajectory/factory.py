"""``make_trajectory``: validated construction of the reference trajectories.

Kinds (positions NED [m], path parameter tau [s], see ``paths.py``):

* ``hover``: ``(0, 0, -altitude)``, constant heading.
* ``lissajous``: the seed's eq. (17), ``(a sin(b tau), a sin(2 b tau),
  -altitude + (a/4) cos(b tau))``; defaults a = 1 m, b = 0.5 rad/s, altitude 1.0 m.
* ``circle``: ``(radius cos(omega tau), radius sin(omega tau), -altitude)``; defaults
  radius 0.75 m, omega 1.7 rad/s, altitude 0.8 m.

Every kind is flown through the C^6 time warp of ``timewarp.py`` (start and stop blends of
``blend_time`` [s] inside ``duration`` [s]), so in cruise ``tau = t - blend_time / 2``.

User kinds (issue #11), built by :func:`trajectory_from_settings` from a ``[trajectory]``
section: ``waypoints`` (``waypoints.py``: minimum-snap/crackle through the rows, rest-to-rest
legs through the warp, timed by ``max_speed``/``max_accel``) and ``csv`` (``csvpath.py``: the
file's samples smoothed, flown on the file's clock between two blends).  For both the plan's
own length is flown; ``duration`` must be at least that long and the last point is held
until ``duration``.
"""

from __future__ import annotations

import math
from numbers import Real
from typing import TYPE_CHECKING

from companion.trajectory.csvpath import make_csv_trajectory, parse_csv
from companion.trajectory.paths import CirclePath, HoverPath, LissajousPath
from companion.trajectory.reference import Trajectory
from companion.trajectory.timewarp import TimeWarp
from companion.trajectory.warped import WarpedTrajectory
from companion.trajectory.waypoints import make_waypoint_trajectory

if TYPE_CHECKING:
    from slungload_core.config_sections import TrajectoryConfig

KINDS = ("hover", "lissajous", "circle")
USER_KINDS = ("waypoints", "csv")
"""Kinds built from user data by :func:`trajectory_from_settings` (not by ``make_trajectory``)."""
DEFAULT_ALTITUDE_M = {"hover": 1.0, "lissajous": 1.0, "circle": 0.8}
"""Per-kind default of ``altitude`` [m] (height of the path centre above the NED origin)."""


def _real(name: str, value: object) -> float:
    """``value`` as a finite float, or ValueError naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, Real):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    result = float(value)
    if not math.isfinite(result):
        raise ValueError(f"{name}: expected a finite number, got {value!r}")
    return result


def _check_positive(name: str, value: float, unit: str) -> None:
    if value <= 0.0:
        raise ValueError(f"{name}: expected > 0 {unit}, got {value!r}")


def _check_nonzero(name: str, value: float) -> None:
    if value == 0.0:
        raise ValueError(f"{name}: expected a nonzero rate [rad/s], got {value!r}")


def _positive(name: str, value: object, unit: str) -> float:
    result = _real(name, value)
    _check_positive(name, result, unit)
    return result


def _heading_rad(heading: object) -> float | None:
    """None for ``"tangent"``, else the constant heading converted from degrees."""
    if isinstance(heading, str):
        if heading == "tangent":
            return None
        raise ValueError(
            f"heading: expected 'tangent' or a finite number of degrees, got {heading!r}"
        )
    if isinstance(heading, bool) or not isinstance(heading, Real) or not math.isfinite(heading):
        raise ValueError(
            f"heading: expected 'tangent' or a finite number of degrees, got {heading!r}"
        )
    return math.radians(float(heading))


def make_trajectory(
    kind: str,
    *,
    a: float = 1.0,
    b: float = 0.5,
    radius: float = 0.75,
    omega: float = 1.7,
    altitude: float | None = None,
    heading: str | float = "tangent",
    duration: float,
    blend_time: float,
) -> Trajectory:
    """Build a load reference trajectory with analytic time derivatives 0..6.

    kind:       ``"hover"``, ``"lissajous"`` or ``"circle"``.
    a [m], b [rad/s]: Lissajous amplitude (> 0) and rate (!= 0; < 0 flies it backwards),
        eq. (17).
    radius [m] (> 0), omega [rad/s] (!= 0; < 0 clockwise seen from above): circle.
    altitude [m]: height of the path centre (> 0), ``z = -altitude`` NED; None = per-kind
        default (``DEFAULT_ALTITUDE_M``).  The Lissajous dips to ``altitude - a/4``, which
        must stay > 0 (above the NED origin).
    heading:    ``"tangent"`` (direction of dp/dtau; for hover, which has no tangent, 0 =
        North) or a constant heading in DEGREES from North toward East.
    duration [s]: total length including both blends, > 0 and ``>= 2 * blend_time``.
    blend_time [s]: length of each start/stop blend, >= 0.  0 = no blends: the reference
        jumps from the held start hover into cruise speed at t = 0 (and stops abruptly at
        ``duration``); any blend_time > 0 gives derivatives 1..6 zero at both ends.

    Every numeric argument must be a finite number; ranges are checked only for the
    arguments the kind uses (a hover config may carry ``radius = 0``).
    Raises ValueError naming the argument, with what was expected and what arrived.
    """
    if kind not in KINDS:
        raise ValueError(f"kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    # Every numeric argument must be a finite number (a config always carries them all);
    # ranges are checked only where the kind uses the argument.
    a, b = _real("a", a), _real("b", b)
    radius, omega = _real("radius", radius), _real("omega", omega)
    if altitude is None:
        altitude = DEFAULT_ALTITUDE_M[kind]
    altitude = _positive("altitude", altitude, "m")
    yaw0 = _heading_rad(heading)
    blend_time = _real("blend_time", blend_time)
    if blend_time < 0.0:
        raise ValueError(f"blend_time: expected >= 0 s, got {blend_time!r}")
    duration = _positive("duration", duration, "s")
    if duration < 2.0 * blend_time:
        raise ValueError(
            f"duration: expected >= 2 * blend_time = {2.0 * blend_time!r} s, got {duration!r} s"
        )

    if kind == "hover":
        path: HoverPath | LissajousPath | CirclePath = HoverPath(altitude, 0.0 if yaw0 is None else yaw0)
    elif kind == "lissajous":
        _check_positive("a", a, "m")
        _check_nonzero("b", b)
        if altitude - 0.25 * a <= 0.0:
            raise ValueError(
                f"altitude: expected > a/4 = {0.25 * a!r} m for the lissajous "
                f"(lowest point altitude - a/4 must stay above 0), got {altitude!r} m"
            )
        path = LissajousPath(a, b, altitude, yaw0)
    else:
        _check_positive("radius", radius, "m")
        _check_nonzero("omega", omega)
        path = CirclePath(radius, omega, altitude, yaw0)
    return WarpedTrajectory(kind, path, TimeWarp(duration, blend_time))


def trajectory_from_settings(tc: TrajectoryConfig, csv_text: str | None = None) -> Trajectory:
    """The trajectory of a ``[trajectory]`` section: every kind, the one entry point.

    ``csv_text``: the contents of ``tc.csv_file`` for kind ``"csv"`` (this package does no
    I/O: ``companion.runtime.trajectory_config.trajectory_from_config`` reads the file).
    ValueError naming the key on bad settings.
    """
    if tc.kind == "waypoints":
        return make_waypoint_trajectory(
            tc.waypoints, frame=tc.frame, heading=tc.heading, max_speed=tc.max_speed,
            max_accel=tc.max_accel, smoothness=tc.smoothness, duration=tc.duration)
    if tc.kind == "csv":
        if csv_text is None:
            raise ValueError("trajectory.csv_file: kind 'csv' needs the file's text (set csv_file to "
                             "the path of a CSV of t, x, y, z[, yaw])")
        t, xyz, yaw = parse_csv(csv_text, f"trajectory.csv_file {tc.csv_file!r}")
        return make_csv_trajectory(
            t, xyz, yaw, frame=tc.frame, heading=tc.heading, max_speed=tc.max_speed,
            max_accel=tc.max_accel, smoothness=tc.smoothness, blend_time=tc.blend_time,
            duration=tc.duration, name=f"trajectory.csv_file {tc.csv_file!r}")
    return make_trajectory(tc.kind, a=tc.a, b=tc.b, radius=tc.radius, omega=tc.omega, altitude=tc.altitude,
                           heading=tc.heading, duration=tc.duration, blend_time=tc.blend_time)
