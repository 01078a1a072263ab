"""Mocap input over zenoh: subscribes ``<namespace>/*/pose`` (or another ROS 2 key layout,
below) and delivers decoded per-body samples, stamped on arrival, to a callback or a bounded
queue (DESIGN.md §6).

Key styles (``key_style``; `key_expr` builds the subscription, `body_of` parses a key):

- ``"ros2dds"`` (default): ``<namespace>/<body>/pose``, PoseStamped CDR (encapsulation header
  included). This project's bridge and ``companion mocap-bridge`` publish it, and so does
  zenoh-bridge-ros2dds for a ROS topic ``/<namespace>/<body>/pose`` (the topic name without
  its leading slash is the key, the payload the raw CDR). Any ROS 2 driver publishing one
  PoseStamped per body on ``/<prefix>/<body>/pose`` is covered by ``namespace = "<prefix>"``:
  vrpn_mocap (``/vrpn_mocap/<tracker>/pose``: namespace "vrpn_mocap"), vrpn_client_ros
  (``/vrpn_client_node/<tracker>/pose``: namespace "vrpn_client_node"), this project's ROS
  convention ``/mocap/<body>/pose``. NOT covered without a ROS-side remap: Raphtor's
  natnet_ros2 (``<tracker>/pose_stamped``, in Motive's own axes unless configured) and
  mocap4ros2 (``rigid_bodies``: one mocap4r2_msgs/RigidBodies array, not decoded here).
- ``"rmw_zenoh"``: ROS 2 nodes on rmw_zenoh_cpp, no bridge. rmw_zenoh's data key is
  ``<domain_id>/<topic without the leading/trailing slash>/<DDS type name>/<type hash>``
  (rmw_zenoh_cpp liveliness_utils.cpp `TopicInfo`), here
  ``<domain_id>/<namespace>/<body>/pose/geometry_msgs::msg::dds_::PoseStamped_/<hash>`` with
  hash ``RIHS01_<64 hex>`` from Iron on (Jazzy: `POSE_STAMPED_RIHS01`) and
  ``TypeHashNotSupported`` on Humble; the hash chunk is subscribed as ``*`` so both match.
  The payload is the same CDR with its encapsulation header (rmw_zenoh type_support.cpp
  serializes the encapsulation first); the attachment rmw_zenoh adds (sequence number,
  source timestamp [ns, system clock], publisher gid: `rmw_zenoh_attachment`) is ignored.
- ``"named_poses"``: motion_capture_tracking (Crazyswarm2's mocap node) publishes all bodies
  of a capture in one ``motion_capture_tracking_interfaces/msg/NamedPoseArray`` on its
  ``poses`` topic; through zenoh-bridge-ros2dds the key is ``<namespace>/poses`` (the bridge
  run with ``-n /<namespace>`` prefixes it, or run the node in that namespace). Each message
  is split into one sample per named pose (same stamp, frame id, key), so validation,
  assembly and estimation are unchanged; bodies other than quad_body/load_body count as
  ``unknown_body``. motion_capture_tracking >= 1.0.6 is needed (before, the header stamp
  was never set: every sample would be a non-monotonic stamp); NamedPoseArrayV2 is not
  decoded.
- ``"rmw_zenoh_named_poses"``: the same message under rmw_zenoh:
  ``<domain_id>/<namespace>/poses/motion_capture_tracking_interfaces::msg::dds_::NamedPoseArray_/*``.

A source of one style never sees another style's keys (they differ in chunk count or first
chunk), so a wrong ``key_style`` shows as no samples at all, not as garbage.

This is the wire layer only: samples stay in the sender's frames (world ENU / body FLU,
REP-103, quaternion (x, y, z, w)) as tuples of floats; the estimation side converts once
with `slungload_core.frames` and validates ages and quaternion norms. Malformed payloads are
dropped and counted by reason (`slungload_core.cdr.MALFORMED_REASONS`).

Session: `open_mocap_session` is peer mode, multicast scouting off, no listener, connecting to
``tcp/127.0.0.1:7447`` (the sim bridge's default); it keeps retrying in the background until
the publisher is up. Endpoints are loopback only unless ``allow_remote=True`` (an arena mocap
host). (The bridge's `sim_bridge.zenoh_session` builds the same config; the companion does
not import sim_bridge.)

Thread model: zenoh calls `_on_sample` on its own thread. With a callback, the callback runs
there (keep it short; its exceptions are counted in ``callback_errors``, never raised into
zenoh). Without, samples go to a queue of ``maxsize`` that drops the OLDEST sample when full
(a controller wants the newest pose), counted in ``overflowed``; read with `get` or `drain`.
"""

from __future__ import annotations

import json
import queue
import struct
import threading
import time
from dataclasses import dataclass
from typing import Callable

import zenoh

from slungload_core.cdr import MALFORMED_REASONS, MalformedPoseError, decode_named_pose_array, decode_pose_stamped
from slungload_core.endpoints import parse_zenoh_endpoint

DEFAULT_CONNECT = ("tcp/127.0.0.1:7447",)
NAMESPACE = "mocap"
KEY_STYLES = ("ros2dds", "rmw_zenoh", "named_poses", "rmw_zenoh_named_poses")
MAX_DOMAIN_ID = 232                   # ROS_DOMAIN_ID upper bound (rmw_zenoh accepts any size_t)
POSE_STAMPED_DDS = "geometry_msgs::msg::dds_::PoseStamped_"
NAMED_POSE_ARRAY_DDS = "motion_capture_tracking_interfaces::msg::dds_::NamedPoseArray_"
HUMBLE_TYPE_HASH = "TypeHashNotSupported"   # rmw_zenoh on Humble (no type hashes)
# RIHS01 of geometry_msgs/msg/PoseStamped (Iron, Jazzy, Kilted, Rolling); rosbags'
# Typestore.hash_rihs01 computes the same (tests/unit/mocap/test_key_styles.py)
POSE_STAMPED_RIHS01 = "RIHS01_10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8"
_ATTACHMENT = struct.Struct("<qqB")


def _check_style(key_style: str, domain_id: int) -> None:
    if key_style not in KEY_STYLES:
        raise ValueError(f"key_style expected one of {KEY_STYLES}, got {key_style!r}")
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) \
            or not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise ValueError(f"domain_id expected an int in [0, {MAX_DOMAIN_ID}] (ROS_DOMAIN_ID), "
                         f"got {domain_id!r}")


def key_expr(key_style: str, namespace: str, domain_id: int = 0) -> str:
    """The zenoh key expression a source of ``key_style`` subscribes (module docstring).

    Raises ValueError for an unknown style or a domain id outside [0, 232].
    """
    _check_style(key_style, domain_id)
    if key_style == "ros2dds":
        return f"{namespace}/*/pose"
    if key_style == "rmw_zenoh":
        return f"{domain_id}/{namespace}/*/pose/{POSE_STAMPED_DDS}/*"
    if key_style == "named_poses":
        return f"{namespace}/poses"
    return f"{domain_id}/{namespace}/poses/{NAMED_POSE_ARRAY_DDS}/*"


def rmw_zenoh_key(domain_id: int, topic: str, dds_type: str = POSE_STAMPED_DDS,
                  type_hash: str = POSE_STAMPED_RIHS01) -> str:
    """rmw_zenoh_cpp's data key of ROS topic ``topic`` (e.g. "/mocap/quad/pose"):
    ``<domain_id>/<topic stripped of leading/trailing '/'>/<dds_type>/<type_hash>``; pass
    `HUMBLE_TYPE_HASH` for a Humble publisher. For publishers and tests."""
    return f"{domain_id}/{topic.strip('/')}/{dds_type}/{type_hash}"


def rmw_zenoh_attachment(sequence_number: int, source_timestamp_ns: int, gid: bytes) -> bytes:
    """The attachment rmw_zenoh_cpp puts on every sample (attachment_helpers.cpp, zenoh-ext
    serialization): int64 sequence number, int64 source timestamp [ns, system clock], then
    the gid as a LEB128 length + bytes (16 bytes = RMW_GID_STORAGE_SIZE from Jazzy on; Humble's
    rmw defines 24). Ignored by the source; here so tests send what rmw_zenoh sends."""
    if len(gid) > 127:
        raise ValueError(f"gid expected at most 127 bytes, got {len(gid)}")
    return _ATTACHMENT.pack(sequence_number, source_timestamp_ns, len(gid)) + bytes(gid)


def body_of(key: str, key_style: str, namespace: str, domain_id: int = 0) -> str | None:
    """The body name in a PoseStamped key of ``key_style`` ("ros2dds": ``<namespace>/<body>/pose``,
    "rmw_zenoh": ``<domain_id>/<namespace>/<body>/pose/<type>/<hash>``), None if ``key`` is not
    such a key. The named-pose styles carry body names in the payload: always None."""
    _check_style(key_style, domain_id)
    if key_style not in ("ros2dds", "rmw_zenoh"):
        return None
    prefix = f"{namespace}/" if key_style == "ros2dds" else f"{domain_id}/{namespace}/"
    if not key.startswith(prefix):
        return None
    parts = key[len(prefix):].split("/")
    if key_style == "ros2dds":
        ok = len(parts) == 2 and parts[1] == "pose"
    else:
        ok = len(parts) == 4 and parts[1] == "pose" and parts[2] == POSE_STAMPED_DDS \
            and bool(parts[3])
    return parts[0] if ok and parts[0] else None


@dataclass(frozen=True, slots=True)
class PoseSample:
    """One decoded mocap message, in the sender's frames.

    key: the zenoh key it came on (e.g. ``<namespace>/<body>/pose``); body: the body's name
    (the key's body chunk, or the NamedPose's name); stamp_s: header stamp = capture time [s]
    (sender's clock); frame_id: header frame id; p_enu: position [m] (x, y, z) world ENU,
    finite; q_enu_flu_xyzw: orientation (x, y, z, w) ENU<-FLU as sent (anything for a point
    body such as the load: identity, or NaN from motion_capture_tracking's NamedPoseArray);
    t_arrival: arrival time [s] on the source's clock (default time.monotonic).
    """

    key: str
    body: str
    stamp_s: float
    frame_id: str
    p_enu: tuple[float, float, float]
    q_enu_flu_xyzw: tuple[float, float, float, float]
    t_arrival: float


def _check_endpoint(endpoint: str, allow_remote: bool) -> str:
    """endpoint, checked by the config loader's parser (slungload_core.endpoints)."""
    parse_zenoh_endpoint(endpoint, allow_remote=allow_remote)
    return endpoint


def open_mocap_session(*, connect=DEFAULT_CONNECT, listen=(), mode: str = "peer",
                       allow_remote: bool = False) -> zenoh.Session:
    """A zenoh session for mocap input (see module docstring).

    Raises ValueError for malformed or (without allow_remote) non-loopback endpoints, an
    unknown mode; zenoh.ZError if zenoh cannot open (e.g. a listen port in use).
    """
    if mode not in ("peer", "router", "client"):
        raise ValueError(f"mode expected 'peer', 'router' or 'client', got {mode!r}")
    if isinstance(connect, str) or isinstance(listen, str):
        raise ValueError(f"connect/listen expected sequences of endpoints, got {connect!r}, "
                         f"{listen!r}")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("connect/endpoints",
                     json.dumps([_check_endpoint(e, allow_remote) for e in connect]))
    cfg.insert_json5("listen/endpoints",
                     json.dumps([_check_endpoint(e, allow_remote) for e in listen]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(cfg)


class ZenohMocapSource:
    """Subscriber of `key_expr` (``key_style``, ``namespace``, ``domain_id``) on ``session``
    (see module docstring).

    Args:
        session: an open zenoh session (not closed by `close` unless opened by `open`).
        namespace: key prefix (default "mocap"); bodies are whatever the sender publishes.
        key_style: one of `KEY_STYLES` (default "ros2dds"); domain_id: ROS_DOMAIN_ID, the
            first key chunk of the rmw_zenoh styles.
        callback: called with each `PoseSample` on zenoh's thread; None = queue them.
        maxsize: queue bound (ignored with a callback).
        clock: arrival-time clock [s].

    Counters (read any time): received (payloads seen), delivered (samples: a NamedPoseArray
    payload yields one per pose), overflowed, callback_errors, malformed ({reason: count}, per
    payload), internal_errors (an exception other than `MalformedPoseError` while decoding:
    a bug, counted and dropped, never raised into zenoh), last_error (message of the last
    drop).
    """

    def __init__(self, session: zenoh.Session, *, namespace: str = NAMESPACE,
                 callback: Callable[[PoseSample], None] | None = None, maxsize: int = 256,
                 clock: Callable[[], float] = time.monotonic, key_style: str = "ros2dds",
                 domain_id: int = 0) -> None:
        if not isinstance(namespace, str) or not namespace or set("*$?#") & set(namespace) \
                or namespace.startswith("/") or namespace.endswith("/") or "//" in namespace:
            raise ValueError(f"namespace expected a zenoh key prefix like 'mocap', got "
                             f"{namespace!r}")
        if maxsize < 1:
            raise ValueError(f"maxsize expected >= 1, got {maxsize}")
        self.namespace = namespace
        self.key_style = key_style
        self.domain_id = domain_id
        self.key_expr = key_expr(key_style, namespace, domain_id)
        self._named = key_style in ("named_poses", "rmw_zenoh_named_poses")
        self._rmw = key_style == "rmw_zenoh"
        self._prefix_len = len(namespace) + 1 + (len(str(domain_id)) + 1 if self._rmw else 0)
        self._callback = callback
        self._clock = clock
        self._q: queue.Queue[PoseSample] = queue.Queue(maxsize=maxsize)
        self._lock = threading.Lock()
        self.received = self.delivered = self.overflowed = self.callback_errors = 0
        self.internal_errors = 0
        self._malformed = {r: 0 for r in MALFORMED_REASONS}
        self.last_error: str | None = None
        self._own_session: zenoh.Session | None = None
        self._sub: zenoh.Subscriber[None] | None = session.declare_subscriber(self.key_expr, self._on_sample)

    @classmethod
    def open(cls, *, connect=DEFAULT_CONNECT, allow_remote: bool = False,
             **kwargs) -> "ZenohMocapSource":
        """A source on its own `open_mocap_session` (closed by `close`)."""
        session = open_mocap_session(connect=connect, allow_remote=allow_remote)
        try:
            src = cls(session, **kwargs)
        except BaseException:
            session.close()
            raise
        src._own_session = session
        return src

    @property
    def malformed(self) -> dict[str, int]:
        with self._lock:
            return dict(self._malformed)

    def get(self, timeout: float | None = None) -> PoseSample | None:
        """The oldest queued sample, waiting up to ``timeout`` [s] (None = forever); None if
        none arrived in time."""
        try:
            return self._q.get(timeout=timeout)
        except queue.Empty:
            return None

    def drain(self) -> list[PoseSample]:
        """All queued samples, oldest first (non-blocking)."""
        out = []
        q = self._q
        while True:
            try:
                out.append(q.get_nowait())
            except queue.Empty:
                return out

    def close(self) -> None:
        """Undeclare the subscriber (idempotent); close the session if `open` made it."""
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None
        if self._own_session is not None:
            self._own_session.close()
            self._own_session = None

    def __enter__(self) -> "ZenohMocapSource":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _on_sample(self, sample: zenoh.Sample) -> None:
        """zenoh's callback (also called directly by the fuzz target with a stand-in sample:
        anything with ``key_expr`` and ``payload.to_bytes()``). Never raises."""
        try:
            self._on_sample_(sample)
        except Exception as exc:  # noqa: BLE001 - never raise into zenoh's thread
            with self._lock:
                self.internal_errors += 1
                self.last_error = f"internal error: {exc!r}"

    def _on_sample_(self, sample: zenoh.Sample) -> None:
        t = self._clock()
        key = str(sample.key_expr)
        with self._lock:
            self.received += 1
        try:
            if self._named:
                stamp, frame_id, poses = decode_named_pose_array(sample.payload.to_bytes())
            else:
                stamp, frame_id, p, q = decode_pose_stamped(sample.payload.to_bytes())
        except MalformedPoseError as exc:
            with self._lock:
                self._malformed[exc.reason] += 1
                self.last_error = f"{key}: {exc}"
            return
        if self._named:
            for name, p, q in poses:
                self._emit(PoseSample(key, name, stamp, frame_id, p, q, t))
            return
        body = key[self._prefix_len:].partition("/")[0] if self._rmw else key[self._prefix_len:-5]
        self._emit(PoseSample(key, body, stamp, frame_id, p, q, t))

    def _emit(self, s: PoseSample) -> None:
        key = s.key
        if self._callback is not None:
            try:
                self._callback(s)
            except Exception as exc:  # noqa: BLE001 - never let a user error kill zenoh's thread
                with self._lock:
                    self.callback_errors += 1
                    self.last_error = f"{key}: callback raised {exc!r}"
                return
        else:
            q_ = self._q
            while True:
                try:
                    q_.put_nowait(s)
                    break
                except queue.Full:
                    try:
                        q_.get_nowait()
                    except queue.Empty:
                        pass
                    with self._lock:
                        self.overflowed += 1
        with self._lock:
            self.delivered += 1
