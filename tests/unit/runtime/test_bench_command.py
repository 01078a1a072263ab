"""`companion bench --json` end to end: the real command in its own process, at the quick sizes
(``COMPANION_BENCH_QUICK=1``), exits 0 and prints every section with measured content.

No timing targets (those are BENCHMARKS.md's): only what any working measurement has, positive
finite timings ordered p50 <= p99 <= max, a positive real-time factor, the counts it was asked for.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from slungload_tools.bench import QUICK_ENV, QUICK_SIZES

TIMEOUT_S = 120.0   # the quick run takes ~10-20 s on a shared 2-core machine
SECTIONS = ("controller_step", "controller_torque_step", "controller_quad_only_step", "controller_step_gc_off",
            "controller_step_inflight", "predictor", "estimator_update", "trajectory_sample", "plant_step",
            "plant_step_torque_rk4")


def _companion() -> list[str]:
    exe = Path(sys.executable).with_name("companion")
    if exe.exists():
        return [str(exe)]
    found = shutil.which("companion")
    if found is None:
        pytest.skip("the companion console script is not installed")
    return [found]


@pytest.fixture(scope="module")
def bench_run() -> tuple[int, dict, str]:
    env = {**os.environ, QUICK_ENV: "1"}
    proc = subprocess.Popen([*_companion(), "bench", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=env, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=TIMEOUT_S)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate()
        pytest.fail(f"companion bench --json did not finish in {TIMEOUT_S:g} s")
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, f"expected one JSON line on stdout, got {len(lines)}: {out[:500]!r} (stderr {err[-500:]!r})"
    return proc.returncode, json.loads(lines[0]), err


def test_that_the_bench_command_exits_zero_with_the_quick_sizes(bench_run):
    code, res, err = bench_run
    assert code == 0, err[-2000:]
    assert res["bench_sizes"] == QUICK_SIZES


@pytest.mark.parametrize("section", SECTIONS)
def test_that_every_timing_section_is_measured(bench_run, section):
    _, res, _ = bench_run
    v = {q: res[f"{section}_us_{q}"] for q in ("p50", "p90", "p99", "max")}
    assert all(type(x) is float and math.isfinite(x) for x in v.values()), v
    assert 0.0 < v["p50"] <= v["p90"] <= v["p99"] <= v["max"], v
    assert res[f"{section}_calls"] >= 1


def test_that_the_counts_are_the_ones_asked_for(bench_run):
    _, res, _ = bench_run
    assert res["plant_step_calls"] == res["plant_step_torque_rk4_calls"] == QUICK_SIZES["plant_steps"]
    assert res["trajectory_sample_calls"] == QUICK_SIZES["controller_steps"]
    assert res["controller_step_calls"] == max(QUICK_SIZES["controller_steps"], res["controller_recorded_steps"])
    assert res["controller_recorded_steps"] > 0 and res["record_flight_flown_s"] > 0.0


def test_that_the_whole_flights_report_a_positive_realtime_factor(bench_run):
    _, res, _ = bench_run
    assert len(res["sim_realtime_factor_runs"]) == QUICK_SIZES["sim_runs"]
    assert 0.0 < res["sim_realtime_factor_min"] <= res["sim_realtime_factor"] <= res["sim_realtime_factor_max"]
    assert all(math.isfinite(x) and x > 0.0 for x in res["sim_realtime_factor_runs"])
    assert res["sim_realtime_factor_cpu"] > 0.0
    assert all(0.0 < f <= QUICK_SIZES["flight_s"] + 1e-9 for f in res["sim_flown_s_runs"])


def test_that_the_machine_is_named(bench_run):
    _, res, _ = bench_run
    assert res["cpu_model"] and res["nproc"] >= 1 and res["python"].startswith("3.")
    assert res["date_utc"].endswith("+00:00") and res["bench_wall_s"] > 0.0
