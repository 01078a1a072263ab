"""Issue #9 item 4 through a real `sim-bridge` process: short mocap outages mid-circle are flown
through and the track completes -- a 0.5 s blackout of both bodies and a 2 s occlusion of the
load marker -- scored against the bridge's truth outside [fault start, fault end + 2 s]; the
JSON reports the outage and the RMS window it left out (DESIGN.md §9)."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

from tests.sitl.test_companion_sitl import SPEED, VENV_BIN, _events, landed_and_disarmed

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

BAR = 0.030  # [m] load RMSE outside the outage and the 2 s after it
FAULT_T = 25.0  # [s] bridge (= companion, on the bridge's sim clock) time of the fault
PORTS = {"blackout": (14870, 7520), "occlusion": (14872, 7521)}  # unused elsewhere (grep 1487, 752)


def sitl(tmp_path: Path, ports, *args: str, timeout: float = 240.0):
    mav, zen = ports
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "companion"), "sitl", "--json", "--no-plots", "--speed", f"{SPEED:g}", "--out", str(out),
           "--mavlink-port", str(mav), "--zenoh-port", str(zen), "--trajectory", "circle", "--duration", "26", *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no metrics printed (exit {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
    return json.loads(lines[-1]), p


def check_outage(m: dict, duration: float) -> None:
    """One outage, where and as long as the fault, and its exclusion window [start, end + 2 s]."""
    (o,) = m["outages"]
    t0 = m["track_start_s"]
    assert o[0] + t0 == pytest.approx(FAULT_T, abs=0.03), (o, t0)  # the last frame before the fault
    assert o[1] - o[0] == pytest.approx(duration, abs=0.04), o
    assert m["rmse_excluded"] == [[o[0], pytest.approx(o[1] + 2.0, abs=1e-6)]]


def test_a_half_second_blackout_mid_circle_is_flown_through_and_the_track_completes(tmp_path):
    m, p = sitl(tmp_path, PORTS["blackout"], "--fault", f"mocap_blackout@{FAULT_T:g}:0.5")
    print(f"blackout 0.5 s: load RMSE {m['load_rmse_m'] * 100:.2f} cm (window), "
          f"{m['load_rmse_track_m'] * 100:.2f} cm (track), outages {m['outages']}, exit {m['exit']}")
    assert m["exit"] == "completed" and p.returncode == 0, (m["exit"], p.stderr[-3000:])
    landed_and_disarmed(m)
    check_outage(m, 0.5)
    assert m["load_rmse_m"] <= BAR and m["load_rmse_track_m"] <= BAR, m
    ev = _events(tmp_path / "out")
    kinds = [k for _, k, _ in ev]
    assert {"coast", "mocap_back", "reacquire", "rejoin"} <= set(kinds), kinds
    assert "mocap_lost" not in kinds and "land_request" not in kinds  # not the brake-and-land path
    phases = [x for _, k, x in ev if k == "phase"]
    assert "track -> coast" in phases and "reacquire -> track" in phases and "track -> goto_land" in phases
    assert not any("brake" in x for x in phases)
    assert m["counters"].get("level_steps", 0) == 0  # the slung-load law flew throughout


def test_a_two_second_load_occlusion_mid_circle_is_flown_through_on_the_vehicle_pose(tmp_path):
    m, p = sitl(tmp_path, PORTS["occlusion"], "--fault", f"load_occlusion@{FAULT_T:g}:2")
    print(f"occlusion 2 s: load RMSE {m['load_rmse_m'] * 100:.2f} cm (window), "
          f"{m['load_rmse_track_m'] * 100:.2f} cm (track), outages {m['outages']}, exit {m['exit']}")
    assert m["exit"] == "completed" and p.returncode == 0, (m["exit"], p.stderr[-3000:])
    landed_and_disarmed(m)
    check_outage(m, 2.0)
    assert m["load_rmse_m"] <= BAR and m["load_rmse_track_m"] <= BAR, m
    kinds = [k for _, k, _ in _events(tmp_path / "out")]
    assert {"coast_load", "mocap_back", "reacquire", "rejoin"} <= set(kinds), kinds
    assert "coast" not in kinds and "mocap_lost" not in kinds and "land_request" not in kinds
    assert m["counters"]["observer_vehicle_frames"] >= 150  # ~200 vehicle poses corrected the model meanwhile
