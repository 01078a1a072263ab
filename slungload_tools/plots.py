"""PNG plots of a simulated or flown slung-load flight, like the seed paper's Fig. 2 and 3.

`write_plots` turns a flight log (numpy arrays at the control rate) into six PNG figures:

====================  ==========================================================================
``load_error.png``    load position error ``e_x = x_L - x_L^d`` components and norm [cm] (Fig. 2a),
                      the RMS of ``|e_x|`` over the RMS window in the title, optional quad-only
                      baseline norm overlaid
``disturbance.png``   disturbance estimate ``Δ̄`` (solid) vs true ``Δ`` (dashed), body FRD [N]
``cable.png``         cable direction ``q`` vs ``q^d`` (dashed), and the angle between them [deg]
``attitude_psi.png``  attitude error function ``Ψ`` (V₁) on a log axis, floor 1e-12
``thrust_rates.png``  thrust [N]; body rates measured vs commanded, FRD [rad/s]
``path3d.png``        3D path of load, reference and quad with equal axis scaling, altitude up
====================  ==========================================================================

Every time-axis panel has a dashed vertical line at ``window_start_s`` (start of the RMS window).

Log keys (``N`` samples, world NED, body FRD, SI units):
``t`` (N,) [s]; ``p_L``, ``p_L_ref``, ``p_Q`` (N, 3) [m]; ``q``, ``q_d`` (N, 3) unit cable
directions (quad to load); ``delta_true_frd``, ``delta_est_frd`` (N, 3) [N]; ``psi_att`` (N,) [-];
``thrust_n`` (N,) [N]; ``omega_frd``, ``omega_cmd_frd`` (N, 3) [rad/s].
Optional, together: ``baseline_t`` (M,) [s] and ``baseline_p_L`` (M, 3) [m], a quad-only run
flown against the same reference; its error is taken against ``p_L_ref`` linearly interpolated
at ``baseline_t``.

``t`` must be finite and non-decreasing. Non-finite values in the other channels (a diverged
run) are drawn as gaps and left out of the RMS rather than rejected.

The figure builders (``load_error_figure`` ... ``path3d_figure``) are public: ``logplot`` draws
MCAP flight logs with them, passing a ``TimeStyle`` and optional ground-truth overlays
``p_L_true``, ``p_Q_true``, ``q_true`` (N, 3); ``delta_true_frd`` may then be absent.

Uses ``matplotlib.figure.Figure`` with the Agg canvas directly: no pyplot, no global backend
state, safe to call from any thread or process. Long logs are decimated by a fixed stride for
drawing only (at most ``MAX_PLOT_POINTS`` per line); the RMS uses every sample.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

DPI = 110
MAX_PLOT_POINTS = 2000
PSI_FLOOR = 1e-12
FIGURE_NAMES = ("load_error", "disturbance", "cable", "attitude_psi", "thrust_rates", "path3d")

_VECTOR_KEYS = (
    "p_L", "p_L_ref", "p_Q", "q", "q_d", "delta_true_frd", "delta_est_frd",
    "omega_frd", "omega_cmd_frd",
)
_SCALAR_KEYS = ("psi_att", "thrust_n")
_BASELINE_KEYS = ("baseline_t", "baseline_p_L")
_AXES_NED = ("x (north)", "y (east)", "z (down)")
_AXES_FRD = ("x (fwd)", "y (right)", "z (down)")
_COLORS = ("C0", "C1", "C2")
_WINDOW_STYLE = {"color": "0.35", "linestyle": "--", "linewidth": 1.0}
_TRUE_STYLE = {"color": "C3", "lw": 1.0, "alpha": 0.85}


@dataclass(frozen=True, slots=True)
class TimeStyle:
    """Time-axis marks: dashed line at ``marker_s`` [s] (also the load-error RMS start; the RMS
    ends at ``rms_end_s``), bottom ``xlabel``, shaded ``(start_s, end_s, label)`` phase spans."""

    marker_s: float
    marker_label: str = "RMS window start"
    xlabel: str = "time t [s]"
    rms_end_s: float = math.inf
    spans: tuple[tuple[float, float, str], ...] = ()


def write_plots(
    log: Mapping[str, np.ndarray], out_dir: Path, *, title: str, window_start_s: float
) -> list[Path]:
    """Write the six flight figures as PNG files into ``out_dir`` (created, parents ok).

    Args:
        log: flight log, keys and shapes as in the module docstring.
        out_dir: destination folder.
        title: shown as every figure's suptitle (e.g. "lissajous / slungload / paper-lab").
        window_start_s: start of the RMS window [s]; marked on every time axis.

    Returns:
        The written paths, in the order of ``FIGURE_NAMES``.

    Raises:
        ValueError: a key is missing or has the wrong shape (message names the key, expected
            and got shape), ``t`` is non-finite or decreasing, or the baseline is incomplete.
    """
    figures = build_figures(log, title=title, window_start_s=window_start_s)
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        path = out_dir / f"{name}.png"
        fig.savefig(path, dpi=DPI, format="png")
        paths.append(path)
    return paths


def build_figures(
    log: Mapping[str, np.ndarray], *, title: str, window_start_s: float
) -> dict[str, Figure]:
    """Validate ``log`` and build the six figures (not saved), keyed by ``FIGURE_NAMES``."""
    if not math.isfinite(window_start_s):
        raise ValueError(f"window_start_s: expected a finite number, got {window_start_s!r}")
    data = _validate(log)
    style = TimeStyle(float(window_start_s))
    return {
        "load_error": load_error_figure(data, title, style),
        "disturbance": disturbance_figure(data, title, style),
        "cable": cable_figure(data, title, style),
        "attitude_psi": psi_figure(data, title, style),
        "thrust_rates": thrust_rates_figure(data, title, style),
        "path3d": path3d_figure(data, title),
    }


def window_rms(t: np.ndarray, err_norm: np.ndarray, window_start_s: float,
               window_end_s: float = math.inf) -> float:
    """RMS of ``err_norm`` (N,) over samples with ``window_start_s <= t <= window_end_s``,
    ignoring non-finite samples; NaN if the window holds no finite sample."""
    sel = err_norm[(t >= window_start_s) & (t <= window_end_s) & np.isfinite(err_norm)]
    return float(np.sqrt(np.mean(sel * sel))) if sel.size else float("nan")


# --- validation ---------------------------------------------------------------------------


def _as_float(log: Mapping[str, np.ndarray], key: str) -> np.ndarray:
    try:
        arr = np.asarray(log[key], dtype=float)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"log[{key!r}]: expected a numeric array, got {exc}") from None
    return arr


def _check_time(key: str, t: np.ndarray) -> None:
    if t.ndim != 1 or t.shape[0] < 2:
        raise ValueError(f"log[{key!r}]: expected shape (N,) with N >= 2, got {t.shape}")
    if not np.all(np.isfinite(t)):
        bad = np.count_nonzero(~np.isfinite(t))
        raise ValueError(f"log[{key!r}]: expected finite times, got {bad} non-finite")
    dec = np.flatnonzero(np.diff(t) < 0.0)
    if dec.size:
        raise ValueError(
            f"log[{key!r}]: expected non-decreasing times, got a decrease at index {dec[0] + 1}"
        )


def _validate(log: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Shape-check every key against ``N = len(t)``; return float copies with non-finite as NaN."""
    required = ("t", *_VECTOR_KEYS, *_SCALAR_KEYS)
    missing = [k for k in required if k not in log]
    if missing:
        raise ValueError(f"log: missing key(s) {', '.join(repr(k) for k in missing)}")
    t = _as_float(log, "t")
    _check_time("t", t)
    n = t.shape[0]
    data = {"t": t}
    for key in required[1:]:
        expected = (n, 3) if key in _VECTOR_KEYS else (n,)
        arr = _as_float(log, key)
        if arr.shape != expected:
            raise ValueError(f"log[{key!r}]: expected shape {expected}, got {arr.shape}")
        data[key] = np.where(np.isfinite(arr), arr, np.nan)
    present = [k for k in _BASELINE_KEYS if k in log]
    if len(present) == 1:
        other = next(k for k in _BASELINE_KEYS if k not in log)
        raise ValueError(f"log: {present[0]!r} given without {other!r}; the baseline needs both")
    if present:
        bt = _as_float(log, "baseline_t")
        _check_time("baseline_t", bt)
        bp = _as_float(log, "baseline_p_L")
        if bp.shape != (bt.shape[0], 3):
            raise ValueError(
                f"log['baseline_p_L']: expected shape {(bt.shape[0], 3)}, got {bp.shape}"
            )
        data["baseline_t"] = bt
        data["baseline_p_L"] = np.where(np.isfinite(bp), bp, np.nan)
    return data


# --- helpers ------------------------------------------------------------------------------


def stride_idx(n: int) -> np.ndarray:
    """Drawing indices: every k-th sample, at most ~MAX_PLOT_POINTS of them, plus the last."""
    step = max(1, math.ceil(n / MAX_PLOT_POINTS))
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def new_time_figure(title: str, nrows: int, height_in: float) -> tuple[Figure, list]:
    """Figure (11 in wide, Agg canvas) with ``nrows`` stacked panels sharing the time axis."""
    fig = Figure(figsize=(11.0, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(nrows, 1, sharex=True, squeeze=False)[:, 0].tolist()
    fig.suptitle(title)
    return fig, axes


def finish_time_axes(axes: list, style: TimeStyle) -> None:
    """Phase spans, marker line, grid and legend on each panel; time label on the bottom one."""
    colors: dict[str, str] = {}
    for start, end, label in style.spans:
        new = label not in colors
        color = colors.setdefault(label, f"C{len(colors) % 10}")
        for i, ax in enumerate(axes):
            ax.axvspan(start, end, color=color, alpha=0.08, lw=0,
                       label=f"phase: {label}" if new and i == 0 else None)
    for i, ax in enumerate(axes):
        ax.axvline(style.marker_s, label=style.marker_label if i == 0 else None, **_WINDOW_STYLE)
        ax.grid(True, alpha=0.4)
        if ax.get_legend_handles_labels()[0]:  # outside the axes on the right: hides no data
            ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), borderaxespad=0.0,
                      fontsize="small")
    axes[-1].set_xlabel(style.xlabel)


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle between rows of a and b (N, 3) [deg]; atan2 form, accurate near 0 and 180 deg."""
    cross = np.linalg.norm(np.cross(a, b), axis=1)
    dot = np.einsum("ij,ij->i", a, b)
    return np.degrees(np.arctan2(cross, dot))


# --- figures ------------------------------------------------------------------------------


def load_error_figure(d: Mapping[str, np.ndarray], title: str, style: TimeStyle) -> Figure:
    """Load position error components and norm [cm]; overlays: baseline, ``p_L_true``."""
    t, w, w_end = d["t"], style.marker_s, style.rms_end_s
    e_m = d["p_L"] - d["p_L_ref"]
    norm_m = np.linalg.norm(e_m, axis=1)
    rms_m = window_rms(t, norm_m, w, w_end)
    span = f"t ≥ {w:g} s" if math.isinf(w_end) else f"{w:g} s ≤ t ≤ {w_end:g} s"
    head = f"load error RMS over {span}: " + (
        f"{100.0 * rms_m:.2f} cm" if math.isfinite(rms_m) else "n/a (no samples)"
    )
    fig, (ax_c, ax_n) = new_time_figure(title, 2, 7.0)
    i = stride_idx(t.size)
    for k in range(3):
        ax_c.plot(t[i], 100.0 * e_m[i, k], color=_COLORS[k], lw=1.2, label=f"$e_x$ {_AXES_NED[k]}")
    ax_n.plot(t[i], 100.0 * norm_m[i], color="k", lw=1.4, label=r"$\|e_x\|$ slung-load controller")
    if "baseline_t" in d:
        bt = d["baseline_t"]
        ref = np.column_stack([np.interp(bt, t, d["p_L_ref"][:, k]) for k in range(3)])
        b_norm_m = np.linalg.norm(d["baseline_p_L"] - ref, axis=1)
        b_rms_m = window_rms(bt, b_norm_m, w)
        bi = stride_idx(bt.size)
        ax_n.plot(bt[bi], 100.0 * b_norm_m[bi], color="C3", lw=1.0, alpha=0.8,
                  label=r"$\|e_x\|$ quad-only baseline")
        if math.isfinite(b_rms_m):
            head += f"  (quad-only baseline: {100.0 * b_rms_m:.2f} cm)"
    if "p_L_true" in d:
        true_norm_m = np.linalg.norm(d["p_L_true"] - d["p_L_ref"], axis=1)
        ax_n.plot(t[i], 100.0 * true_norm_m[i], ls="--", label=r"$\|e_x\|$ (truth)", **_TRUE_STYLE)
        true_rms_m = window_rms(t, true_norm_m, w, w_end)
        if math.isfinite(true_rms_m):
            head += f"  (true load: {100.0 * true_rms_m:.2f} cm)"
    fig.suptitle(f"{title}\n{head}")
    ax_c.set_ylabel("load position error $e_x$ [cm]\n(NED)")
    ax_n.set_ylabel(r"$\|e_x\|$ [cm]")
    ax_n.set_ylim(bottom=0.0)
    finish_time_axes([ax_c, ax_n], style)
    return fig


def disturbance_figure(d: Mapping[str, np.ndarray], title: str, style: TimeStyle) -> Figure:
    """Δ̄ estimate (solid) and, when ``delta_true_frd`` is present, the true Δ (dashed) [N]."""
    t = d["t"]
    has_true = "delta_true_frd" in d
    fig, (ax,) = new_time_figure(title, 1, 5.5)
    i = stride_idx(t.size)
    for k in range(3):
        ax.plot(t[i], d["delta_est_frd"][i, k], color=_COLORS[k], lw=1.3,
                label=rf"$\bar\Delta$ estimate {_AXES_FRD[k]}")
        if has_true:
            ax.plot(t[i], d["delta_true_frd"][i, k], color=_COLORS[k], lw=1.1, ls="--",
                    label=rf"$\Delta$ true {_AXES_FRD[k]}")
    ax.set_ylabel("body-frame disturbance force (FRD) [N]")
    ax.set_title(r"disturbance estimate $\bar\Delta$ (solid) vs true $\Delta$ (dashed)"
                 if has_true else r"disturbance estimate $\bar\Delta$")
    finish_time_axes([ax], style)
    return fig


def cable_figure(d: Mapping[str, np.ndarray], title: str, style: TimeStyle) -> Figure:
    """Cable direction q vs q^d and the angle between them [deg]; overlay: ``q_true``."""
    t = d["t"]
    fig, (ax_q, ax_a) = new_time_figure(title, 2, 7.0)
    i = stride_idx(t.size)
    for k in range(3):
        ax_q.plot(t[i], d["q"][i, k], color=_COLORS[k], lw=1.3, label=f"$q$ {_AXES_NED[k]}")
        ax_q.plot(t[i], d["q_d"][i, k], color=_COLORS[k], lw=1.1, ls="--",
                  label=f"$q^d$ {_AXES_NED[k]}")
    ax_a.plot(t[i], _angle_deg(d["q"][i], d["q_d"][i]), color="k", lw=1.3,
              label=r"$\angle(q, q^d)$")
    if "q_true" in d:
        ax_a.plot(t[i], _angle_deg(d["q_true"][i], d["q_d"][i]), ls="--",
                  label=r"$\angle(q_{true}, q^d)$ (truth)", **_TRUE_STYLE)
    ax_q.set_ylabel("cable direction (NED, unit) [-]")
    ax_q.set_title("cable direction $q$ (solid) vs desired $q^d$ (dashed)")
    ax_a.set_ylabel(r"angle between $q$ and $q^d$ [deg]")
    ax_a.set_ylim(bottom=0.0)
    finish_time_axes([ax_q, ax_a], style)
    return fig


def psi_figure(d: Mapping[str, np.ndarray], title: str, style: TimeStyle) -> Figure:
    """Attitude error function Ψ on a log axis (floor ``PSI_FLOOR``)."""
    t = d["t"]
    fig, (ax,) = new_time_figure(title, 1, 5.5)
    i = stride_idx(t.size)
    ax.semilogy(t[i], np.clip(d["psi_att"][i], PSI_FLOOR, None), color="C4", lw=1.3,
                label=r"$\Psi(R_e)$ ($V_1$)")
    ax.set_ylabel(rf"attitude error function $\Psi$ [-] (log, floor {PSI_FLOOR:g})")
    ax.set_title(r"attitude error $\Psi = \Sigma_i\, \lambda_i (1 - e_i^T R_e e_i)$"
                 ": finite-time convergence")
    finish_time_axes([ax], style)
    return fig


def thrust_rates_figure(d: Mapping[str, np.ndarray], title: str, style: TimeStyle) -> Figure:
    """Thrust [N]; body rates measured vs commanded, FRD [rad/s]."""
    t = d["t"]
    fig, axes = new_time_figure(title, 4, 9.0)
    i = stride_idx(t.size)
    axes[0].plot(t[i], d["thrust_n"][i], color="k", lw=1.3, label="commanded thrust $f$")
    axes[0].set_ylabel("thrust [N]")
    names = ("roll rate p", "pitch rate q", "yaw rate r")
    for k in range(3):
        ax = axes[k + 1]
        ax.plot(t[i], d["omega_frd"][i, k], color=_COLORS[k], lw=1.2, label=f"{names[k]} measured")
        ax.plot(t[i], d["omega_cmd_frd"][i, k], color="k", lw=0.9, ls="--",
                label=f"{names[k]} commanded")
        ax.set_ylabel(f"$\\omega$ {_AXES_FRD[k]}\n[rad/s]")
    axes[1].set_title("body rates (FRD): measured (solid) vs commanded (dashed)")
    finish_time_axes(axes, style)
    return fig


def path3d_figure(d: Mapping[str, np.ndarray], title: str) -> Figure:
    """3D path of load, reference, quad (+ truth); NED drawn as (east, north, up) = (y, x, -z)."""
    fig = Figure(figsize=(8.5, 7.5), layout="constrained")
    FigureCanvasAgg(fig)
    fig.suptitle(title)
    ax = fig.add_subplot(projection="3d")
    i = stride_idx(d["t"].size)
    series = (  # reference last so that it stays visible on top of a converged load path
        ("p_Q", "quadrotor", {"color": "C1", "lw": 0.7, "alpha": 0.8}),
        ("p_L", "load", {"color": "C0", "lw": 1.8}),
        ("p_Q_true", "quadrotor (truth)", {"color": "C3", "lw": 0.6, "alpha": 0.6, "ls": ":"}),
        ("p_L_true", "load (truth)", {"color": "C3", "lw": 1.0, "ls": ":"}),
        ("p_L_ref", "load reference", {"color": "k", "ls": "--", "lw": 1.0}),
    )
    pts = []
    for key, label, style in series:
        if key not in d:
            continue
        p = d[key][i]
        enu = np.column_stack([p[:, 1], p[:, 0], -p[:, 2]])
        ax.plot(enu[:, 0], enu[:, 1], enu[:, 2], label=label, **style)
        pts.append(enu)
    start = d["p_L"][0]
    ax.scatter([start[1]], [start[0]], [-start[2]], color="C0", marker="o", s=25,
               label="load start")
    _equal_3d_axes(ax, np.concatenate(pts))
    ax.set_xlabel("east  $y$ [m]", labelpad=8)
    ax.set_ylabel("north  $x$ [m]", labelpad=8)
    ax.set_zlabel("up  $-z$ [m]", labelpad=8)
    ax.set_title("3D path: load (solid) vs reference (dashed), quadrotor (thin)")
    ax.legend(loc="upper left", fontsize="small")
    fig.text(0.01, 0.01, "NED data shown with altitude up: axes are east = y, north = x, up = -z "
             "(right-handed view, equal scaling)", fontsize="small", color="0.3")
    return fig


def _equal_3d_axes(ax, pts: np.ndarray) -> None:
    """Same metres per unit length on all three axes; a flat axis still gets some height."""
    finite = pts[np.all(np.isfinite(pts), axis=1)]
    if finite.size == 0:
        return
    lo, hi = finite.min(axis=0), finite.max(axis=0)
    span = np.maximum(hi - lo, 1e-3)
    span = np.maximum(span, 0.25 * span.max()) * 1.08
    mid = 0.5 * (lo + hi)
    ax.set_xlim(mid[0] - span[0] / 2, mid[0] + span[0] / 2)
    ax.set_ylim(mid[1] - span[1] / 2, mid[1] + span[1] / 2)
    ax.set_zlim(mid[2] - span[2] / 2, mid[2] + span[2] / 2)
    ax.set_box_aspect(tuple(span.tolist()))
