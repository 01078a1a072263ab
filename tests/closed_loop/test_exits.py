"""Honest exits of the in-process flight (issue #9 item 1, DESIGN.md §9): a flight whose load or
vehicle touches the ground, leaves the geofence, tilts beyond safety.max_tilt_deg or whose load
error stays above the bound of companion.runtime.exits ends ``crashed: ...`` / ``diverged: ...``,
never ``completed``; ``companion sim`` then exits non-zero. Each case is forced by the world,
not by the controller, and checked against the logged truth."""

from __future__ import annotations

import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.runtime.exits import LOAD_ERR_BOUND_M, LOAD_ERR_HOLD_S
from slungload_core.config import load_config, profile_path, trajectory_path
from slungload_tools.sim import run_sim

REPO = Path(__file__).resolve().parents[2]
EXIT_T = re.compile(r" at t=(\d+\.\d\d) s$")

# Too little thrust to hold the load up (0.3 x 6 N < 2.55 N), started hanging at rest on the
# reference: whatever the controller does, the load falls the 1 m to the ground.
WEAK = """
[impairments]
thrust_gain = 0.3
[sim]
start = "offset"
start_load_offset = 0.0
start_tilt_deg = 0.0
start_cable_deg = 0.0
"""


def fly(tmp_path, profile: str, trajectory: str, overlay: str, duration: float, controller: str = "slungload"):
    f = tmp_path / "overlay.toml"
    f.write_text(overlay, encoding="utf-8")
    cfg = load_config([profile_path(profile), trajectory_path(trajectory), f], {"trajectory": {"duration": duration}})
    return run_sim(cfg, controller=controller, profile=profile)


def exit_time(res) -> float:
    m = EXIT_T.search(res.exit)
    assert m, res.exit
    return float(m.group(1))


def longest_above(t: np.ndarray, e: np.ndarray, bound: float) -> float:
    """Longest time [s] the error stayed above ``bound`` without a break."""
    best, start = 0.0, None
    for ti, ei in zip(t, e):
        if ei > bound:
            start = ti if start is None else start
            best = max(best, ti - start)
        else:
            start = None
    return best


def test_that_the_load_on_the_ground_is_a_crash_not_completed(tmp_path):
    res = fly(tmp_path, "ideal", "hover", WEAK, 8.0)
    log = res.log
    assert res.exit.startswith("crashed: load touched the ground at t="), res.exit
    assert res.metrics["exit"] == res.exit
    # the ground plane holds the load at z = 0 exactly: the old `z > 0` test never fired
    assert log["p_L"][-1][2] == pytest.approx(0.0, abs=0.01)
    assert np.all(log["p_L"][:-1, 2] < 0.0)
    t_hit = exit_time(res)
    assert t_hit == pytest.approx(log["t"][-1], abs=0.011)  # the flight stopped there
    assert 0.3 < t_hit < 1.5  # a 1 m fall at ~3 m/s^2
    assert res.metrics["duration_s"] < 1.5


def test_that_without_a_ground_plane_a_load_at_ground_height_is_a_crash(tmp_path):
    res = fly(tmp_path, "ideal", "hover", WEAK + "[world]\nground = false\n", 8.0)
    assert res.exit.startswith("crashed: load touched the ground"), res.exit
    assert res.log["p_L"][-1][2] >= 0.0 and np.all(res.log["p_L"][:-1, 2] < 0.0)


def test_that_leaving_the_geofence_is_a_crash(tmp_path):
    # plan_check off: the plan check would refuse this plan before the flight (the in-flight rule is tested)
    fence = "[safety]\nfence_min_ned = [-0.6, -0.6, -3.0]\nfence_max_ned = [0.6, 0.6, 0.5]\nplan_check = false\n"
    res = fly(tmp_path, "paper-lab", "lissajous", fence, 10.0)  # the Lissajous spans ±1 m
    assert res.exit.startswith("crashed: "), res.exit
    assert "left the geofence at [" in res.exit and "m NED" in res.exit
    p = np.concatenate([res.log["p_L"], res.log["p_Q"]], axis=1)[:, [0, 1, 3, 4]]
    outside = np.any(np.abs(p) > 0.6, axis=1)
    assert not np.any(outside[:-1]) and outside[-1]  # stopped at the first sample outside
    assert exit_time(res) == pytest.approx(res.log["t"][-1], abs=0.006)


def test_that_a_tilt_beyond_max_tilt_is_a_crash(tmp_path):
    # the circle needs ~13° (plan_check off: the plan check would refuse it before the flight)
    res = fly(tmp_path, "paper-lab", "circle", "[safety]\nmax_tilt_deg = 5.0\nplan_check = false\n", 10.0)
    assert res.exit.startswith("crashed: tilt "), res.exit
    assert "> safety.max_tilt_deg 5 deg" in res.exit
    tilt = np.degrees(np.arccos(np.clip(res.log["R_ned_frd"][:, 2, 2], -1, 1)))
    assert np.all(tilt[:-1] <= 5.0) and tilt[-1] > 5.0
    assert res.metrics["max_tilt_deg"] == pytest.approx(tilt[-1])


def test_that_a_load_error_above_the_bound_for_the_hold_time_is_a_divergence(tmp_path):
    """A 3 m/s wind on a draggy load at the end of a 1.5 m cable: the quad-only baseline holds
    the vehicle where the load should hang and the load trails ~1.3 m downwind — flying, inside
    the fence, below max tilt, off the ground."""
    world = "[cable]\nlength = 1.5\n[plant.load]\ndrag_coeff = 0.05\n[impairments]\nwind = [3.0, 0.0, 0.0]\n"
    res = fly(tmp_path, "paper-lab", "hover", world, 10.0, controller="quad-only")
    assert res.exit.startswith("diverged: load error "), res.exit
    assert f"above {LOAD_ERR_BOUND_M:g} m for {LOAD_ERR_HOLD_S:.1f} s" in res.exit
    t, e = res.log["t"], np.linalg.norm(res.log["p_L"] - res.log["p_L_ref"], axis=1)
    assert longest_above(t, e, LOAD_ERR_BOUND_M) == pytest.approx(LOAD_ERR_HOLD_S, abs=0.011)
    assert exit_time(res) == pytest.approx(t[-1], abs=0.006) and t[-1] < 9.0


def test_that_a_heavy_drag_flight_is_never_reported_completed_with_the_load_lost(tmp_path):
    """The world of issue #9 (drag 0.05 on both bodies, 1.5 m/s wind) printed "completed" with
    the load 1-2 m off or on the ground. Whatever the controller manages, a "completed" flight
    must have kept the load within the bound and off the ground."""
    world = ("[plant.load]\ndrag_coeff = 0.05\n[plant.vehicle]\ndrag_coeff = 0.05\n"
             "[impairments]\nwind = [1.5, -0.8, 0.0]\n")
    res = fly(tmp_path, "paper-lab", "circle", world, 10.0)
    t, e = res.log["t"], np.linalg.norm(res.log["p_L"] - res.log["p_L_ref"], axis=1)
    if res.exit == "completed":
        assert longest_above(t, e, LOAD_ERR_BOUND_M) < LOAD_ERR_HOLD_S and float(np.max(e)) <= 5.0
        assert np.all(res.log["p_L"][:, 2] < -0.01)
    else:
        assert res.exit.startswith(("crashed: ", "diverged: ")), res.exit


def test_that_the_start_state_takes_cable_and_load_from_the_plant(tmp_path):
    """With a plant cable longer than the model's, the off-reference start still hangs the load
    on the true cable (it raised 'taut state expected |p_L - p_A| = l' before)."""
    res = fly(tmp_path, "ideal", "hover", "[plant.cable]\nlength = 0.7\n[plant.load]\nmass = 0.06\n", 8.0)
    d0 = float(np.linalg.norm(res.log["p_L"][0] - res.log["p_Q"][0]))
    assert d0 == pytest.approx(0.7, abs=1e-3)
    assert res.exit == "completed"


def test_that_companion_sim_exits_non_zero_for_a_crash(tmp_path):
    f = tmp_path / "weak.toml"
    f.write_text(WEAK, encoding="utf-8")
    r = subprocess.run([sys.executable, "-m", "companion.cli", "sim", "--profile", "ideal", "--trajectory", "hover",
                        "--config", str(f), "--duration", "8", "--json"], cwd=REPO, capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == 1, r.stderr
    m = json.loads(r.stdout)
    assert m["exit"].startswith("crashed: load touched the ground at t=")
    assert m["duration_s"] < 1.5 and math.isfinite(m["load_rmse_m"])
