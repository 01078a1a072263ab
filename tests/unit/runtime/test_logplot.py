"""Tests for slungload_tools.logplot: the PNGs of a synthetic MCAP flight log, what the figures
show (window RMS, truth overlays, Euler angles, alignment gaps, timing numbers), and the errors."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from companion.runtime.flightlog import FlightLog, NotAnMcapError, load_log
from slungload_tools import logplot
from slungload_tools.logplot import FIGURE_NAMES, build_log_figures, euler_zyx_deg, plot_log
from tests.unit.runtime.test_flightlog import T0, _quat_yaw_pitch_roll, synthetic_flight, write_synthetic_log

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def flight() -> dict[str, list]:
    return synthetic_flight()


@pytest.fixture(scope="module")
def log_path(flight, tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("logplot") / "flight.mcap"
    write_synthetic_log(path, flight)
    return path


@pytest.fixture(scope="module")
def figures(log_path):
    return build_log_figures(load_log(log_path), title="synthetic")


def _labels(ax) -> list[str]:
    return [ln.get_label() for ln in ax.get_lines()]


def test_that_plot_log_writes_the_nine_pngs_in_order(log_path, tmp_path):
    out = tmp_path / "a" / "b"
    paths = plot_log(log_path, out)
    assert [p.name for p in paths] == [f"{n}.png" for n in FIGURE_NAMES]
    assert len(FIGURE_NAMES) == 9 and all(p.parent == out for p in paths)
    for path in paths:
        data = path.read_bytes()
        assert data[:8] == PNG_SIGNATURE and data[-8:-4] == b"IEND", path.name
        assert len(data) > 20_000, (path.name, len(data))
        pixels = imread(path)
        assert pixels[..., :3].std() > 0.05, path.name  # not a blank canvas


def test_that_the_default_title_names_the_file_and_the_metadata(log_path, tmp_path):
    fig_title = logplot._default_title(log_path, load_log(log_path).metadata)
    assert fig_title == "flight.mcap / paper-lab / circle / slungload"


def test_that_a_config_section_repr_in_the_metadata_gives_its_kind():
    meta = {"config": {"trajectory": "{'kind': 'lissajous', 'a': 1.0, 'b': 0.5}",
                       "vehicle": "{'mass': 0.21}", "profile": "x" * 80}}
    assert logplot._meta_value(meta, "trajectory") == "lissajous"
    assert logplot._meta_value(meta, "profile") == ""  # too long for a title
    assert logplot._default_title(Path("f.mcap"), meta) == "f.mcap / lissajous"
    spans = ((0.0, 5.0, "takeoff"), (5.0, 50.0, "track"))
    style = logplot._style(spans, meta, 0.0)
    assert style.marker_s == 35.0 and style.rms_end_s == 50.0  # track start + 30 s (Lissajous)


def test_that_the_error_title_is_the_rms_over_the_track_window(flight, figures):
    """circle: window from track start (8 s) + 20 s to track end (52 s)."""
    e = np.array([rec["e_x"] for _, rec in flight["/control"]])
    s = np.array([t for t, _ in flight["/control"]]) - T0
    sel = (s >= 28.0) & (s <= 52.0)
    rms_cm = 100.0 * math.sqrt(np.mean(np.sum(e[sel] ** 2, axis=1)))
    text = figures["load_error"].get_suptitle()
    assert f"28 s ≤ t ≤ 52 s: {rms_cm:.2f} cm" in text, text
    assert "true load:" in text  # /truth present
    marks = [ln for ln in figures["load_error"].axes[0].get_lines()
             if ln.get_label() == "RMS window start"]
    assert len(marks) == 1 and marks[0].get_xdata()[0] == pytest.approx(28.0)


def test_that_time_axes_shade_the_phases_and_carry_units(figures):
    for name, fig in figures.items():
        if name in ("path3d", "timing"):
            continue
        axes = [ax for ax in fig.axes if ax.get_ylabel()]
        for ax in axes:
            assert re.search(r"\[.+\]", ax.get_ylabel()), (name, ax.get_ylabel())
        labels = [str(p.get_label()) for p in axes[0].patches]
        assert [lb for lb in labels if lb.startswith("phase:")] == [
            "phase: idle", "phase: takeoff", "phase: track", "phase: land"], (name, labels)
        assert any("time since log start [s]" in ax.get_xlabel() for ax in fig.axes), name


def test_that_truth_is_overlaid_when_present(figures, flight, tmp_path):
    assert "load (truth)" in _labels(figures["path3d"].axes[0])
    assert any("truth" in lb for lb in _labels(figures["cable"].axes[1]))
    assert any(lb.startswith(r"$\Delta$ true") for lb in _labels(figures["disturbance"].axes[0]))
    path = tmp_path / "notruth.mcap"
    write_synthetic_log(path, {k: v[:500] for k, v in flight.items() if k != "/truth"})
    figs = build_log_figures(load_log(path), title="x")
    assert not any("truth" in lb for lb in _labels(figs["path3d"].axes[0]))
    assert not any("true" in lb for lb in _labels(figs["disturbance"].axes[0]))
    assert "true load" not in figs["load_error"].get_suptitle()


def test_that_euler_angles_round_trip_for_both_quaternion_signs():
    rng = np.random.default_rng(3)
    angles = np.column_stack([rng.uniform(-3.0, 3.0, 50), rng.uniform(-1.5, 1.5, 50),
                              rng.uniform(-3.1, 3.1, 50)])  # roll, pitch, yaw [rad]
    quats = np.array([_quat_yaw_pitch_roll(y, p, r) for r, p, y in angles])
    for sign in (1.0, -1.0):
        np.testing.assert_allclose(euler_zyx_deg(sign * quats), np.degrees(angles), atol=1e-9)
    assert np.isnan(euler_zyx_deg(np.full((1, 4), np.nan))).all()


def test_that_the_attitude_figure_shows_measured_and_desired_in_degrees(figures):
    ax_yaw = figures["attitude"].axes[2]
    meas = next(ln for ln in ax_yaw.get_lines() if ln.get_label() == "yaw measured")
    want = next(ln for ln in ax_yaw.get_lines() if ln.get_label() == "yaw desired $R_d$")
    s = meas.get_xdata()  # seconds since log start = the synthetic flight's own time
    assert len(s) > 1000
    np.testing.assert_allclose(meas.get_ydata(), np.degrees(0.3 * np.sin(0.2 * s)), atol=1e-6)
    np.testing.assert_allclose(want.get_ydata(), np.degrees(0.3 * np.sin(0.2 * s) + 0.01),
                               atol=1e-6)


def test_that_state_rows_are_matched_by_time_and_missing_ones_are_gaps(flight, tmp_path):
    part = {k: v[:400] for k, v in flight.items()}
    part["/state"] = [row for i, row in enumerate(part["/state"]) if not 100 <= i < 150]
    part["/reference"] = [(t + 0.004, rec) for t, rec in part["/reference"]]  # within tol
    path = tmp_path / "gaps.mcap"
    write_synthetic_log(path, part)
    fig = build_log_figures(load_log(path), title="x")["thrust_rates"]
    y = next(ln for ln in fig.axes[1].get_lines() if "measured" in ln.get_label()).get_ydata()
    assert len(y) == 400
    assert np.isnan(y[100:150]).all() and np.isfinite(y[:100]).all() and np.isfinite(y[150:]).all()
    np.testing.assert_allclose(y[:100], [rec["omega_frd"][0] for _, rec in flight["/state"][:100]])
    err = build_log_figures(load_log(path), title="x")["load_error"].axes[0].get_lines()[0]
    assert np.isfinite(err.get_ydata()[150:]).all()  # reference matched despite the 4 ms offset


def test_that_the_timing_figure_reports_counts_rates_and_percentiles(flight, figures):
    fig = figures["timing"]
    text = fig.get_suptitle()
    assert "6000 control steps, 7 overruns" in text, text
    assert "setpoints sent 2700 (45.0 Hz, 2295 B/s)" in text, text
    a2s = np.array([rec["arrival_to_send_s"] for _, rec in flight["/timing"]])
    p99_ms = np.percentile(a2s, 99) * 1e3
    labels = _labels(fig.axes[1])
    assert f"p99 {p99_ms:.3f} ms" in labels and "budget 2 ms" in labels, labels
    assert fig.axes[1].get_xlabel() == "mocap arrival → setpoint sent [ms]"


def test_that_negative_not_applicable_timings_are_left_out_of_the_percentiles(flight, tmp_path):
    part = {k: v[:400] for k, v in flight.items()}
    part["/timing"] = [(t, {**rec, "arrival_to_send_s": -1.0}) if i % 2 else (t, rec)
                       for i, (t, rec) in enumerate(part["/timing"])]
    path = tmp_path / "neg.mcap"
    write_synthetic_log(path, part)
    fig = build_log_figures(load_log(path), title="x")["timing"]
    kept = [rec["arrival_to_send_s"] for t, rec in part["/timing"] if rec["arrival_to_send_s"] >= 0]
    labels = _labels(fig.axes[1])
    assert f"p50 {np.percentile(kept, 50) * 1e3:.3f} ms" in labels, labels
    legend = [tx.get_text() for tx in fig.axes[1].get_legend().get_texts()]
    assert "200 steps" in legend, legend


def test_that_a_minimal_log_still_gives_every_figure(flight, tmp_path):
    path = tmp_path / "min.mcap"
    write_synthetic_log(path, {"/control": flight["/control"][:300]})
    paths = plot_log(path, tmp_path / "out")
    assert [p.stem for p in paths] == list(FIGURE_NAMES)
    assert all(p.stat().st_size > 5_000 for p in paths)


def test_that_an_unfinished_log_is_plotted_and_says_so(flight, tmp_path):
    path = tmp_path / "open.mcap"
    log = FlightLog(path, validate=False, flush_interval_s=3600.0)
    for topic in ("/state", "/control", "/reference"):
        for t, rec in flight[topic][:300]:
            log.write(topic, t, rec)
    assert log.flush()
    figs = build_log_figures(load_log(path), title="x")  # before close: no summary yet
    log.close()
    assert "[unfinished log" in figs["load_error"].get_suptitle()


def test_that_bad_files_raise_the_clear_error_and_write_nothing(tmp_path):
    out = tmp_path / "out"
    missing = tmp_path / "missing.mcap"
    with pytest.raises(FileNotFoundError, match=re.escape(f"{missing}: not an MCAP flight log (")):
        plot_log(missing, out)
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"PK\x03\x04 definitely a zip file")
    with pytest.raises(NotAnMcapError, match=re.escape(f"{junk}: not an MCAP flight log (")):
        plot_log(junk, out)
    empty_log = tmp_path / "empty.mcap"
    FlightLog(empty_log, validate=False).close()
    with pytest.raises(ValueError, match="not a plottable flight log.*got 0"):
        plot_log(empty_log, out)
    assert not out.exists()
