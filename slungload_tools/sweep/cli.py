"""``companion sweep SPEC.toml [--out DIR] [--workers N] [--resume] [--json]`` (DESIGN.md §9).

Writes ``DIR/cases/<id>.toml`` (each case's overlay: axis values and seed), ``DIR/parts/``
(one Parquet row per finished case), ``DIR/results.parquet``, ``DIR/summary.json`` and
``DIR/figures/`` (``slungload_tools.sweep.figures``; each axis's influence on the outcome,
``slungload_tools.sweep.influence``, in summary.json); a copy
of the spec as ``DIR/spec.toml`` and its cases as ``DIR/plan.json`` (``--resume`` refuses a spec
whose cases differ; ``timeout_s`` may change).  ``DIR``: ``--out``,
default ``out/sweep/<spec name>``.  Exit 0 when every
case completed, 1 when some did not, 2 for a bad spec or usage."""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from companion.cli_common import Progress
from slungload_tools.sweep import influence
from slungload_tools.sweep.dask_engine import DaskUnavailable, dask_missing, run_dask
from slungload_tools.sweep.engine import Job, Outcome, run_local
from slungload_tools.sweep.spec import SpecError, load_spec, write_cases

DEFAULT_TIMEOUT_FACTOR = 10.0  # per-case deadline: this many times the flight's duration ...
MIN_TIMEOUT_S = 30.0           # ... but never under this [s] (process start on a loaded machine)


def _say(msg: str) -> None:
    print(f"companion sweep: {msg}", file=sys.stderr, flush=True)


def _clean(v: Any) -> Any:
    """NaN → None, so summary.json is standard JSON."""
    if isinstance(v, float) and not math.isfinite(v):
        return None
    if isinstance(v, dict):
        return {k: _clean(x) for k, x in v.items()}
    if isinstance(v, list):
        return [_clean(x) for x in v]
    return v


class SweepProgress(Progress):
    """The sweep's progress bar on stderr (``companion.cli_common.Progress`` draws it: redrawn
    in place every 0.5 s on a TTY, else a plain line every 5 s; ``COMPANION_PROGRESS_S``
    overrides the period)::

        sweep [#####.....] 12/40 cases  3 failed  1.9 case/s  ETA 0:15

    ``failed``: finished cases whose exit is not ``completed``.  The rate is the observed one:
    the cases finished in this run over the wall time since it started [case/s]; the ETA is
    the cases left at that rate (``-`` before the first case finishes).  ``now``: the clock [s]."""

    WIDTH = 10  # characters of the bar

    def __init__(self, total: int, *, now: Callable[[], float] = time.monotonic, **kw: Any) -> None:
        super().__init__("sweep", **kw)
        self.total, self.done, self.failed, self._now = total, 0, 0, now
        self._start = now()

    def case_done(self, completed: bool) -> None:
        self.done += 1
        self.failed += 0 if completed else 1

    def line(self) -> str:
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(frac * self.WIDTH + 1e-9)
        elapsed = self._now() - self._start
        rate = self.done / elapsed if elapsed > 0 and self.done else 0.0
        if rate > 0:
            left = int(round((self.total - self.done) / rate))
            h, rem = divmod(left, 3600)
            eta = f"{h}:{rem // 60:02d}:{rem % 60:02d}" if h else f"{rem // 60}:{rem % 60:02d}"
            speed = f"{rate:.2f}" if rate < 1 else f"{rate:.1f}"
        else:
            eta, speed = "-", "-"
        return (f"sweep [{bar:.<{self.WIDTH}}] {self.done}/{self.total} cases  {self.failed} failed  "
                f"{speed} case/s  ETA {eta}")


def cmd_sweep(args: argparse.Namespace) -> int:
    if getattr(args, "dask", None) and (why := dask_missing()) is not None:
        _say(why)  # before any file is written
        return 2
    try:
        from slungload_tools.sweep import results  # pyarrow, of the [sim] extra
    except ImportError as exc:
        _say(f"needs pyarrow ({exc}); install it with: pip install 'slungload-companion[sim]'")
        return 2
    try:
        spec = load_spec(args.spec)
    except SpecError as exc:
        _say(str(exc))
        return 2
    out = Path(args.out) if args.out else Path("out") / "sweep" / spec.path.stem
    parts_dir, cases_dir = out / "parts", out / "cases"
    plan_path = out / "plan.json"
    plan = json.dumps({"profile": spec.profile, "trajectory": spec.trajectory, "config": [str(p) for p in spec.config],
                       "duration": spec.duration, "cases": [[c.case_id, c.values, c.seed] for c in spec.cases]},
                      sort_keys=True)
    if args.resume:
        if plan_path.exists() and plan_path.read_text() != plan:
            _say(f"--resume: the cases of {spec.path} differ from those in {plan_path}; the case ids would not "
                 "match (use another --out)")
            return 2
    elif results.done_ids(parts_dir):
        _say(f"{out} already holds results; --resume to finish them, or another --out")
        return 2
    out.mkdir(parents=True, exist_ok=True)
    (out / "spec.toml").write_text(spec.path.read_text())
    plan_path.write_text(plan)
    try:
        durations = write_cases(spec, cases_dir)
    except SpecError as exc:
        _say(str(exc))
        return 2
    sch = results.schema(spec)
    done = results.done_ids(parts_dir) if args.resume else set()
    todo = [c for c in spec.cases if c.case_id not in done]
    by_id = {c.case_id: c for c in spec.cases}
    jobs = [Job(c.case_id, [*spec.base_paths(), cases_dir / f"{c.case_id}.toml"], spec.overrides(),
                spec.timeout_s or max(MIN_TIMEOUT_S, DEFAULT_TIMEOUT_FACTOR * durations[c.case_id]))
            for c in todo]
    workers = args.workers or os.cpu_count() or 1
    if not args.json:
        where = f"the Dask cluster at {args.dask}" if getattr(args, "dask", None) else f"{workers} workers"
        _say(f"{len(spec.cases)} cases ({len(done)} done before), {len(todo)} to fly on {where} -> {out}")
    prog = SweepProgress(len(todo))

    def on_done(o: Outcome) -> None:
        results.write_part(parts_dir, results.row(by_id[o.case_id], o, sch), sch)
        prog.case_done(o.exit == "completed")

    if not args.json and todo:
        prog.start()
    try:
        if getattr(args, "dask", None):
            try:
                run_dask(jobs, address=args.dask, profile=spec.profile or "custom", on_done=on_done)
            except DaskUnavailable as exc:
                _say(str(exc))
                return 2
        else:
            run_local(jobs, profile=spec.profile or "custom", workers=workers, on_done=on_done)
    finally:
        prog.stop()
        table = results.merge(parts_dir, out / "results.parquet", sch)
    if not args.json and todo:
        print(prog.line(), file=sys.stderr, flush=True)
    summ = results.summary(table, spec, cases_dir)
    summ["results"] = str(out / "results.parquet")
    summ.update(_figures(table.to_pylist(), spec, out / "figures"))
    summ = _clean(summ)
    (out / "summary.json").write_text(json.dumps(summ, indent=2) + "\n")
    if args.json:
        print(json.dumps(summ))
    else:
        _print_summary(summ)
    return 0 if summ["completed"] == summ["cases"] else 1


def _figures(rows: list[dict[str, Any]], spec: Any, fig_dir: Path) -> dict[str, Any]:
    """summary.json's ``influence`` (each axis's η², ``influence.influence``) and ``figures``
    (the PNG paths, ``figures.write_figures``); a figure that cannot be drawn is reported
    (``figures_error``), never loses the sweep's results."""
    infl = influence.influence(rows, list(spec.axes))
    try:
        from slungload_tools.sweep import figures  # matplotlib, of the [sim] extra
        paths = figures.write_figures(rows, {k: kind for k, (kind, _) in spec.axes.items()}, fig_dir,
                                      infl["ranked"])
    except Exception as exc:  # noqa: BLE001 - the table is written; say what the figures lack
        _say(f"figures not written: {type(exc).__name__}: {exc}")
        return {"influence": infl, "figures": [], "figures_error": f"{type(exc).__name__}: {exc}"}
    return {"influence": infl, "figures": [str(p) for p in paths]}


def _score(v: float | None) -> str:
    return "-" if v is None else f"{v:.2f}"


def _cm(v: float | None) -> str:
    return "-" if v is None else f"{v * 100:.2f} cm"


def _print_summary(s: dict[str, Any]) -> None:
    r = s["load_rmse_m"]
    rate = s["completion_rate"]
    print(f"cases                {s['cases']} ({s['finished']} finished, {s['completed']} completed, "
          f"{'-' if rate is None else f'{rate * 100:.1f} %'})")
    print(f"load RMSE            p50 {_cm(r['p50'])}, p90 {_cm(r['p90'])}, max {_cm(r['max'])} (completed cases)")
    for why, n in sorted(s["not_completed"].items(), key=lambda kv: -kv[1]):
        print(f"not completed        {n} x {why}")
    for w in s["worst"]:
        print(f"worst {w['case_id']}         {w['exit']}, load RMSE {_cm(w['load_rmse_m'])}, {w['values']}, seed {w['seed']}")
        print(f"  {w['rerun']}")
    print(f"results              {s['results']}")
    infl = s.get("influence") or {}
    sc = infl.get(infl.get("target") or "", None) or {}
    if infl.get("ranked"):
        ranked = ", ".join(f"{a} {_score(sc[a]['eta2_adj'])}" for a in infl["ranked"])
        print(f"influence            {ranked} (adjusted eta^2 of {infl['target']})")
    for f in s.get("figures", []):
        print(f"figure               {f}")
