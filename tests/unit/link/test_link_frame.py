"""SetpointPacker: byte-identical to pymavlink's SET_ATTITUDE_TARGET (plain and signed),
decodable by pymavlink, sequence and signing state shared with pymavlink's own sends."""

from __future__ import annotations

import os

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import ardupilotmega as mav2
from pymavlink.generator.mavcrc import x25crc

from companion.link.frame import SetpointPacker, crc_mcrf4xx

rates = st.floats(-20.0, 20.0, width=32)


def _mav(signed: bool) -> mav2.MAVLink:
    m = mav2.MAVLink(None, srcSystem=7, srcComponent=191)
    if signed:
        m.signing.secret_key = bytes(range(32))
        m.signing.sign_outgoing = True
        m.signing.link_id = 3
        m.signing.timestamp = 123_456_789
    return m


def test_that_the_crc_is_mavlinks_x25():
    for n in (0, 1, 39, 50, 255):
        d = os.urandom(n)
        assert crc_mcrf4xx(d) == x25crc(d).crc
        assert crc_mcrf4xx(d, b"\x31") == x25crc(d + b"\x31").crc


@pytest.mark.parametrize("signed", [False, True])
@given(ms=st.integers(0, 2**32 - 1), r=rates, p=rates, y=rates, u=st.floats(0.0, 1.0, width=32),
       seq=st.integers(0, 255))
def test_that_frames_equal_pymavlinks(signed, ms, r, p, y, u, seq):
    ours, theirs = _mav(signed), _mav(signed)
    ours.seq = theirs.seq = seq
    buf = SetpointPacker(ours).pack(ms, 1, 1, 128, r, p, y, u)
    ref = theirs.set_attitude_target_encode(ms, 1, 1, 128, [1.0, 0.0, 0.0, 0.0], r, p, y, u).pack(theirs)
    assert buf == ref
    assert len(buf) == (64 if signed else 51)
    assert ours.seq == (seq + 1) % 256                   # pymavlink's send() advances it too
    assert ours.signing.timestamp == theirs.signing.timestamp   # both +1 when signed


def test_that_pymavlink_decodes_the_frames_with_signature_check():
    tx = _mav(True)
    rx = _mav(True)
    rx.signing.sign_outgoing = False
    pk = SetpointPacker(tx)
    msgs = []
    for i in range(5):
        msgs += rx.parse_buffer(pk.pack(1000 + i, 1, 1, 128, 0.1, -0.2, 0.3 * i, 0.55)) or []
    assert [m.get_type() for m in msgs] == ["SET_ATTITUDE_TARGET"] * 5
    assert [m.get_seq() for m in msgs] == [0, 1, 2, 3, 4]
    m = msgs[-1]
    assert (m.time_boot_ms, m.type_mask, list(m.q)) == (1004, 128, [1.0, 0.0, 0.0, 0.0])
    assert m.body_yaw_rate == pytest.approx(1.2) and m.thrust == pytest.approx(0.55)
    assert rx.signing.goodsig_count == 5 and rx.signing.badsig_count == 0


def test_that_sequence_numbers_interleave_with_pymavlinks_own_frames():
    class Sink:
        def __init__(self):
            self.frames = []

        def write(self, b):
            self.frames.append(bytes(b))

    sink = Sink()
    tx = mav2.MAVLink(sink, srcSystem=1, srcComponent=191)
    pk = SetpointPacker(tx)
    tx.send(tx.heartbeat_encode(18, 8, 0, 0, 4))
    sink.frames.append(pk.pack(0, 1, 1, 128, 0.0, 0.0, 0.0, 0.5))
    tx.send(tx.heartbeat_encode(18, 8, 0, 0, 4))
    assert [f[4] for f in sink.frames] == [0, 1, 2]
    assert tx.total_bytes_sent == sum(len(f) for f in sink.frames)
