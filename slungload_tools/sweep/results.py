"""The sweep's table: one Parquet part per finished case (``DIR/parts/<id>.parquet``, written
when the case finishes, atomically), merged into ``DIR/results.parquet``; the summary.

Columns: ``case_id``; each axis under its ``section.key`` name (float64, string, bool, or a
list of float64 for vector keys); ``seed``; ``exit``; the §8 metrics (float64, NaN when the
case did not fly; the body-frame vectors as ``disturbance_true_n_x`` .. ``_z``,
``disturbance_est_n_x`` .. ``_z`` [N]); ``wall_s`` [s] (the case's config load, flight and metrics, in the process that flew it);
``error`` ("" unless the case raised or timed out).  The parts are the record: ``--resume``
runs the cases without one."""

from __future__ import annotations

import math
import os
import re
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from slungload_tools.sweep.engine import Outcome
from slungload_tools.sweep.spec import Case, Spec

SCALAR_METRICS = ("duration_s", "window_start_s", "load_rmse_m", "load_max_err_m", "quad_rmse_m",
                  "cable_err_rms_rad", "attitude_psi_rms", "thrust_saturation_fraction", "max_tilt_deg",
                  "realtime_factor", "cpu_s")
VECTOR_METRICS = ("disturbance_true_n", "disturbance_est_n")
METRIC_COLUMNS = SCALAR_METRICS + tuple(f"{m}_{a}" for m in VECTOR_METRICS for a in "xyz")


def _axis_type(values: list[Any]) -> pa.DataType:
    if all(isinstance(v, bool) for v in values):
        return pa.bool_()
    if all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
        return pa.float64()
    if all(isinstance(v, list) for v in values):
        return pa.list_(pa.float64())
    return pa.string()


def schema(spec: Spec) -> pa.Schema:
    """The table's schema, from every case of the spec (so all parts agree)."""
    fields = [pa.field("case_id", pa.string())]
    fields += [pa.field(k, _axis_type([c.values[k] for c in spec.cases])) for k in spec.axes]
    fields += [pa.field("seed", pa.int64()), pa.field("exit", pa.string())]
    fields += [pa.field(m, pa.float64()) for m in METRIC_COLUMNS]
    fields += [pa.field("wall_s", pa.float64()), pa.field("error", pa.string())]
    return pa.schema(fields)


def _metric(m: dict[str, Any], key: str) -> float:
    v = m.get(key)
    return float(v) if isinstance(v, (int, float)) else math.nan


def row(case: Case, out: Outcome, sch: pa.Schema) -> dict[str, Any]:
    r: dict[str, Any] = {"case_id": case.case_id}
    for k, v in case.values.items():
        t = sch.field(k).type
        r[k] = (str(v) if t == pa.string() else [float(x) for x in v] if pa.types.is_list(t)
                else v if t == pa.bool_() else float(v))
    r.update(seed=case.seed, exit=out.exit, wall_s=out.wall_s, error=out.error)
    for k in SCALAR_METRICS:
        r[k] = _metric(out.metrics, k)
    for k in VECTOR_METRICS:
        vec = out.metrics.get(k) or [math.nan] * 3
        for a, v in zip("xyz", vec, strict=False):
            r[f"{k}_{a}"] = float(v)
    return r


def write_part(parts_dir: Path, r: dict[str, Any], sch: pa.Schema) -> Path:
    """One row as ``parts_dir/<case_id>.parquet`` (written to a temporary name, then renamed)."""
    parts_dir.mkdir(parents=True, exist_ok=True)
    path = parts_dir / f"{r['case_id']}.parquet"
    tmp = path.with_suffix(".tmp")
    pq.write_table(pa.Table.from_pylist([r], schema=sch), tmp)
    os.replace(tmp, path)
    return path


def done_ids(parts_dir: Path) -> set[str]:
    """The case ids with a part (finished, whatever their exit)."""
    return {p.stem for p in parts_dir.glob("*.parquet")} if parts_dir.is_dir() else set()


def merge(parts_dir: Path, out_path: Path, sch: pa.Schema) -> pa.Table:
    """Every part → ``out_path`` (rows by case id); returns the table."""
    parts = sorted(parts_dir.glob("*.parquet")) if parts_dir.is_dir() else []
    table = (pa.concat_tables([pq.read_table(p, schema=sch) for p in parts]) if parts
             else sch.empty_table())
    table = table.sort_by("case_id")
    tmp = out_path.with_suffix(".tmp")
    pq.write_table(table, tmp)
    os.replace(tmp, out_path)
    return table


def reason(exit_: str) -> str:
    """An exit's kind, for counting: the text before ' at t=', and in a ``crashed:``,
    ``diverged:`` or ``plan refused:`` exit every number as ``…`` (README's exit table), so
    ``crashed: tilt 45.3 deg > safety.max_tilt_deg 45 deg`` counts as ``crashed: tilt … deg >
    safety.max_tilt_deg … deg`` with every other tilt crash."""
    why = exit_.split(" at t=")[0]
    if why.startswith(("crashed: ", "diverged: ", "plan refused: ")):
        why = re.sub(r"-?\d+(?:\.\d+)?", "…", why)
        why = re.sub(r" \(by .*\)$", "", why.replace("plan refused: t = … s: ", "plan refused: "))
    return why


def summary(table: pa.Table, spec: Spec, cases_dir: Path, *, worst: int = 5) -> dict[str, Any]:
    """Cases, completion rate, load RMSE p50/p90/max [m] of the completed cases, the other
    exits counted by reason (`reason`), the ``worst`` cases with rerun lines
    (completed cases by load RMSE after the ones that did not complete)."""
    rows = table.to_pylist()
    done = [r for r in rows if r["exit"] == "completed"]
    rmse = np.array([r["load_rmse_m"] for r in done], dtype=float)
    reasons: dict[str, int] = {}
    for r in rows:
        if r["exit"] != "completed":
            why = reason(r["exit"])
            reasons[why] = reasons.get(why, 0) + 1

    def badness(r: dict[str, Any]) -> tuple[int, float]:
        v = r["load_rmse_m"]
        return (0 if r["exit"] != "completed" else 1, -(v if math.isfinite(v) else math.inf))

    worst_rows = sorted(rows, key=badness)[:worst]
    pct = (lambda q: float(np.percentile(rmse, q))) if rmse.size else (lambda q: math.nan)
    return {
        "spec": str(spec.path), "cases": len(spec.cases), "finished": len(rows), "completed": len(done),
        "completion_rate": len(done) / len(spec.cases) if spec.cases else math.nan,
        "load_rmse_m": {"p50": pct(50), "p90": pct(90), "max": float(rmse.max()) if rmse.size else math.nan},
        "not_completed": reasons,
        "worst": [{"case_id": r["case_id"], "exit": r["exit"], "load_rmse_m": r["load_rmse_m"],
                   "values": {k: r[k] for k in spec.axes}, "seed": r["seed"],
                   "rerun": spec.rerun_line(cases_dir / f"{r['case_id']}.toml")} for r in worst_rows],
    }
