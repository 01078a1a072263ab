"""`pack_setpoint` / `MavlinkTransport.send_setpoint`: SET_ATTITUDE_TARGET packed and signed by
pymavlink, decoded back to the same fields, signatures accepted by pymavlink's own check with
the key and refused without it, one sequence number and signing clock shared with the link's
other frames (heartbeats), and every byte on the wire accounted."""

from __future__ import annotations

import socket
import struct
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2
from pymavlink.generator.mavcrc import x25crc

from companion.link.accounting import Accounting
from companion.link.config import LinkConfig
from companion.link.transport import MavlinkTransport, pack_setpoint
from companion.link.vehicle_state import VehicleState

KEY = bytes(range(32))
rates = st.floats(-20.0, 20.0, width=32)
unit = st.floats(-1.0, 1.0, width=32)


def _tx(signed: bool, key: bytes = KEY) -> mav2.MAVLink:
    m = mav2.MAVLink(None, srcSystem=7, srcComponent=191)
    if signed:
        m.signing.secret_key = key
        m.signing.sign_outgoing = True
        m.signing.link_id = 3
        m.signing.timestamp = 123_456_789
    return m


def _rx(key: bytes | None) -> mav2.MAVLink:
    """A receiver; with a key it checks signatures (and refuses unsigned frames)."""
    m = mav2.MAVLink(None, srcSystem=1, srcComponent=1)
    m.robust_parsing = True
    if key is not None:
        m.signing.secret_key = key
    return m


def _setpoints(msgs) -> list:
    return [m for m in msgs if m.get_type() == "SET_ATTITUDE_TARGET"]


def _f32(x: float) -> float:
    return struct.unpack("<f", struct.pack("<f", x))[0]


@pytest.mark.parametrize("signed", [False, True])
@given(ms=st.integers(0, 2**32 - 1), r=rates, p=rates, y=rates, u=st.floats(0.0, 1.0, width=32),
       q=st.tuples(unit, unit, unit, unit), mask=st.sampled_from([128, 7]),
       seq=st.integers(0, 255))
def test_that_a_packed_setpoint_decodes_to_the_same_fields(signed, ms, r, p, y, u, q, mask, seq):
    tx = _tx(signed)
    tx.seq = seq
    ts0 = tx.signing.timestamp
    buf = pack_setpoint(tx, ms, (1, 2), mask, r, p, y, u, q)
    assert len(buf) == (64 if signed else 51)           # type_mask != 0: never truncated
    assert (buf[0], buf[1], buf[2], buf[4], buf[5], buf[6]) == (0xFD, 39, int(signed), seq, 7, 191)
    assert buf[7] | buf[8] << 8 | buf[9] << 16 == mav2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET
    assert tx.seq == (seq + 1) % 256
    assert tx.signing.timestamp == ts0 + (1 if signed else 0)
    assert (tx.total_packets_sent, tx.total_bytes_sent) == (1, len(buf))
    rx = _rx(KEY if signed else None)
    (m,) = _setpoints(rx.parse_buffer(buf) or [])
    assert (m.time_boot_ms, m.target_system, m.target_component, m.type_mask) == (ms, 1, 2, mask)
    assert list(m.q) == [_f32(c) for c in q]
    assert (m.body_roll_rate, m.body_pitch_rate, m.body_yaw_rate, m.thrust) == (r, p, y, u)
    assert m.get_seq() == seq and m.get_srcSystem() == 7 and m.get_srcComponent() == 191
    if signed:
        assert (rx.signing.goodsig_count, rx.signing.badsig_count) == (1, 0)


def test_that_pymavlinks_signature_check_accepts_the_key_and_refuses_a_wrong_one():
    tx = _tx(True)
    frames = [pack_setpoint(tx, 1000 + i, (1, 1), 128, 0.1, -0.2, 0.3 * i, 0.55) for i in range(5)]
    good, wrong, unsigned_rx = _rx(KEY), _rx(bytes(32)), _rx(None)
    got = [_setpoints(good.parse_buffer(f) or []) for f in frames]
    assert [len(g) for g in got] == [1] * 5
    assert [g[0].get_seq() for g in got] == [0, 1, 2, 3, 4]
    assert got[-1][0].body_yaw_rate == pytest.approx(1.2) and got[-1][0].thrust == pytest.approx(0.55)
    assert (good.signing.goodsig_count, good.signing.badsig_count) == (5, 0)
    assert [_setpoints(wrong.parse_buffer(f) or []) for f in frames] == [[]] * 5
    assert (wrong.signing.goodsig_count, wrong.signing.badsig_count) == (0, 5)
    tampered = bytearray(frames[0])                      # one payload bit, CRC made valid again
    tampered[14] ^= 0x01
    crc = x25crc(bytes(tampered[1:49]) + bytes((mav2.MAVLink_set_attitude_target_message.crc_extra,)))
    tampered[49:51] = crc.crc.to_bytes(2, "little")
    fresh = _rx(KEY)
    assert _setpoints(fresh.parse_buffer(bytes(tampered)) or []) == []
    assert (fresh.signing.goodsig_count, fresh.signing.badsig_count) == (0, 1)
    assert len(_setpoints(_rx(None).parse_buffer(bytes(tampered)) or [])) == 1   # only the signature
    # a receiver without a key does not check: the frame decodes (signing is the vehicle's job)
    assert len(_setpoints(unsigned_rx.parse_buffer(frames[0]) or [])) == 1


def test_that_a_frame_signed_with_another_key_is_refused():
    tx = _tx(True, key=bytes(range(1, 33)))
    rx = _rx(KEY)
    assert _setpoints(rx.parse_buffer(pack_setpoint(tx, 5, (1, 1), 128, 0, 0, 0, 0.5)) or []) == []
    assert rx.signing.badsig_count == 1


def test_that_sequence_numbers_interleave_with_pymavlinks_own_frames():
    class Sink:
        def __init__(self):
            self.frames = []

        def write(self, b):
            self.frames.append(bytes(b))

    sink = Sink()
    tx = mav2.MAVLink(sink, srcSystem=1, srcComponent=191)
    tx.seq = 254
    tx.send(tx.heartbeat_encode(18, 8, 0, 0, 4))
    sink.frames.append(pack_setpoint(tx, 0, (1, 1), 128, 0.0, 0.0, 0.0, 0.5))
    tx.send(tx.heartbeat_encode(18, 8, 0, 0, 4))
    assert [f[4] for f in sink.frames] == [254, 255, 0]
    assert tx.total_packets_sent == 3
    assert tx.total_bytes_sent == sum(len(f) for f in sink.frames)


def test_that_the_transport_sends_signed_setpoints_the_vehicle_can_verify():
    rx_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx_sock.bind(("127.0.0.1", 0))
    rx_sock.settimeout(1.0)
    port = rx_sock.getsockname()[1]
    cfg = LinkConfig(url=f"udpout:127.0.0.1:{port}", signing_key=KEY, source_system=9)
    acc = Accounting(cfg.budget_bytes_s)
    tr = MavlinkTransport(cfg, VehicleState(time.monotonic, 0, 1.5), acc)
    tr.open()
    try:
        t_end = time.monotonic() + 2.0                 # the rx thread's first heartbeat, then ours
        while acc.heartbeats_sent == 0 and time.monotonic() < t_end:
            time.sleep(0.001)
        sizes = [tr.send_setpoint(time.monotonic(), 100 + i, (1, 1), 128, 0.01 * i, 0.0, -0.5,
                                  0.6) for i in range(20)]
    finally:
        tr.close()
    datagrams = []
    try:
        while True:
            datagrams.append(rx_sock.recv(2048))
            rx_sock.settimeout(0.2)
    except socket.timeout:
        pass
    rx_sock.close()
    rx = _rx(KEY)
    msgs = [m for d in datagrams for m in rx.parse_buffer(d) or []]
    sps = _setpoints(msgs)
    assert sizes == [64] * 20
    assert [m.time_boot_ms for m in sps] == list(range(100, 120))
    assert [m.body_roll_rate for m in sps] == [_f32(0.01 * i) for i in range(20)]
    assert {(m.type_mask, m.body_yaw_rate, m.thrust) for m in sps} == {(128, -0.5, _f32(0.6))}
    assert all(m.get_srcSystem() == 9 and m.get_srcComponent() == 191 for m in msgs)
    assert any(m.get_type() == "HEARTBEAT" for m in msgs)        # the rx thread's, same seq
    seqs = [m.get_seq() for m in msgs]
    assert seqs == [s % 256 for s in range(seqs[0], seqs[0] + len(seqs))]
    assert (rx.signing.goodsig_count, rx.signing.badsig_count) == (len(msgs), 0)
    assert acc.bytes_out == sum(len(d) for d in datagrams)       # every byte accounted
