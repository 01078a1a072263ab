"""The flight director's exit rules (companion.runtime.exits) on synthetic states: a crash or a
divergence while the load is carried is the mission's exit however the failsafe landing goes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.runtime.exits import LOAD_ERR_BOUND_M, LOAD_ERR_HOLD_S
from companion.runtime.mission import MissionConfig, SafetyConfig, VehicleView
from tests.unit.runtime.test_mission import DT, OFF, ON, Run, hanging, state


def ref_now(r) -> np.ndarray:
    return r.d._load_plan.traj.sample(r.t).p_ned[0]


def at_ref(r, offset=(0.0, 0.0, 0.0), R=None):
    """The load hanging taut at its reference now (+ offset), the vehicle 0.5 m above it."""
    p_L = ref_now(r) + np.array(offset, float)
    s = state(r.t, p_L - np.array([0.0, 0.0, 0.5]), p_L)
    return s if R is None else dataclasses.replace(s, R_ned_frd=np.asarray(R, float))


def tilted(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


def land_fully(r):
    """Fly the landing to the end on states that follow it (as test_mission's full mission)."""
    r.until("lower", lambda t: hanging(t))
    r.until("release", lambda t: state(t, (0, 0, -0.45), (0, 0, 0.0)))
    r.until("descend", lambda t: state(t, (0.3, 0, -0.3), (0, 0, 0.0)))
    r.until("touchdown", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)))
    r.until("done", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)), limit=200.0)


def test_that_the_load_touching_the_ground_in_track_is_a_crash_even_after_a_safe_landing():
    r = Run(duration=20.0)
    r.to_track()
    for _ in range(50):
        r.step(at_ref(r))
    assert r.d.verdict is None
    t_hit = r.t
    r.step(state(r.t, (0, 0, -0.51), (0, 0, -0.01)))  # the load 1 cm above its resting height
    assert r.d.verdict == f"crashed: load touched the ground at t={t_hit:.2f} s"
    assert r.d.phase == "goto_land"  # the failsafe: land
    land_fully(r)
    assert r.actions[-1] == "disarm"
    assert r.d.exit == r.d.verdict  # not "completed", not "landed early"
    assert r.d.ended.startswith("landed early: crashed: load touched the ground")
    assert any(k == "mission_end" for _, k, _ in r.d.events)


def test_that_the_vehicle_touching_the_ground_in_track_is_a_crash():
    r = Run(duration=20.0)
    r.to_track()
    r.step(state(r.t, (0, 0, -0.06), (0.5, 0, -0.05)))  # vehicle 1 cm above its resting height
    assert r.d.verdict.startswith("crashed: vehicle touched the ground at t=")


def test_that_the_ground_under_the_load_at_take_off_and_landing_is_no_crash():
    r = Run()
    r.to_track()
    land_fully(r)
    assert r.d.verdict is None and r.d.exit == "completed"


def test_that_leaving_the_geofence_in_track_is_a_crash_and_lands():
    r = Run(duration=20.0)
    r.to_track()
    t_out = r.t
    dem = r.step(at_ref(r, (3.2, 0.0, 0.0)))  # fence_max_ned x = 3 m: 0.2 m out, inside the margin
    assert r.d.verdict.startswith("crashed: load left the geofence at [3.20, ")
    assert r.d.verdict.endswith(f"m NED at t={t_out:.2f} s")
    assert r.d.phase == "goto_land" and dem.mode == "slungload"
    assert "autoland" not in r.actions


def test_that_far_beyond_the_geofence_margin_the_autopilot_lands():
    r = Run(duration=20.0)
    r.to_track()
    dem = r.step(at_ref(r, (0.0, -3.7, 0.0)))  # y = -3.7 m: 0.7 m beyond the fence, margin 0.5 m
    assert r.d.verdict.startswith("crashed: load left the geofence at [")
    assert r.d.phase == "autoland" and dem.action == "autoland"


def test_that_a_second_breach_beyond_the_margin_hands_the_landing_to_the_autopilot():
    r = Run(duration=20.0)
    r.to_track()
    r.step(at_ref(r, (3.2, 0.0, 0.0)))
    first = r.d.verdict
    assert r.d.phase == "goto_land"
    r.step(at_ref(r, (3.7, 0.0, 0.0)))
    assert r.d.phase == "autoland" and r.d.verdict == first  # the first verdict stays


def test_that_a_tilt_beyond_max_tilt_is_a_crash_and_far_beyond_it_autolands():
    r = Run(duration=20.0)
    r.to_track()
    r.step(at_ref(r, R=tilted(44.0)))
    assert r.d.verdict is None
    r.step(at_ref(r, R=tilted(50.0)))
    assert r.d.verdict.startswith("crashed: tilt 50 deg > safety.max_tilt_deg 45 deg at t=")
    assert r.d.phase == "goto_land"
    r.step(at_ref(r, R=tilted(70.0)))  # > 1.5 x 45 deg
    assert r.d.phase == "autoland"


def test_that_the_load_error_above_the_bound_for_the_hold_time_is_a_divergence():
    r = Run(duration=30.0)
    r.to_track()
    off = (0.0, LOAD_ERR_BOUND_M + 0.05, 0.0)
    t0 = r.t
    while r.d.verdict is None:
        r.step(at_ref(r, off))
        assert r.t - t0 < LOAD_ERR_HOLD_S + 0.1
    t_div = r.t - DT
    assert t_div - t0 == pytest.approx(LOAD_ERR_HOLD_S, abs=DT + 1e-9)
    assert r.d.verdict == (f"diverged: load error {LOAD_ERR_BOUND_M + 0.05:.2f} m, above {LOAD_ERR_BOUND_M:g} m "
                           f"for {LOAD_ERR_HOLD_S:.1f} s at t={t_div:.2f} s")
    assert r.d.phase == "goto_land"


def test_that_a_load_error_that_comes_back_within_the_hold_time_is_no_divergence():
    r = Run(duration=30.0)
    r.to_track()
    off = (0.0, LOAD_ERR_BOUND_M + 0.05, 0.0)
    for _ in range(2):
        for _ in range(int(0.8 * LOAD_ERR_HOLD_S / DT)):
            r.step(at_ref(r, off))
        r.step(at_ref(r))  # one step back within the bound
    assert r.d.verdict is None and r.d.phase == "track"


def test_that_with_the_vehicle_link_lost_the_crash_is_recorded_but_nothing_commanded():
    r = Run(duration=20.0)
    r.to_track()
    lost = VehicleView(link_alive=False, armed=True, offboard=True, mode="offboard")
    r.step(at_ref(r, (3.2, 0.0, 0.0)), view=lost)
    assert r.d.verdict.startswith("crashed: load left the geofence")
    assert r.d.phase == "track" and not any(k == "land_request" for _, k, _ in r.d.events)
    r.step(at_ref(r), view=OFF)  # the vehicle's failsafe landed it
    assert r.d.exit == r.d.verdict


def test_that_a_land_request_mid_track_brakes_the_load_reference_then_goes_above_the_take_off_spot():
    """Before: the land request kept the track reference until the trajectory's end and lowered
    the load wherever that was (a geofence breach kept flying the trajectory)."""
    r = Run(kind="circle", duration=20.0)
    r.to_track()
    for _ in range(300):
        r.step(at_ref(r))
    before = r.d._load_plan.traj.sample(r.t)
    r.d.request_land(r.t, "interrupted")
    assert r.d.phase == "goto_land" and r.d.track_t1 == pytest.approx(r.t)
    after = r.d._load_plan.traj.sample(r.t)
    np.testing.assert_allclose(after.p_ned[:2], before.p_ned[:2], atol=1e-12)  # position, velocity
    assert np.linalg.norm(before.p_ned[1]) > 1.0  # it was moving (1.3 m/s on the circle)
    t_stop = r.d._load_plan.t_end
    assert t_stop - r.t == pytest.approx(1.5 * np.linalg.norm(before.p_ned[1]))
    while r.t < t_stop + 3 * DT:
        dem = r.step(at_ref(r))
    assert r.d.phase == "goto_land"
    above = dem.ref_load.sample(1e6).p_ned[0]
    np.testing.assert_allclose(above, (r.d.p_L0[0], r.d.p_L0[1], r.d.ground_L_z - MissionConfig().takeoff_lift_m))
    assert SafetyConfig().fence_margin_m == 0.5  # the margin the tests above rely on
    assert ON.link_alive
