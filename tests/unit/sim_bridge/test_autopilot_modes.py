"""Emulated autopilot modes: custom_mode encodings, DO_SET_MODE / SET_MODE rules and acks of
both personalities, OFFBOARD's setpoint-stream requirement, HEARTBEAT base_mode flags."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.autopilot.ardupilot import MODES as AP_MODES
from sim_bridge.autopilot.px4 import MODES as PX4_MODES
from sim_bridge.plant import PlantParams
from tests.sitl._harness import SimVehicle

ACC, TMP, FAIL, DEN = (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_TEMPORARILY_REJECTED,
                       mav.MAV_RESULT_FAILED, mav.MAV_RESULT_DENIED)
CUSTOM = mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def _set_mode(ap, t, main, sub=0, base=CUSTOM):
    return ap.command(t, mav.MAV_CMD_DO_SET_MODE, (base, main, sub, 0, 0, 0, 0))


@pytest.mark.parametrize(("name", "custom"), [
    ("OFFBOARD", 6 << 16), ("POSCTL", 3 << 16), ("ALTCTL", 2 << 16),
    ("AUTO.LAND", (4 << 16) | (6 << 24)), ("AUTO.LOITER", (4 << 16) | (3 << 24)),
    ("AUTO.TAKEOFF", (4 << 16) | (2 << 24)), ("MANUAL", 1 << 16)])
def test_that_px4_custom_modes_are_encoded_main_in_bits_16_23_and_sub_in_24_31(name, custom):
    assert PX4_MODES[name].custom_mode == custom


@pytest.mark.parametrize(("name", "number"), [
    ("STABILIZE", 0), ("ALT_HOLD", 2), ("GUIDED", 4), ("LOITER", 5), ("LAND", 9),
    ("GUIDED_NOGPS", 20)])
def test_that_ardupilot_custom_mode_is_the_copter_mode_number(name, number):
    assert AP_MODES[name].custom_mode == number


def test_that_px4_offboard_is_refused_until_setpoints_stream_at_2hz_for_more_than_a_second():
    v = SimVehicle("px4", network=False)
    ap = v.ap
    v.step_for(0.1)
    assert _set_mode(ap, v.t, 6) == TMP
    assert ap.pop_statustexts() == [(mav.MAV_SEVERITY_CRITICAL,
                                     "Switching to Offboard is currently not available")]
    for _ in range(3):                              # 1 Hz: gaps too long, never a stream
        ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0, 0, 0), 0.2)
        v.step_for(1.0)
    assert _set_mode(ap, v.t, 6) == TMP
    for _ in range(4):                              # 2.5 Hz for 1.2 s: > 1 s, accepted
        ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0, 0, 0), 0.2)
        v.step_for(0.4)
    ap.attitude_target(v.t, 128, (1, 0, 0, 0), (0, 0, 0), 0.2)
    assert _set_mode(ap, v.t, 6) == ACC
    assert ap.mode_name == "OFFBOARD" and ap.custom_mode == 6 << 16
    assert ap.user_mode.name == "OFFBOARD"


def test_that_px4_refuses_modes_that_cannot_run_here_and_denies_unknown_ones():
    ap = EmulatedAutopilot("px4", PlantParams())
    for main, sub, display in ((1, 0, "Manual"), (7, 0, "Stabilized"), (5, 0, "Acro"),
                               (4, 4, "Mission"), (4, 5, "Return")):
        assert _set_mode(ap, 0.0, main, sub) == TMP
        assert ap.pop_statustexts()[-1][1] == f"Switching to {display} is currently not available"
    assert _set_mode(ap, 0.0, 4, 77) == TMP                       # unknown auto sub mode
    assert ap.pop_statustexts() == [(mav.MAV_SEVERITY_CRITICAL, "Unsupported auto mode")]
    assert _set_mode(ap, 0.0, 42) == DEN
    assert ap.mode_name == "AUTO.LOITER"
    for main, sub, name in ((3, 0, "POSCTL"), (2, 0, "ALTCTL"), (4, 6, "AUTO.LAND"),
                            (4, 3, "AUTO.LOITER")):
        assert _set_mode(ap, 0.0, main, sub) == ACC and ap.mode_name == name


def test_that_px4_base_mode_without_custom_flag_selects_like_px4():
    ap = EmulatedAutopilot("px4", PlantParams())
    guided_manual = mav.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED | mav.MAV_MODE_FLAG_GUIDED_ENABLED
    assert ap.command(0.0, 176, (guided_manual, 0, 0, 0, 0, 0, 0)) == ACC
    assert ap.mode_name == "POSCTL"
    assert ap.command(0.0, 176, (mav.MAV_MODE_FLAG_AUTO_ENABLED, 0, 0, 0, 0, 0, 0)) == TMP


def test_that_set_mode_messages_are_acked_as_each_autopilot_does():
    px4 = EmulatedAutopilot("px4", PlantParams())
    assert px4.set_mode_message(0.0, CUSTOM, 3 << 16) == (176, ACC)
    assert px4.mode_name == "POSCTL"
    ap = EmulatedAutopilot("ardupilot", PlantParams())
    assert ap.set_mode_message(0.0, CUSTOM, 20) == (11, ACC)
    assert ap.mode_name == "GUIDED_NOGPS"
    assert ap.set_mode_message(0.0, 0, 5) == (11, DEN)            # no custom flag


def test_that_ardupilot_refuses_unknown_and_not_emulated_modes_with_failed():
    ap = EmulatedAutopilot("ardupilot", PlantParams())
    assert _set_mode(ap, 0.0, 99) == FAIL
    assert ap.pop_statustexts() == [(mav.MAV_SEVERITY_WARNING, "No such mode 99")]
    assert _set_mode(ap, 0.0, 6) == FAIL
    assert ap.pop_statustexts() == [(mav.MAV_SEVERITY_WARNING,
                                     "Mode change to RTL failed: not emulated")]
    assert ap.mode_name == "STABILIZE"
    for number, name in ((20, "GUIDED_NOGPS"), (9, "LAND"), (5, "LOITER"), (2, "ALT_HOLD"),
                         (4, "GUIDED"), (0, "STABILIZE")):
        assert _set_mode(ap, 0.0, number) == ACC and ap.mode_name == name


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_that_heartbeat_flags_follow_arming_and_mode(personality):
    v = SimVehicle(personality, network=False)
    ap = v.ap
    v.step_for(0.05)
    assert ap.base_mode & CUSTOM and not ap.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert ap.system_status == mav.MAV_STATE_STANDBY
    assert ap.landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    if personality == "ardupilot":
        assert _set_mode(ap, v.t, 4) == ACC                        # GUIDED: guided flag
        assert ap.base_mode & mav.MAV_MODE_FLAG_GUIDED_ENABLED
    assert ap.command(v.t, 400, (1, 0, 0, 0, 0, 0, 0)) == ACC
    assert ap.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
    assert ap.system_status == mav.MAV_STATE_ACTIVE
