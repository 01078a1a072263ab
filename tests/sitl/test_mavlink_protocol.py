"""MAVLink conformance of the endpoint over UDP: heartbeat encoding, stream rates and
SET_MESSAGE_INTERVAL / REQUEST_DATA_STREAM, AUTOPILOT_VERSION, the parameter protocol
(PX4 bytewise vs ArduPilot C-cast integers), COMMAND_INT and SET_MODE acks, answering a
client that talks first, telemetry contents against the true state."""

from __future__ import annotations

import math
import struct
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mav

from tests.sitl._harness import Gcs, SimVehicle, wait_for

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]


def _rate(gcs: Gcs, typ: str, window_s: float) -> float:
    n0 = gcs.counts.get(typ, 0)
    time.sleep(window_s)
    return (gcs.counts.get(typ, 0) - n0) / window_s


def _int_bytewise(x: float) -> int:
    return struct.unpack("<i", struct.pack("<f", x))[0]


def _param_read(gcs: Gcs, name: str):
    n0 = gcs.counts.get("PARAM_VALUE", 0)
    gcs.send("param_request_read", gcs.target, 1, name.encode(), -1)
    assert wait_for(lambda: gcs.counts.get("PARAM_VALUE", 0) > n0
                    and gcs.last["PARAM_VALUE"].param_id == name, 2.0), name
    return gcs.last["PARAM_VALUE"]


def test_that_px4_streams_encodes_and_answers_like_px4():
    v = SimVehicle("px4", index=27, airborne=True).start()
    gcs = Gcs(27)
    try:
        hb = gcs.last["HEARTBEAT"]
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (28, 1)
        assert (hb.type, hb.autopilot) == (mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4)
        assert hb.custom_mode == (4 << 16) | (3 << 24)             # AUTO.LOITER
        assert hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED       # airborne start: armed
        assert hb.system_status == mav.MAV_STATE_ACTIVE
        n0 = dict(gcs.counts)
        time.sleep(2.0)
        rates = {k: (gcs.counts.get(k, 0) - n0.get(k, 0)) / 2.0 for k in
                 ("ATTITUDE", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED",
                  "GLOBAL_POSITION_INT", "SYS_STATUS", "BATTERY_STATUS", "EXTENDED_SYS_STATE")}
        for typ, hz in {"ATTITUDE": 50, "ATTITUDE_QUATERNION": 50, "LOCAL_POSITION_NED": 30,
                        "GLOBAL_POSITION_INT": 10}.items():
            assert rates[typ] == pytest.approx(hz, rel=0.15), (typ, rates)
        for typ in ("SYS_STATUS", "BATTERY_STATUS", "EXTENDED_SYS_STATE"):
            assert 1.0 <= rates[typ] <= 3.0, (typ, rates)

        # contents against the true state (hovering 1.5 m up, level)
        lp, gp, att = gcs.last["LOCAL_POSITION_NED"], gcs.last["GLOBAL_POSITION_INT"], gcs.last["ATTITUDE"]
        assert lp.z == pytest.approx(v.plant.pose()[0][2], abs=0.02)
        assert abs(att.roll) < 0.01 and abs(att.pitch) < 0.01
        assert gp.lat == pytest.approx(473977420, abs=20) and gp.relative_alt == pytest.approx(0, abs=20)
        bat = gcs.last["BATTERY_STATUS"]
        assert bat.current_battery == pytest.approx(100 * (0.3 + 1.8 * 0.26 * 9.81), rel=0.05)
        assert bat.voltages[0] < 4200 and bat.voltages[2] == 65535     # 2S, sagging under load
        assert gcs.last["EXTENDED_SYS_STATE"].landed_state == mav.MAV_LANDED_STATE_IN_AIR

        # SET_MESSAGE_INTERVAL: ATTITUDE to 10 Hz; an unknown stream is UNSUPPORTED
        assert gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30, 100000) == mav.MAV_RESULT_ACCEPTED
        time.sleep(0.2)
        assert _rate(gcs, "ATTITUDE", 1.5) == pytest.approx(10, abs=1.5)
        assert gcs.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000) == mav.MAV_RESULT_UNSUPPORTED

        # AUTOPILOT_VERSION on both requests; PX4 advertises bytewise parameters
        n0 = gcs.counts.get("AUTOPILOT_VERSION", 0)
        assert gcs.command(mav.MAV_CMD_REQUEST_MESSAGE, 148) == mav.MAV_RESULT_ACCEPTED
        assert gcs.command(mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, 1) == mav.MAV_RESULT_ACCEPTED
        assert wait_for(lambda: gcs.counts.get("AUTOPILOT_VERSION", 0) >= n0 + 2, 2.0)
        caps = gcs.last["AUTOPILOT_VERSION"].capabilities
        assert caps & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        assert caps & mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        assert gcs.last["AUTOPILOT_VERSION"].flight_sw_version >> 24 == 1

        # parameters: list, read, bytewise INT32 set, rejected value, unknown name
        n0 = gcs.counts.get("PARAM_VALUE", 0)
        gcs.send("param_request_list", gcs.target, 1)
        count = len(v.ap.params)
        assert wait_for(lambda: gcs.counts.get("PARAM_VALUE", 0) >= n0 + count, 3.0)
        assert gcs.last["PARAM_VALUE"].param_count == count
        assert _param_read(gcs, "COM_OF_LOSS_T").param_value == pytest.approx(1.0)
        pv = _param_read(gcs, "COM_OBL_RC_ACT")
        assert pv.param_type == mav.MAV_PARAM_TYPE_INT32 and _int_bytewise(pv.param_value) == 0
        four = struct.unpack("<f", struct.pack("<i", 4))[0]
        gcs.send("param_set", gcs.target, 1, b"COM_OBL_RC_ACT", four, mav.MAV_PARAM_TYPE_INT32)
        assert wait_for(lambda: v.ap.params.get("COM_OBL_RC_ACT") == 4, 2.0)
        gcs.send("param_set", gcs.target, 1, b"COM_OF_LOSS_T", 1e6, mav.MAV_PARAM_TYPE_REAL32)
        assert wait_for(lambda: v.ep.counters.get("param_rejected", 0) == 1, 2.0)
        assert v.ap.params.get("COM_OF_LOSS_T") == 1.0
        gcs.send("param_set", gcs.target, 1, b"NO_SUCH_PARAM", 1.0, mav.MAV_PARAM_TYPE_REAL32)
        assert wait_for(lambda: v.ep.counters.get("param_unknown", 0) == 1, 2.0)

        # COMMAND_INT and the SET_MODE message (PX4 acks it as DO_SET_MODE)
        n0 = len(gcs.acks)
        gcs.send("command_int", gcs.target, 1, 0, mav.MAV_CMD_DO_SET_MODE, 0, 0, 1, 3, 0, 0,
                 0, 0, 0)
        assert wait_for(lambda: v.ap.mode_name == "POSCTL", 2.0)
        gcs.send("set_mode", gcs.target, 1, (4 << 16) | (3 << 24))
        assert wait_for(lambda: v.ap.mode_name == "AUTO.LOITER", 2.0)
        assert wait_for(lambda: len(gcs.acks) >= n0 + 2, 2.0)
        assert [(a.command, a.result) for a in gcs.acks[n0:n0 + 2]] == [(176, 0), (176, 0)]

        # a client that talks first (udpout to the vehicle's port) is answered too
        out = mavutil.mavlink_connection("udpout:127.0.0.1:14607", source_system=250)
        try:
            out.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            assert out.recv_match(type="HEARTBEAT", blocking=True, timeout=3.0) is not None
        finally:
            out.close()
        assert len(v.ep.peers) == 2 and v.alive
    finally:
        gcs.close()
        v.stop()


def test_that_ardupilot_encodes_modes_params_and_stream_requests_like_ardupilot():
    v = SimVehicle("ardupilot", index=28).start()
    gcs = Gcs(28)
    try:
        hb = gcs.last["HEARTBEAT"]
        assert hb.autopilot == mav.MAV_AUTOPILOT_ARDUPILOTMEGA and hb.custom_mode == 0
        assert hb.system_status == mav.MAV_STATE_STANDBY
        assert not hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED
        pv = _param_read(gcs, "GUID_TIMEOUT")
        assert pv.param_value == pytest.approx(3.0)
        pv = _param_read(gcs, "SYSID_THISMAV")
        assert pv.param_type == mav.MAV_PARAM_TYPE_INT16 and pv.param_value == 29.0   # C cast
        assert gcs.command(mav.MAV_CMD_REQUEST_MESSAGE, 148) == mav.MAV_RESULT_ACCEPTED
        assert wait_for(lambda: "AUTOPILOT_VERSION" in gcs.last, 2.0)
        caps = gcs.last["AUTOPILOT_VERSION"].capabilities
        assert caps & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        # SET_MODE: ArduPilot acks with command = 11 (the message id), FAILED for a bad mode
        n0 = len(gcs.acks)
        gcs.send("set_mode", gcs.target, 1, 20)
        gcs.send("set_mode", gcs.target, 1, 6)                 # RTL: not emulated
        assert wait_for(lambda: len(gcs.acks) >= n0 + 2, 2.0)
        assert [(a.command, a.result) for a in gcs.acks[n0:n0 + 2]] == \
            [(11, mav.MAV_RESULT_ACCEPTED), (11, mav.MAV_RESULT_FAILED)]
        assert v.ap.mode_name == "GUIDED_NOGPS"
        assert gcs.wait_text("Mode change to RTL failed", 2.0)
        assert wait_for(lambda: gcs.last["HEARTBEAT"].custom_mode == 20, 2.0)
        # REQUEST_DATA_STREAM (what MAVProxy sends): EXTRA1 (ATTITUDE) at 4 Hz
        gcs.send("request_data_stream", gcs.target, 1, mav.MAV_DATA_STREAM_EXTRA1, 4, 1)
        time.sleep(0.3)
        assert _rate(gcs, "ATTITUDE", 1.5) == pytest.approx(4, abs=1.0)
        assert _rate(gcs, "LOCAL_POSITION_NED", 1.0) == pytest.approx(30, rel=0.2)
        assert math.isfinite(v.t) and v.alive
    finally:
        gcs.close()
        v.stop()
