"""The exit rules (DESIGN.md §9): when a flight is ``crashed: <what> at t=<s> s`` or
``diverged: <what> at t=<s> s`` instead of ``completed``. Shared by ``companion sim`` (the plant's
truth, slungload_tools.sim.flight_judge), ``companion sitl`` (the bridge's truth log too,
`truth_ground_contact`) and the real loop (mocap estimates; the flight director's
`ExitRules`). The CLI exits 0 only for ``completed``.

  * ``crashed: <load|vehicle> touched the ground at t=...`` — outside the take-off and landing
    phases. In-process (no take-off or landing there: the whole flight): the plant's contact
    state (a touchdown located inside a step, or a body resting on the ground plane, which holds
    the load at ``world.ground_z_ned`` and the vehicle's CoM ``world.landing_gear_height`` above
    it; without a ground plane, a body at or beyond that height). Real loop: a body within
    ``GROUND_TOL_M`` of its resting height (measured before take-off; for an airborne start the
    configured floor) in ``mission_types.CARRY_PHASES`` — from the move to the trajectory's
    start to the end of the move back — and in slack_hold / brake / handover entered from them.
    SITL also reads the bridge's truth over the same window (1 mm tolerance).
  * ``crashed: <load|vehicle> left the geofence at [x, y, z] m NED at t=...`` — a body outside
    the box ``safety.fence_min_ned`` .. ``safety.fence_max_ned`` (bounds inclusive); real loop:
    in ``mission_types.GUARDED_PHASES`` (take-off to lowering the load).
  * ``crashed: tilt <a> deg > safety.max_tilt_deg <b> deg at t=...`` — the vehicle's tilt (angle
    between body z and world down); real loop: in ``GUARDED_PHASES``.
  * ``diverged: load error <e> m, above 0.5 m for 5.0 s at t=...`` — the load farther than
    ``LOAD_ERR_BOUND_M`` from its reference for ``LOAD_ERR_HOLD_S`` without a break
    (`LoadErrorWatch`; real loop: in ``LOAD_REF_PHASES``, the error at the frame's capture
    time); ``diverged: load error <e> m > 5 m at t=...`` at once beyond ``LOAD_ERR_MAX_M``;
    ``diverged: non-finite state at t=...``.

The bounds against measured flights (in-process): the nominal flights of every
profile and trajectory, the quad-only baseline included, stay within 0.25 m of the reference
once started; the default config's start 0.2 m off the reference swings the load out to 2.2 m,
above 0.5 m for at most 2.5 s. A load 0.5 m off its reference for 5 s has failed to fly the
trajectory in a 6 m arena, whatever the cause.

The real loop does not stop at a verdict: the vehicle is in the air, so the director lands — from
a slung-load phase by the vehicle-only brake-and-land path of a mocap outage, the autopilot's LAND
beyond the fence by ``safety.fence_margin_m`` or tilted beyond 1.5 ``max_tilt_deg`` — and the
verdict stays the exit however the landing goes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from companion.runtime.mission_types import CARRY_PHASES, GUARDED_PHASES, LOAD_REF_PHASES, Exit, Phase, SafetyConfig
from companion.trajectory.reference import Trajectory

GROUND_TOL_M = 0.02  # [m] real loop: a body this close to its resting height is on the ground
LOAD_ERR_BOUND_M = 0.5  # [m] load error bound ...
LOAD_ERR_HOLD_S = 5.0  # [s] ... held this long without a break → diverged
LOAD_ERR_MAX_M = 5.0  # [m] load error beyond this → diverged at once


def crashed(what: str, t: float) -> str:
    """The ``exit`` string of a crash: ``crashed: <what> at t=<t> s``."""
    return f"{Exit.CRASHED}: {what} at t={t:.2f} s"


def diverged(what: str, t: float) -> str:
    """The ``exit`` string of a divergence: ``diverged: <what> at t=<t> s``."""
    return f"{Exit.DIVERGED}: {what} at t={t:.2f} s"


def tilt_deg(R_ned_frd) -> float:
    """Tilt [deg] of R_ned_frd (shape (3, 3) or rows): the angle between body z and world down."""
    return math.degrees(math.acos(max(-1.0, min(1.0, float(R_ned_frd[2][2])))))


def fence_breach(bodies: Mapping[str, Sequence[float]], fence_min_ned: Sequence[float],
                 fence_max_ned: Sequence[float]) -> tuple[str, float] | None:
    """The first body of ``bodies`` (name → position [m, NED]) outside the box, as
    (``"<name> left the geofence at [x, y, z] m NED"``, distance beyond it [m]); None if all are
    inside (bounds inclusive). Non-finite positions are outside."""
    for name, p in bodies.items():
        over = 0.0
        inside = True
        for i in range(3):
            v = float(p[i])
            if not (fence_min_ned[i] <= v <= fence_max_ned[i]):
                inside = False
                over = max(over, fence_min_ned[i] - v, v - fence_max_ned[i]) if math.isfinite(v) else math.inf
        if not inside:
            xyz = ", ".join(f"{float(v):.2f}" for v in p[:3])
            return f"{name} left the geofence at [{xyz}] m NED", over
    return None


class LoadErrorWatch:
    """Load-error rule of the exit: `update` returns the ``diverged: ...`` verdict once the error
    [m] has stayed above ``bound_m`` for ``hold_s`` [s] without a break, or is above ``max_m``
    or not finite; else None. Feed it samples in time order (any rate)."""

    __slots__ = ("bound_m", "hold_s", "max_m", "_since")

    def __init__(self, bound_m: float = LOAD_ERR_BOUND_M, hold_s: float = LOAD_ERR_HOLD_S,
                 max_m: float = LOAD_ERR_MAX_M) -> None:
        self.bound_m, self.hold_s, self.max_m = bound_m, hold_s, max_m
        self._since: float | None = None

    def reset(self) -> None:
        """Forget the running excursion (e.g. after a phase without a load reference)."""
        self._since = None

    def update(self, t: float, err_m: float) -> str | None:
        if not math.isfinite(err_m):
            return diverged("non-finite state", t)
        if err_m > self.max_m:
            return diverged(f"load error {err_m:.2f} m > {self.max_m:g} m", t)
        if err_m <= self.bound_m:
            self._since = None
            return None
        if self._since is None:
            self._since = t
        if t - self._since >= self.hold_s - 1e-9:
            return diverged(f"load error {err_m:.2f} m, above {self.bound_m:g} m for {t - self._since:.1f} s", t)
        return None


def truth_ground_contact(t: np.ndarray, p_L_d: np.ndarray, p_Q_d: np.ndarray, *, ground_z_ned: float,
                         landing_gear_m: float, t0: float, t1: float, tol_m: float = 1e-3) -> str | None:
    """The first ground contact in ``t0 <= t <= t1`` of a truth log (times [s], load and vehicle
    z [m, NED], shape (N,)), as a ``crashed: ...`` verdict, or None. The simulated ground holds
    the load at exactly ``ground_z_ned`` and the vehicle's CoM at ``ground_z_ned −
    landing_gear_m``; ``tol_m`` covers the log's rounding."""
    t = np.asarray(t, float)
    sel = (t >= t0) & (t <= t1)
    first: tuple[float, str] | None = None
    for name, z, z_g in (("load", p_L_d, ground_z_ned), ("vehicle", p_Q_d, ground_z_ned - landing_gear_m)):
        hit = sel & ~(np.asarray(z, float) < z_g - tol_m)  # NaN counts as contact
        if np.any(hit):
            ti = float(t[int(np.argmax(hit))])
            if first is None or ti < first[0]:
                first = (ti, name)
    return None if first is None else crashed(f"{first[1]} touched the ground", first[0])


class ExitRules:
    """The exit rules on the real loop's estimates (the flight director's; module docstring). It
    keeps whether the load is being carried (told of each phase change by `entered`) and the
    load-error excursion; `breach` reads one fresh estimate and returns the verdict. What to do
    about it (land, and how) is the director's."""

    __slots__ = ("safety", "carried", "_err_watch")

    def __init__(self, safety: SafetyConfig) -> None:
        self.safety = safety
        self.carried = False  # the load has been carried to the trajectory and not yet lowered
        self._err_watch = LoadErrorWatch()

    def entered(self, phase: Phase) -> None:
        """On entering ``phase``: is the load being carried (judged for ground contact)?"""
        if phase in CARRY_PHASES:
            self.carried = True
        elif phase not in _STAY_CARRIED:
            self.carried = False

    def breach(self, t: float, est, phase: Phase, load_ref: Trajectory | None, ground_L_z: float,
               ground_Q_z: float) -> tuple[str | None, bool]:
        """(verdict or None, severe) of the rules of ``phase`` on the estimate ``est`` at ``t`` [s]:
        ``load_ref`` the load's reference (sampled at the frame's capture time), ``ground_L_z`` /
        ``ground_Q_z`` [m, NED z] the resting heights of the load and the vehicle's CoM. Severe:
        beyond the fence by more than ``safety.fence_margin_m``, or tilted beyond 1.5
        ``max_tilt_deg``."""
        s = self.safety
        found: str | None = None
        severe = False
        if phase in GUARDED_PHASES:
            out = fence_breach({"load": est.p_L_ned, "vehicle": est.p_Q_ned}, s.fence_min_ned, s.fence_max_ned)
            tilt = tilt_deg(est.R_ned_frd)
            if out is not None:
                found, severe = crashed(out[0], t), out[1] > s.fence_margin_m
            elif tilt > s.max_tilt_deg:
                found = crashed(f"tilt {tilt:.0f} deg > safety.max_tilt_deg {s.max_tilt_deg:g} deg", t)
                severe = tilt > 1.5 * s.max_tilt_deg
        if found is None and self.carried and phase in _GROUND_JUDGED:
            for name, z, z_rest in (("load", est.p_L_ned[2], ground_L_z), ("vehicle", est.p_Q_ned[2], ground_Q_z)):
                if z > z_rest - GROUND_TOL_M:
                    found = crashed(f"{name} touched the ground", t)
                    break
        if phase in LOAD_REF_PHASES and load_ref is not None:
            ref = load_ref.sample(float(est.t)).p_ned_derivs[0].tolist()
            p = est.p_L_ned.tolist()
            div = self._err_watch.update(t, math.dist(p, ref))
            found = found or div
        else:
            self._err_watch.reset()
        return found, severe


# entered from a carried phase, these keep judging ground contact (their own failsafes)
_STAY_CARRIED = (Phase.SLACK_HOLD, Phase.BRAKE, Phase.HANDOVER, Phase.MOCAP_LOST, Phase.RECOVER)
_GROUND_JUDGED = CARRY_PHASES + (Phase.SLACK_HOLD, Phase.BRAKE, Phase.HANDOVER)
