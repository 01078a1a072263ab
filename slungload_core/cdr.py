"""`geometry_msgs/msg/PoseStamped` as ROS 2 CDR (little endian): the mocap wire payload; and
`motion_capture_tracking_interfaces/msg/NamedPoseArray` (motion_capture_tracking /
Crazyswarm2's ``poses`` topic: all bodies of one capture in one message), decoded at the end.

DESIGN.md §6: a mocap body is published on ``<namespace>/<body>/pose`` as a PoseStamped the
way a ROS 2 mocap driver looks through zenoh-bridge-ros2dds: header.stamp = capture time,
frame_id (e.g. ``"world"``), pose in world ENU / body FLU (REP-103), quaternion (x, y, z, w).
This module only (de)serializes; frame conversion to NED/FRD is `slungload_core.frames`.

Codec: hand-rolled with `struct` for exactly this message, byte-for-byte equal to the
`rosbags` typestore (ROS 2 Humble types) both ways (tests/unit/mocap/test_cdr.py). Why not
rosbags itself: called at 100 Hz from a loop that sleeps in between (cold caches), its six
dataclass constructions and generated code per message cost many times what one `struct`
call does, to serialize and to deserialize alike.

Layout (offsets from the start of the payload, CDR alignment counted after the 4-byte
encapsulation header):

    0   encapsulation  00 01 (CDR_LE) + 2 option bytes (low 2 bits: trailing pad count)
    4   stamp.sec int32, stamp.nanosec uint32
    12  frame_id: uint32 length n (including the NUL), n bytes UTF-8 + NUL
    ..  pad to 8, then position x y z, orientation x y z w: 7 float64

Malformed input raises `MalformedPoseError` (a ValueError) whose ``reason`` is one of
`MALFORMED_REASONS`, so receivers can count rejections by cause.
"""

from __future__ import annotations

import functools
import math
import struct

CDR_LE = b"\x00\x01"
CDR_BE = b"\x00\x00"
MAX_FRAME_ID_BYTES = 255          # [bytes] longer frame ids are rejected (ROS ids are short)
MALFORMED_REASONS = ("truncated", "encapsulation", "length", "frame_id", "stamp", "non_finite",
                     "name")  # "name": NamedPoseArray only

_U32 = struct.Struct("<I")
_STAMP = struct.Struct("<iI")
_POSE = struct.Struct("<7d")
_INT32_MAX = 2**31 - 1
_isfinite = math.isfinite


class MalformedPoseError(ValueError):
    """A payload that is not a well-formed, finite PoseStamped; ``reason`` names the cause."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"malformed PoseStamped ({reason}): {detail}")
        self.reason = reason


def stamp_from_seconds(stamp_s: float) -> tuple[int, int]:
    """[s] -> (sec int32, nanosec in [0, 1e9)), rounded to the nearest nanosecond.

    Negative times floor (ROS convention: -0.25 s is (-1, 750000000)).
    Raises ValueError if not finite or beyond the int32 seconds range.
    """
    if not _isfinite(stamp_s):
        raise ValueError(f"stamp_s expected finite seconds, got {stamp_s!r}")
    sec = math.floor(stamp_s)
    nsec = round((stamp_s - sec) * 1e9)          # exact split: no 1e18-sized product
    if nsec >= 1_000_000_000:
        sec, nsec = sec + 1, nsec - 1_000_000_000
    if not -_INT32_MAX - 1 <= sec <= _INT32_MAX:
        raise ValueError(f"stamp_s expected within the int32 seconds range, got {stamp_s!r}")
    return sec, nsec


@functools.lru_cache(maxsize=64)
def _layout(frame_id: str) -> tuple[struct.Struct, bytes]:
    """(Struct of the whole message, NUL-terminated frame id) for one frame_id."""
    if not isinstance(frame_id, str) or not frame_id or "\x00" in frame_id:
        raise ValueError(f"frame_id expected a non-empty str without NUL, got {frame_id!r}")
    fid = frame_id.encode() + b"\x00"
    if len(fid) - 1 > MAX_FRAME_ID_BYTES:
        raise ValueError(f"frame_id expected <= {MAX_FRAME_ID_BYTES} UTF-8 bytes, got "
                         f"{len(fid) - 1}")
    pad = -(12 + len(fid)) % 8                   # doubles align to 8 after the 4-byte header
    return struct.Struct(f"<4siII{len(fid)}s{pad}x7d"), fid


def pose_stamped_layout(frame_id: str) -> tuple[struct.Struct, bytes]:
    """(Struct of a whole PoseStamped message, NUL-terminated frame id): for encoders that
    validate once and pack many (sim_bridge.mocap_pub)."""
    return _layout(frame_id)


def encode_pose_stamped(stamp_s: float, frame_id: str, p_xyz, q_xyzw) -> bytes:
    """Serialize one PoseStamped (CDR little endian, encapsulation header included).

    Args:
        stamp_s: header stamp [s] (capture time), split into (sec, nanosec).
        frame_id: header frame id, non-empty, no NUL, <= 255 UTF-8 bytes.
        p_xyz: position [m] (3 numbers) in the frame_id frame (world ENU for mocap).
        q_xyzw: orientation quaternion (x, y, z, w) (ROS order), sent as given.

    Raises:
        ValueError: wrong lengths, non-finite numbers, bad frame_id or stamp out of range.
    """
    sec, nsec = stamp_from_seconds(stamp_s)
    st, fid = _layout(frame_id)
    try:
        x, y, z = (float(v) for v in p_xyz)
        qx, qy, qz, qw = (float(v) for v in q_xyzw)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"expected p_xyz 3 numbers and q_xyzw 4 numbers, got {p_xyz!r}, {q_xyzw!r}"
                         ) from exc
    if not (_isfinite(x) and _isfinite(y) and _isfinite(z) and _isfinite(qx) and _isfinite(qy)
            and _isfinite(qz) and _isfinite(qw)):
        raise ValueError(f"expected finite pose, got p_xyz={p_xyz!r}, q_xyzw={q_xyzw!r}")
    return st.pack(b"\x00\x01\x00\x00", sec, nsec, len(fid), fid, x, y, z, qx, qy, qz, qw)


def _cdr_le_header(payload: bytes | bytearray | memoryview) -> bytes:
    """``payload`` as bytes, checked to be little-endian CDR with at least the 16 bytes of a
    Header's encapsulation, stamp and frame_id length; MalformedPoseError "truncated" /
    "encapsulation" otherwise."""
    b = bytes(payload)
    n = len(b)
    if n < 4:
        raise MalformedPoseError("truncated", f"{n} bytes, shorter than the 4-byte CDR header")
    rep = b[:2]
    if rep != CDR_LE:
        what = "big-endian CDR (00 00) is not supported" if rep == CDR_BE else \
            f"encapsulation {rep.hex(' ')} is not CDR_LE (00 01)"
        raise MalformedPoseError("encapsulation", what)
    if n < 16:
        raise MalformedPoseError("truncated", f"{n} bytes, header needs at least 16")
    return b


def decode_pose_stamped(payload) -> tuple[float, str, tuple, tuple]:
    """Parse one PoseStamped CDR payload (bytes-like).

    Returns:
        (stamp_s [s], frame_id, (x, y, z) [m], (qx, qy, qz, qw)), all floats finite. The
        quaternion is returned as sent (its norm is the consumer's check: for a point body,
        e.g. the load, drivers may send anything).

    Raises:
        MalformedPoseError: ``reason`` "truncated" (shorter than its own frame_id says),
        "encapsulation" (not CDR_LE), "length" (trailing bytes beyond the declared padding),
        "frame_id" (empty, too long, unterminated, with a NUL inside or not UTF-8), "stamp"
        (nanosec >= 1e9), "non_finite" (NaN or inf in the pose).
    """
    b = _cdr_le_header(payload)
    n = len(b)
    slen = _U32.unpack_from(b, 12)[0]
    if not 1 <= slen <= MAX_FRAME_ID_BYTES + 1:
        raise MalformedPoseError("frame_id", f"frame_id length {slen} outside [1, "
                                 f"{MAX_FRAME_ID_BYTES + 1}] (NUL included)")
    body = 12 + slen                     # data bytes after the encapsulation header
    off = 4 + body + (-body % 8)         # the 7 doubles
    expected = off + 56
    pad = b[3] & 3                       # XCDR: option bits give the trailing pad count
    if n < expected:
        raise MalformedPoseError("truncated", f"{n} bytes, frame_id of {slen - 1} bytes needs "
                                 f"{expected}")
    if n != expected + pad:
        raise MalformedPoseError("length", f"{n} bytes, expected {expected + pad} "
                                 f"({n - expected} trailing, {pad} declared as padding)")
    if b[15 + slen] != 0:
        raise MalformedPoseError("frame_id", f"frame_id of {slen} bytes not NUL-terminated")
    raw = b[16:15 + slen]
    if not raw or 0 in raw:
        raise MalformedPoseError("frame_id", f"frame_id {raw!r} empty or with a NUL inside")
    try:
        fid = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MalformedPoseError("frame_id", f"frame_id not UTF-8: {exc}") from exc
    sec, nsec = _STAMP.unpack_from(b, 4)
    if nsec >= 1_000_000_000:
        raise MalformedPoseError("stamp", f"nanosec {nsec} >= 1e9")
    x, y, z, qx, qy, qz, qw = _POSE.unpack_from(b, off)
    if not (_isfinite(x) and _isfinite(y) and _isfinite(z) and _isfinite(qx) and _isfinite(qy)
            and _isfinite(qz) and _isfinite(qw)):
        raise MalformedPoseError("non_finite", f"position ({x}, {y}, {z}), orientation "
                                 f"({qx}, {qy}, {qz}, {qw})")
    return sec + nsec * 1e-9, fid, (x, y, z), (qx, qy, qz, qw)


# ----------------------------------------------------------------------------- NamedPoseArray
NAMED_POSE_ARRAY = "motion_capture_tracking_interfaces/msg/NamedPoseArray"
MAX_NAMED_POSES = 1024            # [-] more poses in one message are rejected ("length")
_NPA_HEADER = struct.Struct("<4siII")  # encapsulation, stamp sec, nanosec, frame_id length


def _check_name(what: str, raw: bytes) -> str:
    if not raw or 0 in raw:
        raise MalformedPoseError("frame_id" if what == "frame_id" else "name",
                                 f"{what} {raw!r} empty or with a NUL inside")
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MalformedPoseError("frame_id" if what == "frame_id" else "name",
                                 f"{what} not UTF-8: {exc}") from exc


def encode_named_pose_array(stamp_s: float, frame_id: str, poses) -> bytes:
    """Serialize one `motion_capture_tracking_interfaces/msg/NamedPoseArray` (CDR little
    endian, encapsulation header included): ``std_msgs/Header header`` then ``NamedPose[]
    poses``, a NamedPose being ``string name`` + ``geometry_msgs/Pose pose``.

    Args:
        stamp_s: header stamp [s]; frame_id: header frame id (non-empty, no NUL, <= 255 bytes).
        poses: sequence of (name, (x, y, z) [m], (qx, qy, qz, qw)); names as frame ids.
            Orientations may be NaN (the driver's "no orientation" for a point body);
            positions must be finite.

    Raises:
        ValueError: bad stamp, frame id, name, lengths, a non-finite position or more than
        `MAX_NAMED_POSES` poses.
    """
    sec, nsec = stamp_from_seconds(stamp_s)
    _, fid = _layout(frame_id)
    poses = list(poses)
    if len(poses) > MAX_NAMED_POSES:
        raise ValueError(f"poses expected at most {MAX_NAMED_POSES}, got {len(poses)}")
    out = bytearray(_NPA_HEADER.pack(b"\x00\x01\x00\x00", sec, nsec, len(fid)))
    out += fid
    out += b"\x00" * (-(len(out) - 4) % 4)
    out += _U32.pack(len(poses))
    for item in poses:
        try:
            name, p_xyz, q_xyzw = item
            _, nm = _layout(name)
            x, y, z = (float(v) for v in p_xyz)
            q = tuple(float(v) for v in q_xyzw)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"pose expected (name, 3 numbers, 4 numbers), got {item!r}: {exc}"
                             ) from exc
        if len(q) != 4 or not (_isfinite(x) and _isfinite(y) and _isfinite(z)):
            raise ValueError(f"pose {name!r}: expected a finite position and 4 quaternion "
                             f"numbers, got {p_xyz!r}, {q_xyzw!r}")
        out += _U32.pack(len(nm))
        out += nm
        out += b"\x00" * (-(len(out) - 4) % 8)
        out += _POSE.pack(x, y, z, *q)
    return bytes(out)


def decode_named_pose_array(payload) -> tuple[float, str, list[tuple[str, tuple, tuple]]]:
    """Parse one `motion_capture_tracking_interfaces/msg/NamedPoseArray` CDR payload (the
    ``poses`` topic of motion_capture_tracking / Crazyswarm2; layout in
    `encode_named_pose_array`; CDR alignment counted after the 4-byte encapsulation header).

    Returns:
        (stamp_s [s], frame_id, [(name, (x, y, z) [m], (qx, qy, qz, qw)), ...]) in message
        order. Positions are finite; an orientation may be NaN (motion_capture_tracking sends
        NaN for a body tracked without orientation, e.g. a single-marker load): the
        consumer's check, as for PoseStamped's quaternion norm.

    Raises:
        MalformedPoseError: ``reason`` as `decode_pose_stamped` ("truncated",
        "encapsulation", "length" (trailing bytes, or more than `MAX_NAMED_POSES` poses),
        "frame_id", "stamp", "non_finite" (a position NaN/inf, or an inf orientation)), plus
        "name" (a pose's name empty, too long, unterminated, with a NUL or not UTF-8).
    """
    b = _cdr_le_header(payload)
    n = len(b)
    _, sec, nsec, slen = _NPA_HEADER.unpack_from(b, 0)
    if nsec >= 1_000_000_000:
        raise MalformedPoseError("stamp", f"nanosec {nsec} >= 1e9")
    if not 1 <= slen <= MAX_FRAME_ID_BYTES + 1:
        raise MalformedPoseError("frame_id", f"frame_id length {slen} outside [1, "
                                 f"{MAX_FRAME_ID_BYTES + 1}] (NUL included)")
    off = 16 + slen
    if n < off:
        raise MalformedPoseError("truncated", f"{n} bytes, frame_id of {slen - 1} bytes needs "
                                 f"{off}")
    if b[off - 1] != 0:
        raise MalformedPoseError("frame_id", f"frame_id of {slen} bytes not NUL-terminated")
    fid = _check_name("frame_id", b[16:off - 1])
    off += -(off - 4) % 4
    if n < off + 4:
        raise MalformedPoseError("truncated", f"{n} bytes, the poses count needs {off + 4}")
    count = _U32.unpack_from(b, off)[0]
    off += 4
    if count > MAX_NAMED_POSES:
        raise MalformedPoseError("length", f"{count} poses, more than {MAX_NAMED_POSES}")
    poses = []
    for i in range(count):
        off += -(off - 4) % 4
        if n < off + 4:
            raise MalformedPoseError("truncated", f"{n} bytes, pose {i} of {count} needs "
                                     f"{off + 4}")
        mlen = _U32.unpack_from(b, off)[0]
        if not 1 <= mlen <= MAX_FRAME_ID_BYTES + 1:
            raise MalformedPoseError("name", f"pose {i}: name length {mlen} outside [1, "
                                     f"{MAX_FRAME_ID_BYTES + 1}] (NUL included)")
        end = off + 4 + mlen
        if n < end:
            raise MalformedPoseError("truncated", f"{n} bytes, pose {i}'s name needs {end}")
        if b[end - 1] != 0:
            raise MalformedPoseError("name", f"pose {i}: name of {mlen} bytes not "
                                     "NUL-terminated")
        name = _check_name(f"pose {i}: name", b[off + 4:end - 1])
        off = end + (-(end - 4) % 8)
        if n < off + 56:
            raise MalformedPoseError("truncated", f"{n} bytes, pose {i} ({name!r}) needs "
                                     f"{off + 56}")
        x, y, z, qx, qy, qz, qw = _POSE.unpack_from(b, off)
        off += 56
        if not (_isfinite(x) and _isfinite(y) and _isfinite(z)) \
                or math.isinf(qx) or math.isinf(qy) or math.isinf(qz) or math.isinf(qw):
            raise MalformedPoseError("non_finite", f"pose {i} ({name!r}): position ({x}, {y}, "
                                     f"{z}), orientation ({qx}, {qy}, {qz}, {qw})")
        poses.append((name, (x, y, z), (qx, qy, qz, qw)))
    pad = b[3] & 3
    if n != off + pad:
        raise MalformedPoseError("length", f"{n} bytes, expected {off + pad} "
                                 f"({n - off} trailing, {pad} declared as padding)")
    return sec + nsec * 1e-9, fid, poses
