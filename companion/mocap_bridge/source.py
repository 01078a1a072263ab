"""Frames from a mocap system, through a libmotioncapture worker process that is started
again whenever the mocap host drops (`worker` says why a process).

States: ``waiting`` (no worker; the next attempt at ``t_retry``) -> ``connecting`` (worker
started, motioncapture.connect running) -> ``streaming`` (frames arriving) -> back to
``waiting`` when connect fails or takes longer than ``connect_timeout_s``, when
waitForNextFrame raises, when no frame came for ``stall_s`` (a blocked waitForNextFrame) or the
worker died; each transition is one readable line through ``say``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from multiprocessing.connection import Connection


@dataclass(frozen=True, slots=True)
class Reading:
    """One mocap frame as the worker read it.

    t_mono: receipt time [s] on time.monotonic (after waitForNextFrame returned);
    t_wall: the same instant on time.time [s] (epoch), for the header stamp;
    bodies: {mocap name: (px, py, pz, qw, qx, qy, qz) in the system's world frame [m] and its
    body frame (Hamilton, w first), or None when the system did not report it};
    names: every rigid-body name the system tracks (as of the newest change).
    """

    t_mono: float
    t_wall: float
    bodies: dict[str, tuple[float, ...] | None]
    names: tuple[str, ...]


class MocapSource:
    """A libmotioncapture system read in a worker process, with reconnects.

    Args:
        system: libmotioncapture type ("vicon", "optitrack", ..., "mock").
        options: its connect options ({"hostname": ..., ...; mock: "rigid_bodies", "frequency"}).
        wanted: the rigid-body names to read.
        reconnect_s [s]: wait between attempts; stall_s [s]: no frame this long while
        streaming = dropped; connect_timeout_s [s]: connect abandoned after this.
        say: one-line messages; clock: time.monotonic (the worker's t_mono clock).
    """

    def __init__(self, system: str, options: dict[str, str], wanted: list[str], *,
                 reconnect_s: float, stall_s: float, connect_timeout_s: float,
                 say: Callable[[str], None], clock: Callable[[], float] = time.monotonic) -> None:
        self.system, self.options, self.wanted = system, dict(options), list(wanted)
        self.reconnect_s, self.stall_s, self.connect_timeout_s = reconnect_s, stall_s, connect_timeout_s
        self._say, self._clock = say, clock
        self.state = "waiting"
        self.t_retry = clock()
        self._t_state = self.t_retry
        self._t_last = 0.0
        self._t_start = self.t_retry
        self._proc: subprocess.Popen | None = None
        self._conn: Connection | None = None
        self.names: tuple[str, ...] | None = None   # tracked names of this connection (None: no frame yet)
        self.attempts = self.connects = self.drops = 0
        self.fatal: str | None = None             # the worker cannot run at all (exit 2)

    @property
    def where(self) -> str:
        host = self.options.get("hostname")
        return f"{self.system} at {host}" if host else self.system

    def poll(self, timeout: float) -> Reading | None:
        """The next frame, waiting up to ``timeout`` [s]; None if none (state changes happen
        here too)."""
        now = self._clock()
        if self.state == "waiting":
            if now < self.t_retry:
                time.sleep(min(timeout, self.t_retry - now))
                return None
            self._start()
            now = self._clock()
        conn = self._conn
        assert conn is not None
        limit = self.connect_timeout_s if self.state == "connecting" else self.stall_s
        t_ref = self._t_state if self.state == "connecting" else self._t_last
        try:
            ready = conn.poll(max(0.0, min(timeout, t_ref + limit - now)))
            msg = conn.recv() if ready else None
        except (EOFError, OSError):
            code = self._proc.poll() if self._proc is not None else None
            self._drop(f"the libmotioncapture worker exited (code {code})")
            return None
        if msg is None:
            if self._clock() >= t_ref + limit:
                what = (f"connect gave no answer in {self.connect_timeout_s:g} s (mocap_bridge.connect_timeout_s)"
                        if self.state == "connecting"
                        else f"no frame for {self.stall_s:g} s (mocap_bridge.stall_s): host dropped?")
                self._drop(what)
            return None
        kind = msg[0]
        if kind == "frame":
            _, t_mono, t_wall, bodies, names = msg
            if names is not None:
                self.names = names
            self._t_last = t_mono
            return Reading(t_mono, t_wall, bodies, self.names or ())
        if kind == "connected":
            self.state, self._t_state, self._t_last = "streaming", msg[1], msg[1]
            self.connects += 1
            self._say(f"connected to {self.where} in {msg[1] - self._t_start:.2f} s")
            return None
        _, what, text = msg
        if what == "import":
            self.fatal = text
        self._drop(f"{what} failed: {text}")
        return None

    def _start(self) -> None:
        r, w = os.pipe()
        spec = json.dumps({"system": self.system, "options": self.options, "wanted": self.wanted})
        try:
            self._proc = subprocess.Popen([sys.executable, "-m", "companion.mocap_bridge.worker", str(w), spec],
                                          pass_fds=(w,), stdin=subprocess.DEVNULL)
        finally:
            os.close(w)
        self._conn = Connection(r, writable=False)
        self.attempts += 1
        self.names = None
        self.state = "connecting"
        self._t_start = self._t_state = self._clock()
        if self.attempts > 1:
            self._say(f"reconnecting to {self.where} (attempt {self.attempts})")

    def _drop(self, why: str) -> None:
        was = self.state
        self._stop_worker()
        self.state = "waiting"
        self.t_retry = self._clock() + self.reconnect_s
        if was == "streaming":
            self.drops += 1
        if self.fatal is None:
            self._say(f"{self.where}: {why}; retrying in {self.reconnect_s:g} s (mocap_bridge.reconnect_s)")

    def _stop_worker(self) -> None:
        if self._proc is not None:
            if self._proc.poll() is None:
                self._proc.kill()
            try:
                self._proc.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                pass
            self._proc = None
        if self._conn is not None:
            self._conn.close()
            self._conn = None

    def close(self) -> None:
        """Kill the worker (idempotent)."""
        self._stop_worker()
        self.state = "closed"
