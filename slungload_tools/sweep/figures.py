"""The figures of a sweep (issue #12 item 3), PNGs in ``DIR/figures/`` written at its end.

==========================  ===============================================================
``rmse_vs_<axis>.png``      one per axis: the load RMSE [cm] of each completed case against
                            the axis's value (a log x axis for a ``loguniform`` axis; bool,
                            string and vector axes as categories); the cases that did not
                            complete as red crosses on a band above the highest RMSE. Grid
                            and categorical axes spread the cases of one value by their seed
                            (a fixed sideways offset per seed) so they do not hide each other.
``completion_map.png``      over the two most influential axes (``influence.influence``:
                            the η² ranking): left, the completion rate of each cell of their
                            groups (quantile bins or values, ``influence.bins``) with
                            ``completed/cases``; right, the median load RMSE [cm] of the
                            cell's completed cases.  A sweep with one axis (or one that
                            varies) gets a 1-D plot under the same name: the completion rate
                            per group as bars, the median RMSE on a second y axis.
==========================  ===============================================================

``<axis>`` is the axis's ``section.key`` with any character other than letters, digits, ``.``,
``-`` and ``_`` replaced by ``_``.  Uses ``matplotlib.figure.Figure`` with the Agg canvas (no
pyplot, no global backend state), as ``slungload_tools.plots``."""

from __future__ import annotations

import math
import re
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from slungload_tools.sweep.influence import bins

DPI = 110
SEED_SPREAD = 0.12  # [-] of the spacing between neighbouring values: the width the seeds of one value spread over


def figure_name(axis: str) -> str:
    return "rmse_vs_" + re.sub(r"[^A-Za-z0-9._-]", "_", axis) + ".png"


def _save(fig: Figure, path: Path) -> Path:
    FigureCanvasAgg(fig)
    fig.savefig(path, dpi=DPI)
    return path


def _seed_offsets(seeds: Sequence[int], width: float) -> np.ndarray:
    """A sideways offset per case from its seed's position among the sweep's seeds."""
    order = sorted(set(seeds))
    if len(order) < 2:
        return np.zeros(len(seeds))
    pos = {s: i / (len(order) - 1) - 0.5 for i, s in enumerate(order)}
    return np.array([pos[s] * width for s in seeds])


def rmse_figure(rows: list[dict[str, Any]], axis: str, kind: str) -> Figure:
    """Load RMSE of the completed cases against ``axis`` (``kind``: the spec's axis kind)."""
    vals = [r[axis] for r in rows]
    done = np.array([r["exit"] == "completed" and math.isfinite(r["load_rmse_m"]) for r in rows], dtype=bool)
    rmse_cm = np.array([r["load_rmse_m"] * 100.0 if d else math.nan for r, d in zip(rows, done, strict=True)])
    seeds = [int(r["seed"]) for r in rows]
    fig = Figure(figsize=(6.4, 4.2))
    ax = fig.add_subplot(1, 1, 1)
    numeric = all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in vals)
    if numeric:
        x = np.array(vals, dtype=float)
        if kind in ("grid", "choice"):
            uniq = np.unique(x)
            step = float(np.min(np.diff(uniq))) if uniq.size > 1 else max(abs(float(uniq[0])), 1.0)
            if kind == "grid" and uniq.size > 1 and np.all(uniq > 0) and uniq[-1] / uniq[0] > 20:
                ax.set_xscale("log")  # a grid over decades: spread by a factor, not a step
                x = x * float(np.min(uniq[1:] / uniq[:-1])) ** _seed_offsets(seeds, SEED_SPREAD)
            else:
                x = x + _seed_offsets(seeds, SEED_SPREAD * step)
            if uniq.size <= 12:
                ax.set_xticks(uniq, [f"{u:g}" for u in uniq])
        elif kind == "loguniform":
            ax.set_xscale("log")
        ax.set_xlabel(axis)
    else:
        codes, labels, _ = bins(vals)
        x = codes + _seed_offsets(seeds, 2 * SEED_SPREAD)
        ax.set_xticks(range(len(labels)), labels, rotation=20 if len(labels) > 4 else 0)
        ax.set_xlim(-0.6, len(labels) - 0.4)
        ax.set_xlabel(axis)
    ok = rmse_cm[done]
    top = float(np.max(ok)) if ok.size else 1.0
    logy = ok.size > 1 and float(np.min(ok)) > 0 and top / float(np.min(ok)) > 30
    if logy:
        ax.set_yscale("log")
    band = top * (2.0 if logy else 1.15)
    if ok.size:
        ax.plot(x[done], ok, "o", ms=4, color="tab:blue", alpha=0.75, label=f"completed ({ok.size})")
    if (~done).any():
        ax.plot(x[~done], np.full(int((~done).sum()), band), "x", ms=6, color="tab:red",
                label=f"not completed ({int((~done).sum())})")
        ax.axhline(band, color="tab:red", lw=0.6, ls=":")
    ax.set_ylim(None if logy else 0.0, band * (1.6 if logy else 1.08))
    ax.set_ylabel("load RMSE [cm]")
    ax.set_title(f"load RMSE vs {axis}: {ok.size} of {len(rows)} completed", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize=8)
    fig.tight_layout()
    return fig


def _cells(rows: list[dict[str, Any]], axis: str) -> tuple[np.ndarray, list[str]]:
    codes, labels, _ = bins([r[axis] for r in rows])
    return codes, labels


def completion_figure(rows: list[dict[str, Any]], axes: Sequence[str]) -> Figure:
    """Completion rate (and median load RMSE of the completed cases) over one or two axes."""
    done = np.array([r["exit"] == "completed" for r in rows], dtype=bool)
    rmse_cm = np.array([r["load_rmse_m"] * 100.0 for r in rows], dtype=float)
    if len(axes) == 1:
        a = axes[0]
        ca, la = _cells(rows, a)
        k = len(la)
        n = np.array([np.sum(ca == i) for i in range(k)])
        c = np.array([np.sum(done & (ca == i)) for i in range(k)])
        med = np.array([np.nanmedian(rmse_cm[done & (ca == i)]) if c[i] else math.nan for i in range(k)])
        fig = Figure(figsize=(6.4, 4.2))
        ax = fig.add_subplot(1, 1, 1)
        ax.bar(range(k), c / np.maximum(n, 1), color="tab:green", alpha=0.7)
        for i in range(k):
            ax.text(i, min(c[i] / max(n[i], 1), 1.0) + 0.02, f"{c[i]}/{n[i]}", ha="center", fontsize=8)
        ax.set_ylim(0, 1.12)
        ax.set_ylabel("completion rate")
        ax.set_xticks(range(k), la, rotation=20 if k > 4 else 0)
        ax.set_xlabel(a)
        ax2 = ax.twinx()
        ax2.plot(range(k), med, "o-", color="tab:blue")
        ax2.set_ylim(bottom=0.0)
        ax2.set_ylabel("median load RMSE of the completed [cm]", color="tab:blue")
        ax.set_title(f"completion over {a}: {int(done.sum())} of {len(rows)}", fontsize=10)
        fig.tight_layout()
        return fig
    a, b = axes[0], axes[1]
    ca, la = _cells(rows, a)
    cb, lb = _cells(rows, b)
    n = np.zeros((len(lb), len(la)), dtype=int)
    c = np.zeros_like(n)
    med = np.full(n.shape, math.nan)
    for j in range(len(lb)):
        for i in range(len(la)):
            cell = (ca == i) & (cb == j)
            n[j, i], c[j, i] = int(cell.sum()), int((cell & done).sum())
            if c[j, i]:
                med[j, i] = float(np.nanmedian(rmse_cm[cell & done]))
    rate = np.where(n > 0, c / np.maximum(n, 1), math.nan)
    fig = Figure(figsize=(11.0, 4.6))
    for p, (grid, cmap, title, unit) in enumerate(((rate, "RdYlGn", "completion rate", ""),
                                                  (med, "viridis", "median load RMSE, completed", " cm"))):
        ax = fig.add_subplot(1, 2, p + 1)
        im = ax.imshow(np.ma.masked_invalid(grid), origin="lower", aspect="auto", cmap=cmap,
                       vmin=0.0 if p == 0 else None, vmax=1.0 if p == 0 else None)
        fig.colorbar(im, ax=ax, shrink=0.85)
        for j in range(len(lb)):
            for i in range(len(la)):
                if n[j, i]:
                    txt = f"{c[j, i]}/{n[j, i]}" if p == 0 else ("-" if math.isnan(med[j, i])
                                                                else f"{med[j, i]:.2g}{unit}")
                    ax.text(i, j, txt, ha="center", va="center", fontsize=7,
                            bbox={"facecolor": "white", "alpha": 0.6, "lw": 0, "pad": 1})
        ax.set_xticks(range(len(la)), la, rotation=25, fontsize=7)
        ax.set_yticks(range(len(lb)), lb, fontsize=7)
        ax.set_xlabel(a)
        ax.set_ylabel(b)
        ax.set_title(title, fontsize=10)
    fig.suptitle(f"{int(done.sum())} of {len(rows)} completed, over the two most influential axes", fontsize=10)
    fig.tight_layout()
    return fig


def write_figures(rows: list[dict[str, Any]], axes: Mapping[str, str], fig_dir: Path,
                  ranked: Sequence[str]) -> list[Path]:
    """Every figure of the sweep into ``fig_dir``; ``rows``: the results table's rows (finished
    cases), ``axes``: axis → its kind (``grid``, ``uniform``, ...), ``ranked``: the axes, most
    influential first (``influence.influence``; empty: the spec's order).  Returns the paths:
    one ``rmse_vs_<axis>.png`` per axis, then ``completion_map.png``; none without rows or axes."""
    if not rows or not axes:
        return []
    fig_dir.mkdir(parents=True, exist_ok=True)
    paths = [_save(rmse_figure(rows, a, kind), fig_dir / figure_name(a)) for a, kind in axes.items()]
    order = [a for a in ranked if a in axes] + [a for a in axes if a not in ranked]
    varied = [a for a in order if len(_cells(rows, a)[1]) > 1] or order[:1]
    paths.append(_save(completion_figure(rows, varied[:2]), fig_dir / "completion_map.png"))
    return paths
