"""The bridge's zenoh side: one PoseStamped per body per mocap frame on
``<namespace>/<body>/pose`` (DESIGN.md §6), with the publisher settings of the sim bridge's
mocap publisher (express, drop on congestion, real-time priority).

Frames: libmotioncapture hands over positions in the mocap system's world frame and
orientations of the rigid body's frame, both as the mocap software defines them. They are
published as they come, as world ENU / body FLU (REP-103): right for a z-up world (VICON,
Qualisys and OptiTrack with "Up Axis: Z" streaming, the usual lab set-up) and a body frame
defined x forward, z up. The companion (mocap.frame = "enu") then takes NED north = the
mocap's y, east = its x, down = -z; only the arena's heading differs from true north, which
the controller does not care about. No other world frame is offered (a y-up OptiTrack stream
must be switched to z-up in Motive). The only conversion here is the quaternion order,
(w, x, y, z) -> ROS (x, y, z, w), through `slungload_core.frames`.

Stamp: libmotioncapture gives no capture time, so header.stamp = receipt time (time.time,
epoch [s], read right after waitForNextFrame returned) minus ``system_latency`` [s]
(mocap.system_latency: the system's capture -> receipt latency, from its documentation or a
measurement; 0 = stamp on receipt). The load is a point: its position with the identity
orientation, as the sim bridge sends it.
"""

from __future__ import annotations

import math
from typing import Any

import zenoh

from companion.mocap.zenoh_source import open_mocap_session
from slungload_core import frames
from slungload_core.cdr import encode_pose_stamped

FRAME_ID = "world"
_IDENTITY_XYZW = (0.0, 0.0, 0.0, 1.0)
_QUAT_NORM_MIN = 0.5            # [-] below: the system's "no rotation" (zeros), not a pose


class BridgeSessionError(RuntimeError):
    """zenoh refused the bridge's session (e.g. the listen port is taken)."""


def open_bridge_session(listen: str, *, allow_remote: bool = False) -> zenoh.Session:
    """Peer session listening on ``listen`` (loopback unless allow_remote), multicast scouting
    off: `companion.mocap.zenoh_source.open_mocap_session`'s config, as a publisher."""
    try:
        return open_mocap_session(connect=(), listen=(listen,), mode="peer", allow_remote=allow_remote)
    except zenoh.ZError as exc:
        raise BridgeSessionError(f"zenoh could not listen on {listen} (mocap_bridge.listen): {exc}") from exc


def pose_payload(stamp_s: float, body: tuple[float, ...] | None, *, point: bool) -> bytes | None:
    """CDR PoseStamped of one body, or None if it is not a pose this frame (missing, non-finite,
    or, unless ``point``, a rotation of norm < 0.5).

    body: (px, py, pz, qw, qx, qy, qz) as libmotioncapture gives them (position [m] in the
    mocap's world = ENU, rotation ENU <- FLU, Hamilton w first); point: the load (orientation
    sent as identity); stamp_s: header stamp [s].
    """
    if body is None:
        return None
    p_enu = body[:3]
    if not all(map(math.isfinite, p_enu)):
        return None
    if point:
        return encode_pose_stamped(stamp_s, FRAME_ID, p_enu, _IDENTITY_XYZW)
    q_enu_flu_wxyz = body[3:7]
    if not all(map(math.isfinite, q_enu_flu_wxyz)) or math.hypot(*q_enu_flu_wxyz) < _QUAT_NORM_MIN:
        return None
    q_enu_flu_xyzw = frames.quat_xyzw_from_wxyz(q_enu_flu_wxyz).tolist()
    return encode_pose_stamped(stamp_s, FRAME_ID, p_enu, q_enu_flu_xyzw)


class PosePublisher:
    """Publishers of the vehicle's and the load's keys on ``session`` (not closed here).

    Args:
        namespace: key prefix (mocap.namespace); quad_body, load_body: the published body
            names (mocap.quad_body / mocap.load_body: what the companion subscribes).
        system_latency [s]: subtracted from the receipt time for the stamp.
    """

    def __init__(self, session: zenoh.Session, *, namespace: str, quad_body: str, load_body: str,
                 system_latency: float) -> None:
        self.quad_key = f"{namespace}/{quad_body}/pose"
        self.load_key = f"{namespace}/{load_body}/pose"
        self.system_latency = float(system_latency)
        opts: dict[str, Any] = dict(congestion_control=zenoh.CongestionControl.DROP,
                                    priority=zenoh.Priority.REAL_TIME, express=True)
        self._pub_quad = session.declare_publisher(self.quad_key, **opts)
        self._pub_load = session.declare_publisher(self.load_key, **opts)
        self.published = 0

    def publish(self, t_wall: float, quad: tuple[float, ...] | None,
                load: tuple[float, ...] | None) -> tuple[bool, bool]:
        """Publish one frame received at ``t_wall`` [s, epoch]; returns (quad sent, load sent)."""
        stamp = t_wall - self.system_latency
        pq = pose_payload(stamp, quad, point=False)
        pl = pose_payload(stamp, load, point=True)
        if pq is not None:
            self._pub_quad.put(pq)
            self.published += 1
        if pl is not None:
            self._pub_load.put(pl)
            self.published += 1
        return pq is not None, pl is not None

    def close(self) -> None:
        self._pub_quad.undeclare()
        self._pub_load.undeclare()
