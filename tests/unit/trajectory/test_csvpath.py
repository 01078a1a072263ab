"""Kind "csv": the parser, the C^6 smoothing fit, the file's timing, the limits, the rejects."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.runtime.trajectory_config import trajectory_from_config
from companion.trajectory.csvpath import FIT_TOL_M, make_csv_trajectory, parse_csv
from slungload_core.config import ConfigError, load_config, profile_path, trajectory_path

BLEND = 3.0


def _text(rows, header="t,x,y,z"):
    return "\n".join([header] + [",".join(f"{v:.6f}" for v in r) for r in rows]) + "\n"


def _helix(n=161, dt=0.1, speed=0.2):
    """A slow helix-like path, NED, t from 2 s (not 0: the file's own clock)."""
    t = 2.0 + dt * np.arange(n)
    th = speed * (t - 2.0) / 0.5
    return t, np.column_stack([0.5 * np.cos(th), 0.5 * np.sin(th), -1.0 - 0.1 * np.sin(0.5 * th)])


def _traj(t, xyz, yaw=None, **kw):
    kw.setdefault("blend_time", BLEND)
    kw.setdefault("duration", 100.0)
    return make_csv_trajectory(t, xyz, yaw, **kw)


def _m(traj, t: float) -> np.ndarray:
    ref = traj.sample(t)
    return np.column_stack([ref.p_ned_derivs, ref.yaw_derivs])


def test_that_the_parser_reads_comments_any_column_order_and_an_optional_yaw():
    text = "# a comment\n\n z , T,x,YAW,y\n-1.0,0.0,1.0,90,2.0\n-1.5,1.0,1.5,80,2.5\n" \
           "-1.0,2.0,1.0,70,2.0\n# mid comment\n-1.0,3.5,1.0,60,2.0\n"
    t, xyz, yaw = parse_csv(text)
    np.testing.assert_array_equal(t, [0.0, 1.0, 2.0, 3.5])
    np.testing.assert_array_equal(xyz[1], [1.5, 2.5, -1.5])
    assert yaw is not None and yaw.tolist() == [90.0, 80.0, 70.0, 60.0]
    assert parse_csv(_text([[0, 0, 0, 0], [1, 1, 0, 0], [2, 2, 0, 0], [3, 3, 0, 0]]))[2] is None


@pytest.mark.parametrize("text,match", [
    ("", r"empty file"),
    ("t,x,y\n0,0,0\n", r"line 1: expected a header naming the columns t, x, y, z"),
    ("t,x,y,z,w\n0,0,0,0,0\n", r"line 1: expected a header"),
    ("t,x,y,z\n0,0,0,0\n1,1,0,0\n", r"expected at least 4 data rows, got 2"),
    ("t,x,y,z\n0,0,0,0\n1,1,0\n2,2,0,0\n3,3,0,0\n", r"line 3: expected 4 values"),
    ("t,x,y,z\n0,0,0,0\n1,one,0,0\n2,2,0,0\n3,3,0,0\n", r"line 3: expected numbers"),
    ("t,x,y,z\n0,0,0,0\n1,nan,0,0\n2,2,0,0\n3,3,0,0\n", r"line 3: expected finite numbers"),
    ("# c\nt,x,y,z\n0,0,0,0\n2,1,0,0\n1,2,0,0\n3,3,0,0\n", r"line 5: t = 1.0 s does not increase.*sorted"),
])
def test_that_bad_files_are_rejected_naming_the_line(text, match):
    with pytest.raises(ValueError, match=r"trajectory\.csv_file.*" + match):
        parse_csv(text)


def test_that_the_fit_follows_the_samples_on_the_files_own_clock():
    t, xyz = _helix()
    traj = _traj(t, xyz, heading=0.0)
    assert traj.plan_duration == pytest.approx(t[-1] - t[0] + BLEND)
    for i in range(0, len(t), 10):
        tau = t[i] - t[0]
        if BLEND / 2 <= tau <= t[-1] - t[0] - BLEND / 2:  # in cruise: the file's timing, shifted
            np.testing.assert_allclose(traj.sample(tau + BLEND / 2).p_ned_derivs[0], xyz[i], atol=1e-3)
    # the blends start and end exactly at the first and last samples' fitted points, at rest
    for t_rest, row in ((0.0, xyz[0]), (traj.plan_duration, xyz[-1])):
        m = _m(traj, t_rest)
        np.testing.assert_allclose(m[0, :3], row, atol=1e-3)
        assert np.abs(m[1:]).max() < 1e-12


def test_that_derivatives_match_finite_differences_and_are_continuous_at_the_knots():
    t, xyz = _helix()
    traj = _traj(t, xyz, heading="tangent")
    assert len(traj.knot_times) > 20
    knots = np.array(traj.knot_times)
    h = 1e-4
    for s in np.random.default_rng(2).uniform(0.2, traj.plan_duration - 0.2, 30):
        if np.min(np.abs(knots - s)) < 1e-3 or abs(s - BLEND) < 1e-3 or abs(s - traj.plan_duration + BLEND) < 1e-3:
            continue
        fd = (_m(traj, s - 2 * h) - 8 * _m(traj, s - h) + 8 * _m(traj, s + h) - _m(traj, s + 2 * h)) / (12 * h)
        mid = _m(traj, s)
        scale = np.maximum(1.0, np.abs(mid[1:]))
        assert (np.abs(fd[:-1] - mid[1:]) <= 1e-5 * scale).all(), f"t={s}"
    for k in traj.knot_times:
        left, right = _m(traj, k - 1e-7), _m(traj, k + 1e-7)
        assert (np.abs(left - right) / np.maximum(1.0, np.abs(left))).max() < 1e-5, f"knot {k}"


def test_that_sparse_samples_get_a_knot_each_and_crackle_works_too():
    t = np.array([0.0, 2.0, 4.0, 6.0, 8.0, 10.0])
    xyz = np.column_stack([0.1 * t, 0.05 * t, -1.0 - 0.0 * t])
    traj = _traj(t, xyz, smoothness="crackle", heading=10.0)
    assert len(traj.knot_times) == 4  # a knot at each inner sample (t = 2, 4, 6, 8 s: all in cruise)
    for k in traj.knot_times:
        left, right = _m(traj, k - 1e-7), _m(traj, k + 1e-7)
        assert (np.abs(left - right) / np.maximum(1.0, np.abs(left))).max() < 1e-5


def test_that_enu_rows_and_yaw_land_where_expected_in_ned():
    t = np.arange(8.0)
    xyz_enu = np.column_stack([1.0 + 0.05 * t, 2.0 + 0.0 * t, 1.5 + 0.0 * t])  # drifting East
    traj = _traj(t, xyz_enu, np.full(8, 90.0), frame="enu")
    start = traj.sample(0.0)
    np.testing.assert_allclose(start.p_ned_derivs[0], [2.0, 1.0, -1.5], atol=1e-4)
    assert start.yaw_derivs[0] == pytest.approx(0.0, abs=1e-6)  # ENU 90 deg = facing North


def test_that_the_speed_and_acceleration_limits_are_measured_and_reported():
    t, xyz = _helix(speed=0.2)  # ~0.2 m/s tangential
    traj = _traj(t, xyz, heading=0.0, max_speed=0.5, max_accel=0.5)
    ts = np.linspace(0.0, traj.plan_duration, 4001)
    v = max(float(np.linalg.norm(traj.sample(s).p_ned_derivs[1])) for s in ts)
    assert traj.peak_speed == pytest.approx(v, rel=1e-2) and 0.15 < v < 0.5


@pytest.mark.parametrize("kw,match", [
    (dict(max_speed=0.15), r"speed reaches 0\.\d+ m/s at t = [\d.]+ s of the file \(near row \d+.*trajectory\.max_speed"),
    (dict(max_accel=0.02), r"acceleration reaches .* trajectory\.max_accel"),
])
def test_that_a_path_too_fast_for_the_limits_is_rejected_naming_the_time_and_row(kw, match):
    t, xyz = _helix(speed=0.2)
    with pytest.raises(ValueError, match=r"trajectory\.csv_file: cannot be followed: .*" + match):
        _traj(t, xyz, heading=0.0, **kw)


def test_that_a_corner_too_sharp_to_smooth_is_rejected_naming_the_row():
    t = np.arange(0.0, 10.0, 0.1)
    x = np.where(t < 5.0, 0.1 * t, 0.5)
    y = np.where(t < 5.0, 0.0, 0.1 * (t - 5.0))
    xyz = np.column_stack([x, y, np.full_like(t, -1.0)])
    xyz[50, 0] += 0.2  # a spike
    with pytest.raises(ValueError, match=rf"misses row \d+ \(t = [\d.]+ s\) by 0\.\d+ m > {FIT_TOL_M}"):
        _traj(t, xyz, heading=0.0, max_speed=5.0, max_accel=50.0)


@pytest.mark.parametrize("kw,match", [
    (dict(blend_time=0.0), r"trajectory\.blend_time: kind csv"),
    (dict(duration=5.0), r"trajectory\.duration: 5 s is shorter than the CSV path"),
    (dict(smoothness="jerk"), r"trajectory\.smoothness"),
])
def test_that_bad_settings_are_rejected_naming_the_key(kw, match):
    t, xyz = _helix()
    with pytest.raises(ValueError, match=match):
        _traj(t, xyz, heading=0.0, **kw)


def test_that_the_preset_reads_its_csv_relative_to_its_config_file():
    cfg = load_config([profile_path("paper-lab"), trajectory_path("csv")])
    traj = trajectory_from_config(cfg)
    assert traj.kind == "csv" and traj.duration == cfg.trajectory.duration >= traj.plan_duration
    # path.csv starts at ENU (0.5, 0, 1.0), yaw 90 deg ENU: NED (0, 0.5, -1.0), heading 0
    start = traj.sample(0.0)
    np.testing.assert_allclose(start.p_ned_derivs[0], [0.0, 0.5, -1.0], atol=1e-3)
    assert start.yaw_derivs[0] == pytest.approx(0.0, abs=1e-6)
    assert traj.peak_speed <= cfg.trajectory.max_speed and traj.peak_accel <= cfg.trajectory.max_accel


def test_that_a_relative_csv_file_is_relative_to_the_config_that_set_it(tmp_path, monkeypatch):
    sub = tmp_path / "cfgs"
    sub.mkdir()
    t, xyz = _helix()
    (sub / "mine.csv").write_text(_text(np.column_stack([t, xyz])), encoding="utf-8")
    (sub / "mine.toml").write_text('[trajectory]\nkind = "csv"\ncsv_file = "mine.csv"\nheading = 0.0\n'
                                   'duration = 30.0\nblend_time = 3.0\n', encoding="utf-8")
    monkeypatch.chdir(tmp_path)  # not where the CSV is
    traj = trajectory_from_config(load_config([sub / "mine.toml"]))
    np.testing.assert_allclose(traj.sample(0.0).p_ned_derivs[0], xyz[0], atol=1e-3)
    missing = load_config([sub / "mine.toml"], {"trajectory": {"csv_file": "nowhere.csv"}})
    with pytest.raises(ConfigError, match=r"trajectory\.csv_file: cannot read .*nowhere\.csv"):
        trajectory_from_config(missing)
    with pytest.raises(ValueError, match=r"trajectory\.csv_file: kind 'csv' needs a CSV file"):
        trajectory_from_config(load_config([sub / "mine.toml"], {"trajectory": {"csv_file": ""}}))
    assert math.isfinite(traj.plan_duration)


def test_that_coordinates_beyond_any_arena_are_refused_before_the_fit_without_numpy_warnings():
    """A 1e200 m coordinate overflowed the fit's normal equations to inf (RuntimeWarning in the
    trajectory_files fuzz target); it is now refused naming the row (warnings are errors here)."""
    import warnings

    t, xyz = _helix()
    xyz = xyz.copy()
    xyz[7, 1] = 1e200
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"row 8 .* within ±10000 m"):
            _traj(t, xyz)


def test_that_rows_closer_than_a_tenth_of_a_millisecond_are_refused_naming_the_line():
    """t spacing 1e-60 s gave h^7 = 0 in the fit's penalty and numpy's 0/0 warnings (fuzz)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(ValueError, match=r"line 4: t = .* within 0.0001 s of the previous row"):
            parse_csv("t,x,y,z\n0,0,0,-1\n1,0,0,-1\n1.00000001,0,0,-1\n2,0,0,-1\n3,0,0,-1\n", "f.csv")
        t, xyz = _helix()
        t = t.copy()
        t[5] = t[4] + 1e-6
        with pytest.raises(ValueError, match="at least 0.0001 s apart"):
            _traj(t, xyz)
