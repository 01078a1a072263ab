"""The bridge's zenoh session (DESIGN.md §6) and its run-time control input, the fault key.

Session: peer mode by default, multicast scouting off, explicit loopback endpoints only
(``tcp/127.0.0.1:7447`` listened on by default); ``mode="router"`` for fleets (several
bridges and companions meeting at one process), ``"client"`` to attach to someone else's
router. Every endpoint must be ``tcp/`` or ``udp/`` on a loopback IP literal (127.0.0.0/8 or
[::1]); the bridge never listens on or connects to any other address.

Fault key ``<namespace>/sim/fault``: `FaultListener` decodes small JSON objects
``{"kind": "...", "duration": s, ...}`` into a bounded queue that the bridge loop empties with
`FaultListener.drain` (alias ``poll``; no callback into the loop thread). It checks form only:
``kind`` a non-empty string, ``duration`` (optional) a finite number >= 0 [s], no NaN/inf
anywhere, at most `FAULT_MAX_BYTES`; what a kind means is the bridge's business. Rejections
are counted by reason in `FaultListener.rejected`. `publish_fault` is the matching sender
(tests, tools). `FaultListener` is also importable from `sim_bridge.mocap_pub`.
"""

from __future__ import annotations

import ipaddress
import json
import math
import queue
import threading

import zenoh

DEFAULT_LISTEN = ("tcp/127.0.0.1:7447",)
MODES = ("peer", "router", "client")
FAULT_MAX_BYTES = 4096
FAULT_QUEUE_SIZE = 64
FAULT_REJECT_REASONS = ("too_large", "utf8", "json", "not_object", "kind", "duration",
                        "non_finite", "overflow")
_PROTOCOLS = ("tcp", "udp")


class ZenohSessionError(RuntimeError):
    """zenoh refused to open the session (e.g. the listen port is taken)."""


def check_loopback_endpoint(endpoint: str) -> str:
    """Validate ``tcp/<loopback ip>:<port>`` (or udp; IPv6 as ``[::1]``) and return it.

    Raises ValueError saying what was expected and what arrived.
    """
    if not isinstance(endpoint, str):
        raise ValueError(f"endpoint expected a str like 'tcp/127.0.0.1:7447', got {endpoint!r}")
    proto, sep, addr = endpoint.partition("/")
    if not sep or proto not in _PROTOCOLS:
        raise ValueError(f"endpoint expected '<tcp|udp>/<loopback ip>:<port>', got {endpoint!r}")
    host, sep, port = addr.rpartition(":")
    if host.startswith("[") and host.endswith("]"):
        host = host[1:-1]
    try:
        ip = ipaddress.ip_address(host)
        port_n = int(port)
    except ValueError:
        ip, port_n = None, -1
    if not sep or ip is None or not 0 <= port_n <= 65535 or not port.isdigit():
        raise ValueError(f"endpoint expected '<tcp|udp>/<loopback ip>:<port 0-65535>', got "
                         f"{endpoint!r}")
    if not ip.is_loopback:
        raise ValueError(f"endpoint expected a loopback address (127.0.0.0/8 or [::1]), got "
                         f"{endpoint!r}")
    return endpoint


def session_config(*, listen=DEFAULT_LISTEN, connect=(), mode: str = "peer") -> zenoh.Config:
    """The zenoh Config for `open_session` (see there); exposed for inspection and tests."""
    if mode not in MODES:
        raise ValueError(f"mode expected one of {MODES}, got {mode!r}")
    if isinstance(listen, str) or isinstance(connect, str):
        raise ValueError(f"listen/connect expected sequences of endpoints, got {listen!r}, "
                         f"{connect!r}")
    listen = [check_loopback_endpoint(e) for e in listen]
    connect = [check_loopback_endpoint(e) for e in connect]
    if mode == "client" and listen:
        raise ValueError(f"mode 'client' cannot listen, got listen={listen}")
    if mode == "client" and not connect:
        raise ValueError("mode 'client' needs a router to connect to, got connect=()")
    cfg = zenoh.Config()
    cfg.insert_json5("mode", json.dumps(mode))
    cfg.insert_json5("listen/endpoints", json.dumps(listen))
    cfg.insert_json5("connect/endpoints", json.dumps(connect))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


def open_session(*, listen=DEFAULT_LISTEN, connect=(), mode: str = "peer") -> zenoh.Session:
    """Open the bridge's zenoh session.

    Args:
        listen: endpoints to listen on (loopback only); default ``("tcp/127.0.0.1:7447",)``.
        connect: endpoints to connect to (loopback only), e.g. a router; a peer that cannot
            reach them yet keeps retrying in the background.
        mode: ``"peer"`` | ``"router"`` | ``"client"``.

    Raises:
        ValueError: a non-loopback or malformed endpoint, an unknown mode.
        ZenohSessionError: zenoh failed to open (e.g. "Address already in use").
    """
    cfg = session_config(listen=listen, connect=connect, mode=mode)
    try:
        return zenoh.open(cfg)
    except zenoh.ZError as exc:
        raise ZenohSessionError(f"zenoh session (mode {mode}, listen {list(listen)}, connect "
                                f"{list(connect)}) failed to open: {exc}") from exc


def check_namespace(namespace: str) -> str:
    """A key prefix like ``mocap`` or ``arena/mocap``: no wildcards or empty chunks."""
    if (not isinstance(namespace, str) or not namespace or set("*$?#") & set(namespace)
            or "//" in namespace or namespace.startswith("/") or namespace.endswith("/")):
        raise ValueError(f"namespace expected a zenoh key prefix like 'mocap' or 'arena/mocap' "
                         f"(no wildcards, no empty chunks), got {namespace!r}")
    zenoh.KeyExpr(namespace)                            # zenoh's own check, raises on error
    return namespace


def fault_key(namespace: str = "mocap") -> str:
    """``<namespace>/sim/fault``."""
    return f"{check_namespace(namespace)}/sim/fault"


def publish_fault(session: zenoh.Session, fault: dict, *, namespace: str = "mocap") -> None:
    """Send one fault object (checked like the listener checks it) on the fault key; rare
    control messages, so blocking on congestion rather than dropping."""
    payload = json.dumps(fault, allow_nan=False).encode()
    _parse_fault(payload)                         # raises MalformedFaultError on a bad object
    session.put(fault_key(namespace), payload, congestion_control=zenoh.CongestionControl.BLOCK)


class FaultListener:
    """Subscribes ``<namespace>/sim/fault`` and queues parsed fault dicts for the bridge.

    Thread model: zenoh calls `_on_sample` on its own thread; the bridge loop calls `drain`
    (non-blocking, cheap when empty: one ``queue.Queue.empty`` check).

    ``key`` / ``parse`` / ``reasons`` make it the listener of another control key of the same
    kind (`battery_swap_listener`): ``parse(payload) -> dict`` raising `MalformedFaultError`.

    Attributes:
        received: payloads seen; accepted: dicts queued.
        rejected: {reason: count} for reasons in `FAULT_REJECT_REASONS` ("overflow" = parsed
            but the queue of `maxsize` was full; the newest is dropped).
        last_error: message of the last rejection (for the bridge's log), or None.
    """

    def __init__(self, session: zenoh.Session, namespace: str = "mocap", *,
                 maxsize: int = FAULT_QUEUE_SIZE, key: str | None = None, parse=None,
                 reasons: tuple[str, ...] = FAULT_REJECT_REASONS) -> None:
        self.key = fault_key(namespace) if key is None else key
        self._parse = _parse_fault if parse is None else parse
        self._q: queue.Queue[dict] = queue.Queue(maxsize=maxsize)
        self._lock = threading.Lock()
        self.received = 0
        self.accepted = 0
        self._rejected = {r: 0 for r in (*reasons, "overflow")}
        self.last_error: str | None = None
        self._sub: zenoh.Subscriber[None] | None = session.declare_subscriber(self.key, self._on_sample)

    @property
    def rejected(self) -> dict[str, int]:
        with self._lock:
            return dict(self._rejected)

    def drain(self) -> list[dict]:
        """All faults received since the last call, in arrival order (empty list if none)."""
        q = self._q
        if q.empty():
            return []
        out = []
        while True:
            try:
                out.append(q.get_nowait())
            except queue.Empty:
                return out

    poll = drain

    def close(self) -> None:
        """Undeclare the subscriber (idempotent; the session stays open)."""
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None

    def _on_sample(self, sample: zenoh.Sample) -> None:
        with self._lock:
            self.received += 1
        try:
            fault = self._parse(sample.payload.to_bytes())
            self._q.put_nowait(fault)
        except MalformedFaultError as exc:
            self._reject(exc.reason, str(exc))
        except queue.Full:
            self._reject("overflow", f"fault queue full ({self._q.maxsize}), dropped {fault!r}")
        else:
            with self._lock:
                self.accepted += 1

    def _reject(self, reason: str, message: str) -> None:
        with self._lock:
            self._rejected[reason] += 1
            self.last_error = message


class MalformedFaultError(ValueError):
    """A fault payload that is not a well-formed fault object; ``reason`` names the cause."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"fault rejected ({reason}): {detail}")
        self.reason = reason


def _no_constants(name: str):
    raise MalformedFaultError("non_finite", f"{name} is not a finite number")


def _finite_float(text: str) -> float:
    v = float(text)
    if not math.isfinite(v):
        raise MalformedFaultError("non_finite", f"{text} overflows to {v}")
    return v


def _json_object(payload: bytes, *, empty_ok: bool = False) -> dict:
    """A control payload as a JSON object (size, UTF-8, JSON without NaN/inf, an object; empty
    text is ``{}`` if ``empty_ok``); raises `MalformedFaultError` with the reason."""
    if len(payload) > FAULT_MAX_BYTES:
        raise MalformedFaultError("too_large", f"{len(payload)} bytes > {FAULT_MAX_BYTES}")
    try:
        text = payload.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise MalformedFaultError("utf8", str(exc)) from exc
    if empty_ok and not text.strip():
        return {}
    try:
        obj = json.loads(text, parse_constant=_no_constants, parse_float=_finite_float)
    except MalformedFaultError:
        raise
    except (ValueError, RecursionError) as exc:        # JSONDecodeError, int digit limits, depth
        raise MalformedFaultError("json", str(exc) or type(exc).__name__) from exc
    if not isinstance(obj, dict):
        raise MalformedFaultError("not_object", f"expected a JSON object, got {type(obj).__name__}")
    return obj


def _parse_fault(payload: bytes) -> dict:
    obj = _json_object(payload)
    kind = obj.get("kind")
    if not isinstance(kind, str) or not kind.strip():
        raise MalformedFaultError("kind", f"expected 'kind' a non-empty string, got {kind!r}")
    if "duration" in obj:
        d = obj["duration"]
        if isinstance(d, bool) or not isinstance(d, (int, float)) or not 0 <= d < math.inf:
            raise MalformedFaultError("duration", f"expected 'duration' a finite number >= 0 [s], "
                               f"got {d!r}")
    return obj


SWAP_REJECT_REASONS = ("too_large", "utf8", "json", "non_finite", "not_object", "key", "vehicle")


def battery_swap_key(namespace: str = "mocap") -> str:
    """``<namespace>/sim/battery_swap`` (sim_bridge.bridge: a charged pack, vehicles on the ground)."""
    return f"{check_namespace(namespace)}/sim/battery_swap"


def parse_battery_swap(payload: bytes, vehicles: int) -> int | None:
    """The payload of ``<ns>/sim/battery_swap``: empty or a JSON object with at most a
    ``vehicle`` index in [0, vehicles); returns it (None: every vehicle). Raises
    `MalformedFaultError` with a reason in `SWAP_REJECT_REASONS`."""
    obj = _json_object(payload, empty_ok=True)
    extra = sorted(set(obj) - {"vehicle"})
    if extra:
        raise MalformedFaultError("key", f"unknown key(s) {extra}: only 'vehicle'")
    idx = obj.get("vehicle")
    if idx is not None and not (type(idx) is int and 0 <= idx < vehicles):
        raise MalformedFaultError("vehicle", f"expected 'vehicle' an index 0..{vehicles - 1}, got {idx!r}")
    return idx


def battery_swap_listener(session: zenoh.Session, namespace: str, vehicles: int) -> FaultListener:
    """The listener of ``<namespace>/sim/battery_swap``: queues ``{"vehicle": i or None}``."""
    return FaultListener(session, namespace, key=battery_swap_key(namespace), reasons=SWAP_REJECT_REASONS,
                         parse=lambda payload: {"vehicle": parse_battery_swap(payload, vehicles)})
