"""``--live``: the flight served over the Foxglove WebSocket protocol on 127.0.0.1.

``attach_scene(flog, cfg, trajectory, live_port=...)`` puts the Foxglove scene
(``companion.runtime.foxglove_scene``: ``/scene``, ``/tf``, ``/plots``, ``/health``) into the
flight log, and with a port also starts a ``LiveServer`` (``foxglove-sdk``) that gets the very
same encoded messages. Both are fed by the flight log's writer thread (``FlightLog.derive``):
the 100 Hz control step only appends its records to the log's queue, as without ``--live``;
decimation to ``[live] rate_hz``, building and encoding the scene happen on that thread, and
the SDK queues each message per client (a slow client loses old messages, never the loop).
With no client subscribed a message is not handed to the SDK at all (counted in ``skipped``).

Open ``ws://127.0.0.1:<port>`` in Foxglove (Open connection → Foxglove WebSocket) and import
``configs/foxglove-layout.json``; the same layout opens the flight's MCAP log.

A port in use is a ``LiveError`` naming the port and the fix (``--live-port``, ``[live] port``);
``companion run|track|sitl`` then exits with ``EXIT_LIVE`` (7) before flying.
"""

from __future__ import annotations

import logging
import sys
import threading

from companion.runtime.foxglove_scene import CHANNELS, SceneFeed, path_of

log = logging.getLogger("companion.live")
HOST = "127.0.0.1"
EXIT_LIVE = 7  # process exit code: the live view could not start (the flight did not start)


class LiveError(RuntimeError):
    """The live view cannot start (port in use, no flight log)."""


def live_url(port: int) -> str:
    return f"ws://{HOST}:{port}"


def live_port(args, cfg) -> int | None:
    """The live view's port from ``--live`` / ``--live-port`` (which implies ``--live``) and
    ``[live] port``; None without either flag."""
    port = getattr(args, "live_port", None)
    if port is None and not getattr(args, "live", False):
        return None
    return int(port if port is not None else cfg.live.port)


class LiveServer:
    """A Foxglove WebSocket server on ``HOST:port`` (0 = a free port) with the scene's channels.

    ``publish(topic, t_ns, data)`` logs already-encoded bytes on ``topic`` (thread-safe, never
    blocks). Counters per topic: ``published`` (handed to the SDK: a client was subscribed),
    ``skipped`` (no client subscribed)."""

    def __init__(self, port: int, *, name: str = "slung-load companion") -> None:
        import foxglove

        self._ctx = foxglove.Context()
        try:
            self._server = foxglove.start_server(name=name, host=HOST, port=int(port), context=self._ctx)
        except RuntimeError as exc:  # foxglove's FoxgloveError: "Failed to bind port: Address already in use"
            raise LiveError(f"live view: cannot serve on {HOST}:{port} ({exc}); choose a free port with "
                            "--live-port PORT or [live] port") from exc
        self.port = int(self._server.port)
        self._channels = {}
        for ch in CHANNELS:
            schema = foxglove.Schema(name=ch.schema_name, encoding=ch.schema_encoding, data=ch.schema_data)
            self._channels[ch.topic] = foxglove.Channel(ch.topic, schema=schema, message_encoding=ch.message_encoding,
                                                        context=self._ctx)
        self.published = dict.fromkeys(self._channels, 0)
        self.skipped = dict.fromkeys(self._channels, 0)
        self._lock = threading.Lock()
        self._closed = False

    @property
    def url(self) -> str:
        return live_url(self.port)

    def topics(self) -> tuple[str, ...]:
        return tuple(self._channels)

    def publish(self, topic: str, t_ns: int, data: bytes) -> None:
        ch = self._channels[topic]
        if self._closed or not ch.has_sinks():
            self.skipped[topic] += 1
            return
        ch.log(data, log_time=int(t_ns))
        self.published[topic] += 1

    def close(self) -> None:
        """Stop the server (idempotent)."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        try:
            self._server.stop()
        except Exception:  # closing after the flight: say it, never raise
            log.exception("live view: stopping the server failed")

    def __enter__(self) -> LiveServer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def scene_feed(cfg, trajectory) -> SceneFeed:
    """The scene of a flight on ``cfg`` along ``trajectory`` (its planned path drawn)."""
    return SceneFeed(rate_hz=cfg.live.rate_hz, track_s=cfg.live.track_s, path_ned=path_of(trajectory),
                     link_budget_bytes_s=cfg.link.budget_bytes_s, arm_length=cfg.vehicle.arm_length)


def attach_scene(flog, cfg, trajectory, *, live_port: int | None = None) -> LiveServer | None:
    """The Foxglove scene into the flight log ``flog`` and, with ``live_port``, the live view
    (returned; the caller closes it after the log), its URL printed on stderr (also under
    ``--json``: it is what to open). Raises ``LiveError`` (port in use; a live view without a
    flight log)."""
    server = None
    if live_port is not None:
        if flog is None:
            raise LiveError("live view: --live needs the flight log (it feeds the view)")
        server = LiveServer(live_port)
        print(f"companion: live view: {server.url} -- open in Foxglove: Open connection -> Foxglove WebSocket "
              "(layout: configs/foxglove-layout.json)", file=sys.stderr, flush=True)
    if flog is not None:
        flog.derive(scene_feed(cfg, trajectory), sinks=(server.publish,) if server is not None else ())
    return server
