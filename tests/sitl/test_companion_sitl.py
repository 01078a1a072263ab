"""Issue #4: whole missions through a real `sim-bridge` process (`companion sitl`): from the
ground, take off, track, land, disarm — scored against the bridge's ground truth; and the
faults, each judged by what the simulated vehicle physically did.

The flights run at ``SITL_SPEED`` x real time (bridge and companion clock together; default 3)
so the suite stays within its budget; the figures in BENCHMARKS.md are from speed-1 flights.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.truthlog import read_truth

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

SPEED = float(os.environ.get("SITL_SPEED", "3"))
VENV_BIN = Path(sys.executable).parent
BAR = {"circle": 0.030, "lissajous": 0.020}
DUR = {"circle": 30.0, "lissajous": 60.0}  # the RMS windows start at 20 s / 30 s of tracking


def _ports(i: int) -> tuple[int, int]:
    return 14800 + 2 * i, 7480 + i


def sitl(tmp_path: Path, i: int, *args: str, timeout: float = 240.0) -> tuple[dict, subprocess.CompletedProcess]:
    mav, zen = _ports(i)
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "companion"), "sitl", "--json", "--no-plots", "--speed", f"{SPEED:g}", "--out", str(out),
           "--mavlink-port", str(mav), "--zenoh-port", str(zen), *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no metrics printed (exit {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
    return json.loads(lines[-1]), p


def landed_and_disarmed(m: dict) -> None:
    vf = m["vehicle_final"]
    assert not vf["armed"], m
    assert vf["p_Q_d"] > -0.10, f"vehicle not on the ground at the end: z = {vf['p_Q_d']:.3f} m NED"


CASES = [("px4", "pymavlink"), ("px4", "mavsdk"), ("ardupilot", "pymavlink")]


@pytest.mark.parametrize("traj", ["circle", "lissajous"])
@pytest.mark.parametrize("autopilot,link", CASES)
def test_mission_from_the_ground_meets_the_accuracy_bar(tmp_path, autopilot, link, traj):
    i = CASES.index((autopilot, link)) * 2 + (traj == "lissajous")
    m, p = sitl(tmp_path, i, "--trajectory", traj, "--autopilot", autopilot, "--link", link,
                "--duration", str(DUR[traj]))
    assert m["exit"] == "completed", (m["exit"], p.stderr[-3000:])
    assert m["load_rmse_m"] <= BAR[traj], m["load_rmse_m"]
    landed_and_disarmed(m)
    assert m["timing"]["compute_s"]["p99"] < 0.005  # generous here; the bar is benchmarked (BENCHMARKS.md)


def test_arducopter_without_guid_options_bit3_is_refused_before_arming(tmp_path):
    m, p = sitl(tmp_path, 6, "--trajectory", "hover", "--autopilot", "ardupilot", "--no-guid-fix",
                "--duration", "5")
    assert m["code"] == 4 and m["exit"].startswith("preflight refused")
    assert "GUID_OPTIONS" in m["exit"] and "8" in m["exit"]  # names the parameter and the value to set
    _, truth = read_truth(tmp_path / "out" / "truth" / "truth0.csv")
    assert not truth["armed"].any()  # never armed
