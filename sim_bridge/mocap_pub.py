"""The bridge's mocap publisher: one vehicle's quadrotor pose and load position on zenoh, as a
ROS 2 mocap driver looks through zenoh-bridge-ros2dds (DESIGN.md §6).

Keys ``<namespace>/<body>/pose``, bodies ``quad`` and ``load`` for vehicle 0, ``quad<i>`` and
``load<i>`` for vehicle i > 0 (defaults: namespace ``mocap``). Payload
``geometry_msgs/msg/PoseStamped``, CDR little endian, byte-for-byte as rosbags' ROS 2 Humble
typestore serializes it (`_PoseEncoder`): header.stamp = capture time [s] (+ an optional
constant offset, e.g. to stamp in epoch time), frame_id ``"world"``, pose in world ENU / body
FLU (REP-103). The load is a point: its position with the identity orientation. Publishers:
express, drop on congestion, real-time priority.

Frames: the NED->ENU and NED/FRD->ENU/FLU maps are `slungload_core.frames` (the only place with
them). Its functions take numpy arrays, whose per-call overhead dominates at this size, so at
import the linear maps are read off those functions on the basis vectors and applied here with
plain floats; `tests/unit/mocap/test_mocap_pub.py` checks the two agree on random inputs.

Cost: see `MocapPublisher.publish`.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import zenoh

from sim_bridge.zenoh_session import (
    FaultListener,  # noqa: F401 - re-exported (zenoh_session's docstring)
    check_namespace,
)
from slungload_core import frames
from slungload_core.cdr import pose_stamped_layout, stamp_from_seconds

NAMESPACE = "mocap"
FRAME_ID = "world"
_isfinite = math.isfinite
_ndarray = np.ndarray


def _probe(fn, n: int) -> tuple[tuple[float, ...], ...]:
    """Rows of the matrix of the linear map ``fn`` (R^n -> R^n), read off the basis."""
    cols = [np.asarray(fn(np.eye(n)[j]), dtype=float).tolist() for j in range(n)]
    return tuple(tuple(cols[j][i] for j in range(n)) for i in range(n))


# p_enu = M_P p_ned;  q_enu_flu (x, y, z, w) = M_Q q_ned_frd (w, x, y, z)
_M_P = _probe(frames.p_enu_from_ned, 3)
_M_Q = _probe(lambda q: frames.quat_xyzw_from_wxyz(frames.quat_enu_flu_from_ned_frd(q)), 4)


def p_enu_from_ned(p_ned) -> tuple[float, float, float]:
    """World position NED -> ENU as a float tuple (== `slungload_core.frames.p_enu_from_ned`)."""
    a, b, c = p_ned
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = _M_P
    return (m00 * a + m01 * b + m02 * c, m10 * a + m11 * b + m12 * c, m20 * a + m21 * b + m22 * c)


def quat_xyzw_enu_flu_from_ned_frd(q_ned_frd) -> tuple[float, float, float, float]:
    """Attitude (w, x, y, z) NED/FRD -> ROS (x, y, z, w) ENU/FLU as a float tuple
    (== `frames.quat_xyzw_from_wxyz(frames.quat_enu_flu_from_ned_frd(q))`)."""
    a, b, c, d = q_ned_frd
    r0, r1, r2, r3 = _M_Q
    return (r0[0] * a + r0[1] * b + r0[2] * c + r0[3] * d,
            r1[0] * a + r1[1] * b + r1[2] * c + r1[3] * d,
            r2[0] * a + r2[1] * b + r2[2] * c + r2[3] * d,
            r3[0] * a + r3[1] * b + r3[2] * c + r3[3] * d)


def body_names(index: int = 0) -> tuple[str, str]:
    """(quad body, load body) of vehicle ``index``: ("quad", "load"), ("quad1", "load1"), ..."""
    if isinstance(index, bool) or not isinstance(index, int) or index < 0:
        raise ValueError(f"vehicle index expected an int >= 0, got {index!r}")
    sfx = str(index) if index else ""
    return f"quad{sfx}", f"load{sfx}"


def pose_key(namespace: str, body: str) -> str:
    """``<namespace>/<body>/pose``, validated as a plain (wildcard-free) zenoh key."""
    key = f"{check_namespace(namespace)}/{body}/pose"
    zenoh.KeyExpr(key)                                  # zenoh's own check, raises on error
    return key


class _PoseEncoder:
    """PoseStamped CDR (little endian) for one frame_id: the layout of
    `slungload_core.cdr` (the one place the wire format is written down), with the validation
    hoisted out of the per-frame path (the publisher checks finiteness itself).
    Not rosbags' own serializer: its dataclass constructions and generated code per message
    cost many times more at 100 Hz (cold caches).
    """

    __slots__ = ("_pack", "_fid", "_n")

    def __init__(self, frame_id: str) -> None:
        st, fid = pose_stamped_layout(frame_id)
        self._pack = st.pack
        self._fid, self._n = fid, len(fid)

    def encode(self, sec: int, nsec: int, p: tuple, q: tuple) -> bytes:
        return self._pack(b"\x00\x01\x00\x00", sec, nsec, self._n, self._fid,
                          p[0], p[1], p[2], q[0], q[1], q[2], q[3])


_IDENTITY_XYZW = (0.0, 0.0, 0.0, 1.0)


class MocapPublisher:
    """Publishes vehicle ``index``'s quad pose and load position on ``session``.

    Args:
        session: an open zenoh session (`sim_bridge.zenoh_session.open_session`); not closed
            by `close`.
        namespace: key prefix (default "mocap"); index: vehicle number (bodies `body_names`).
        frame_id: header frame id [-]; stamp_offset: added to t_capture for the stamp [s].

    Attributes:
        published: PoseStamped messages put on the wire (2 per frame, 1 if the load is hidden).
        frames: publish() calls that published; occluded: frames without the load;
        rejected: frames not published because an input was non-finite or of the wrong size
            (never raised into the bridge loop); last_error: the reason of the last one.
    """

    __slots__ = ("namespace", "index", "frame_id", "stamp_offset", "quad_key", "load_key",
                 "_enc", "_pub_quad", "_pub_load", "published", "frames", "occluded",
                 "rejected", "last_error", "_closed")

    def __init__(self, session: zenoh.Session, *, namespace: str = NAMESPACE, index: int = 0,
                 frame_id: str = FRAME_ID, stamp_offset: float = 0.0) -> None:
        quad, load = body_names(index)
        self.quad_key, self.load_key = pose_key(namespace, quad), pose_key(namespace, load)
        self._enc = _PoseEncoder(frame_id)
        if not _isfinite(stamp_offset):
            raise ValueError(f"stamp_offset expected finite seconds, got {stamp_offset!r}")
        self.namespace, self.index = namespace, index
        self.frame_id, self.stamp_offset = frame_id, float(stamp_offset)
        opts: dict[str, Any] = dict(congestion_control=zenoh.CongestionControl.DROP,
                    priority=zenoh.Priority.REAL_TIME, express=True)
        self._pub_quad = session.declare_publisher(self.quad_key, **opts)
        self._pub_load = session.declare_publisher(self.load_key, **opts)
        self.published = self.frames = self.occluded = self.rejected = 0
        self.last_error: str | None = None
        self._closed = False

    def publish(self, t_capture: float, p_quad_ned, quat_ned_frd, p_load_ned, *,
                load_visible: bool = True) -> None:
        """Publish one mocap frame captured at ``t_capture`` [s] (the bridge's clock).

        Args:
            p_quad_ned: quad position [m] NED, 3 numbers; quat_ned_frd: attitude (w, x, y, z)
                NED<-FRD, published as given (the plant keeps it unit);
            p_load_ned: load position [m] NED; load_visible: False = occluded, the load is
                not published this frame (what a real mocap does with a lost marker).

        Non-finite or mis-sized inputs publish nothing and count in ``rejected``.

        Cost, both bodies: the two zenoh puts are most of it; our part (conversion, checks,
        two encodes) is plain-float arithmetic. tests/sitl/test_mocap_pubsub.py prints the
        figures of its run; measured ones are in BENCHMARKS.md (SITL bridge).

        Raises:
            RuntimeError: after `close`.
        """
        if self._closed:
            raise RuntimeError(f"MocapPublisher({self.quad_key}, {self.load_key}) is closed")
        if p_quad_ned.__class__ is _ndarray:                 # numpy scalars: slow scalar math
            p_quad_ned = p_quad_ned.tolist()
        if quat_ned_frd.__class__ is _ndarray:
            quat_ned_frd = quat_ned_frd.tolist()
        if p_load_ned.__class__ is _ndarray:
            p_load_ned = p_load_ned.tolist()
        try:
            stamp = t_capture + self.stamp_offset
            if not _isfinite(stamp):
                raise ValueError(f"t_capture expected finite, got {t_capture!r}")
            sec, nsec = stamp_from_seconds(stamp)
            pq = p_enu_from_ned(p_quad_ned)
            qq = quat_xyzw_enu_flu_from_ned_frd(quat_ned_frd)
            pl = p_enu_from_ned(p_load_ned) if load_visible else (0.0, 0.0, 0.0)
            x, y, z = pq
            a, b, c, d = qq
            u, v, w = pl
            if not (_isfinite(x) and _isfinite(y) and _isfinite(z) and _isfinite(a)
                    and _isfinite(b) and _isfinite(c) and _isfinite(d) and _isfinite(u)
                    and _isfinite(v) and _isfinite(w)):
                raise ValueError(f"non-finite pose: p_quad_ned={p_quad_ned!r}, "
                                 f"quat_ned_frd={quat_ned_frd!r}, p_load_ned={p_load_ned!r}")
        except (TypeError, ValueError) as exc:
            self.rejected += 1
            self.last_error = f"frame at t={t_capture!r} not published: {exc}"
            return
        enc = self._enc.encode
        self._pub_quad.put(enc(sec, nsec, pq, qq))
        self.published += 1
        if load_visible:
            self._pub_load.put(enc(sec, nsec, pl, _IDENTITY_XYZW))
            self.published += 1
        else:
            self.occluded += 1
        self.frames += 1

    def publish_sample(self, sample, *, load_visible: bool = True) -> None:
        """`publish` for a `sim_bridge.impairments.MocapSample` (what MocapSampler delivers)."""
        self.publish(sample.t_capture, sample.p_quad_ned, sample.quat_ned_frd, sample.p_load_ned,
                     load_visible=load_visible)

    @property
    def subscribed(self) -> bool:
        """True if both keys have a matching subscriber right now (for the status line).

        zenoh 1.10 reports the match a few ms before the subscriber's route is in place: the
        first frame(s) after a subscriber appears can still be lost (measured: the first put
        right after matching is lost about half the time on loopback).
        """
        return (not self._closed and self._pub_quad.matching_status
                and self._pub_load.matching_status)

    def close(self) -> None:
        """Undeclare both publishers (idempotent); the session is the caller's."""
        if not self._closed:
            self._closed = True
            self._pub_quad.undeclare()
            self._pub_load.undeclare()
