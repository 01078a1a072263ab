"""`companion sweep`'s influence scores, figures and progress bar (issue #12 items 3 and 5):
η² on synthetic tables where one axis decides the outcome, the PNGs and their cell counts,
the bar's numbers on a stepped clock, and one real sweep through the console entry point."""

from __future__ import annotations

import io
import json
import math
import os
import struct
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from slungload_tools.sweep.cli import SweepProgress
from slungload_tools.sweep.figures import completion_figure, figure_name, write_figures
from slungload_tools.sweep.influence import bins, eta_squared, influence

REPO = Path(__file__).resolve().parents[3]
AXES = {"load.mass": "uniform", "impairments.link_latency": "loguniform", "cable.length": "grid",
        "sim.integrator": "choice", "impairments.wind": "choice"}


def table(n: int = 80, seed: int = 3, *, decides: str | None = "load.mass", rmse_by: str | None = None) -> list[dict]:
    """A results table of ``n`` cases: ``decides`` (numeric) above its median -> not completed;
    with ``rmse_by`` every case completes and the load RMSE grows with that numeric axis."""
    rng = np.random.default_rng(seed)
    rows = []
    for i in range(n):
        r = {"case_id": f"c{i:05d}", "seed": i % 2,
             "load.mass": float(rng.uniform(0.02, 0.3)), "impairments.link_latency": float(np.exp(rng.uniform(-6, -2))),
             "cable.length": [0.4, 0.6][i // 2 % 2], "sim.integrator": ["rk4", "rk2"][int(rng.integers(0, 2))],
             "impairments.wind": [[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 3.0, 0.0]][int(rng.integers(0, 3))]}
        r["load_rmse_m"] = 0.004 + 0.002 * float(rng.random())
        r["exit"] = "completed"
        rows.append(r)
    if decides:
        med = float(np.median([r[decides] for r in rows]))
        for r in rows:
            if r[decides] > med:
                r["exit"], r["load_rmse_m"] = "crashed: load touched the ground at t=1.3 s", 0.4
    if rmse_by:
        for r in rows:
            r["load_rmse_m"] = 0.003 + 0.05 * r[rmse_by] + 0.0005 * float(rng.random())
    return rows


def test_that_eta_squared_and_the_bins_measure_what_they_say():
    assert eta_squared([0, 0, 1, 1], [0, 0, 1, 1])[0] == pytest.approx(1.0)
    assert eta_squared([0, 1, 0, 1], [0, 0, 1, 1])[0] == pytest.approx(0.0)
    # 3 groups of 2: between 2 * ((1 - 3)^2 + 0 + (5 - 3)^2) = 16 of total 16 + 3 * 2 * 0.25 = 17.5
    eta2, adj = eta_squared([0.5, 1.5, 2.5, 3.5, 4.5, 5.5], [0, 0, 1, 1, 2, 2])
    assert eta2 == pytest.approx(16 / 17.5) and adj == pytest.approx(1 - (1 - 16 / 17.5) * 5 / 3)
    assert all(math.isnan(v) for v in eta_squared([1.0, 1.0, 1.0], [0, 1, 2]))
    codes, labels, ranged = bins(list(np.linspace(0.0, 1.0, 100)))
    assert ranged and len(labels) == 5 and np.bincount(codes).tolist() == [20] * 5
    assert labels[0] == "0–0.192" and labels[-1] == "0.808–1"
    codes, labels, ranged = bins([0.6, 0.4, 0.6, 0.4])  # a grid: one group per value, ascending
    assert not ranged and labels == ["0.4", "0.6"] and codes.tolist() == [1, 0, 1, 0]
    assert bins([True, False, True])[1] == ["False", "True"]
    assert bins([[0.0, 0.0, 0.0], [2.0, 0.0, 0.0], [0.0, 0.0, 0.0]])[0].tolist() == [0, 1, 0]


def test_that_the_axis_that_decides_completion_ranks_first_and_the_others_score_near_zero():
    res = influence(table(), list(AXES))
    assert res["target"] == "not_completed" and res["ranked"][0] == "load.mass"
    sc = res["not_completed"]
    assert sc["load.mass"]["eta2_adj"] > 0.6 and sc["load.mass"]["groups"] == 5
    assert all(sc[a]["eta2_adj"] < 0.1 for a in AXES if a != "load.mass"), sc
    # another table: the latency decides -> it ranks first; the grid axis alone decides -> it does
    assert influence(table(decides="impairments.link_latency"), list(AXES))["ranked"][0] == "impairments.link_latency"
    assert influence(table(decides="cable.length"), list(AXES))["ranked"][0] == "cable.length"
    # everything completed: the load RMSE's rank is the target, the axis it follows ranks first
    res = influence(table(decides=None, rmse_by="load.mass"), list(AXES))
    assert res["target"] == "load_rmse_rank" and res["not_completed"] is None
    assert res["ranked"][0] == "load.mass" and res["load_rmse_rank"]["load.mass"]["eta2_adj"] > 0.8
    # nothing varies: no ranking rather than a made-up one
    flat = [dict(r, load_rmse_m=0.01) for r in table(n=6, decides=None)]
    assert influence(flat[:2], list(AXES))["ranked"] == []


def test_that_exits_of_one_kind_are_counted_together_whatever_their_numbers():
    from slungload_tools.sweep.results import reason

    tilts = [reason(f"crashed: tilt {d} deg > safety.max_tilt_deg 45 deg at t={t} s") for d, t in ((45.3, 1.2), (47.1, 56))]
    assert tilts == ["crashed: tilt … deg > safety.max_tilt_deg … deg"] * 2
    assert reason("crashed: vehicle left the geofence at [-1.41, -3.02, -1.93] m NED at t=3.1 s") == \
        "crashed: vehicle left the geofence at […, …, …] m NED"
    assert reason("plan refused: t = 1.41 s: nominal thrust 5.50 N > safety.thrust_max_n 5.5 N (by 0.000 N; "
                  "peak 5.55 N at t = 3.39 s)") == "plan refused: nominal thrust … N > safety.thrust_max_n … N"
    assert [reason(e) for e in ("timeout", "error: died with exit code 1")] == ["timeout", "error: died with exit code 1"]


def _png_size(path: Path) -> tuple[int, int]:
    head = path.read_bytes()[:24]
    assert head[:8] == b"\x89PNG\r\n\x1a\n", f"{path} is not a PNG"
    return struct.unpack(">II", head[16:24])


def test_that_each_axis_gets_its_rmse_figure_and_the_map_counts_every_case(tmp_path):
    rows = table()
    ranked = influence(rows, list(AXES))["ranked"]
    paths = write_figures(rows, AXES, tmp_path / "figs", ranked)
    assert [p.name for p in paths] == [figure_name(a) for a in AXES] + ["completion_map.png"]
    assert "rmse_vs_load.mass.png" in [p.name for p in paths]
    for p in paths:
        w, h = _png_size(p)
        assert w >= 600 and h >= 400 and p.stat().st_size > 10_000
    # the map's cells: "completed/cases" over the two top axes add up to the table
    fig = completion_figure(rows, ranked[:2])
    cells = [t.get_text() for t in fig.axes[0].texts]
    done, total = (sum(int(c.split("/")[i]) for c in cells) for i in (0, 1))
    assert (done, total) == (sum(r["exit"] == "completed" for r in rows), len(rows))
    assert fig.axes[0].get_xlabel() == "load.mass"
    # one axis: a 1-D completion plot under the same name; its bars are the completion rates
    one = write_figures(rows, {"load.mass": "uniform"}, tmp_path / "one", ["load.mass"])
    assert [p.name for p in one] == ["rmse_vs_load.mass.png", "completion_map.png"]
    bars = [b.get_height() for b in completion_figure(rows, ["load.mass"]).axes[0].patches]
    assert len(bars) == 5 and bars[:2] == [1.0, 1.0] and bars[-2:] == [0.0, 0.0]
    assert write_figures([], AXES, tmp_path / "none", []) == []


def test_that_the_progress_bar_shows_the_counts_the_observed_rate_and_its_eta():
    clock = [100.0]
    prog = SweepProgress(40, now=lambda: clock[0], stream=io.StringIO(), tty=False)
    assert prog.line() == "sweep [..........] 0/40 cases  0 failed  - case/s  ETA -"
    for i in range(12):
        prog.case_done(completed=i % 4 != 0)
    clock[0] = 106.0  # 12 cases in 6 s: 2 case/s, 28 left: 14 s
    assert prog.line() == "sweep [###.......] 12/40 cases  3 failed  2.0 case/s  ETA 0:14"
    clock[0] = 100.0 + 12 * 400.0  # 0.0025 case/s: 28 left take 3 h 6 min 40 s
    assert prog.line().endswith("0.00 case/s  ETA 3:06:40")
    # on a TTY the line is redrawn in place by the thread, and cleared at the end
    tty = io.StringIO()
    prog = SweepProgress(2, stream=tty, tty=True, period_s=0.02).start()
    prog.case_done(completed=True)
    time.sleep(0.2)
    prog.stop()
    out = tty.getvalue()
    assert out.count("\r\x1b[K") >= 3 and "\n" not in out and "1/2 cases  0 failed" in out


def test_that_a_sweep_writes_its_figures_and_influence_and_draws_its_progress(tmp_path):
    """4 cases: safety.thrust_max_n 2 N is below the hover thrust (the plan check refuses it at
    once), 5.5 N flies an 11 s ideal hover; cable.length does not matter."""
    spec = tmp_path / "s.toml"
    spec.write_text('[base]\nprofile = "ideal"\ntrajectory = "hover"\nduration = 11.0\n'
                    '[axes."safety.thrust_max_n"]\ngrid = [5.5, 2.0]\n[axes."cable.length"]\ngrid = [0.45, 0.55]\n')
    env = {**os.environ, "COMPANION_PROGRESS_S": "0.5"}
    r = subprocess.run([sys.executable, "-m", "companion.cli", "sweep", str(spec), "--out", str(tmp_path / "out"),
                        "--workers", "2"], cwd=REPO, capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 1, r.stderr
    summ = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert (summ["cases"], summ["completed"]) == (4, 2)
    infl = summ["influence"]
    assert infl["target"] == "not_completed" and infl["ranked"] == ["safety.thrust_max_n", "cable.length"]
    assert infl["not_completed"]["safety.thrust_max_n"]["eta2"] == 1.0
    assert infl["not_completed"]["cable.length"]["eta2"] == 0.0
    figs = [Path(f) for f in summ["figures"]]
    assert [f.name for f in figs] == ["rmse_vs_safety.thrust_max_n.png", "rmse_vs_cable.length.png",
                                      "completion_map.png"]
    assert all(f.parent == tmp_path / "out" / "figures" and _png_size(f)[0] > 0 for f in figs)
    assert all(f"figure               {f}" in r.stdout for f in figs)
    assert "influence            safety.thrust_max_n 1.00, cable.length 0.00" in r.stdout
    assert "sweep [##########] 4/4 cases  2 failed" in r.stderr  # not a TTY: plain lines
    assert "\r" not in r.stderr
    # --json: one JSON object on stdout, no progress on stderr
    r = subprocess.run([sys.executable, "-m", "companion.cli", "sweep", str(spec), "--out", str(tmp_path / "out"),
                        "--resume", "--json"], cwd=REPO, capture_output=True, text=True, timeout=120, env=env)
    assert r.returncode == 1 and "sweep [" not in r.stderr
    assert json.loads(r.stdout)["influence"]["ranked"][0] == "safety.thrust_max_n"
