"""Kind "waypoints": min-snap / min-crackle through user rows, C^6, at rest where it must be."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.trajectory.polyspline import interpolating_spline
from companion.trajectory.waypoints import MAX_YAW_RATE, make_waypoint_trajectory
from slungload_core.config import load_config, profile_path, trajectory_path
from slungload_core.config_sections import TrajectoryConfig

SQUARE = [[-0.6, -0.6, -1.0], [0.6, -0.6, -1.0, 0.0, 2.0], [0.6, 0.6, -1.0], [-0.6, 0.6, -1.0],
          [-0.6, -0.6, -1.0]]
# 3D, yaws on some rows (one across the +-180 cut), a dwell in the middle, 6 points
MIXED = [[0.0, 0.0, -1.0, 170.0], [0.8, 0.2, -1.3], [1.0, 1.0, -1.2, -170.0, 1.5], [0.2, 1.4, -0.8],
         [-0.5, 0.6, -1.0, 45.0], [0.0, 0.0, -1.0]]


def _plan(rows=SQUARE, **kw):
    kw.setdefault("duration", 120.0)
    kw.setdefault("max_speed", 0.5)
    kw.setdefault("max_accel", 0.5)
    return make_waypoint_trajectory(rows, **kw)


def _m(traj, t: float) -> np.ndarray:
    """Jet as (7, 4): columns N, E, D, psi."""
    ref = traj.sample(t)
    return np.column_stack([ref.p_ned_derivs, ref.yaw_derivs])


def _five_point(traj, t: float, h: float) -> np.ndarray:
    return (_m(traj, t - 2 * h) - 8 * _m(traj, t - h) + 8 * _m(traj, t + h) - _m(traj, t + 2 * h)) / (12 * h)


PLANS = [
    pytest.param(dict(rows=SQUARE, heading=0.0), id="square-snap"),
    pytest.param(dict(rows=SQUARE, heading="tangent", smoothness="crackle"), id="square-crackle-tangent"),
    pytest.param(dict(rows=MIXED, heading="tangent"), id="mixed-snap"),
    pytest.param(dict(rows=MIXED, heading=30.0, smoothness="crackle", frame="enu"), id="mixed-crackle-enu"),
]


@pytest.mark.parametrize("kw", PLANS)
def test_that_every_derivative_order_matches_finite_differences(kw):
    traj = _plan(**kw)
    marks = np.array(traj.knot_times + traj.rest_times)
    rng = np.random.default_rng(1)
    checked = 0
    for t in rng.uniform(0.0, traj.plan_duration, 60):
        if np.min(np.abs(marks - t)) < 1e-3:  # the 7th derivative jumps at knots and rest points
            continue
        h = 1e-4
        coarse, fine, mid = _five_point(traj, t, h), _five_point(traj, t, h / 2), _m(traj, t)
        scale = np.maximum(1.0, np.maximum(np.abs(mid[:-1]), np.abs(mid[1:])))
        estimate = np.abs(coarse[:-1] - fine[:-1])
        assert (estimate <= 1e-5 * scale).all(), f"t={t}: differences not converged"
        error = np.abs(fine[:-1] - mid[1:])
        assert (error <= 2 * estimate + 1e-8 * scale).all(), f"t={t}: {np.argwhere(error > 2 * estimate + 1e-8 * scale)}"
        checked += 1
    assert checked >= 50


@pytest.mark.parametrize("kw", PLANS)
def test_that_derivatives_0_to_6_are_continuous_at_every_knot_and_rest_point(kw):
    traj = _plan(**kw)
    assert len(traj.knot_times) == len(kw["rows"]) - 3  # all but the ends and the one dwell
    eps = 1e-7
    for t in traj.knot_times + traj.rest_times:
        left, right = _m(traj, t - eps), _m(traj, t + eps)
        scale = np.maximum(1.0, np.abs(left))
        jump = np.abs(left - right) / scale
        assert jump.max() < 1e-5, f"t={t}: jump {jump.max()} in rows {np.argwhere(jump >= 1e-5)[:, 0]}"


def test_that_the_continuity_check_sees_the_7th_derivative_jump_at_a_knot():
    """The same one-sided comparison on the slope of row 6: the degree-7 spline is C^6 but not
    C^7 at pass-through waypoints, so the check would catch a missing continuity row."""
    traj = _plan(SQUARE, heading=0.0)
    t, h = traj.knot_times[0], 1e-4
    left = (_m(traj, t) - _m(traj, t - h)) / h
    right = (_m(traj, t + h) - _m(traj, t)) / h
    assert np.abs(left[6, :3] - right[6, :3]).max() > 1e-2


@pytest.mark.parametrize("kw", PLANS)
def test_that_rest_points_have_derivatives_1_to_6_exactly_zero_at_the_waypoint(kw):
    traj = _plan(**kw)
    rows = kw["rows"]
    rest_rows = [0] + [i for i, r in enumerate(rows) if len(r) == 5 and r[4] > 0] + [len(rows) - 1]
    assert len(traj.rest_times) == 2 * (len(rest_rows) - 1)
    for t in traj.rest_times:
        m = _m(traj, t)
        assert np.abs(m[1:]).max() < 1e-12
    # the dwell is held: its two rest times are dwell apart, the position does not move
    if rows is MIXED:
        t_arrive, t_leave = traj.rest_times[1], traj.rest_times[2]
        assert t_leave - t_arrive == pytest.approx(1.5)
        mid = traj.sample(0.5 * (t_arrive + t_leave))
        want = rows[2][:3] if kw.get("frame", "ned") == "ned" else [rows[2][1], rows[2][0], -rows[2][2]]
        np.testing.assert_allclose(mid.p_ned_derivs[0], want, atol=1e-12)
        assert np.abs(mid.p_ned_derivs[1:]).max() == 0.0


def test_that_the_path_passes_through_every_waypoint_at_its_knot():
    traj = _plan(SQUARE, heading=0.0)
    times = [traj.rest_times[0], traj.rest_times[1], *traj.knot_times, traj.rest_times[-1]]
    for t, row in zip(times, SQUARE, strict=True):
        np.testing.assert_allclose(traj.sample(t).p_ned_derivs[0], row[:3], atol=1e-9)


@pytest.mark.parametrize("vmax,amax", [(0.5, 0.5), (0.3, 2.0), (2.0, 0.2)])
def test_that_the_time_allocation_meets_both_limits_and_reaches_the_binding_one(vmax, amax):
    traj = _plan(MIXED, heading="tangent", max_speed=vmax, max_accel=amax)
    peaks = []
    for t0, t1 in zip(traj.rest_times[::2], traj.rest_times[1::2], strict=True):  # each leg
        jets = [traj.sample(t) for t in np.linspace(t0, t1, 10001)]
        v = max(float(np.linalg.norm(j.p_ned_derivs[1])) for j in jets)
        a = max(float(np.linalg.norm(j.p_ned_derivs[2])) for j in jets)
        r = max(abs(float(j.yaw_derivs[1])) for j in jets)
        assert v <= vmax * 1.001 and a <= amax * 1.001 and r <= MAX_YAW_RATE * 1.001
        assert max(v / vmax, a / amax, r / MAX_YAW_RATE) >= 0.97  # not needlessly slow: one limit binds
        peaks.append((v, a, r))
    v, a, r = np.max(peaks, axis=0)
    assert traj.peak_speed == pytest.approx(v, rel=5e-3)
    assert traj.peak_accel == pytest.approx(a, rel=5e-3)
    assert traj.peak_yaw_rate == pytest.approx(r, rel=5e-3)


def test_that_time_scaling_is_exact_speed_1_over_alpha_acceleration_1_over_alpha_squared():
    flat = [r[:3] + [0.0] * (len(r) >= 4) + r[4:] for r in MIXED]  # no yaw turns: speed binds
    fast = _plan(flat, heading=0.0, max_speed=1.0, max_accel=100.0)
    slow = _plan(flat, heading=0.0, max_speed=0.5, max_accel=100.0)
    assert slow.plan_duration - 1.5 == pytest.approx(2.0 * (fast.plan_duration - 1.5), rel=1e-9)
    assert slow.peak_speed == pytest.approx(0.5 * fast.peak_speed, rel=1e-9)
    assert slow.peak_accel == pytest.approx(0.25 * fast.peak_accel, rel=1e-9)


def test_that_an_enu_waypoint_lands_where_expected_in_ned():
    rows = [[1.0, 2.0, 1.5, 90.0], [1.0, 3.0, 1.5, 0.0]]  # ENU: 1 m East, 2 m North, 1.5 m up
    traj = _plan(rows, frame="enu")
    start, end = traj.sample(0.0), traj.sample(traj.plan_duration)
    np.testing.assert_allclose(start.p_ned_derivs[0], [2.0, 1.0, -1.5], atol=1e-12)
    np.testing.assert_allclose(end.p_ned_derivs[0], [3.0, 1.0, -1.5], atol=1e-12)
    # ENU yaw 90 deg (facing North) is NED heading 0; ENU yaw 0 (facing East) is NED +90 deg
    assert start.yaw_derivs[0] == pytest.approx(0.0, abs=1e-12)
    assert end.yaw_derivs[0] == pytest.approx(math.pi / 2, abs=1e-12)


def test_that_yaw_turns_the_short_way_across_plus_minus_180():
    traj = _plan([[0.0, 0.0, -1.0, 170.0], [1.0, 0.0, -1.0, -170.0]])
    y0, y1 = traj.sample(0.0).yaw_derivs[0], traj.sample(traj.plan_duration).yaw_derivs[0]
    assert math.degrees(y1 - y0) == pytest.approx(20.0)


def test_that_tangent_heading_follows_the_chords():
    traj = _plan([[0.0, 0.0, -1.0], [0.0, 1.0, -1.0]], heading="tangent")  # due East
    assert traj.sample(0.5 * traj.plan_duration).yaw_derivs[0] == pytest.approx(math.pi / 2)


def test_that_min_crackle_is_c8_and_min_snap_c6_at_interior_knots():
    h, vals = [1.0, 0.7, 1.6, 0.9], np.array([[0.0], [1.0], [-0.5], [2.0], [0.3]])
    for k, smooth in ((4, 6), (5, 8)):
        p = interpolating_spline(h, vals, k)
        c = p.coeffs
        for i in range(len(h) - 1):
            for r in range(smooth + 1):
                left = sum(math.perm(j, r) * c[i, j, 0] for j in range(r, 2 * k)) / h[i] ** r
                right = math.factorial(r) * c[i + 1, r, 0] / h[i + 1] ** r
                assert left == pytest.approx(right, rel=1e-8, abs=1e-8), (k, i, r)
            r = smooth + 1  # the next order jumps
            left = sum(math.perm(j, r) * c[i, j, 0] for j in range(r, 2 * k)) / h[i] ** r
            assert abs(left - math.factorial(r) * c[i + 1, r, 0] / h[i + 1] ** r) > 1e-3


def test_that_the_reference_holds_the_last_waypoint_until_duration():
    traj = _plan(SQUARE, heading=0.0, duration=40.0)
    assert traj.duration == 40.0 and traj.plan_duration < 40.0
    for t in (traj.plan_duration + 0.1, 39.9, 40.0, 55.0):
        m = _m(traj, t)
        np.testing.assert_allclose(m[0, :3], SQUARE[-1], atol=1e-12)
        assert np.abs(m[1:]).max() == 0.0


@pytest.mark.parametrize("rows,kw,match", [
    ([[0.0, 0.0, -1.0]], {}, r"trajectory\.waypoints: expected at least 2 rows"),
    ([[0.0, 0.0, -1.0], [0.0, 0.0, -1.0]], {}, r"trajectory\.waypoints\[1\]: repeats waypoint 0.*dwell_s"),
    ([[0.0, 0.0, -1.0], [1.0, math.nan, -1.0]], {}, r"trajectory\.waypoints\[1\]: expected a finite number"),
    ([[0.0, 0.0, -1.0], [1.0, 0.0]], {}, r"trajectory\.waypoints\[1\]: expected \[x, y, z\]"),
    ([[0.0, 0.0, -1.0, 0.0, -1.0], [1.0, 0.0, -1.0]], {}, r"trajectory\.waypoints\[0\]: dwell_s expected >= 0"),
    (SQUARE, {"duration": 10.0}, r"trajectory\.duration: 10 s is shorter than the waypoint plan.*set duration >="),
    (SQUARE, {"max_speed": 0.0}, r"trajectory\.max_speed: expected > 0"),
    (SQUARE, {"smoothness": "jerk"}, r"trajectory\.smoothness"),
    (SQUARE, {"frame": "xyz"}, r"trajectory\.frame"),
])
def test_that_bad_waypoints_are_rejected_naming_the_key_and_row(rows, kw, match):
    with pytest.raises(ValueError, match=match):
        _plan(rows, **kw)


def test_that_the_square_preset_builds_through_the_config_entry_point():
    cfg = load_config([profile_path("paper-lab"), trajectory_path("square")])
    tc: TrajectoryConfig = cfg.trajectory
    from companion.runtime.trajectory_config import trajectory_from_config

    traj = trajectory_from_config(cfg)
    assert tc.kind == "waypoints" and traj.duration == tc.duration >= traj.plan_duration
    np.testing.assert_allclose(traj.sample(0.0).p_ned_derivs[0], tc.waypoints[0][:3])
    fmin, fmax = np.array(cfg.safety.fence_min_ned), np.array(cfg.safety.fence_max_ned)
    pts = np.array([traj.sample(t).p_ned_derivs[0] for t in np.linspace(0, traj.duration, 500)])
    assert (pts > fmin + 1.0).all() and (pts < fmax - 1.0).all()  # well inside the fence


def test_that_companion_sim_refuses_a_duration_shorter_than_the_plan_as_a_config_error(capsys):
    from companion.cli import main

    assert main(["sim", "--profile", "paper-lab", "--trajectory", "square", "--duration", "10", "--json"]) == 2
    err = capsys.readouterr().err
    assert "config error: trajectory.duration: 10 s is shorter than the waypoint plan" in err
    assert "set duration >= 32.5 s" in err


def test_that_waypoints_beyond_any_arena_are_refused_naming_the_row():
    rows = [list(r) for r in SQUARE]
    rows[2][0] = -3e5
    with pytest.raises(ValueError, match=r"trajectory.waypoints: row 3 .* within ±10000 m"):
        _plan(rows)
