"""Failsafes of the emulated autopilot: PX4 offboard loss by COM_OBL_RC_ACT (hold delay
COM_FAIL_ACT_T, land, hold, terminate, disarm) and return to OFFBOARD when the stream comes
back; ArduPilot GUID_TIMEOUT levels the vehicle and holds its height."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.sitl._harness import SimVehicle

CRIT = mav.MAV_SEVERITY_CRITICAL


def _offboard_flight(params: dict | None = None) -> SimVehicle:
    """PX4 hovering in OFFBOARD at ~1.5 m on a 20 Hz rate setpoint stream; returns at the
    last setpoint (the stream stops there)."""
    v = SimVehicle("px4", network=False, airborne=True, params=params)
    ap = v.ap
    for _ in range(25):
        ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0.0, 0.0, 0.0), ap.hover_throttle)
        v.step_for(0.05)
    assert ap.command(v.t, 176, (1, 6, 0, 0, 0, 0, 0)) == mav.MAV_RESULT_ACCEPTED
    for _ in range(10):
        ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0.0, 0.0, 0.0), ap.hover_throttle)
        v.step_for(0.05)
    ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0.0, 0.0, 0.0), ap.hover_throttle)
    ap.pop_statustexts()
    return v


def _failsafe_events(ap):
    return [(e.t, e.detail) for e in ap.events if e.kind == "failsafe"]


def test_that_offboard_loss_holds_for_com_fail_act_t_then_lands_and_disarms():
    v = _offboard_flight({"COM_FAIL_ACT_T": 2.0})
    ap, t_last = v.ap, v.ap.sp_last_t
    assert v.run_until(lambda s: s.ap.failsafe, 1.2)
    (t_fs, what), = _failsafe_events(ap)
    assert t_fs - t_last == pytest.approx(1.0, abs=0.011)        # COM_OF_LOSS_T, 10 ms tick
    assert what == "offboard loss: Hold for 2 s, then Land"
    assert ap.mode_name == "AUTO.LOITER" and ap.user_mode.name == "OFFBOARD"
    assert ap.pop_statustexts() == [(CRIT, "Failsafe activated, entering Hold for 2 seconds")]
    alt = v.altitude
    v.step_for(1.9)
    assert ap.mode_name == "AUTO.LOITER" and abs(v.altitude - alt) < 0.05      # holding
    v.step_for(0.15)
    assert ap.mode_name == "AUTO.LAND"
    assert _failsafe_events(ap)[-1][0] - t_fs == pytest.approx(2.0, abs=0.011)
    assert ap.pop_statustexts() == [(CRIT, "Failsafe activated")]
    assert v.run_until(lambda s: not s.ap.armed, 8.0)
    assert v.altitude == 0.0 and ap.events[-1].detail == "Disarmed by landing"


@pytest.mark.parametrize(("action", "mode", "armed"), [
    (4, "AUTO.LAND", True), (5, "AUTO.LOITER", True), (3, "AUTO.LAND", True),
    (7, "OFFBOARD", False), (6, "OFFBOARD", False)])
def test_that_com_obl_rc_act_selects_the_offboard_loss_action(action, mode, armed):
    v = _offboard_flight({"COM_OBL_RC_ACT": action})
    assert v.run_until(lambda s: s.ap.failsafe or not s.ap.armed, 1.2)
    v.step_for(3.0)
    assert v.ap.mode_name == mode and v.ap.armed == armed
    assert v.ap.terminated == (action == 6)
    if not armed:
        assert v.touchdowns == 1                                  # motors off: it fell


def test_that_the_vehicle_returns_to_offboard_when_the_stream_comes_back():
    v = _offboard_flight({"COM_FAIL_ACT_T": 5.0})
    ap = v.ap
    assert v.run_until(lambda s: s.ap.failsafe, 1.2) and ap.mode_name == "AUTO.LOITER"
    for i in range(25):                                            # 1.25 s of setpoints again
        ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0.0, 0.0, 0.0), ap.hover_throttle)
        v.step_for(0.05)
        if i == 15:
            assert ap.mode_name == "AUTO.LOITER"                   # not before 1 s of stream
    v.step_for(0.02)
    assert ap.mode_name == "OFFBOARD" and ap.failsafe == ""
    assert _failsafe_events(ap)[-1][1] == "offboard signal regained: back to OFFBOARD"


def test_that_a_user_mode_change_ends_the_offboard_failsafe():
    v = _offboard_flight()
    assert v.run_until(lambda s: s.ap.failsafe, 1.2)
    assert v.ap.command(v.t, 176, (1, 3, 0, 0, 0, 0, 0)) == mav.MAV_RESULT_ACCEPTED
    v.step_for(7.0)
    assert v.ap.mode_name == "POSCTL" and v.ap.failsafe == "" and v.ap.armed


def test_that_ardupilot_guid_timeout_levels_and_holds_height():
    v = SimVehicle("ardupilot", network=False, airborne=True, start_alt=2.0)
    ap = v.ap
    assert ap.command(v.t, 176, (1, 20, 0, 0, 0, 0, 0)) == mav.MAV_RESULT_ACCEPTED
    roll = math.radians(8.0)
    q = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
    for _ in range(20):                                   # 8 deg roll, climb rate 0
        ap.attitude_target(v.t, 7, q, (0, 0, 0), 0.5)
        v.step_for(0.05)
    assert v.tilt_deg == pytest.approx(8.0, abs=0.3)
    t_last = ap.sp_last_t
    v.step_for(2.9)
    assert v.tilt_deg == pytest.approx(8.0, abs=0.3)      # latest setpoint held
    alt = v.altitude
    v.step_for(0.6)                                       # GUID_TIMEOUT 3 s passed
    assert v.ap.t - t_last > 3.0 and v.tilt_deg < 0.5
    v.step_for(1.0)
    assert abs(v.altitude - alt) < 0.1 and abs(ap.v[2]) < 0.05
    assert ap.mode_name == "GUIDED_NOGPS" and ap.failsafe == "" and ap.pop_statustexts() == []


def test_that_a_loss_timeout_shorter_than_the_stream_gap_fails_over_once_without_flapping():
    """COM_OF_LOSS_T 0.3 s < the 0.55 s the stream rule tolerates: the stream still looks
    alive when the failsafe starts, but only setpoints newer than the loss bring OFFBOARD
    back (it used to flip between AUTO.LAND and OFFBOARD every tick until 0.55 s)."""
    v = _offboard_flight({"COM_OF_LOSS_T": 0.3, "COM_OBL_RC_ACT": 4})
    ap, t_last = v.ap, v.ap.sp_last_t
    v.step_for(1.0)
    modes = [e.detail for e in ap.events if e.kind == "mode" and e.t > t_last]
    assert modes == ["OFFBOARD -> AUTO.LAND (failsafe)"]
    assert _failsafe_events(ap)[0][0] - t_last == pytest.approx(0.3, abs=0.011)
    for _ in range(25):                                           # the stream comes back
        ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0.0, 0.0, 0.0), ap.hover_throttle)
        v.step_for(0.05)
    assert ap.mode_name == "OFFBOARD"
