"""Telemetry streams of the emulated autopilot without sockets: rates and their changes,
message contents against the true state, the flat-earth global position, battery sag."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot.telemetry import Telemetry
from tests.sitl._harness import SimVehicle


def _run(v: SimVehicle, tel: Telemetry, seconds: float) -> dict[str, int]:
    sent: dict[str, int] = {}

    def send(msg):
        sent[msg.get_type()] = sent.get(msg.get_type(), 0) + 1
        msg.pack(mav.MAVLink(None, 1, 1))             # every message must encode

    for _ in range(int(round(seconds / 1e-3))):
        v.step()
        tel.due(v.t, v.plant, send)
    return sent


def test_that_streams_run_at_their_rates_and_can_be_changed_and_disabled():
    v = SimVehicle("px4", network=False, airborne=True)
    tel = Telemetry(mav, v.ap, {"GLOBAL_POSITION_INT": 0.0})
    sent = _run(v, tel, 1.999)
    assert sent["ATTITUDE"] == 100 and sent["ATTITUDE_QUATERNION"] == 100
    assert sent["LOCAL_POSITION_NED"] == 60 and sent["HEARTBEAT"] == 2
    assert sent["SYS_STATUS"] == 4 and sent["BATTERY_STATUS"] == 4 and sent["HOME_POSITION"] == 1
    assert "GLOBAL_POSITION_INT" not in sent
    assert tel.set_interval(mav.MAVLINK_MSG_ID_ATTITUDE, 200_000)            # 5 Hz
    assert tel.set_interval(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, 0.0)     # default: 0 Hz
    assert tel.set_interval(mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, -1)       # off
    assert not tel.set_interval(9999, 1000)
    sent = _run(v, tel, 2.0)
    assert sent["ATTITUDE"] == 10 and "LOCAL_POSITION_NED" not in sent
    with pytest.raises(ValueError, match="unknown streams"):
        Telemetry(mav, v.ap, {"VFR_HUD": 4.0})
    with pytest.raises(ValueError, match=r"rates\['ATTITUDE'\]"):
        Telemetry(mav, v.ap, {"ATTITUDE": -1.0})


def test_that_a_requested_interval_is_capped_at_250_hz_per_stream():
    """SET_MESSAGE_INTERVAL of 1 µs for every stream was 1 kHz each (9,000 datagrams/s of
    telemetry to anyone who asked); the cap is MAX_STREAM_HZ, the config's rates likewise."""
    v = SimVehicle("px4", network=False, airborne=True)
    tel = Telemetry(mav, v.ap, None)
    for name in tel.ids:
        assert tel.set_interval(tel.ids[name], 1)
    sent = _run(v, tel, 1.0)
    assert max(sent.values()) <= 251 and min(sent.values()) >= 249, sent
    assert sum(sent.values()) <= 9 * 251
    with pytest.raises(ValueError, match=r"rates\['ATTITUDE'\]: expected a rate in \[0, 250\] Hz"):
        Telemetry(mav, v.ap, {"ATTITUDE": 1000.0})


def test_that_contents_follow_the_true_state_and_the_flat_earth_origin():
    v = SimVehicle("ardupilot", network=False, airborne=True, start_alt=2.0)
    tel = Telemetry(mav, v.ap, None)
    v.step_for(0.05)
    lat0, lon0, _ = v.ap.origin_lla
    lat, lon, alt = tel.lla_of((111.0, -50.0, -2.0))
    assert (lat * 1e-7 - lat0) * math.pi / 180.0 * 6378137.0 == pytest.approx(111.0, abs=0.01)
    east = (lon * 1e-7 - lon0) * math.pi / 180.0 * 6378137.0 * math.cos(math.radians(lat0))
    assert east == pytest.approx(-50.0, abs=0.01) and alt == 2000
    gp = tel.build(mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, v.t, v.plant)
    assert gp.relative_alt == 0 and gp.alt == 2000                      # home = start here
    lp = tel.build(mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED, v.t, v.plant)
    assert lp.z == pytest.approx(-2.0, abs=1e-6)
    ext = tel.build(mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, v.t, v.plant)
    assert ext.landed_state == mav.MAV_LANDED_STATE_IN_AIR
    hb = tel.build(mav.MAVLINK_MSG_ID_HEARTBEAT, v.t, v.plant)
    assert (hb.autopilot, hb.custom_mode) == (mav.MAV_AUTOPILOT_ARDUPILOTMEGA, 5)   # LOITER
    assert tel.build(mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION, v.t, v.plant).flight_sw_version >> 24 == 4
    assert tel.build(12345, v.t, v.plant) is None


def test_that_the_battery_sags_under_load_and_drains():
    v = SimVehicle("px4", network=False, airborne=True)
    tel = Telemetry(mav, v.ap, None)
    v.step_for(1.0)
    flying = tel.build(mav.MAVLINK_MSG_ID_BATTERY_STATUS, v.t, v.plant)
    rest_mv = v.ap.battery.resting_voltage_v / 2 * 1000
    i_a = flying.current_battery / 100.0
    assert i_a == pytest.approx(0.3 + 1.8 * v.pp.m_T * v.pp.g, rel=0.02)
    assert flying.voltages[0] == pytest.approx(rest_mv - 0.015 * i_a * 1000, abs=2)
    assert flying.current_consumed == pytest.approx(i_a / 3.6, abs=1)        # mAh in 1 s
    assert flying.charge_state == mav.MAV_BATTERY_CHARGE_STATE_OK
    sys = tel.build(mav.MAVLINK_MSG_ID_SYS_STATUS, v.t, v.plant)
    assert sys.voltage_battery == pytest.approx(2 * flying.voltages[0], abs=2)
