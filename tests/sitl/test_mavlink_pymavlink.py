"""pymavlink against the PX4 personality over UDP: OFFBOARD is refused without a setpoint
stream and accepted after > 1 s of one; thrust above hover climbs; losing the stream holds
(COM_FAIL_ACT_T), then lands and disarms. Real sockets, real time, no mocks."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.sitl._harness import Gcs, SimVehicle, wait_for

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(90)]
INDEX = 20
OFFBOARD = (mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 6, 0)
LOITER_CUSTOM = (4 << 16) | (3 << 24)
LAND_CUSTOM = (4 << 16) | (6 << 24)


@pytest.fixture
def px4():
    v = SimVehicle("px4", index=INDEX, params={"COM_FAIL_ACT_T": 3.0}).start()
    gcs = Gcs(INDEX)
    yield v, gcs
    gcs.close()
    v.stop()


def test_that_offboard_needs_a_stream_climbs_and_its_loss_holds_lands_and_disarms(px4):
    v, gcs = px4
    hover = v.ap.hover_throttle
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.wait_text("Switching to Offboard is currently not available", 2.0)
    assert v.ap.mode_name == "AUTO.LOITER"

    gcs.stream(20.0, 0.0)                           # a 20 Hz stream, 0.5 s: still too short
    time.sleep(0.5)
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    time.sleep(0.8)                                 # > 1 s of stream now
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mav.MAV_RESULT_ACCEPTED
    assert wait_for(lambda: gcs.last["HEARTBEAT"].custom_mode == 6 << 16, 2.0)
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    assert wait_for(lambda: gcs.last["HEARTBEAT"].base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED, 2.0)
    assert v.altitude == 0.0 and v.resting             # thrust 0: still on the ground

    gcs.stream(20.0, hover + 0.04)                     # rates 0, thrust above hover: climb
    assert wait_for(lambda: v.altitude > 0.5, 5.0), v.altitude
    assert wait_for(lambda: -gcs.last["LOCAL_POSITION_NED"].z > 0.5, 1.0)
    assert wait_for(lambda: gcs.last["GLOBAL_POSITION_INT"].relative_alt > 500, 1.0)
    gcs.stream(20.0, hover)
    time.sleep(0.4)
    gcs.stream(0.0, 0.0)                               # the companion dies
    last_sp = v.ap.sp_last_t
    assert gcs.wait_text("Failsafe activated, entering Hold for 3 seconds", 3.0)
    fs = next(e for e in v.ap.events if e.kind == "failsafe")
    assert 1.0 <= fs.t - last_sp <= 1.06               # COM_OF_LOSS_T = 1 s (10 ms tick)
    assert v.ap.failsafe == "offboard_loss"
    assert wait_for(lambda: v.ap.t >= fs.t + 1.0, 2.0)  # braked by now: it holds
    alt_hold = v.altitude
    assert wait_for(lambda: v.ap.t >= fs.t + 2.5, 2.0)
    assert v.ap.mode_name == "AUTO.LOITER" and abs(v.altitude - alt_hold) < 0.15
    assert alt_hold > 0.5
    assert gcs.last["HEARTBEAT"].custom_mode == LOITER_CUSTOM      # sent within the hold
    assert gcs.last["HEARTBEAT"].system_status == mav.MAV_STATE_CRITICAL

    assert wait_for(lambda: v.ap.mode_name == "AUTO.LAND", 2.0)
    land = [e for e in v.ap.events if e.kind == "failsafe"][-1]
    assert land.detail == "offboard loss: Land" and 2.99 <= land.t - fs.t <= 3.02
    assert gcs.wait_text("Failsafe activated", 1.0)
    assert wait_for(lambda: gcs.last["HEARTBEAT"].custom_mode == LAND_CUSTOM, 2.0)
    time.sleep(0.5)
    assert v.altitude > 0.2                            # still descending, at MPC_LAND_SPEED
    assert gcs.last["LOCAL_POSITION_NED"].vz == pytest.approx(0.7, abs=0.1)
    assert wait_for(lambda: not v.ap.armed, 20.0)
    assert gcs.wait_text("Disarmed by landing", 2.0)
    assert v.altitude == 0.0 and v.ap.landed
    assert wait_for(lambda: not gcs.last["HEARTBEAT"].base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED, 2.0)
    assert gcs.last["EXTENDED_SYS_STATE"].landed_state == mav.MAV_LANDED_STATE_ON_GROUND
    assert v.ep.counters.get("rx_bad_crc", 0) == 0 and v.alive


def test_that_disarm_in_the_air_is_refused_and_force_disarm_drops_the_vehicle(px4):
    v, gcs = px4
    gcs.stream(25.0, 0.0)
    time.sleep(1.2)
    assert gcs.command(mav.MAV_CMD_DO_SET_MODE, *OFFBOARD) == mav.MAV_RESULT_ACCEPTED
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    gcs.stream(25.0, v.ap.hover_throttle + 0.06)
    assert wait_for(lambda: v.altitude > 1.2, 6.0)
    gcs.stream(25.0, v.ap.hover_throttle)
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0) == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert gcs.wait_text("Disarming denied: not landed", 2.0)
    assert v.ap.armed
    alt = v.altitude
    assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196) == mav.MAV_RESULT_ACCEPTED
    assert not v.ap.armed and not v.ap.demand.motors_on
    assert wait_for(lambda: v.touchdowns >= 1, 3.0)    # motors stopped: it fell
    assert v.impact_speed == pytest.approx((2.0 * 9.81 * alt) ** 0.5, rel=0.15)  # free fall
