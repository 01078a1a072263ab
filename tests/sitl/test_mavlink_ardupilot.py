"""pymavlink against the ArduPilot personality in GUIDED_NOGPS: SET_ATTITUDE_TARGET thrust
is a climb rate (0.5 = hold) unless GUID_OPTIONS bit 3 makes it thrust (0.5 is below this
vehicle's hover throttle, 0.652: it sinks); GUID_TIMEOUT without setpoints levels the
vehicle and holds its height. PARAM_SET / PARAM_VALUE use ArduPilot's C-cast integers."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.sitl._harness import Gcs, SimVehicle, wait_for

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(90)]
INDEX = 21


def _param_set(gcs: Gcs, name: str, value: float, ptype: int) -> float:
    n0 = gcs.counts.get("PARAM_VALUE", 0)
    gcs.send("param_set", gcs.target, 1, name.encode(), value, ptype)
    assert wait_for(lambda: gcs.counts.get("PARAM_VALUE", 0) > n0
                    and gcs.last["PARAM_VALUE"].param_id == name, 2.0)
    return gcs.last["PARAM_VALUE"].param_value


def _settled_drift(v: SimVehicle, settle_s: float, window_s: float) -> float:
    time.sleep(settle_s)
    a = v.altitude
    time.sleep(window_s)
    return v.altitude - a


def test_that_guided_nogps_thrust_is_climb_rate_or_thrust_and_times_out_to_level(tmp_path):
    v = SimVehicle("ardupilot", index=INDEX).start()
    gcs = Gcs(INDEX)
    try:
        hover = v.ap.hover_throttle
        assert 0.6 < hover < 0.7                         # so thrust 0.5 is below hover
        assert gcs.command(mav.MAV_CMD_DO_SET_MODE, 1, 20) == mav.MAV_RESULT_ACCEPTED
        assert wait_for(lambda: gcs.last["HEARTBEAT"].custom_mode == 20, 2.0)
        assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED

        # climb-rate semantics (GUID_OPTIONS = 0): 0.9 climbs at 0.8 * 2.5 m/s, 0.5 holds
        gcs.stream(25.0, 0.9)
        assert wait_for(lambda: v.altitude > 2.5, 4.0), v.altitude
        assert abs(-v.ap.v[2] - 2.0) < 0.3                # WPNAV_SPEED_UP 250 cm/s * 0.8
        gcs.stream(25.0, 0.5)
        assert abs(_settled_drift(v, 1.0, 2.0)) < 0.1
        assert abs(v.ap.demand.thrust_norm - hover) < 0.03  # the climb loop holds with hover

        # thrust-as-thrust: 0.5 is below hover -> it sinks
        assert _param_set(gcs, "GUID_OPTIONS", 8.0, mav.MAV_PARAM_TYPE_INT32) == 8.0
        alt = v.altitude
        time.sleep(0.5)
        assert v.altitude < alt - 0.3 and v.ap.demand.thrust_norm == 0.5
        gcs.stream(25.0, hover + 0.1)                     # thrust above hover: recovers
        assert wait_for(lambda: v.ap.v[2] < -0.3, 2.0)
        assert _param_set(gcs, "GUID_OPTIONS", 0.0, mav.MAV_PARAM_TYPE_INT32) == 0.0
        gcs.stream(25.0, 0.5)
        assert abs(_settled_drift(v, 1.0, 1.0)) < 0.1
        assert v.altitude > 1.0

        # GUID_TIMEOUT: a 5 deg roll attitude target, then silence: held for 3 s, then level
        roll = math.radians(5.0)
        q_roll = (math.cos(roll / 2), math.sin(roll / 2), 0.0, 0.0)
        gcs.stream(25.0, 0.5, type_mask=7, q=q_roll)     # 7: ignore body rates
        assert wait_for(lambda: abs(v.tilt_deg - 5.0) < 0.5, 2.0), v.tilt_deg
        gcs.stream(0.0, 0.0)
        t_last = v.ap.sp_last_t
        assert wait_for(lambda: v.ap.t > t_last + 2.8, 4.0)
        assert abs(v.tilt_deg - 5.0) < 0.5               # latest setpoint still held
        assert wait_for(lambda: v.ap.t > t_last + 3.6, 2.0)
        assert v.tilt_deg < 1.0                           # levelled
        assert v.ap.mode_name == "GUIDED_NOGPS" and v.ap.armed
        assert abs(_settled_drift(v, 0.5, 1.5)) < 0.1    # zero climb rate
        assert v.ap.counters.get("sp_att_ok", 0) > 100
    finally:
        gcs.close()
        v.stop()
