"""PNG figures of an MCAP flight log (``companion plot LOG --out DIR``), like the seed's Figs 5-16.

``plot_log`` writes, in the order of ``FIGURE_NAMES``:

================  ================================================================================
``path3d``        3D load path vs reference, vehicle path (plots.path3d_figure)
``load_error``    load position error components and norm [cm], RMS over the window in the title
``disturbance``   disturbance estimate Δ̄, body FRD [N]
``attitude_psi``  attitude error function Ψ (log axis)
``attitude``      roll, pitch, yaw [deg] of ``/state`` quat_ned_frd vs ``/control`` R_d_quat
``cable``         cable direction q vs q^d, and the angle between them [deg]
``thrust_rates``  commanded thrust [N]; body rates measured vs commanded, FRD [rad/s]
``timing``        histograms of control-step compute time and mocap arrival → setpoint sent with
                  p50 / p99, control period with overruns, mocap frame age
``timeline``      flight phases as shaded spans with the ``/event`` messages; armed, link, cable
                  taut, mocap accepted; battery voltage and rejected mocap samples
================  ================================================================================

When the log holds ``/truth`` (SITL), the true load and vehicle paths, the true load error, the
true cable angle and the true Δ are overlaid.

Time axis: seconds since the first ``/control`` message. ``/control`` defines the control steps;
``/state`` and ``/reference`` rows are matched to them by time (the loop stamps all three with the
time of the state the controller used; a step without a match within half a control period is a
gap). ``/truth`` is linearly interpolated onto the control times. Every time axis shades the
flight phases (from ``/control`` phase). RMS window of the load-error title: the first ``track``
phase, starting ``metrics.window_start_for(trajectory)`` seconds in (metadata key ``trajectory``
in any metadata record; 10 s when absent), or the whole log when there is no ``track`` phase.
"""

from __future__ import annotations

import ast
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from companion.runtime.flightlog_read import FlightLogData, load_log
from companion.runtime.metrics import window_start_for
from slungload_tools import plots
from slungload_tools.plots import TimeStyle, finish_time_axes, new_time_figure

FIGURE_NAMES = ("path3d", "load_error", "disturbance", "attitude_psi", "attitude", "cable",
                "thrust_rates", "timing", "timeline")
ARRIVAL_TO_SEND_BUDGET_S = 0.002  # issue #4: mocap arrival → setpoint bytes sent p99 ≤ 2 ms
_TITLE_KEYS = ("profile", "trajectory", "controller", "autopilot", "link")


def plot_log(path: str | Path, out_dir: str | Path, *, title: str | None = None) -> list[Path]:
    """Read the flight log at ``path`` and write the ``FIGURE_NAMES`` PNGs into ``out_dir``.

    Returns:
        The written paths, in the order of ``FIGURE_NAMES``.

    Raises:
        FileNotFoundError: "<path>: not an MCAP flight log (no such file)".
        NotAnMcapError: "<path>: not an MCAP flight log (...)" (a ValueError).
        ValueError: the log has fewer than 2 ``/control`` messages (nothing to plot).
    """
    path = Path(path)
    log = load_log(path)
    figures = build_log_figures(log, title=title or _default_title(path, log.metadata),
                                source=str(path))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for name, fig in figures.items():
        paths.append(out / f"{name}.png")
        fig.savefig(paths[-1], dpi=plots.DPI, format="png")
    return paths


def build_log_figures(log: FlightLogData, *, title: str, source: str = "log") -> dict[str, Figure]:
    """The ``FIGURE_NAMES`` figures (not saved) of a decoded log; see the module docstring."""
    topics = log.topics
    ctrl = topics.get("/control", {})
    t_abs = np.asarray(ctrl.get("t", []), dtype=float)
    if t_abs.size < 2 or not np.all(np.isfinite(t_abs)):
        raise ValueError(f"{source}: not a plottable flight log (expected >= 2 /control messages "
                         f"with finite t, got {t_abs.size})")
    order = np.argsort(t_abs, kind="stable")
    t0 = float(t_abs[order[0]])
    t = t_abs[order] - t0
    d = _aligned(topics, order, t, t0)
    phases = _strings(ctrl.get("phase"), order)
    spans = _phase_spans(t, phases)
    style = _style(spans, log.metadata, t0)
    if log.truncated:
        title = f"{title} [unfinished log: read up to its last complete chunk]"
    return {
        "path3d": plots.path3d_figure(d, title),
        "load_error": plots.load_error_figure(d, title, style),
        "disturbance": plots.disturbance_figure(d, title, style),
        "attitude_psi": plots.psi_figure(d, title, style),
        "attitude": _attitude_figure(d, title, style),
        "cable": plots.cable_figure(d, title, style),
        "thrust_rates": plots.thrust_rates_figure(d, title, style),
        "timing": _timing_figure(topics, t0, title),
        "timeline": _timeline_figure(topics, t0, spans, title, style),
    }


# --- data ------------------------------------------------------------------------------------


def _default_title(path: Path, metadata: dict) -> str:
    """File name, then profile / trajectory / controller / ... from the metadata when present."""
    found = [_meta_value(metadata, k) for k in _TITLE_KEYS]
    return " / ".join([path.name, *(v for v in found if v)])


def _meta_value(metadata: dict, key: str) -> str:
    """A short metadata value for ``key`` from any record: a plain string (< 40 chars), or the
    ``kind`` of a config section stored as a dict repr ("{'kind': 'circle', ...}"); else ""."""
    for record in metadata.values():
        value = record.get(key, "")
        if value.startswith("{"):
            try:
                value = str(ast.literal_eval(value).get("kind", ""))
            except (ValueError, SyntaxError, AttributeError, TypeError):
                value = ""
        if value and len(value) < 40:
            return value
    return ""


def _col(cols: dict, name: str, n_src: int, width: int) -> np.ndarray:
    """Float column (n_src,) or (n_src, width); NaN when the field is absent."""
    if name not in cols:
        return np.full((n_src, width) if width > 1 else n_src, np.nan)
    arr = np.asarray(cols[name], dtype=float)
    return arr if width == 1 else arr.reshape(n_src, width)


def _match(t_dst: np.ndarray, t_src: np.ndarray, values: np.ndarray, tol: float) -> np.ndarray:
    """Rows of ``values`` whose time is nearest to each ``t_dst`` within ``tol``, else NaN."""
    out = np.full((t_dst.size, *values.shape[1:]), np.nan)
    ok = np.isfinite(t_src)
    if not np.any(ok):
        return out
    order = np.flatnonzero(ok)[np.argsort(t_src[ok], kind="stable")]
    ts = t_src[order]
    j = np.clip(np.searchsorted(ts, t_dst), 1, max(ts.size - 1, 1))
    lo = np.maximum(j - 1, 0)
    j = np.minimum(j, ts.size - 1)
    pick = np.where(np.abs(ts[lo] - t_dst) <= np.abs(ts[j] - t_dst), lo, j)
    hit = np.abs(ts[pick] - t_dst) <= tol
    out[hit] = values[order[pick[hit]]]
    return out


def _interp(t_dst: np.ndarray, t_src: np.ndarray, values: np.ndarray) -> np.ndarray:
    """Linear interpolation per column, NaN outside the source's time range."""
    order = np.argsort(t_src, kind="stable")
    ts, vs = t_src[order], values[order]
    cols = [np.interp(t_dst, ts, vs[:, k], left=np.nan, right=np.nan) for k in range(vs.shape[1])]
    return np.column_stack(cols)


def _aligned(topics: dict, order: np.ndarray, t: np.ndarray, t0: float) -> dict[str, np.ndarray]:
    """The plots.py log dict on the control time base (relative time ``t``)."""
    ctrl = topics["/control"]
    n = len(ctrl["t"])
    d: dict[str, np.ndarray] = {"t": t}
    for key, name, width in (("q_d", "q_d", 3), ("delta_est_frd", "delta_hat_frd", 3),
                             ("psi_att", "psi_att", 1), ("thrust_n", "thrust_n", 1),
                             ("omega_cmd_frd", "omega_cmd_frd", 3), ("R_d_quat", "R_d_quat", 4)):
        d[key] = _col(ctrl, name, n, width)[order]
    period = np.diff(t)
    tol = 0.5 * float(np.median(period[period > 0])) if np.any(period > 0) else 1e-3
    t_abs = t + t0
    for topic, pairs in (
        ("/state", (("p_L", "p_L_ned", 3), ("p_Q", "p_Q_ned", 3), ("q", "q", 3),
                    ("omega_frd", "omega_frd", 3), ("quat_ned_frd", "quat_ned_frd", 4))),
        ("/reference", (("p_L_ref", "p_L_ref_ned", 3),)),
    ):
        cols = topics.get(topic, {})
        m = len(cols.get("t", []))
        t_src = np.asarray(cols.get("t", []), dtype=float)
        for key, name, width in pairs:
            src = _col(cols, name, m, width).reshape(m, width)
            matched = _match(t_abs, t_src, src, tol)
            d[key] = matched[:, 0] if width == 1 else matched
    truth = topics.get("/truth", {})
    if len(truth.get("t", [])) >= 2:
        tt = np.asarray(truth["t"], dtype=float)
        m = tt.size
        for key, name in (("p_L_true", "p_L_ned"), ("p_Q_true", "p_Q_ned"), ("q_true", "q"),
                          ("delta_true_frd", "delta_true_frd")):
            if name in truth:
                d[key] = _interp(t_abs, tt, _col(truth, name, m, 3))
    return d


def _strings(values: list | None, order: np.ndarray) -> list[str]:
    if values is None:
        return [""] * order.size
    return [values[i] if isinstance(values[i], str) else "" for i in order]


def _phase_spans(t: np.ndarray, phases: list[str]) -> tuple[tuple[float, float, str], ...]:
    """Runs of equal phase → (start_s, end_s, phase); each ends where the next one starts."""
    spans, start = [], 0
    for i in range(1, len(phases) + 1):
        if i == len(phases) or phases[i] != phases[start]:
            if phases[start]:
                spans.append((float(t[start]), float(t[min(i, len(t) - 1)]), phases[start]))
            start = i
    return tuple(spans)


def _style(spans: tuple, metadata: dict, t0: float) -> TimeStyle:
    xlabel = f"time since log start [s] (t0 = {t0:.3f} s, companion clock)"
    track = next((s for s in spans if s[2] == "track"), None)
    if track is None:
        return TimeStyle(0.0, "log start (RMS over the whole log)", xlabel, math.inf, spans)
    kind = _meta_value(metadata, "trajectory")
    start = track[0] + window_start_for(kind)
    return TimeStyle(start, "RMS window start", xlabel, track[1], spans)


def euler_zyx_deg(quat_wxyz: np.ndarray) -> np.ndarray:
    """Roll, pitch, yaw [deg] (N, 3) of unit quaternions FRD → NED (N, 4), R = Rz(yaw) Ry(pitch)
    Rx(roll); either quaternion sign gives the same angles; NaN rows stay NaN."""
    q = np.asarray(quat_wxyz, dtype=float).reshape(-1, 4)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    w, x, y, z = q.T
    roll = np.arctan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2.0 * (w * y - z * x), -1.0, 1.0))
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return np.degrees(np.column_stack([roll, pitch, yaw]))


# --- figures ---------------------------------------------------------------------------------


def _attitude_figure(d: dict[str, np.ndarray], title: str, style: TimeStyle) -> Figure:
    t = d["t"]
    with np.errstate(invalid="ignore"):
        meas, want = euler_zyx_deg(d["quat_ned_frd"]), euler_zyx_deg(d["R_d_quat"])
    fig, axes = new_time_figure(title, 3, 8.0)
    i = plots.stride_idx(t.size)
    for k, name in enumerate(("roll", "pitch", "yaw")):
        axes[k].plot(t[i], meas[i, k], color=f"C{k}", lw=1.3, label=f"{name} measured")
        axes[k].plot(t[i], want[i, k], color="k", lw=0.9, ls="--", label=f"{name} desired $R_d$")
        axes[k].set_ylabel(f"{name} [deg]")
    axes[0].set_title("attitude (ZYX Euler of R_ned_frd): measured (solid) vs desired (dashed)")
    finish_time_axes(axes, style)
    return fig


def _duration(cols: dict, name: str, n: int) -> np.ndarray:
    """A /timing duration [s]; negative values (a writer's "not applicable" sentinel) → NaN."""
    x = _col(cols, name, n, 1)
    with np.errstate(invalid="ignore"):
        return np.where(x >= 0.0, x, np.nan)


def _pcts_ms(x: np.ndarray) -> tuple[float, float]:
    x = x[np.isfinite(x)]
    return (float(np.percentile(x, 50)) * 1e3, float(np.percentile(x, 99)) * 1e3) if x.size else (
        math.nan, math.nan)


def _timing_figure(topics: dict, t0: float, title: str) -> Figure:
    fig = Figure(figsize=(11.0, 8.0), layout="constrained")
    FigureCanvasAgg(fig)
    tim = topics.get("/timing", {})
    n = len(tim.get("t", []))
    if n == 0:
        ax = fig.add_subplot()
        ax.text(0.5, 0.5, "no /timing messages in this log", ha="center", va="center")
        ax.set_axis_off()
        fig.suptitle(title)
        return fig
    (ax_c, ax_a), (ax_p, ax_f) = fig.subplots(2, 2)
    t = np.asarray(tim["t"], dtype=float) - t0
    budget_s = ARRIVAL_TO_SEND_BUDGET_S
    for ax, name, label, budget in (
        (ax_c, "compute_s", "control step compute time [ms]", None),
        (ax_a, "arrival_to_send_s", "mocap arrival → setpoint sent [ms]", budget_s),
    ):
        x = _duration(tim, name, n)
        p50, p99 = _pcts_ms(x)
        finite = x[np.isfinite(x)] * 1e3
        if finite.size:
            ax.hist(finite, bins=60, color="C0", alpha=0.8, label=f"{finite.size} steps")
        ax.axvline(p50, color="k", ls="--", lw=1.0, label=f"p50 {p50:.3f} ms")
        ax.axvline(p99, color="C3", ls="--", lw=1.0, label=f"p99 {p99:.3f} ms")
        if budget is not None:
            ax.axvline(budget * 1e3, color="C3", lw=1.6, label=f"budget {budget * 1e3:g} ms")
        ax.set_xlabel(label)
        ax.set_ylabel("control steps [count]")
        ax.legend(fontsize="small")
    period_ms = _duration(tim, "period_s", n) * 1e3
    over = np.asarray(tim.get("overrun", np.zeros(n)), dtype=float) > 0.5
    ax_p.plot(t, period_ms, color="C0", lw=0.8, label="control period")
    ax_p.plot(t[over], period_ms[over], "x", color="C3", label=f"overrun ({int(over.sum())})")
    ax_p.set_ylabel("control period [ms]")
    ax_f.plot(t, _duration(tim, "frame_age_s", n) * 1e3, color="C1", lw=0.8, label="frame age")
    ax_f.set_ylabel("mocap frame age at control time [ms]")
    for ax in (ax_p, ax_f):
        ax.set_xlabel("time since log start [s]")
        ax.grid(True, alpha=0.4)
        ax.legend(fontsize="small")
    sp = topics.get("/setpoint", {})
    sent = np.asarray(sp.get("sent", []), dtype=bool)
    span_s = max(float(t[-1] - t[0]), 1e-9)
    nbytes = float(np.nansum(_col(sp, "bytes", len(sent), 1)[sent])) if sent.size else 0.0
    fig.suptitle(f"{title}\n{n} control steps, {int(over.sum())} overruns; setpoints sent "
                 f"{int(sent.sum())} ({sent.sum() / span_s:.1f} Hz, {nbytes / span_s:.0f} B/s)")
    return fig


def _timeline_figure(topics: dict, t0: float, spans: tuple, title: str, style: TimeStyle) -> Figure:
    fig, (ax_ph, ax_st, ax_b) = new_time_figure(title, 3, 8.0)
    for start, end, label in spans:
        ax_ph.text(0.5 * (start + end), 0.92, label, ha="center", va="top", fontsize="small",
                   rotation=90 if end - start < 2.0 else 0)
    ev = topics.get("/event", {})
    for k, (te, kind, text) in enumerate(zip(ev.get("t", []), ev.get("kind", []),
                                              ev.get("text", []), strict=False)):
        x = float(te) - t0
        ax_ph.axvline(x, color="C3", lw=0.8, label="event" if k == 0 else None)
        ax_ph.text(x, 0.1 + 0.12 * (k % 5), f" {kind}: {str(text)[:40]}", fontsize="x-small",
                   color="C3", clip_on=True)
    ax_ph.set_ylim(0.0, 1.0)
    ax_ph.set_yticks([])
    ax_ph.set_ylabel("phase / events [-]")
    rows = []
    for topic, name in (("/vehicle", "armed"), ("/vehicle", "link_alive"), ("/control", "taut"),
                        ("/mocap", "accepted")):
        cols = topics.get(topic, {})
        if name in cols:
            rows.append((f"{topic.strip('/')} {name}", np.asarray(cols["t"], float) - t0,
                         np.asarray(cols[name], dtype=float)))
    for k, (label, tr, v) in enumerate(rows):
        ax_st.step(tr, 1.5 * k + v, where="post", lw=1.1, label=label)
    ax_st.set_yticks([1.5 * k + 0.5 for k in range(len(rows))], [r[0] for r in rows])
    if not rows:
        ax_st.text(0.5, 0.5, "no /vehicle, /mocap or cable-taut data in this log", ha="center",
                   va="center", transform=ax_st.transAxes)
    ax_st.set_ylabel("status [off / on]")
    veh = topics.get("/vehicle", {})
    if "battery_v" in veh:
        ax_b.plot(np.asarray(veh["t"], float) - t0, _col(veh, "battery_v", len(veh["t"]), 1),
                  color="C2", lw=1.1, label="battery")
    moc = topics.get("/mocap", {})
    if "accepted" in moc:
        rejected = np.cumsum(~np.asarray(moc["accepted"], dtype=bool))
        ax_r = ax_b.twinx()
        ax_r.step(np.asarray(moc["t"], float) - t0, rejected, where="post", color="C3", lw=0.9)
        ax_r.set_ylabel("mocap samples rejected\n(cumulative) [count]", color="C3")
    if "battery_v" not in veh:
        ax_b.text(0.5, 0.5, "no /vehicle battery data in this log", ha="center", va="center",
                  transform=ax_b.transAxes)
    ax_b.set_ylabel("battery voltage [V]")
    finish_time_axes([ax_ph, ax_st, ax_b], style)
    return fig
