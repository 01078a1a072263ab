"""PoseStamped CDR codec (slungload_core.cdr, hand-rolled): round trips, byte equality with
the rosbags typestore both ways, malformed payloads rejected with a named reason."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import example, given
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from slungload_core.cdr import (
    MALFORMED_REASONS,
    MalformedPoseError,
    decode_pose_stamped,
    encode_pose_stamped,
    stamp_from_seconds,
)

TS = get_typestore(Stores.ROS2_HUMBLE)
PS = "geometry_msgs/msg/PoseStamped"
NAN, INF = float("nan"), float("inf")

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
frame_ids = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)),
                    min_size=1, max_size=40)
sec_st = st.integers(min_value=-2**31, max_value=2**31 - 1)
nsec_st = st.integers(min_value=0, max_value=999_999_999)


def rosbags_msg(sec, nsec, frame_id, p, q):
    t = TS.types
    stamp = t["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
    return t[PS](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
            orientation=t["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))


def rosbags_bytes(sec, nsec, frame_id, p, q) -> bytes:
    return bytes(TS.serialize_cdr(rosbags_msg(sec, nsec, frame_id, p, q), PS, little_endian=True))


GOOD = encode_pose_stamped(12.5, "world", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0))


def test_that_the_layout_is_the_ros2_cdr_one():
    # 4 header + 8 stamp + 4 len + "world\0" (6) + pad to 8 after the header (6) + 7 doubles
    assert len(GOOD) == 4 + 8 + 4 + 6 + 6 + 56
    assert GOOD[:4] == b"\x00\x01\x00\x00"
    assert struct.unpack_from("<iIi", GOOD, 4) == (12, 500_000_000, 6)
    assert GOOD[16:22] == b"world\x00"
    assert struct.unpack_from("<7d", GOOD, 28) == (1.0, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0)


@given(sec=sec_st, nsec=nsec_st, frame_id=frame_ids, p=st.tuples(finite, finite, finite),
       q=st.tuples(finite, finite, finite, finite))
@example(sec=2**31 - 1, nsec=999_999_881, frame_id="0", p=(0.0, 0.0, 0.0), q=(0.0, 0.0, 0.0, 0.0))
def test_that_encode_matches_rosbags_byte_for_byte(sec, nsec, frame_id, p, q):
    stamp = sec + nsec * 1e-9
    if stamp >= 2**31:  # the float rounds past the last int32 second: not a ROS stamp, refused
        with pytest.raises(ValueError, match="int32 seconds range"):
            encode_pose_stamped(stamp, frame_id, p, q)
        return
    s2, n2 = stamp_from_seconds(stamp)          # float seconds lose ns beyond ~2^23 s
    assert abs((s2 - sec) * 1e9 + (n2 - nsec)) <= max(1.0, abs(stamp) * 2.3e-16 * 1e9)
    assert encode_pose_stamped(stamp, frame_id, p, q) == rosbags_bytes(s2, n2, frame_id, p, q)


@given(sec=sec_st, nsec=nsec_st, frame_id=frame_ids, p=st.tuples(finite, finite, finite),
       q=st.tuples(finite, finite, finite, finite))
def test_that_decode_reads_what_rosbags_writes(sec, nsec, frame_id, p, q):
    stamp, fid, p2, q2 = decode_pose_stamped(rosbags_bytes(sec, nsec, frame_id, p, q))
    assert fid == frame_id and p2 == p and q2 == q
    assert stamp == sec + nsec * 1e-9


@given(stamp=st.floats(min_value=0.0, max_value=2e9), frame_id=frame_ids,
       p=st.tuples(finite, finite, finite), q=st.tuples(finite, finite, finite, finite))
def test_that_encode_decode_round_trips(stamp, frame_id, p, q):
    b = encode_pose_stamped(stamp, frame_id, p, q)
    stamp2, fid, p2, q2 = decode_pose_stamped(b)
    assert (fid, p2, q2) == (frame_id, p, q)
    assert abs(stamp2 - stamp) <= 0.6e-9 + 4e-16 * stamp      # rounded to the nanosecond
    m = TS.deserialize_cdr(b, PS)                             # and rosbags reads it too
    assert (m.header.frame_id, m.pose.position.z, m.pose.orientation.w) == (frame_id, p[2], q[3])


@pytest.mark.parametrize(("stamp", "expected"), [
    (0.0, (0, 0)), (1.5, (1, 500_000_000)), (-0.25, (-1, 750_000_000)),
    (2.9999999996, (3, 0)), (1_700_000_000.000123, (1_700_000_000, 123_000))])
def test_that_stamps_split_into_sec_and_nanosec(stamp, expected):
    sec, nsec = stamp_from_seconds(stamp)
    assert sec == expected[0] and abs(nsec - expected[1]) <= 120     # float grid 2^-22 s at 1.7e9 s


@pytest.mark.parametrize(("args", "match"), [
    ((NAN, "world", (0, 0, 0), (0, 0, 0, 1)), "stamp_s expected finite"),
    ((2.0**31, "world", (0, 0, 0), (0, 0, 0, 1)), "int32 seconds range"),
    ((0.0, "", (0, 0, 0), (0, 0, 0, 1)), "frame_id expected a non-empty str"),
    ((0.0, "a\x00b", (0, 0, 0), (0, 0, 0, 1)), "without NUL"),
    ((0.0, "x" * 256, (0, 0, 0), (0, 0, 0, 1)), "<= 255 UTF-8 bytes"),
    ((0.0, "world", (0, 0), (0, 0, 0, 1)), "p_xyz 3 numbers"),
    ((0.0, "world", (0, 0, 0), (0, 0, 1)), "q_xyzw 4 numbers"),
    ((0.0, "world", (0, NAN, 0), (0, 0, 0, 1)), "expected finite pose"),
    ((0.0, "world", (0, 0, 0), (0, 0, INF, 1)), "expected finite pose"),
])
def test_that_encode_rejects_bad_input(args, match):
    with pytest.raises(ValueError, match=match):
        encode_pose_stamped(*args)


def _nan_position() -> bytes:
    b = bytearray(GOOD)
    struct.pack_into("<d", b, 28 + 8, NAN)
    return bytes(b)


def _inf_orientation() -> bytes:
    b = bytearray(GOOD)
    struct.pack_into("<d", b, 28 + 48, -INF)
    return bytes(b)


def _patch(offset: int, raw: bytes) -> bytes:
    return GOOD[:offset] + raw + GOOD[offset + len(raw):]


@pytest.mark.parametrize(("payload", "reason", "match"), [
    (b"", "truncated", "0 bytes, shorter than the 4-byte CDR header"),
    (GOOD[:3], "truncated", "3 bytes"),
    (GOOD[:10], "truncated", "header needs at least 16"),
    (GOOD[:-1], "truncated", "83 bytes, frame_id of 5 bytes needs 84"),
    (GOOD[:40], "truncated", "needs 84"),
    (b"\x00\x00" + GOOD[2:], "encapsulation", "big-endian CDR"),
    (b"\x01\x00" + GOOD[2:], "encapsulation", "01 00 is not CDR_LE"),
    (b"\x00\x07" + GOOD[2:], "encapsulation", "00 07 is not CDR_LE"),
    (GOOD + b"\x00", "length", "85 bytes, expected 84"),
    (GOOD + GOOD, "length", "168 bytes"),
    (_patch(12, struct.pack("<I", 0)), "frame_id", "length 0"),
    (_patch(12, struct.pack("<I", 100_000)), "frame_id", "length 100000"),
    (_patch(21, b"x"), "frame_id", "not NUL-terminated"),
    (_patch(16, b"\xff"), "frame_id", "not UTF-8"),
    (_patch(16, b"\x00"), "frame_id", "NUL inside"),
    (_patch(12, struct.pack("<I", 1)), "length", "84 bytes, expected 76"),
    (_patch(8, struct.pack("<I", 1_000_000_000)), "stamp", "nanosec 1000000000 >= 1e9"),
    (_nan_position(), "non_finite", r"position \(1.0, nan, 3.0\)"),
    (_inf_orientation(), "non_finite", "-inf"),
])
def test_that_malformed_payloads_are_rejected_with_a_reason(payload, reason, match):
    with pytest.raises(MalformedPoseError, match=match) as info:
        decode_pose_stamped(payload)
    assert info.value.reason == reason and reason in MALFORMED_REASONS
    assert isinstance(info.value, ValueError)


def test_that_declared_padding_is_accepted_and_only_that():
    padded = GOOD[:3] + b"\x02" + GOOD[4:] + b"\x00\x00"      # XCDR option: 2 pad bytes
    assert decode_pose_stamped(padded)[2] == (1.0, 2.0, 3.0)
    with pytest.raises(MalformedPoseError, match="87 bytes, expected 86"):
        decode_pose_stamped(padded + b"\x00")


def test_that_decode_accepts_memoryview_and_bytearray():
    assert decode_pose_stamped(memoryview(GOOD)) == decode_pose_stamped(bytearray(GOOD))
    assert decode_pose_stamped(GOOD)[0] == 12.5


@given(st.binary(max_size=120))
def test_that_random_bytes_raise_only_malformed_pose_error(raw):
    try:
        stamp, fid, p, q = decode_pose_stamped(raw)
    except MalformedPoseError as exc:
        assert exc.reason in MALFORMED_REASONS
    else:
        assert all(math.isfinite(v) for v in (stamp, *p, *q)) and fid
