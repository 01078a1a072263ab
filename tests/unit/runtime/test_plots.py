"""Tests for slungload_tools.plots: files, PNG validity, content checks on the built figures."""

from __future__ import annotations

import re
import struct
from pathlib import Path

import numpy as np
import pytest
from matplotlib.image import imread

from slungload_tools import plots
from slungload_tools.plots import FIGURE_NAMES, build_figures, window_rms, write_plots

N = 2000
DT = 0.01
WINDOW_S = 10.0
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
REQUIRED = (
    "t", "p_L", "p_L_ref", "p_Q", "q", "q_d", "delta_true_frd", "delta_est_frd",
    "psi_att", "thrust_n", "omega_frd", "omega_cmd_frd",
)


def make_log(
    n: int = N, *, seed: int = 0, tau_s: float = 3.0, amp: float = 1.0
) -> dict[str, np.ndarray]:
    """Synthetic flight: Lissajous reference, errors decaying with time constant tau_s."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) * DT
    w = 2.0 * np.pi / 10.0
    ref = np.column_stack([amp * np.sin(w * t), 0.5 * amp * np.sin(2 * w * t), np.full(n, -1.0)])
    dec = np.exp(-t / tau_s)[:, None]
    p_L = ref + dec * np.array([0.2, -0.1, 0.05]) + 0.002 * rng.standard_normal((n, 3))
    q_d = np.column_stack([0.1 * np.sin(w * t), 0.05 * np.cos(w * t), np.ones(n)])
    q_d /= np.linalg.norm(q_d, axis=1, keepdims=True)
    q = q_d + dec * np.array([0.2, 0.1, 0.0])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    d_true = np.tile([0.02, -0.015, 0.0], (n, 1))
    om_cmd = np.column_stack([0.3 * np.sin(3 * t), 0.2 * np.cos(2 * t), 0.05 * np.sin(t)]) * dec
    return {
        "t": t,
        "p_L": p_L,
        "p_L_ref": ref,
        "p_Q": p_L - 0.6 * q,
        "q": q,
        "q_d": q_d,
        "delta_true_frd": d_true,
        "delta_est_frd": d_true * (1.0 - dec),
        "psi_att": 0.3 * np.maximum(1.0 - t / (2.0 * tau_s / 3.0), 0.0) ** 2,  # 0 after 2 tau/3
        "thrust_n": 3.0 + 0.5 * dec[:, 0] + 0.02 * rng.standard_normal(n),
        "omega_frd": om_cmd + 0.02 * rng.standard_normal((n, 3)),
        "omega_cmd_frd": om_cmd,
    }


def png_size(path: Path) -> tuple[int, int]:
    """(width, height) from the IHDR chunk."""
    head = path.read_bytes()[:24]
    assert head[12:16] == b"IHDR"
    return struct.unpack(">II", head[16:24])


@pytest.fixture(scope="module")
def written(tmp_path_factory) -> list[Path]:
    out = tmp_path_factory.mktemp("plots") / "a" / "b"  # parents must be created
    return write_plots(make_log(), out, title="synthetic / slungload / ideal",
                       window_start_s=WINDOW_S)


def test_that_write_plots_returns_the_six_paths_in_order(written):
    assert [p.name for p in written] == [f"{n}.png" for n in FIGURE_NAMES]
    assert len(FIGURE_NAMES) == 6
    assert len({p.parent for p in written}) == 1


@pytest.mark.parametrize("index", range(6))
def test_that_each_file_is_a_valid_png_of_plausible_size(written, index):
    path = written[index]
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[-8:-4] == b"IEND"
    assert len(data) > 10_000
    width, height = png_size(path)
    assert 700 <= width <= 1400 and 500 <= height <= 1100, (width, height)
    pixels = imread(path)
    assert pixels.shape[:2] == (height, width)
    assert pixels[..., :3].std() > 0.05  # not a blank canvas


def test_that_time_series_figures_are_rendered_at_the_documented_dpi(written):
    width, _ = png_size(written[0])
    assert width == round(11.0 * plots.DPI)


def test_that_the_same_log_gives_identical_images_and_a_different_log_different_ones(
    written, tmp_path
):
    same = write_plots(make_log(), tmp_path / "same", title="synthetic / slungload / ideal",
                       window_start_s=WINDOW_S)
    other = write_plots(make_log(seed=1, tau_s=1.0, amp=1.5), tmp_path / "other",
                        title="synthetic / slungload / ideal", window_start_s=WINDOW_S)
    for a, b, c in zip(written, same, other):
        assert a.read_bytes() == b.read_bytes(), a.name
        pa, pc = imread(a), imread(c)
        assert pa.shape != pc.shape or np.abs(pa - pc).max() > 0.1, a.name


@pytest.mark.parametrize("key", REQUIRED)
def test_that_a_missing_key_raises_value_error_naming_it(key, tmp_path):
    log = make_log(200)
    del log[key]
    with pytest.raises(ValueError, match=re.escape(repr(key))):
        write_plots(log, tmp_path, title="x", window_start_s=0.0)
    assert not any(tmp_path.iterdir())


@pytest.mark.parametrize(
    ("key", "bad_shape", "expected"),
    [
        ("p_L", (200, 2), (200, 3)),
        ("q_d", (199, 3), (200, 3)),
        ("omega_cmd_frd", (3, 200), (200, 3)),
        ("psi_att", (200, 1), (200,)),
        ("thrust_n", (201,), (200,)),
    ],
)
def test_that_a_wrong_shape_raises_with_key_expected_and_got(key, bad_shape, expected):
    log = make_log(200)
    log[key] = np.zeros(bad_shape)
    with pytest.raises(ValueError) as info:
        build_figures(log, title="x", window_start_s=0.0)
    msg = str(info.value)
    assert repr(key) in msg and str(expected) in msg and str(bad_shape) in msg, msg


def test_that_bad_time_axis_raises():
    log = make_log(200)
    log["t"] = log["t"][::-1].copy()
    with pytest.raises(ValueError, match="non-decreasing"):
        build_figures(log, title="x", window_start_s=0.0)
    log = make_log(200)
    log["t"][5] = np.nan
    with pytest.raises(ValueError, match="finite"):
        build_figures(log, title="x", window_start_s=0.0)
    with pytest.raises(ValueError, match="'t'"):
        build_figures({**make_log(200), "t": np.zeros((200, 1))}, title="x", window_start_s=0.0)


def test_that_half_a_baseline_raises_naming_the_missing_key():
    log = make_log(200)
    log["baseline_p_L"] = log["p_L"]
    with pytest.raises(ValueError, match="'baseline_t'"):
        build_figures(log, title="x", window_start_s=0.0)
    log["baseline_t"] = log["t"][:-1]
    with pytest.raises(ValueError, match=re.escape("expected shape (199, 3), got (200, 3)")):
        build_figures(log, title="x", window_start_s=0.0)


def test_that_window_rms_uses_only_finite_samples_inside_the_window():
    t = np.arange(10.0)
    err = np.array([100.0] * 5 + [3.0, 4.0, np.nan, 3.0, 4.0])
    assert window_rms(t, err, 5.0) == pytest.approx(np.sqrt(12.5), rel=1e-12)
    assert np.isnan(window_rms(t, err, 20.0))


def test_that_the_error_title_states_the_window_rms_and_the_baseline_rms():
    log = make_log()
    t = log["t"]
    in_window = t[:, None] >= WINDOW_S
    log["p_L"] = log["p_L_ref"] + np.where(in_window, [0.03, 0.0, 0.04], [1.0, 0.0, 0.0])
    log["baseline_t"] = t[::2]
    log["baseline_p_L"] = log["p_L_ref"][::2] + np.array([0.0, 0.12, 0.0])
    fig = build_figures(log, title="my flight", window_start_s=WINDOW_S)["load_error"]
    text = fig.get_suptitle()
    assert text.startswith("my flight\n")
    assert f"t ≥ {WINDOW_S:g} s: 5.00 cm" in text, text
    assert "quad-only baseline: 12.00 cm" in text, text
    labels = [ln.get_label() for ln in fig.axes[1].get_lines()]
    assert any("baseline" in lb for lb in labels), labels


def test_that_the_error_figure_plots_centimetres():
    log = make_log()
    fig = build_figures(log, title="x", window_start_s=WINDOW_S)["load_error"]
    ex_line = fig.axes[0].get_lines()[0]
    t_plot = ex_line.get_xdata()
    want_cm = 100.0 * np.interp(t_plot, log["t"], log["p_L"][:, 0] - log["p_L_ref"][:, 0])
    np.testing.assert_allclose(ex_line.get_ydata(), want_cm, atol=1e-9)


def test_that_every_time_axis_marks_the_window_start_and_has_a_legend_and_labels():
    figs = build_figures(make_log(), title="title here", window_start_s=WINDOW_S)
    for name, fig in figs.items():
        assert "title here" in fig.get_suptitle(), name
        if name == "path3d":
            continue
        for ax in fig.axes:
            marks = [ln for ln in ax.get_lines() if np.allclose(ln.get_xdata(), WINDOW_S)
                     and ln.get_linestyle() == "--"]
            assert len(marks) == 1, (name, ax.get_ylabel())
            assert ax.get_legend() is not None, name
            assert "[" in ax.get_ylabel(), (name, ax.get_ylabel())
        assert fig.axes[-1].get_xlabel() == "time t [s]", name


def test_that_psi_is_on_a_log_axis_clipped_at_the_floor():
    log = make_log(500)
    log["psi_att"][-1] = -1e-17  # round-off below zero must land on the floor too
    fig = build_figures(log, title="x", window_start_s=WINDOW_S)["attitude_psi"]
    ax = fig.axes[0]
    assert ax.get_yscale() == "log"
    y = ax.get_lines()[0].get_ydata()
    psi = log["psi_att"]
    np.testing.assert_array_equal(y[psi > plots.PSI_FLOOR], psi[psi > plots.PSI_FLOOR])
    np.testing.assert_array_equal(y[psi <= plots.PSI_FLOOR], plots.PSI_FLOOR)
    assert y[-1] == plots.PSI_FLOOR and y[0] == 0.3


def test_that_cable_angle_is_in_degrees():
    log = make_log(200)
    tilt = np.radians(7.0)
    log["q_d"] = np.tile([0.0, 0.0, 1.0], (200, 1))
    log["q"] = np.tile([np.sin(tilt), 0.0, np.cos(tilt)], (200, 1))
    fig = build_figures(log, title="x", window_start_s=0.5)["cable"]
    np.testing.assert_allclose(fig.axes[1].get_lines()[0].get_ydata(), 7.0, atol=1e-9)


def test_that_path3d_uses_equal_scaling_with_altitude_up():
    log = make_log()
    fig = build_figures(log, title="x", window_start_s=WINDOW_S)["path3d"]
    ax = fig.axes[0]
    spans = np.array([np.ptp(ax.get_xlim()), np.ptp(ax.get_ylim()), np.ptp(ax.get_zlim())])
    aspect = np.asarray(ax.get_box_aspect())
    np.testing.assert_allclose(spans / spans[0], aspect / aspect[0], rtol=1e-9)
    assert "up" in ax.get_zlabel() and "-z" in ax.get_zlabel()
    load = next(ln for ln in ax.get_lines() if ln.get_label() == "load")
    _, _, z_up = load.get_data_3d()
    np.testing.assert_allclose(z_up[-1], -log["p_L"][-1, 2])
    quad = next(ln for ln in ax.get_lines() if ln.get_label() == "quadrotor")
    assert quad.get_linewidth() < load.get_linewidth()
    assert np.mean(quad.get_data_3d()[2]) > np.mean(z_up)  # quad above the hanging load
    assert any("altitude up" in tx.get_text() for tx in fig.texts)


def test_that_long_logs_are_decimated_for_drawing_but_keep_the_last_sample():
    log = make_log(50_000)
    fig = build_figures(log, title="x", window_start_s=WINDOW_S)["thrust_rates"]
    x = fig.axes[0].get_lines()[0].get_xdata()
    assert len(x) <= plots.MAX_PLOT_POINTS + 1
    assert x[-1] == log["t"][-1]


def test_that_non_finite_samples_are_drawn_as_gaps_not_rejected():
    log = make_log(500)
    log["thrust_n"][100:120] = np.inf
    log["p_L"][400, 1] = np.nan
    fig = build_figures(log, title="x", window_start_s=1.0)
    y = fig["thrust_rates"].axes[0].get_lines()[0].get_ydata()
    assert np.isnan(y[100:120]).all() and np.isfinite(y[:100]).all()
    assert "cm" in fig["load_error"].get_suptitle()


def test_that_plotting_leaves_pyplot_and_the_global_backend_alone(tmp_path):
    """Run in a fresh interpreter: importing and calling write_plots must not import pyplot."""
    import subprocess
    import sys

    code = (
        "import sys, numpy as np\n"
        "from pathlib import Path\n"
        "sys.path.insert(0, sys.argv[1])\n"
        "from test_plots import make_log\n"
        "from slungload_tools.plots import write_plots\n"
        "write_plots(make_log(200), Path(sys.argv[2]), title='x', window_start_s=0.5)\n"
        "assert 'matplotlib.pyplot' not in sys.modules, 'pyplot imported'\n"
    )
    here = str(Path(__file__).parent)
    root = str(Path(__file__).parents[3])
    res = subprocess.run([sys.executable, "-c", code, here, str(tmp_path)], cwd=root,
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    assert len(list(tmp_path.glob("*.png"))) == 6
