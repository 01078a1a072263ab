"""The plan check before an in-process flight (issue #11 item 3): ``companion sim`` refuses a
plan whose nominal flight breaks a limit — exit ``plan refused: <where and why>``, no flight, the
CLI non-zero — and names the limit."""

from __future__ import annotations

import json
import math

from companion.cli import main
from slungload_core.config import load_config, profile_path, trajectory_path
from slungload_tools.sim import run_sim


def test_that_a_too_fast_circle_is_refused_before_the_flight_with_the_tilt_named():
    cfg = load_config([profile_path("paper-lab"), trajectory_path("circle")], {"trajectory": {"omega": 6.0}})
    res = run_sim(cfg, profile="paper-lab")
    assert res.exit.startswith("plan refused: t = "), res.exit
    assert "nominal tilt" in res.exit and "> safety.max_tilt_deg 45°" in res.exit
    assert res.metrics["exit"] == res.exit and res.metrics["duration_s"] == 0.0
    assert math.isnan(res.metrics["load_rmse_m"]) and res.log == {}


def test_that_too_fast_waypoints_are_refused_by_companion_sim_with_the_thrust_named(tmp_path, capsys):
    fast = tmp_path / "fast.toml"
    fast.write_text("[trajectory]\nmax_speed = 3.0\nmax_accel = 12.0\n", encoding="utf-8")
    square = str(trajectory_path("square"))  # the shipped waypoint square, flown 6x faster
    code = main(["sim", "--profile", "paper-lab", "--config", square, "--config", str(fast), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert code == 1
    assert out["exit"].startswith("plan refused: t = ")
    assert "nominal thrust" in out["exit"] and "> safety.thrust_max_n 5.5 N" in out["exit"]
    assert out["trajectory"] == "waypoints"


def test_that_a_refused_plan_with_out_writes_no_plots_and_exits_1(tmp_path, capsys):
    fast = tmp_path / "fast.toml"
    fast.write_text("[trajectory]\nomega = 6.0\n", encoding="utf-8")
    code = main(["sim", "--profile", "ideal", "--trajectory", "circle", "--config", str(fast), "--json",
                 "--out", str(tmp_path / "plots")])
    out = json.loads(capsys.readouterr().out)
    assert code == 1 and out["exit"].startswith("plan refused: ") and "plots" not in out
    assert not (tmp_path / "plots").exists()
