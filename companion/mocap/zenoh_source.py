"""Mocap input over zenoh: subscribes ``<namespace>/*/pose`` and delivers decoded PoseStamped
samples, stamped on arrival, to a callback or a bounded queue (DESIGN.md §6).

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

import ipaddress
import json
import queue
import threading
import time
from dataclasses import dataclass
from typing import Callable

import zenoh

from slungload_core.cdr import MALFORMED_REASONS, MalformedPoseError, decode_pose_stamped

DEFAULT_CONNECT = ("tcp/127.0.0.1:7447",)
NAMESPACE = "mocap"


@dataclass(frozen=True, slots=True)
class PoseSample:
    """One decoded mocap message, in the sender's frames.

    key: zenoh key ``<namespace>/<body>/pose``; body: its middle chunk;
    stamp_s: header stamp = capture time [s] (sender's clock); frame_id: header frame id;
    p_enu: position [m] (x, y, z) world ENU; q_enu_flu_xyzw: orientation (x, y, z, w) ENU<-FLU
    as sent (identity for a point body such as the load); t_arrival: arrival time [s] on the
    source's clock (default time.monotonic).
    """

    key: str
    body: str
    stamp_s: float
    frame_id: str
    p_enu: tuple[float, float, float]
    q_enu_flu_xyzw: tuple[float, float, float, float]
    t_arrival: float


def _check_endpoint(endpoint: str, allow_remote: bool) -> str:
    proto, sep, addr = str(endpoint).partition("/")
    host, sep2, port = addr.rpartition(":")
    host = host[1:-1] if host.startswith("[") and host.endswith("]") else host
    try:
        ip = ipaddress.ip_address(host)
    except ValueError:
        ip = None
    if (not sep or proto not in ("tcp", "udp") or not sep2 or not port.isdigit()
            or int(port) > 65535 or ip is None):
        raise ValueError(f"endpoint expected '<tcp|udp>/<ip>:<port>', got {endpoint!r}")
    if not allow_remote and not ip.is_loopback:
        raise ValueError(f"endpoint expected a loopback address (127.0.0.0/8 or [::1]; "
                         f"allow_remote=True for an arena host), got {endpoint!r}")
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
    """Subscriber of ``<namespace>/*/pose`` on ``session`` (see module docstring).

    Args:
        session: an open zenoh session (not closed by `close` unless opened by `open`).
        namespace: key prefix (default "mocap"); bodies are whatever the sender publishes.
        callback: called with each `PoseSample` on zenoh's thread; None = queue them.
        maxsize: queue bound (ignored with a callback).
        clock: arrival-time clock [s].

    Counters (read any time): received (payloads seen), delivered, overflowed,
    callback_errors, malformed ({reason: count}), last_error (message of the last drop).
    """

    def __init__(self, session: zenoh.Session, *, namespace: str = NAMESPACE,
                 callback: Callable[[PoseSample], None] | None = None, maxsize: int = 256,
                 clock: Callable[[], float] = time.monotonic) -> None:
        if not isinstance(namespace, str) or not namespace or set("*$?#") & set(namespace) \
                or namespace.startswith("/") or namespace.endswith("/") or "//" in namespace:
            raise ValueError(f"namespace expected a zenoh key prefix like 'mocap', got "
                             f"{namespace!r}")
        if maxsize < 1:
            raise ValueError(f"maxsize expected >= 1, got {maxsize}")
        self.namespace = namespace
        self.key_expr = f"{namespace}/*/pose"
        self._prefix_len = len(namespace) + 1
        self._callback = callback
        self._clock = clock
        self._q: queue.Queue[PoseSample] = queue.Queue(maxsize=maxsize)
        self._lock = threading.Lock()
        self.received = self.delivered = self.overflowed = self.callback_errors = 0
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
        t = self._clock()
        key = str(sample.key_expr)
        with self._lock:
            self.received += 1
        try:
            stamp, frame_id, p, q = decode_pose_stamped(sample.payload.to_bytes())
        except MalformedPoseError as exc:
            with self._lock:
                self._malformed[exc.reason] += 1
                self.last_error = f"{key}: {exc}"
            return
        s = PoseSample(key, key[self._prefix_len:-5], stamp, frame_id, p, q, t)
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
