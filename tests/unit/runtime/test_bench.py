"""Tests for slungload_tools.bench: structure and sanity of the measurements, small counts.

No timing targets here (those are claims for BENCHMARKS.md): only orderings that must hold
for any machine (p50 <= p90 <= p99 <= max, counts exact) and generous upper bounds that only
a broken measurement (wrong units, timing the wrong thing) would exceed.
"""

from __future__ import annotations

import json
import math

import pytest

from companion.control.types import ControlState
from companion.estimation.types import MocapFrame
from companion.trajectory.reference import RefJet
from slungload_tools import bench, sim

GENEROUS_US = 50_000.0  # 50 ms per call: far above any sane step on any machine
STAT_KEYS = {"p50", "p90", "p99", "max", "n"}


@pytest.fixture(scope="module")
def recording() -> bench.FlightRecording:
    return bench.record_flight(8.0)


def assert_sane(stats: dict, n: int) -> None:
    assert STAT_KEYS <= stats.keys()
    assert stats["n"] == n
    assert 0.0 < stats["p50"] <= stats["p90"] <= stats["p99"] <= stats["max"]
    assert stats["p50"] < GENEROUS_US
    assert all(type(stats[k]) is float for k in ("p50", "p90", "p99", "max"))


def test_that_percentiles_are_in_microseconds_and_exact_on_a_known_sample():
    stats = bench.percentiles_us([1000 * k for k in range(1, 101)])  # 1..100 us
    assert stats["p50"] == pytest.approx(50.5, abs=1e-12)
    assert stats["p90"] == pytest.approx(90.1, abs=1e-12)
    assert stats["p99"] == pytest.approx(99.01, abs=1e-12)
    assert stats["max"] == 100.0
    assert stats["n"] == 100


def test_that_percentiles_of_nothing_raise():
    with pytest.raises(ValueError, match="at least one"):
        bench.percentiles_us([])


def test_that_recording_keeps_every_controller_input_of_the_flight(recording):
    # (whether the flight completes is the closed-loop tests' business; the bench records either way)
    assert isinstance(recording.exit, str) and 0.0 < recording.flown_s <= 8.0 + 1e-9
    n = len(recording.steps)
    assert 0.95 * 100 * recording.flown_s <= n <= 100 * recording.flown_s + 1  # 100 Hz mocap, 0.5 % drops
    assert len(recording.inflight_ns["controller"]) == n
    s, ref, dt, *forces = recording.steps[0]
    assert isinstance(s, ControlState) and isinstance(ref, RefJet)
    assert dt == pytest.approx(0.01)
    assert len(forces) == 2  # paper-lab fits the load's drag: the external forces and the drag model replay too
    times = [st[0].t for st in recording.steps]
    assert all(b >= a for a, b in zip(times, times[1:])) and times[-1] > times[0] + 0.9 * recording.flown_s
    assert len(recording.frames) >= n and all(isinstance(f, MocapFrame) for f in recording.frames[:5])
    # paper-lab predicts: the frames reach the ModelObserver (the StateEstimator when it does not)
    assert recording.frames_from in ("estimator", "observer")
    label = "estimator" if recording.frames_from == "estimator" else "observer_correct"
    assert len(recording.inflight_ns[label]) == len(recording.frames)
    assert recording.estimator_kwargs["cable_length"] == recording.cfg.cable.length
    assert len(recording.inflight_ns["predictor"]) == n


def test_that_instrumenting_the_sim_restores_its_factories_even_on_error():
    names = [n for n in ("make_controller", "StateEstimator", "Predictor", "ModelObserver") if hasattr(sim, n)]
    before = {n: getattr(sim, n) for n in names}
    with pytest.raises(KeyError):
        with bench._instrumented_sim():
            assert all(getattr(sim, n) is not before[n] for n in names)
            raise KeyError("boom")
    assert {n: getattr(sim, n) for n in names} == before


@pytest.mark.parametrize("kind, law", [("slungload", "rate"), ("slungload", "torque"), ("quad-only", "rate")])
def test_that_controller_timing_is_ordered_and_counts_every_call(recording, kind, law):
    stats = bench.time_controller(300, recording=recording, kind=kind, law=law)
    assert_sane(stats, 300)
    assert stats["passes"] == 1 and stats["recorded_steps"] == len(recording.steps)


def test_that_controller_timing_replays_the_recording_when_asked_for_more(recording):
    n = len(recording.steps) + 10
    stats = bench.time_controller(n, recording=recording, warmup=0)
    assert_sane(stats, n)
    assert stats["passes"] == 2


def test_that_controller_timing_with_the_collector_paused_restores_it(recording):
    import gc

    assert gc.isenabled()
    assert_sane(bench.time_controller(200, recording=recording, gc_off=True), 200)
    assert gc.isenabled()


def test_that_controller_timing_rejects_bad_arguments(recording):
    with pytest.raises(ValueError, match="n must be >= 1"):
        bench.time_controller(0, recording=recording)
    with pytest.raises(ValueError, match="'slungload' or 'quad-only'"):
        bench.time_controller(10, recording=recording, kind="pid")


def test_that_estimator_timing_replays_the_flight_frames(recording):
    assert_sane(bench.time_estimator(recording), len(recording.frames))
    assert_sane(bench.time_estimator(recording, n=len(recording.frames) + 5), len(recording.frames) + 5)


def test_that_estimator_timing_falls_back_to_synthetic_frames():
    assert_sane(bench.time_estimator(None, n=300), 300)


def test_that_trajectory_sampling_is_timed():
    assert_sane(bench.time_trajectory(300), 300)


@pytest.mark.parametrize("path", ["rates", "torque"])
def test_that_plant_steps_are_timed_on_both_paths(path):
    assert_sane(bench.time_plant(1000, path=path), 1000)


def test_that_plant_timing_rejects_an_unknown_path():
    with pytest.raises(ValueError, match="path must be"):
        bench.time_plant(10, path="thrust")


def test_that_a_short_flight_reports_a_positive_realtime_factor():
    res = bench.time_sim(8.0, runs=1)
    assert len(res["exits"]) == 1 and 0.0 < res["flown_s"][0] <= 8.0 + 1e-9
    assert res["runs"][0] == pytest.approx(res["flown_s"][0] / res["wall_s"][0], rel=1e-9)
    assert 0.0 < res["min"] == res["median"] == res["max"] < 1e5


def test_that_machine_info_names_the_machine_and_commit():
    info = bench.machine_info()
    assert info["nproc"] >= 1 and info["cpu_model"] and info["python"].startswith("3.")
    assert info["date_utc"].endswith("+00:00")
    assert info["git_commit"] == "unknown" or len(info["git_commit"]) >= 4
    assert len(info["loadavg"]) == 3


def test_that_run_bench_returns_the_contract_keys_as_json(capsys):
    res = bench.run_bench(progress=True, flight_s=8.0, sim_runs=1, controller_steps=300, plant_steps=500)
    for prefix in ("controller_step", "controller_torque_step", "controller_quad_only_step",
                   "plant_step", "plant_step_torque_rk4", "estimator_update", "trajectory_sample",
                   "predictor", "controller_step_inflight", "controller_step_gc_off"):
        for q in ("p50", "p90", "p99", "max"):
            assert type(res[f"{prefix}_us_{q}"]) is float, f"{prefix}_us_{q}"
        assert res[f"{prefix}_us_p99"] >= res[f"{prefix}_us_p50"] > 0.0
    assert res["controller_step_calls"] == max(300, res["controller_recorded_steps"])
    assert res["plant_step_calls"] == 500
    assert res["estimator_frames"].startswith("flight (")
    assert res["sim_realtime_factor"] > 0.0 and len(res["sim_realtime_factor_runs"]) == 1
    assert res["sim_realtime_factor_min"] <= res["sim_realtime_factor"]
    for key in ("date_utc", "git_commit", "cpu_model", "nproc", "platform", "python"):
        assert key in res
    assert json.loads(json.dumps(res)) == res
    assert all(math.isfinite(v) for v in res.values() if isinstance(v, float))
    err = capsys.readouterr().err
    assert "companion bench:" in err and "done in" in err
