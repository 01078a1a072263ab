"""The preflight plan check on a config (companion.trajectory.plan_check): the limits from
``[vehicle] [load] [cable] [safety]``, the check, and the one-line refusal. Called by
`companion.runtime.app.fly` before connecting (a refused plan exits 4, as a refused preflight) and
by ``companion sim`` before its flight (exit ``plan refused: ...``)."""

from __future__ import annotations

from companion.trajectory.plan_check import DEFAULT_DT_S, PlanLimits, PlanReport, check_plan
from companion.trajectory.reference import Trajectory
from slungload_core.config import Config
from slungload_core.maths import G

PLAN_REFUSED = "plan refused"
"""The exit string's head: ``plan refused: <the failures>``."""


def plan_limits(cfg: Config) -> PlanLimits:
    """The controller's model and the safety limits of ``cfg``. The thrust ceiling is the lower of
    ``safety.thrust_max_n`` (the command clamp) and ``vehicle.max_thrust`` (full throttle), named
    by the key that binds."""
    s = cfg.safety
    t_max, key = float(s.thrust_max_n), "safety.thrust_max_n"
    if float(cfg.vehicle.max_thrust) < t_max:
        t_max, key = float(cfg.vehicle.max_thrust), "vehicle.max_thrust"
    lo = tuple(float(v) for v in s.fence_min_ned)
    hi = tuple(float(v) for v in s.fence_max_ned)
    return PlanLimits(m_Q=float(cfg.vehicle.mass), m_L=float(cfg.load.mass), cable_length=float(cfg.cable.length),
                      g=G, fence_min_ned=(lo[0], lo[1], lo[2]), fence_max_ned=(hi[0], hi[1], hi[2]),
                      thrust_min_n=float(s.thrust_min_n), thrust_max_n=t_max, max_tilt_deg=float(s.max_tilt_deg),
                      thrust_max_key=key)


def check(cfg: Config, traj: Trajectory, *, dt: float = DEFAULT_DT_S) -> PlanReport:
    """`check_plan` of ``traj`` against ``cfg``'s limits."""
    return check_plan(traj, plan_limits(cfg), dt=dt)


def refusal(report: PlanReport) -> str | None:
    """``plan refused: <failures>`` (one line), or None for a flyable plan."""
    return None if report.ok else f"{PLAN_REFUSED}: {report.reason()}"


def preflight(cfg: Config, traj: Trajectory) -> tuple[str, str | None]:
    """The plan check as the flights run it: (a line to print, the refusal or None). Skipped
    (nothing refused) with ``safety.plan_check = false``."""
    if not cfg.safety.plan_check:
        return "plan check off (safety.plan_check = false)", None
    report = check(cfg, traj)
    return report.summary(), refusal(report)


def refused_metrics(cfg: Config, *, controller: str, profile: str, reason: str) -> dict[str, object]:
    """The DESIGN.md §8 metrics of a flight that did not start (``companion sim`` after a refused
    plan): every key, the numbers NaN, ``exit`` the refusal."""
    from companion.runtime.metrics import METRIC_KEYS, window_start_for

    nan = float("nan")
    m: dict[str, object] = {k: nan for k in METRIC_KEYS}
    kind = cfg.trajectory.kind
    m.update(trajectory=kind, controller=controller, profile=profile, seed=cfg.sim.seed, duration_s=0.0,
             window_start_s=window_start_for(kind), disturbance_true_n=[float(v) for v in cfg.impairments.disturbance_body],
             disturbance_est_n=[nan, nan, nan], thrust_saturation_fraction=0.0, exit=reason, wall_s=0.0,
             realtime_factor=nan)
    return m
