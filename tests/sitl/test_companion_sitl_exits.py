"""Issue #9 item 1 through a real `sim-bridge` process: a geofence breach in the track phase is
the exit (`crashed: ...`, non-zero), although the failsafe then lands the vehicle safely."""

from __future__ import annotations

import numpy as np
import pytest

from tests.sitl.test_companion_sitl import _events, _truth, landed_and_disarmed, sitl

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


def test_a_geofence_breach_in_track_is_a_crash_even_though_the_vehicle_lands(tmp_path):
    fence = tmp_path / "fence.toml"  # the circle (radius 0.75 m about the take-off spot) leaves |y| <= 0.5 m
    # plan_check off: the plan check would refuse the circle before take-off (the in-flight rule is tested)
    fence.write_text("[safety]\nfence_min_ned = [-3.0, -0.5, -3.0]\nfence_max_ned = [3.0, 0.5, 0.5]\nplan_check = false\n")
    m, p = sitl(tmp_path, 20, "--trajectory", "circle", "--duration", "20", "--config", str(fence))
    assert m["exit"].startswith("crashed: ") and "left the geofence at [" in m["exit"], (m["exit"], p.stderr[-3000:])
    assert p.returncode == 1 and m["code"] == 1
    ev = _events(tmp_path / "out")
    t_crash = next(t for t, k, _ in ev if k == "crashed")
    t_track = next(t for t, k, _ in ev if k == "track_start")
    assert t_crash > t_track and m["exit"].endswith(f"at t={t_crash:.2f} s")
    assert m["mission_end"].startswith("landed early: crashed: ")  # the failsafe landing itself went well
    landed_and_disarmed(m)
    truth = _truth(tmp_path)
    assert np.abs(truth["p_L_e"]).max() > 0.5  # it did leave the fence (the truth agrees)
    # the failsafe: the vehicle-only brake at once, then the load put down where it stopped
    # (before, a geofence land request kept flying the remaining ~17 s of the circle)
    assert (t_crash, "phase", "track -> brake") in ev
    t_lower = next(t for t, k, x in ev if k == "phase" and x == "brake -> lower_vehicle")
    assert t_lower - t_crash < 5.0, (t_crash, t_lower)
