"""NamedPoseArray CDR codec (slungload_core.cdr, hand-rolled) against rosbags' serializer with
motion_capture_tracking_interfaces registered as custom types (the .msg text of
IMRCLab/motion_capture_tracking): byte equality both ways, NaN orientations passed through,
malformed payloads rejected with a named reason."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from slungload_core.cdr import (
    MALFORMED_REASONS,
    MAX_NAMED_POSES,
    NAMED_POSE_ARRAY,
    MalformedPoseError,
    decode_named_pose_array,
    encode_named_pose_array,
    stamp_from_seconds,
)

TS = get_typestore(Stores.ROS2_JAZZY)
_types: dict = {}
_types.update(get_types_from_msg("string name\ngeometry_msgs/Pose pose\n",
                                 "motion_capture_tracking_interfaces/msg/NamedPose"))
_types.update(get_types_from_msg("std_msgs/Header header\nNamedPose[] poses\n", NAMED_POSE_ARRAY))
TS.register(_types)
T = TS.types
NAN = float("nan")

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False)
names = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)),
                min_size=1, max_size=20)
pose_st = st.tuples(names, st.tuples(finite, finite, finite),
                    st.tuples(finite, finite, finite, finite))


def rosbags_bytes(sec: int, nsec: int, frame_id: str, poses) -> bytes:
    msg = T[NAMED_POSE_ARRAY](
        header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec),
                                        frame_id=frame_id),
        poses=[T["motion_capture_tracking_interfaces/msg/NamedPose"](
            name=n, pose=T["geometry_msgs/msg/Pose"](
                position=T["geometry_msgs/msg/Point"](x=p[0], y=p[1], z=p[2]),
                orientation=T["geometry_msgs/msg/Quaternion"](x=q[0], y=q[1], z=q[2], w=q[3])))
            for n, p, q in poses])
    return bytes(TS.serialize_cdr(msg, NAMED_POSE_ARRAY, little_endian=True))


def same(a, b) -> bool:
    return all(x == y or (math.isnan(x) and math.isnan(y)) for x, y in zip(a, b, strict=True))


@settings(max_examples=150, deadline=None)
@given(sec=st.integers(0, 2**31 - 1), nsec=st.integers(0, 999_999_999), frame_id=names,
       poses=st.lists(pose_st, max_size=5))
def test_that_encode_and_decode_agree_with_rosbags_byte_for_byte(sec, nsec, frame_id, poses):
    ref = rosbags_bytes(sec, nsec, frame_id, poses)
    stamp, fid, got = decode_named_pose_array(ref)
    assert stamp == sec + nsec * 1e-9 and fid == frame_id
    assert got == [(n, tuple(p), tuple(q)) for n, p, q in poses]
    s = sec + nsec * 1e-9
    if s >= 2**31:                         # rounds past the last int32 second: refused
        return
    s2, n2 = stamp_from_seconds(s)         # float seconds lose ns beyond ~2^23 s
    assert encode_named_pose_array(s, frame_id, poses) == rosbags_bytes(s2, n2, frame_id, poses)


def test_that_a_nan_orientation_passes_through_and_the_layout_is_the_cdr_one():
    poses = [("cf1", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0)), ("load", (4.0, 5.0, 6.0), (NAN,) * 4)]
    b = encode_named_pose_array(12.5, "world", poses)
    assert b == rosbags_bytes(12, 500_000_000, "world", poses)
    # 4 header + 8 stamp + 4 + "world\0" (6) + pad 2 + count 4, then per pose: 4 + name + pad
    # to 8 + 56
    assert b[:4] == b"\x00\x01\x00\x00" and struct.unpack_from("<I", b, 24)[0] == 2
    assert len(b) == 28 + (4 + 4 + 0 + 56) + (4 + 5 + 7 + 56)
    stamp, fid, got = decode_named_pose_array(b)
    assert (stamp, fid, got[0]) == (12.5, "world", poses[0])
    assert got[1][:2] == ("load", (4.0, 5.0, 6.0)) and all(math.isnan(v) for v in got[1][2])
    assert decode_named_pose_array(encode_named_pose_array(1.0, "w", [])) == (1.0, "w", [])


GOOD = encode_named_pose_array(3.25, "world", [("quad", (1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0)),
                                               ("load", (1.0, 2.0, 2.0), (0.0, 0.0, 0.0, 1.0))])


def reason(payload) -> str:
    with pytest.raises(MalformedPoseError) as info:
        decode_named_pose_array(payload)
    assert info.value.reason in MALFORMED_REASONS
    return info.value.reason


def test_that_every_truncation_is_refused_as_truncated():
    assert {reason(GOOD[:n]) for n in range(len(GOOD))} == {"truncated"}


def put(b: bytes, off: int, fmt: str, *v) -> bytes:
    out = bytearray(b)
    struct.pack_into(fmt, out, off, *v)
    return bytes(out)


def test_that_malformed_payloads_are_refused_by_reason():
    first_name = 28                                       # name length of pose 0
    pose0 = 44                       # its 7 doubles: "quad\0" ends at 37, padded to 8 after the header
    cases = {
        "encapsulation": [b"\x00\x00" + GOOD[2:], b"\x00\x03" + GOOD[2:]],
        "length": [GOOD + b"\x00" * 4, put(GOOD, 3, "<B", 2) + b"\x00" * 3,
                   put(GOOD, 24, "<I", MAX_NAMED_POSES + 1)],
        "stamp": [put(GOOD, 8, "<I", 1_000_000_000)],
        "frame_id": [put(GOOD, 12, "<I", 0), put(GOOD, 12, "<I", 300), put(GOOD, 21, "<B", 1),
                     put(GOOD, 16, "<B", 0), put(GOOD, 16, "<B", 0xFF)],
        "name": [put(GOOD, first_name, "<I", 0), put(GOOD, first_name, "<I", 1000),
                 put(GOOD, first_name + 8, "<B", 0x41), put(GOOD, first_name + 4, "<B", 0),
                 put(GOOD, first_name + 4, "<B", 0xC3)],
        "non_finite": [put(GOOD, pose0, "<d", NAN), put(GOOD, pose0 + 16, "<d", math.inf),
                       put(GOOD, pose0 + 24, "<d", -math.inf)],
        "truncated": [put(GOOD, 24, "<I", 3), b"\x00\x01"],
    }
    assert set(cases) <= set(MALFORMED_REASONS)
    for want, payloads in cases.items():
        for p in payloads:
            assert reason(p) == want, (want, p.hex())


def test_that_the_encoder_refuses_what_the_decoder_would():
    for args in ((1.0, "", []), (1.0, "w", [("", (0, 0, 0), (0, 0, 0, 1))]),
                 (1.0, "w", [("a", (NAN, 0, 0), (0, 0, 0, 1))]),
                 (1.0, "w", [("a", (0, 0), (0, 0, 0, 1))]),
                 (1.0, "w", [("a", (0, 0, 0), (0, 0, 1))]),
                 (1.0, "w", [("a", (0, 0, 0), (0, 0, 0, 1))] * (MAX_NAMED_POSES + 1)),
                 (math.inf, "w", [])):
        with pytest.raises(ValueError):
            encode_named_pose_array(*args)
