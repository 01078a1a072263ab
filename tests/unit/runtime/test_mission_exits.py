"""The flight director's exit rules (companion.runtime.exits) on synthetic states: a crash or a
divergence while the load is carried is the mission's exit however the failsafe landing goes."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from companion.runtime.exits import LOAD_ERR_BOUND_M, LOAD_ERR_HOLD_S, ExitRules
from companion.runtime.mission import SafetyConfig, VehicleView
from companion.runtime.mission_types import Phase
from tests.unit.runtime.test_mission import DT, MODEL, OFF, ON, Run, hanging, state


def ref_now(r) -> np.ndarray:
    return r.d.load_plan.traj.sample(r.t).p_ned_derivs[0]


def at_ref(r, offset=(0.0, 0.0, 0.0), R=None):
    """The load hanging taut at its reference now (+ offset), the vehicle 0.5 m above it."""
    p_L = ref_now(r) + np.array(offset, float)
    s = state(r.t, p_L - np.array([0.0, 0.0, 0.5]), p_L)
    return s if R is None else dataclasses.replace(s, R_ned_frd=np.asarray(R, float))


def tilted(deg: float) -> np.ndarray:
    a = math.radians(deg)
    return np.array([[math.cos(a), 0.0, math.sin(a)], [0.0, 1.0, 0.0], [-math.sin(a), 0.0, math.cos(a)]])


def land_fully(r):
    """Fly the normal landing to the end on states that follow it (as test_mission's full mission)."""
    r.until("lower", lambda t: hanging(t))
    r.until("release", lambda t: state(t, (0, 0, -0.45), (0, 0, 0.0)))
    r.until("descend", lambda t: state(t, (0.3, 0, -0.3), (0, 0, 0.0)))
    r.until("touchdown", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)))
    r.until("done", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)), limit=200.0)


def brake_and_land(r):
    """Fly the vehicle-only failsafe landing (brake, lower the load, side-step, descend)."""
    r.until("lower_vehicle", lambda t: hanging(t), limit=200.0)
    r.until("sidestep", lambda t: state(t, (0, 0, -0.45), (0, 0, 0.0)), limit=200.0)
    r.until("descend", lambda t: state(t, (0.3, 0, -0.3), (0, 0, 0.0)), limit=200.0)
    r.until("touchdown", lambda t: state(t, (0.3, 0, -0.05), (0, 0, 0.0)), limit=200.0)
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
    assert r.d.phase == "brake"  # the failsafe: the vehicle-only brake and landing
    brake_and_land(r)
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
    now = at_ref(r, (3.2, 0.0, 0.0))  # fence_max_ned x = 3 m: 0.2 m out, inside the margin
    dem = r.step(now)
    assert r.d.verdict.startswith("crashed: load left the geofence at [3.20, ")
    assert r.d.verdict.endswith(f"m NED at t={t_out:.2f} s")
    # vehicle-only brake from where the vehicle is (the landing path after a mocap outage)
    assert r.d.phase == "brake" and dem.mode == "vehicle" and dem.seed == "vehicle"
    np.testing.assert_allclose(dem.ref_vehicle.sample(t_out).p_ned_derivs[0], now.p_Q_ned)
    assert dem.mass_ff == pytest.approx(MODEL.m_T)
    assert "autoland" not in r.actions
    brake_and_land(r)
    assert r.d.exit == r.d.verdict and r.actions[-1] == "disarm"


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
    assert r.d.phase == "brake"
    r.step(at_ref(r, (3.7, 0.0, 0.0)))
    assert r.d.phase == "autoland" and r.d.verdict == first  # the first verdict stays


def test_that_a_tilt_beyond_max_tilt_is_a_crash_and_far_beyond_it_autolands():
    r = Run(duration=20.0)
    r.to_track()
    r.step(at_ref(r, R=tilted(44.0)))
    assert r.d.verdict is None
    r.step(at_ref(r, R=tilted(50.0)))
    assert r.d.verdict.startswith("crashed: tilt 50 deg > safety.max_tilt_deg 45 deg at t=")
    assert r.d.phase == "brake"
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
    assert r.d.phase == "brake"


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
    assert r.d.failsafe_verdict.startswith("crashed: load left the geofence") and r.d.verdict is None
    assert r.d.phase == "track" and not any(k == "land_request" for _, k, _ in r.d.events)
    r.step(at_ref(r, (3.3, 0.0, 0.0)), view=lost)  # only the first breach is kept
    assert "[3.20, " in r.d.failsafe_verdict
    r.step(at_ref(r), view=OFF)  # the vehicle's failsafe landed it
    assert r.d.exit == f"vehicle_failsafe: vehicle landed and disarmed; while the vehicle's failsafe flew it: " \
                       f"{r.d.failsafe_verdict}"
    assert r.d.exit != "completed" and r.d.ended == "vehicle_failsafe: vehicle landed and disarmed"


def test_that_a_breach_during_a_link_blip_is_the_exit_when_the_vehicle_stayed_in_offboard():
    r = Run(duration=20.0)
    r.to_track()
    lost = VehicleView(link_alive=False, armed=True, offboard=True, mode="offboard")
    r.step(at_ref(r, (3.2, 0.0, 0.0)), view=lost)
    for _ in range(20):
        r.step(at_ref(r))  # the link back, still in offboard, the load back in the fence
    assert r.d.verdict is None and r.d.phase == "track"
    r.d.finish(r.t, "completed")  # however the mission ends, it is not "completed"
    assert r.d.exit == r.d.failsafe_verdict and r.d.exit.startswith("crashed: load left the geofence")


def test_that_a_breach_during_take_off_lands_vehicle_only_from_where_it_is():
    from tests.unit.runtime.test_mission import ground

    r = Run(duration=20.0)
    r.until("arming", ground, OFF)
    r.until("takeoff", ground, OFF)
    r.step(state(r.t, (0, 3.3, -0.6), (0, 3.3, -0.1)))  # drifted out of the fence while climbing
    assert r.d.verdict.startswith("crashed: load left the geofence") and r.d.phase == "descend"  # via descend_direct
    assert SafetyConfig().fence_margin_m == 0.5 and ON.link_alive  # what the tests above rely on


def test_that_the_exit_rules_judge_ground_contact_only_while_the_load_is_carried():
    """ExitRules on its own: what it reads (estimate, phase, reference, resting heights), what it
    returns (verdict, severe)."""
    rules = ExitRules(SafetyConfig())
    down = state(1.0, (0, 0, -0.51), (0, 0, -0.01))  # the load 1 cm above its resting height
    assert rules.breach(1.0, down, Phase.HANDOVER, None, 0.0, -0.05) == (None, False)  # from the take-off
    rules.entered(Phase.GOTO_START)
    rules.entered(Phase.MOCAP_LOST)  # an outage keeps the load carried
    assert rules.breach(1.0, down, Phase.TRACK, None, 0.0, -0.05) == ("crashed: load touched the ground at t=1.00 s",
                                                                      False)
    rules.entered(Phase.LOWER)
    assert rules.breach(1.0, down, Phase.LOWER, None, 0.0, -0.05) == (None, False)
