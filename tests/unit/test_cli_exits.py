"""The flight commands exit 0 only for ``completed`` (DESIGN.md §9): `companion sitl` and
`companion run|track` map the flight's exit to the process exit code."""

from __future__ import annotations

import json

from companion import cli
from companion import cli_common as cli_flight
from slungload_tools import sitl


def test_that_only_completed_exits_zero():
    assert cli_flight.exit_code("completed", 0) == 0
    assert cli_flight.exit_code("crashed: load touched the ground at t=3.00 s", 0) == 1
    assert cli_flight.exit_code("landed early: mocap outage", 1) == 1
    assert cli_flight.exit_code("vehicle lost: no heartbeat", 5) == 5


def test_that_companion_sitl_exits_non_zero_for_a_crash_the_truth_found(tmp_path, monkeypatch, capsys):
    seen = {}

    def fake_run_sitl(cfg, opts, say=None):
        seen["out"] = opts.out_dir
        return {"exit": "crashed: load touched the ground at t=21.30 s", "code": 0,
                "mission_exit": "completed", "wall_s": 1.0}

    monkeypatch.setattr(sitl, "run_sitl", fake_run_sitl)
    rc = cli.main(["sitl", "--trajectory", "circle", "--duration", "10", "--json", "--no-plots",
                   "--out", str(tmp_path / "out")])
    assert rc == 1
    m = json.loads(capsys.readouterr().out)
    assert m["exit"].startswith("crashed: ") and m["mission_exit"] == "completed"
    assert json.loads((tmp_path / "out" / "metrics.json").read_text())["exit"] == m["exit"]
