"""The flight as Foxglove sees it: the log's records → a 3D scene and plot messages.

``SceneFeed`` turns the flight log's records (``flightlog_topics.TOPICS``: /state, /reference,
/control, /timing, /setpoint, /vehicle) into the messages of ``CHANNELS``, decimated to
``rate_hz``. The flight log's writer thread runs it (``FlightLog.derive``): the control step
only appends its records to the log's queue, as before; the scene is built, encoded once and
written to the MCAP file and handed to the live view (``companion.runtime.live``) off the loop.

Channels (the same names live and in the log, so ``configs/foxglove-layout.json`` serves both):

- ``/scene`` ``foxglove.SceneUpdate`` (protobuf): entities ``vehicle`` (a flat cube, body
  size 2 arm × 2 arm, with an arrow along the body's forward axis), ``load`` (a sphere),
  ``cable`` (a line vehicle → load), ``load_ref`` (the load's reference position, a translucent
  sphere), ``track`` (the load's last ``track_s`` seconds, a line strip sampled at
  ``TRACK_HZ``, sent at ``TRACK_HZ``) and ``path`` (the planned trajectory of the load, a line
  strip, sent with the first scene and every ``PATH_EVERY_S`` after it, so that a client that
  connects late or a replay that seeks still draws it).
- ``/tf`` ``foxglove.FrameTransforms`` (protobuf): ``world`` → ``vehicle``.
- ``/plots`` (JSON) and ``/health`` (JSON): numbers Foxglove's Plot panel plots; fields in
  ``flightlog_topics.SCENE_TOPICS``.

Frames. Foxglove's 3D panel is z-up: the ``world`` frame here is ENU (x east, y north, z up)
and ``vehicle`` is the body FLU frame (x forward, y left, z up), i.e. the mocap's own REP-103
frames; the project's NED/FRD values are converted once, through ``slungload_core.frames``.
The plot topics keep the log's frames (NED, FRD) and say so in their field names.

Time. Every message is stamped with the record's ``t`` [s, companion monotonic clock] (MCAP
``log_time``, the live server's log time and the scene entities' ``timestamp``).
"""

from __future__ import annotations

import collections
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from foxglove.messages import (
    ArrowPrimitive,
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    Timestamp,
    Vector3,
)

from companion.runtime.flightlog_topics import NS_PER_S, SCENE_TOPICS, encode_record, topic_schema
from companion.runtime.mission_types import Phase
from slungload_core.frames import p_enu_from_ned, quat_enu_flu_from_ned_frd, quat_xyzw_from_wxyz

WORLD, VEHICLE = "world", "vehicle"  # frame ids: world ENU, vehicle body FLU
TRACK_HZ = 10.0  # [Hz] the load's track: samples per second, and the track entity's send rate
PATH_EVERY_S = 5.0  # [s] the planned path is re-sent this often (late clients, seeking replays)
WINDOW_S = 1.0  # [s] window of the link and mocap rates in /health
PHASES: tuple[str, ...] = tuple(p.value for p in Phase)  # /plots phase_index: index here, -1 unknown


@dataclass(frozen=True, slots=True)
class DerivedChannel:
    """One channel of the scene: ``schema_encoding`` "protobuf" (``schema_data`` a
    FileDescriptorSet) or "jsonschema"; ``message_encoding`` "protobuf" or "json"."""

    topic: str
    schema_name: str
    schema_encoding: str
    schema_data: bytes
    message_encoding: str


def _json_channel(topic: str) -> DerivedChannel:
    import json

    s = topic_schema(topic)
    return DerivedChannel(topic, s["title"], "jsonschema", json.dumps(s).encode(), "json")


def _proto_channel(topic: str, cls) -> DerivedChannel:
    s = cls.get_schema()
    return DerivedChannel(topic, s.name, s.encoding, bytes(s.data), "protobuf")


CHANNELS: tuple[DerivedChannel, ...] = (
    _proto_channel("/scene", SceneUpdate),
    _proto_channel("/tf", FrameTransforms),
    *(_json_channel(topic) for topic in SCENE_TOPICS),
)
TOPIC_NAMES: tuple[str, ...] = tuple(c.topic for c in CHANNELS)

_C_VEHICLE = Color(r=0.2, g=0.5, b=1.0, a=0.9)
_C_ARROW = Color(r=1.0, g=0.3, b=0.2, a=1.0)
_C_LOAD = Color(r=1.0, g=0.6, b=0.0, a=1.0)
_C_REF = Color(r=0.1, g=0.9, b=0.3, a=0.5)
_C_CABLE = Color(r=0.9, g=0.9, b=0.9, a=1.0)
_C_TRACK = Color(r=1.0, g=0.85, b=0.1, a=1.0)
_C_PATH = Color(r=0.1, g=0.8, b=0.3, a=0.6)
_Q_ID = Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)


def _vec(v) -> tuple[float, float, float] | None:
    """A finite 3-vector from a record's field, or None (missing, null, not finite)."""
    if v is None:
        return None
    try:
        x, y, z = (float(c) for c in v)
    except (TypeError, ValueError):
        return None
    return (x, y, z) if math.isfinite(x + y + z) else None


def _num(v) -> float | None:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else None


def _stamp(t: float) -> Timestamp:
    ns = max(int(round(t * NS_PER_S)), 0)
    return Timestamp(sec=ns // NS_PER_S, nsec=ns % NS_PER_S)


def _p3(p_enu) -> Point3:
    return Point3(x=float(p_enu[0]), y=float(p_enu[1]), z=float(p_enu[2]))


def _enu(p_ned) -> tuple[float, float, float]:
    x, y, z = p_enu_from_ned(p_ned)
    return (float(x), float(y), float(z))


class SceneFeed:
    """Records in, encoded scene and plot messages out (module docstring).

    Args:
        rate_hz: scene, /tf, /plots and /health messages per second [Hz] (``[live] rate_hz``).
        track_s: length of the load's drawn track [s] (``[live] track_s``).
        path_ned: the load's planned path, shape (N, 3) NED [m], or None (no ``path`` entity).
        link_budget_bytes_s: the link's byte budget [B/s] (``[link] budget_bytes_s``) for /health.
        arm_length: the vehicle's arm [m] (the cube's half width).
        load_size_m: the load sphere's diameter [m].

    ``feed(topic, t, record)`` returns ``[(topic, t, bytes)]``, usually empty: messages go out on
    the /setpoint record (the last of a control step) once ``1/rate_hz`` has passed since the
    last ones. Counters: ``records`` fed, ``emitted`` batches, ``messages`` returned.
    """

    CHANNELS = CHANNELS

    def __init__(self, *, rate_hz: float, track_s: float, path_ned: Sequence | np.ndarray | None = None,
                 link_budget_bytes_s: float | None = None, arm_length: float = 0.11,
                 load_size_m: float = 0.06) -> None:
        if not (rate_hz > 0.0 and math.isfinite(rate_hz)):
            raise ValueError(f"live.rate_hz: expected a finite number > 0 [Hz], got {rate_hz!r}")
        if not (track_s > 0.0 and math.isfinite(track_s)):
            raise ValueError(f"live.track_s: expected a finite number > 0 [s], got {track_s!r}")
        self.period = 1.0 / rate_hz
        self.track_dt = 1.0 / TRACK_HZ
        self._track: collections.deque = collections.deque(maxlen=max(2, int(round(track_s * TRACK_HZ)) + 1))
        self._path = None if path_ned is None else [_p3(_enu(p)) for p in np.asarray(path_ned, float)]
        self.budget = link_budget_bytes_s
        self.arm = float(arm_length)
        self.load_size = float(load_size_m)
        self._state: dict | None = None
        self._control: dict | None = None
        self._ref: dict | None = None
        self._timing: dict | None = None
        self._vehicle: dict | None = None
        self._sent: collections.deque = collections.deque()  # (t, bytes) of setpoints sent
        self._frames: collections.deque = collections.deque()  # t of steps on a mocap frame
        self._t0: float | None = None
        self._overruns = 0
        self._next = -math.inf
        self._next_track = -math.inf
        self._next_track_send = -math.inf
        self._next_path = -math.inf
        self.records = self.emitted = self.messages = 0

    def feed(self, topic: str, t: float, record: dict) -> list[tuple[str, float, bytes]]:
        self.records += 1
        if topic == "/state":
            self._state = record
            p_L = _vec(record.get("p_L_ned"))
            if p_L is not None and t >= self._next_track:
                self._track.append(_p3(_enu(p_L)))
                self._next_track = t + self.track_dt
        elif topic == "/control":
            self._control = record
        elif topic == "/reference":
            self._ref = record
        elif topic == "/timing":
            self._timing = record
            if record.get("arrival_to_send_s") is not None:
                self._frames.append(t)
            if record.get("overrun"):
                self._overruns += 1
        elif topic == "/vehicle":
            self._vehicle = record
        elif topic == "/setpoint":
            if self._t0 is None:
                self._t0 = t
            if record.get("sent"):
                self._sent.append((t, int(record.get("bytes") or 0)))
            if t >= self._next:  # on average rate_hz; after a gap (no steps) it starts afresh
                nxt = self._next + self.period
                self._next = nxt if nxt > t - self.period else t + self.period
                return self._emit(t)
        return []

    # --- the messages ----------------------------------------------------------------------

    def _emit(self, t: float) -> list[tuple[str, float, bytes]]:
        # time.sleep(0) between the pieces releases the GIL: the control loop, if it waits for it,
        # gets it after one piece (tens of µs), not after the whole batch
        out: list[tuple[str, float, bytes]] = []
        st = self._state
        if st is not None:
            scene, tf = self._scene(t, st)
            time.sleep(0)
            if scene is not None:
                out.append(("/scene", t, scene.encode()))
            if tf is not None:
                out.append(("/tf", t, tf.encode()))
            time.sleep(0)
        out.append(("/plots", t, encode_record(self._plots(t))))
        out.append(("/health", t, encode_record(self._health(t))))
        self.emitted += 1
        self.messages += len(out)
        return out

    def _scene(self, t: float, st: dict) -> tuple[SceneUpdate | None, FrameTransforms | None]:
        stamp = _stamp(t)
        ents = []
        tf = None
        p_Q, p_L = _vec(st.get("p_Q_ned")), _vec(st.get("p_L_ned"))
        quat = st.get("quat_ned_frd")
        if p_Q is not None and quat is not None and all(c is not None for c in quat):
            q_xyzw = quat_xyzw_from_wxyz(quat_enu_flu_from_ned_frd(quat))
            rot = Quaternion(x=float(q_xyzw[0]), y=float(q_xyzw[1]), z=float(q_xyzw[2]), w=float(q_xyzw[3]))
            pq = _enu(p_Q)
            pos = Vector3(x=pq[0], y=pq[1], z=pq[2])
            tf = FrameTransforms(transforms=[FrameTransform(
                timestamp=stamp, parent_frame_id=WORLD, child_frame_id=VEHICLE, translation=pos, rotation=rot)])
            pose = Pose(position=pos, orientation=rot)
            a = self.arm
            ents.append(SceneEntity(
                timestamp=stamp, frame_id=WORLD, id="vehicle",
                cubes=[CubePrimitive(pose=pose, size=Vector3(x=2 * a, y=2 * a, z=0.04), color=_C_VEHICLE)],
                arrows=[ArrowPrimitive(pose=pose, shaft_length=1.5 * a, shaft_diameter=0.015, head_length=0.05,
                                       head_diameter=0.04, color=_C_ARROW)]))
        if p_L is not None:
            pl = _enu(p_L)
            ents.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="load", spheres=[SpherePrimitive(
                pose=Pose(position=Vector3(x=pl[0], y=pl[1], z=pl[2]), orientation=_Q_ID),
                size=Vector3(x=self.load_size, y=self.load_size, z=self.load_size), color=_C_LOAD)]))
            if p_Q is not None:
                ents.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="cable", lines=[LinePrimitive(
                    type=LinePrimitiveLineType.LineStrip, points=[_p3(_enu(p_Q)), _p3(pl)], thickness=0.008,
                    scale_invariant=False, color=_C_CABLE)]))
        ref = _vec(self._ref.get("p_L_ref_ned")) if self._ref is not None else None
        if ref is not None:
            pr = _enu(ref)
            s = 0.8 * self.load_size
            ents.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="load_ref", spheres=[SpherePrimitive(
                pose=Pose(position=Vector3(x=pr[0], y=pr[1], z=pr[2]), orientation=_Q_ID),
                size=Vector3(x=s, y=s, z=s), color=_C_REF)]))
        time.sleep(0)  # (the GIL: see _emit)
        if t >= self._next_track_send and len(self._track) >= 2:
            self._next_track_send = t + self.track_dt
            ents.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="track", lines=[LinePrimitive(
                type=LinePrimitiveLineType.LineStrip, points=list(self._track), thickness=0.01,
                scale_invariant=False, color=_C_TRACK)]))
        if self._path and t >= self._next_path:
            self._next_path = t + PATH_EVERY_S
            ents.append(SceneEntity(timestamp=stamp, frame_id=WORLD, id="path", lines=[LinePrimitive(
                type=LinePrimitiveLineType.LineStrip, points=self._path, thickness=0.006,
                scale_invariant=False, color=_C_PATH)]))
        return (SceneUpdate(entities=ents) if ents else None), tf

    def _plots(self, t: float) -> dict:
        st, c = self._state or {}, self._control or {}
        e_x = _vec(c.get("e_x"))
        load_err = math.sqrt(sum(v * v for v in e_x)) if e_x is not None else None
        if load_err is None and self._ref is not None:  # no controller output: against the reference
            p, r = _vec(st.get("p_L_ned")), _vec(self._ref.get("p_L_ref_ned"))
            if p is not None and r is not None:
                load_err = math.dist(p, r)
        q, q_d = _vec(st.get("q")), _vec(c.get("q_d"))
        cable_err = None
        if q is not None and q_d is not None:
            cable_err = math.acos(max(-1.0, min(1.0, sum(a * b for a, b in zip(q, q_d, strict=True)))))
        phase = str(c.get("phase") or st.get("phase") or "")
        return {"t": t, "phase": phase, "phase_index": PHASES.index(phase) if phase in PHASES else -1,
                "load_err_m": load_err, "e_x_ned": list(e_x) if e_x is not None else None,
                "cable_err_rad": cable_err, "psi_att": _num(c.get("psi_att")),
                "thrust_n": _num(c.get("thrust_n")), "thrust_norm": _num(c.get("thrust_norm")),
                "omega_frd": _vec(st.get("omega_frd")), "omega_cmd_frd": _vec(c.get("omega_cmd_frd")),
                "taut": bool(c.get("taut", False))}

    def _health(self, t: float) -> dict:
        lo = t - WINDOW_S
        while self._sent and self._sent[0][0] < lo:
            self._sent.popleft()
        while self._frames and self._frames[0] < lo:
            self._frames.popleft()
        span = WINDOW_S if self._t0 is not None and t - self._t0 >= WINDOW_S else None  # null: not a full window yet
        sent_bytes = sum(b for _, b in self._sent)
        bytes_s = sent_bytes / span if span else None
        tm, veh = self._timing or {}, self._vehicle or {}
        age = _num(tm.get("frame_age_s"))
        comp, a2s = _num(tm.get("compute_s")), _num(tm.get("arrival_to_send_s"))
        budget = self.budget
        return {"t": t, "link_rate_hz": len(self._sent) / span if span else None, "link_bytes_s": bytes_s,
                "link_budget_bytes_s": budget,
                "link_budget_use": (bytes_s / budget) if (bytes_s is not None and budget) else None,
                "link_alive": bool(veh.get("link_alive", False)), "armed": bool(veh.get("armed", False)),
                "mocap_rate_hz": len(self._frames) / span if span else None,
                "mocap_age_ms": age * 1e3 if age is not None else None,
                "compute_ms": comp * 1e3 if comp is not None else None,
                "arrival_to_send_ms": a2s * 1e3 if a2s is not None else None, "overruns": self._overruns}


def path_of(trajectory, *, points: int = 400) -> np.ndarray:
    """The load's planned path [m, NED], shape (points, 3): ``trajectory.sample(t)`` over
    [0, ``trajectory.duration``] (the track is the trajectory shifted in time only)."""
    duration = float(getattr(trajectory, "duration", 0.0) or 0.0)
    if not (duration > 0.0 and math.isfinite(duration)):
        return np.zeros((0, 3))
    ts = np.linspace(0.0, duration, points)
    return np.array([np.asarray(trajectory.sample(float(t)).p_ned_derivs[0], float) for t in ts])
