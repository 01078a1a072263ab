"""Issue #9 item 4 through a real `sim-bridge` process: short mocap outages mid-circle are flown
through and the track completes -- a 0.5 s blackout of both bodies and a 2 s occlusion of the
load marker -- scored against the bridge's truth outside [fault start, fault end + 2 s]; the
JSON reports the outage and the RMS window it left out (DESIGN.md §9)."""

from __future__ import annotations

import pytest

from tests.sitl.test_companion_sitl import _events, landed_and_disarmed, sitl

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

BAR = 0.030  # [m] load RMSE outside the outage and the 2 s after it
FAULT_T = 25.0  # [s] bridge (= companion, on the bridge's sim clock) time of the fault
# sitl() port indices: MAVLink 14800 + 2 i (14870, 14872), zenoh 7480 + i (7515, 7516); unused elsewhere
PORTS = {"blackout": 35, "occlusion": 36}


def fly_through(tmp_path, kind: str, fault: str, duration: float):
    """A 26 s circle with ``fault`` mid-track: completed, landed and disarmed, the outage
    reported and excluded, both RMS figures within BAR; returns (metrics, flight-log events)."""
    m, p = sitl(tmp_path, PORTS[kind], "--trajectory", "circle", "--duration", "26", "--fault", fault)
    print(f"{kind} {duration:g} s: load RMSE {m['load_rmse_m'] * 100:.2f} cm (window), "
          f"{m['load_rmse_track_m'] * 100:.2f} cm (track), outages {m['outages']}, exit {m['exit']}")
    assert m["exit"] == "completed" and p.returncode == 0, (m["exit"], p.stderr[-3000:])
    landed_and_disarmed(m)
    check_outage(m, duration)
    assert m["load_rmse_m"] <= BAR and m["load_rmse_track_m"] <= BAR, m
    ev = _events(tmp_path / "out")
    return m, ev


def check_outage(m: dict, duration: float) -> None:
    """One outage, where and as long as the fault, and its exclusion window [start, end + 2 s]."""
    (o,) = m["outages"]
    t0 = m["track_start_s"]
    assert o[0] + t0 == pytest.approx(FAULT_T, abs=0.03), (o, t0)  # the last frame before the fault
    assert o[1] - o[0] == pytest.approx(duration, abs=0.04), o
    assert m["rmse_excluded"] == [[o[0], pytest.approx(o[1] + 2.0, abs=1e-6)]]


def test_a_half_second_blackout_mid_circle_is_flown_through_and_the_track_completes(tmp_path):
    m, ev = fly_through(tmp_path, "blackout", f"mocap_blackout@{FAULT_T:g}:0.5", 0.5)
    kinds = [k for _, k, _ in ev]
    assert {"coast", "mocap_back", "reacquire", "rejoin"} <= set(kinds), kinds
    assert "mocap_lost" not in kinds and "land_request" not in kinds  # not the brake-and-land path
    phases = [x for _, k, x in ev if k == "phase"]
    assert "track -> coast" in phases and "reacquire -> track" in phases and "track -> goto_land" in phases
    assert not any("brake" in x for x in phases)
    assert m["counters"].get("level_steps", 0) == 0  # the slung-load law flew throughout


def test_a_two_second_load_occlusion_mid_circle_is_flown_through_on_the_vehicle_pose(tmp_path):
    m, ev = fly_through(tmp_path, "occlusion", f"load_occlusion@{FAULT_T:g}:2", 2.0)
    kinds = [k for _, k, _ in ev]
    assert {"coast_load", "mocap_back", "reacquire", "rejoin"} <= set(kinds), kinds
    assert "coast" not in kinds and "mocap_lost" not in kinds and "land_request" not in kinds
    assert m["counters"]["observer_vehicle_frames"] >= 150  # ~200 vehicle poses corrected the model meanwhile
