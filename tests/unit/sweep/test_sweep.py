"""`companion sweep` (issue #12 items 1 and 3, the local engine): spec expansion, the Parquet
rows against `run_sim` flown directly, failure isolation (a raising and a hanging case) and
--resume, through the real console entry point and real processes."""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
import time
from pathlib import Path

import pyarrow.parquet as pq
import pytest

from slungload_core.config import load_config
from slungload_tools.sim import run_sim
from slungload_tools.sweep.spec import SpecError, case_toml, load_spec, write_cases

REPO = Path(__file__).resolve().parents[3]


def companion(*args: str, timeout: float = 120.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "companion.cli", *args], cwd=REPO, capture_output=True,
                          text=True, timeout=timeout)


def write(path: Path, text: str) -> Path:
    path.write_text(text)
    return path


MIXED = """
samples = 5
seeds = [0, 1, 2]
rng_seed = 7
[base]
profile = "ideal"
trajectory = "hover"
duration = 8.0
[axes."load.mass"]
grid = [0.03, 0.04, 0.05]
[axes."cable.length"]
uniform = [0.4, 0.6]
[axes."impairments.mocap_latency"]
loguniform = [0.001, 0.02]
[axes."vehicle.mass"]
normal = [0.5, 0.01]
[axes."sim.integrator"]
choice = ["rk4", "rk2"]
[axes."impairments.wind"]
grid = [[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]]
"""


def test_that_the_spec_crosses_grids_with_the_samples_and_the_seeds_deterministically(tmp_path):
    spec = load_spec(write(tmp_path / "s.toml", MIXED))
    assert len(spec.cases) == 3 * 2 * 5 * 3  # grid x grid x samples x seeds
    assert len({c.case_id for c in spec.cases}) == len(spec.cases)
    again = load_spec(tmp_path / "s.toml")
    assert [(c.values, c.seed) for c in again.cases] == [(c.values, c.seed) for c in spec.cases]
    lengths = [c.values["cable.length"] for c in spec.cases]
    assert all(0.4 <= v < 0.6 for v in lengths) and len(set(lengths)) == 5  # 5 draws, shared by grid/seeds
    assert all(0.001 <= c.values["impairments.mocap_latency"] < 0.02 for c in spec.cases)
    assert {c.values["sim.integrator"] for c in spec.cases} <= {"rk4", "rk2"}
    assert {tuple(c.values["impairments.wind"]) for c in spec.cases} == {(0.0, 0.0, 0.0), (0.5, 0.0, 0.0)}
    assert [c.seed for c in spec.cases[:3]] == [0, 1, 2]
    other = load_spec(write(tmp_path / "o.toml", MIXED.replace("rng_seed = 7", "rng_seed = 8")))
    assert [c.values["cable.length"] for c in other.cases] != lengths
    # every case's overlay is a valid config, with its axis values in it
    durations = write_cases(spec, tmp_path / "cases")
    assert set(durations) == {c.case_id for c in spec.cases} and set(durations.values()) == {8.0}
    c = spec.cases[-1]
    cfg = load_config([*spec.base_paths(), tmp_path / "cases" / f"{c.case_id}.toml"], spec.overrides())
    assert cfg.load.mass == c.values["load.mass"] and cfg.cable.length == c.values["cable.length"]
    assert cfg.sim.seed == c.seed and list(cfg.impairments.wind) == c.values["impairments.wind"]
    assert "[impairments]" in case_toml(c) and "seed = 2" in case_toml(c)


def test_that_a_misspelt_axis_key_fails_before_any_flight_naming_it(tmp_path):
    spec = load_spec(write(tmp_path / "s.toml", '[base]\nprofile = "ideal"\n[axes."load.mas"]\ngrid = [0.1]\n'))
    with pytest.raises(SpecError, match=r"load\.mas"):
        write_cases(spec, tmp_path / "cases")
    with pytest.raises(SpecError, match=r'axes\."load.mass".*exactly one of'):
        load_spec(write(tmp_path / "t.toml", '[axes."load.mass"]\ngrid = [0.1]\nuniform = [0, 1]\n'))
    r = companion("sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "out"))
    assert r.returncode == 2 and "load.mas" in r.stderr
    assert not (tmp_path / "out" / "parts").exists()


def test_that_the_rows_equal_run_sim_on_each_case_and_resume_flies_only_the_missing_one(tmp_path):
    spec_path = write(tmp_path / "tiny.toml", """
seeds = [0, 1]
[base]
profile = "ideal"
trajectory = "hover"
duration = 8.0
[axes."load.mass"]
grid = [0.03, 0.06]
""")
    out = tmp_path / "out"
    r = companion("sweep", str(spec_path), "--out", str(out), "--workers", "2", "--json")
    assert r.returncode == 0, r.stderr
    summ = json.loads(r.stdout)
    assert summ["cases"] == 4 and summ["completed"] == 4 and summ["completion_rate"] == 1.0
    assert json.loads((out / "summary.json").read_text())["load_rmse_m"] == summ["load_rmse_m"]
    table = pq.read_table(out / "results.parquet").to_pylist()
    assert [row["case_id"] for row in table] == ["c00000", "c00001", "c00002", "c00003"]
    spec = load_spec(spec_path)
    for row in table:
        cfg = load_config([*spec.base_paths(), out / "cases" / f"{row['case_id']}.toml"], spec.overrides())
        m = run_sim(cfg, profile="ideal").metrics
        assert row["exit"] == m["exit"] == "completed"
        assert (row["load.mass"], row["seed"]) == (cfg.load.mass, cfg.sim.seed)
        assert abs(row["load_rmse_m"] - m["load_rmse_m"]) < 1e-12
        assert abs(row["max_tilt_deg"] - m["max_tilt_deg"]) < 1e-9
        assert abs(row["disturbance_est_n_y"] - m["disturbance_est_n"][1]) < 1e-12
    rmses = sorted(row["load_rmse_m"] for row in table)
    assert summ["load_rmse_m"]["max"] == rmses[-1] and rmses[-1] > 0
    assert summ["worst"][0]["rerun"].endswith("--duration 8") and "--config " in summ["worst"][0]["rerun"]
    # resume after losing one case's part: exactly that case flies again, the table is whole
    mtimes = {p.stem: p.stat().st_mtime_ns for p in (out / "parts").glob("*.parquet")}
    (out / "parts" / "c00002.parquet").unlink()
    r = companion("sweep", str(spec_path), "--out", str(out), "--workers", "2", "--resume")
    assert r.returncode == 0, r.stderr
    assert "4 cases (3 done before), 1 to fly" in r.stderr
    after = {p.stem: p.stat().st_mtime_ns for p in (out / "parts").glob("*.parquet")}
    assert [k for k in after if after[k] != mtimes.get(k)] == ["c00002"]
    again = pq.read_table(out / "results.parquet").to_pylist()
    assert [row["load_rmse_m"] for row in again] == [row["load_rmse_m"] for row in table]
    # without --resume an existing result folder is refused
    r = companion("sweep", str(spec_path), "--out", str(out))
    assert r.returncode == 2 and "--resume" in r.stderr


def failing_spec(tmp_path: Path, timeout_s: float, hang_s: float = 3000.0) -> Path:
    """4 cases: an 8 s hover that completes, a ``hang_s`` [s] one that cannot finish inside
    ``timeout_s`` [s], and a "csv" trajectory whose file is not there at both durations (it
    validates: the path is read at flight time, and raises in run_sim).  Also used by
    test_sweep_dask.py."""
    write(tmp_path / "base.toml", f'[trajectory]\ncsv_file = "{tmp_path / "missing.csv"}"\n')
    return write(tmp_path / "bad.toml", f"""
timeout_s = {timeout_s}
[base]
profile = "ideal"
trajectory = "hover"
config = ["base.toml"]
[axes."trajectory.kind"]
grid = ["hover", "csv"]
[axes."trajectory.duration"]
grid = [8.0, {hang_s}]
""")


def test_that_a_raising_and_a_hanging_case_are_recorded_without_stopping_the_others(tmp_path):
    spec_path = failing_spec(tmp_path, 4.0)
    out = tmp_path / "out"
    t0 = time.monotonic()
    r = companion("sweep", str(spec_path), "--out", str(out), "--workers", "2", "--json")
    wall = time.monotonic() - t0
    assert r.returncode == 1, r.stderr
    rows = {(row["trajectory.kind"], row["trajectory.duration"]): row
            for row in pq.read_table(out / "results.parquet").to_pylist()}
    assert len(rows) == 4
    assert rows[("hover", 8.0)]["exit"] == "completed" and rows[("hover", 8.0)]["load_rmse_m"] < 1.0
    hang = rows[("hover", 3000.0)]
    assert hang["exit"] == "timeout" and 4.0 <= hang["wall_s"] < 10.0 and math.isnan(hang["load_rmse_m"])
    for d in (8.0, 3000.0):
        row = rows[("csv", d)]
        assert row["exit"].startswith("error: ConfigError: trajectory.csv_file: cannot read"), row["exit"]
        assert row["error"] == row["exit"] and math.isnan(row["load_rmse_m"])
    summ = json.loads(r.stdout)
    assert summ["completed"] == 1 and summ["completion_rate"] == 0.25
    assert summ["not_completed"]["timeout"] == 1 and sum(summ["not_completed"].values()) == 3
    assert {w["case_id"] for w in summ["worst"][:3]} == {row["case_id"] for row in rows.values()
                                                          if row["exit"] != "completed"}
    assert wall < 30.0  # the hanging flight was killed at its deadline, not flown for minutes


def test_that_an_interrupted_sweep_keeps_its_finished_cases_and_resume_completes_it(tmp_path):
    spec_path = write(tmp_path / "long.toml", """
timeout_s = 60.0
[base]
profile = "ideal"
trajectory = "hover"
[axes."trajectory.duration"]
grid = [8.0, 3000.0, 8.5]
""")
    out = tmp_path / "out"
    # SIGINT at its default in the child: a suite started in the background by a non-interactive
    # shell (or under nohup) passes SIGINT on *ignored*, and Ctrl-C would never reach the sweep
    proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "sweep", str(spec_path), "--out", str(out),
                             "--workers", "2"], cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    t0 = time.monotonic()
    while not (out / "parts" / "c00000.parquet").exists() and time.monotonic() - t0 < 30:
        time.sleep(0.05)
    time.sleep(1.0)  # c00001 (3000 s) is flying; c00002 finishes meanwhile
    proc.send_signal(2)  # SIGINT: Ctrl-C
    _, err = proc.communicate(timeout=20)
    interrupted_s = time.monotonic() - t0
    assert proc.returncode != 0 and interrupted_s < 15.0, err  # the 3000 s flight was killed, not waited for
    kept = [row["case_id"] for row in pq.read_table(out / "results.parquet").to_pylist()]
    assert kept == ["c00000", "c00002"]
    # --resume with a shorter deadline (the cases are the same) flies c00001 alone, into a timeout
    write(tmp_path / "long2.toml", spec_path.read_text().replace("60.0", "3.0"))
    r = companion("sweep", str(tmp_path / "long2.toml"), "--out", str(out), "--resume", "--json")
    assert r.returncode == 1, r.stderr
    rows = pq.read_table(out / "results.parquet").to_pylist()
    assert [(row["case_id"], row["exit"]) for row in rows] == [
        ("c00000", "completed"), ("c00001", "timeout"), ("c00002", "completed")]
    # a spec whose cases differ is refused
    write(tmp_path / "long3.toml", spec_path.read_text().replace("8.5", "9.0"))
    r = companion("sweep", str(tmp_path / "long3.toml"), "--out", str(out), "--resume")
    assert r.returncode == 2 and "differ" in r.stderr


def test_that_a_reused_worker_survives_a_timeout_and_one_that_dies_mid_case_is_recorded_and_replaced(tmp_path):
    import os
    import signal
    from concurrent.futures import ThreadPoolExecutor

    from slungload_tools.sweep import engine

    spec = load_spec(write(tmp_path / "s.toml", '[base]\nprofile = "ideal"\ntrajectory = "hover"\n'
                                                '[axes."trajectory.duration"]\ngrid = [600.0, 8.0]\n'))
    write_cases(spec, tmp_path / "cases")
    long, short = (engine.read_layers([*spec.base_paths(), tmp_path / "cases" / f"{c.case_id}.toml"])
                   for c in spec.cases)
    w = engine._Worker(engine._context())
    try:
        late = w.run("c00000", long, spec.overrides(), "ideal", 1.0)  # stops itself at its deadline ...
        pid = w.proc.pid
        assert late.exit == "timeout" and 1.0 <= late.wall_s < engine.hard_deadline_s(1.0), late
        ok = w.run("c00001", short, spec.overrides(), "ideal", 60.0)  # ... and the same process flies on
        assert ok.exit == "completed" and w.proc.pid == pid and ok.metrics["load_rmse_m"] < 1.0
        with ThreadPoolExecutor(1) as pool:  # killed mid-flight (as an OOM kill would): recorded, replaced
            fut = pool.submit(w.run, "c00000", long, spec.overrides(), "ideal", 60.0)
            time.sleep(0.5)
            os.kill(pid, signal.SIGKILL)
            died = fut.result(timeout=20)
        assert died.exit == died.error == f"error: died with exit code {-signal.SIGKILL}" and died.wall_s < 10
        again = w.run("c00001", short, spec.overrides(), "ideal", 60.0)
        assert again.exit == "completed" and w.proc.pid != pid
        assert again.metrics["load_rmse_m"] == ok.metrics["load_rmse_m"]
    finally:
        w.kill()
