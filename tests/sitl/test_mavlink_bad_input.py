"""Bad input over real UDP: each kind is counted by reason, nothing is acted on, and the
simulation keeps running (its clock advances and it keeps sending heartbeats). Also MAVLink 2
signing: unsigned or wrongly signed commands are rejected, correctly signed ones work."""

from __future__ import annotations

import math
import os
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mav

from tests.sitl._harness import Gcs, SimVehicle, wait_for

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]


def _frame(msg, *, sysid: int = 255, compid: int = 190) -> bytes:
    m = mav.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    return bytes(msg.pack(m))


def _sat(target: int, type_mask: int, thrust: float, rates=(0.0, 0.0, 0.0)):
    return mav.MAVLink_set_attitude_target_message(0, target, 1, type_mask, [1.0, 0.0, 0.0, 0.0],
                                                   rates[0], rates[1], rates[2], thrust)


@pytest.fixture
def vehicle():
    v = SimVehicle("px4", index=25).start()
    raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    raw.bind(("127.0.0.1", 0))
    yield v, raw, ("127.0.0.1", 14580 + 25)
    raw.close()
    v.stop()


def test_that_each_kind_of_bad_input_is_counted_and_the_sim_keeps_running(vehicle):
    v, raw, dest = vehicle
    sysid = v.ap.sysid
    good = _frame(_sat(sysid, 128, 0.3))
    crc_broken = bytearray(good)
    crc_broken[-1] ^= 0xFF
    sends = {
        "rx_bad_magic": b"hello, not mavlink",
        "rx_bad_truncated": good[:20],
        "rx_bad_crc": bytes(crc_broken),
        "rx_bad_unknown_msgid": bytes([0xFD, 2, 0, 0, 0, 255, 190, 0x39, 0x30, 0x00, 1, 2, 0, 0]),
        "rx_wrong_target": _frame(_sat(sysid + 7, 128, 0.3)),
    }
    for frame in sends.values():
        raw.sendto(frame, dest)
    raw.sendto(os.urandom(300), dest)                        # noise: counted, not fatal
    bad_sp = {"sp_reject_nan": _sat(sysid, 128, math.nan),
              "sp_reject_thrust_range": _sat(sysid, 128, 1.5),
              "sp_reject_thrust_ignored": _sat(sysid, 128 | 64, 0.5),
              "sp_reject_rate_range": _sat(sysid, 128, 0.5, rates=(25.0, 0.0, 0.0))}
    for msg in bad_sp.values():
        raw.sendto(_frame(msg), dest)
    unknown_cmd = mav.MAVLink_command_long_message(sysid, 1, 31999, 0, 0, 0, 0, 0, 0, 0, 0)
    raw.sendto(_frame(unknown_cmd), dest)
    wrong_cmd = mav.MAVLink_command_long_message(sysid + 9, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    raw.sendto(_frame(wrong_cmd), dest)

    ep, ap = v.ep.counters, v.ap.counters
    # the wrong-target arm is the last datagram: wait for it too (it can be read after the
    # unknown command's count shows, and the check below then saw 1 of 2)
    assert wait_for(lambda: ep.get("cmd_unsupported", 0) == 1
                    and ep.get("rx_wrong_target", 0) >= 2, 2.0), ep
    for key in sends:
        assert ep.get(key, 0) >= 1, (key, ep)
    assert ep["rx_wrong_target"] == 2                          # the setpoint and the arm
    for key in bad_sp:
        assert ap.get(key, 0) == 1, (key, ap)
    assert ap.get("sp_att_ok", 0) == 0                         # none of them was held
    assert v.ap.sp_att is None and v.ap.sp_last_t == -math.inf  # no stream kept alive
    assert not v.ap.armed                                      # the wrong-target arm: ignored
    # the UNSUPPORTED ack went back to the sender
    raw.settimeout(2.0)
    acks = []
    end = time.monotonic() + 2.0
    parser = mav.MAVLink(None)
    parser.robust_parsing = True
    while time.monotonic() < end and not acks:
        data = raw.recv(4096)
        for m in parser.parse_buffer(data) or []:
            if m.get_type() == "COMMAND_ACK":
                acks.append(m)
    assert acks and acks[0].command == 31999 and acks[0].result == mav.MAV_RESULT_UNSUPPORTED
    t0 = v.t
    assert wait_for(lambda: v.t > t0 + 0.5, 2.0) and v.alive  # the loop still runs
    gcs = Gcs(25)
    try:
        assert gcs.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
    finally:
        gcs.close()


KEY = bytes(range(32))


def test_that_with_signing_only_correctly_signed_commands_act():
    v = SimVehicle("ardupilot", index=26, signing_key=KEY).start()
    try:
        plain = Gcs(26)                                         # unsigned: sees telemetry
        assert plain.last["HEARTBEAT"].get_header().incompat_flags & 1      # signed frames
        assert plain.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=1.0) is None
        assert v.ep.counters.get("rx_bad_unsigned", 0) >= 1 and not v.ap.armed
        plain.send("heartbeat", mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        assert wait_for(lambda: v.ep.counters.get("rx_heartbeat", 0) == 1, 2.0)  # passes
        plain.attitude_target(0.7)
        plain.send("set_mode", v.ap.sysid, 1, 20)
        assert wait_for(lambda: v.ep.counters.get("rx_bad_unsigned", 0) >= 3, 2.0)
        assert v.ap.mode_name == "STABILIZE" and v.ap.counters.get("sp_att_ok", 0) == 0
        plain.close()

        wrong = Gcs(26, signing_key=bytes(32))
        assert wrong.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout_s=1.0) is None
        assert v.ep.counters.get("rx_bad_signature", 0) >= 1 and not v.ap.armed
        wrong.close()

        signed = Gcs(26, signing_key=KEY)
        assert signed.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        assert v.ap.armed and v.alive
        signed.close()
    finally:
        v.stop()
