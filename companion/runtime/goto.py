"""``companion goto X Y Z``: the load to a point, held there, then the landing — a mission like any
other, flown by `companion.runtime.app.fly` on a `PointHold` trajectory.

The mission does the rest (companion.runtime.mission): from a landed start it takes off and lifts
the load; from an airborne start it hands over where the vehicle is; then ``goto_start`` moves the
load to the trajectory's start — here the target — on the C^6 segment at ``mission.move_speed``;
``track`` holds the target for the trajectory's duration; ``goto_land`` moves the load back above
its take-off spot and lands.

Exit (DESIGN.md §9 strings, the process code of `goto_exit_code`):
  * ``--hold S``: the hold lasts S seconds; then the landing; ``completed`` (exit 0).
  * no ``--hold``: the hold lasts until Ctrl-C (SIGINT) or SIGTERM — `UNBOUNDED_HOLD_S`, in
    practice. The landing that follows is the normal end of a goto: the exit string stays what
    the mission says (``landed early: interrupted``), and the process exits 0 when the load had
    reached the target (the hold had started) and nothing else went wrong. A crash, a fence
    breach or a divergence is the mission's verdict and takes precedence over the interruption
    (the exit string is ``crashed: ...`` / ``diverged: ...``), so it never exits 0; nor does an
    interruption before the target was reached.
"""

from __future__ import annotations

import math

import numpy as np

from companion.trajectory.reference import JET_ORDER, RefJet
from slungload_core.config import Config
from slungload_core.frames import p_ned_from_enu

UNBOUNDED_HOLD_S = 1.0e6
"""[s] the hold's length without ``--hold`` (11.6 days: until Ctrl-C, in practice)."""

MIN_HEIGHT_M = 0.1
"""[m] a target closer to the ground (``world.ground_z_ned``) than this is refused."""

NORMAL_END = ("landed early: interrupted", "landed early: terminated")
"""The exits of a hold without ``--hold`` ended by Ctrl-C / SIGTERM: the normal end of a goto."""


class PointHold:
    """The load at rest at ``p_ned`` [m] with heading ``yaw_rad`` [rad] for ``duration`` [s]: every
    derivative zero. ``plan_horizon_s = 0``: the plan check need not sample the hold's length
    (companion.trajectory.plan_check)."""

    __slots__ = ("kind", "duration", "plan_horizon_s", "_jet")

    def __init__(self, p_ned: np.ndarray, yaw_rad: float, duration: float) -> None:
        if not (math.isfinite(duration) and duration > 0.0):
            raise ValueError(f"duration: expected a finite number > 0 s, got {duration!r}")
        p = np.zeros((JET_ORDER + 1, 3))
        p[0] = np.asarray(p_ned, dtype=float)
        y = np.zeros(JET_ORDER + 1)
        y[0] = float(yaw_rad)
        self.kind = "goto"
        self.duration = float(duration)
        self.plan_horizon_s = 0.0
        self._jet = RefJet(0.0, p, y)
        self._jet.p_ned_derivs.flags.writeable = False
        self._jet.yaw_derivs.flags.writeable = False

    def sample(self, t: float) -> RefJet:
        return self._jet.retimed(t)


def target_ned(xyz: tuple[float, float, float], frame: str) -> np.ndarray:
    """The target [m] in NED from the command line's ``frame`` ("ned" or "enu")."""
    if frame == "ned":
        return np.asarray(xyz, dtype=float)
    if frame == "enu":
        return p_ned_from_enu(np.asarray(xyz, dtype=float))
    raise ValueError(f"--frame: expected 'ned' or 'enu', got {frame!r}")


def heading_rad(yaw_deg: float, frame: str) -> float:
    """The NED heading [rad] (from North toward East) of ``yaw_deg`` given in ``frame``: NED yaw
    from North toward East, ENU yaw from East toward North (REP-103), mapped through the heading
    vector (slungload_core.frames)."""
    if frame == "ned":
        return math.radians(yaw_deg)
    a = math.radians(yaw_deg)
    d = p_ned_from_enu(np.array([math.cos(a), math.sin(a), 0.0]))
    return math.atan2(float(d[1]), float(d[0]))


def target_problems(cfg: Config, p_ned: np.ndarray, *, frame: str, given: tuple[float, float, float]) -> list[str]:
    """Why the load cannot be sent to ``p_ned`` [m]: non-finite, below the ground (or within
    `MIN_HEIGHT_M` of it), the load or the vehicle above it (the cable's length, hanging) outside
    the geofence. Empty: fine."""
    shown = f"({given[0]:g}, {given[1]:g}, {given[2]:g}) {frame.upper()}"
    if not np.isfinite(p_ned).all():
        return [f"target {shown}: expected finite numbers"]
    problems: list[str] = []
    ground = float(cfg.world.ground_z_ned)
    if p_ned[2] > ground - MIN_HEIGHT_M:
        hint = ""
        if frame == "ned" and given[2] > 0.0:
            hint = f" (NED: z is down, 'goto {given[0]:g} {given[1]:g} {-given[2]:g}' is {given[2]:g} m up; or --frame enu)"
        problems.append(f"target {shown}: load at z = {p_ned[2]:.2f} m NED is below the ground or within "
                        f"{MIN_HEIGHT_M:g} m of it (world.ground_z_ned = {ground:g} m){hint}")
    lo, hi = cfg.safety.fence_min_ned, cfg.safety.fence_max_ned
    vehicle = p_ned - np.array([0.0, 0.0, float(cfg.cable.length)])
    for body, p in (("load", p_ned), ("vehicle above it", vehicle)):
        for i, ax in enumerate("xyz"):
            if p[i] < lo[i] or p[i] > hi[i]:
                key, bound = ("fence_min_ned", lo[i]) if p[i] < lo[i] else ("fence_max_ned", hi[i])
                problems.append(f"target {shown}: {body} at {ax} = {p[i]:.2f} m NED is outside the geofence "
                                f"(safety.{key}[{i}] = {bound:g} m)")
    return problems


def hold_trajectory(cfg: Config, xyz: tuple[float, float, float], *, frame: str = "ned", yaw_deg: float = 0.0,
                    hold_s: float | None = None) -> PointHold:
    """The goto's trajectory; ValueError naming the problem for a target it refuses
    (`target_problems`) or a bad ``hold_s`` (> 0 s)."""
    p = target_ned(xyz, frame)
    problems = target_problems(cfg, p, frame=frame, given=xyz)
    if problems:
        raise ValueError("; ".join(problems))
    if hold_s is not None and not (math.isfinite(hold_s) and hold_s > 0.0):
        raise ValueError(f"--hold: expected a finite number > 0 s, got {hold_s!r}")
    return PointHold(p, heading_rad(yaw_deg, frame), UNBOUNDED_HOLD_S if hold_s is None else hold_s)


def goto_exit_code(exit_reason: str, code: int, events: list | tuple | None, *, hold_s: float | None) -> int:
    """The process exit code of a goto (module docstring): 0 for ``completed``; 0 for a hold
    without ``--hold`` that was interrupted (`NORMAL_END`) once the load had reached the target
    (a ``track_start`` event); else the flight's code (1 when it has none)."""
    if exit_reason == "completed":
        return 0
    reached = any(kind == "track_start" for _, kind, _ in (events or ()))
    if hold_s is None and exit_reason in NORMAL_END and reached:
        return 0
    return code or 1
