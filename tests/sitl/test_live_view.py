"""``companion sitl --live``: a whole SITL mission served over the Foxglove WebSocket protocol,
watched by an independent client (the ``websockets`` package, not the SDK): ``serverInfo`` and
``advertise`` text messages, ``subscribe``, then binary ``messageData`` frames (opcode 0x01,
u32 subscription id, u64 log time [ns], payload).

The SDK (foxglove-sdk 0.30) speaks the protocol under the subprotocol name ``foxglove.sdk.v1``;
the client offers that and the older ``foxglove.websocket.v1``.

Suite time: the watched mission is the ArduPilot + pymavlink circle of
tests/sitl/test_companion_sitl.py (its duration and every assertion: ``check_mission``), with
``--live`` besides, not a separate 8 s hover: one flight less in the suite.
"""

from __future__ import annotations

import asyncio
import json
import math
import os
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from companion.runtime.flightlog import read_log
from tests.sitl.test_companion_sitl import DUR, check_mission
from tests.unit.runtime.test_live import scene_entities

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

SPEED = float(os.environ.get("SITL_SPEED", "3"))
VENV_BIN = Path(sys.executable).parent
RATE_HZ = 30.0  # configs/default.toml [live] rate_hz
MAV_PORT, ZENOH_PORT = 15620, 7620


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Watcher:
    """Connects (retrying) to ws://127.0.0.1:port, subscribes to every advertised channel and
    keeps, per topic, the message count, the first/last log time [ns] and the payloads of
    /plots and of /scene (a sample), until the server goes away or ``stop`` is set."""

    def __init__(self, port: int) -> None:
        self.port = port
        self.stop = threading.Event()
        self.info: dict = {}
        self.topics: dict[int, str] = {}
        self.counts: dict[str, int] = {}
        self.span: dict[str, list[int]] = {}
        self.plots: list[dict] = []
        self.health: list[dict] = []
        self.scenes: list[bytes] = []
        self.error: BaseException | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        try:
            asyncio.run(self._watch())
        except BaseException as exc:  # noqa: BLE001 - reported by the test
            self.error = exc

    async def _watch(self) -> None:
        import websockets

        deadline = time.monotonic() + 60.0
        while True:
            try:
                ws = await websockets.connect(f"ws://127.0.0.1:{self.port}",
                                              subprotocols=["foxglove.sdk.v1", "foxglove.websocket.v1"])
                break
            except OSError:
                if time.monotonic() > deadline or self.stop.is_set():
                    raise
                await asyncio.sleep(0.1)
        async with ws:
            subs = []
            try:
                while not self.stop.is_set():
                    try:
                        msg = await asyncio.wait_for(ws.recv(), 0.5)
                    except asyncio.TimeoutError:
                        continue
                    if isinstance(msg, str):
                        doc = json.loads(msg)
                        if doc["op"] == "serverInfo":
                            self.info = doc
                        elif doc["op"] == "advertise":
                            for ch in doc["channels"]:
                                sub = len(self.topics) + 1
                                self.topics[sub] = ch["topic"]
                                subs.append({"id": sub, "channelId": ch["id"]})
                            await ws.send(json.dumps({"op": "subscribe", "subscriptions": subs[-len(doc["channels"]):]}))
                        continue
                    if msg[0] != 0x01:
                        continue
                    sub, t_ns = struct.unpack_from("<IQ", msg, 1)
                    topic, payload = self.topics[sub], msg[13:]
                    self.counts[topic] = self.counts.get(topic, 0) + 1
                    span = self.span.setdefault(topic, [t_ns, t_ns])
                    span[1] = t_ns
                    if topic == "/plots":
                        self.plots.append(json.loads(payload))
                    elif topic == "/health":
                        self.health.append(json.loads(payload))
                    elif topic == "/scene" and self.counts[topic] % 10 == 1:
                        self.scenes.append(bytes(payload))
            except websockets.ConnectionClosed:
                return  # the flight ended: the server stopped


def test_a_sitl_mission_with_live_is_watched_by_an_independent_websocket_client(tmp_path):
    port = _free_port()
    watcher = Watcher(port)
    cmd = [str(VENV_BIN / "companion"), "sitl", "--json", "--no-plots", "--speed", f"{SPEED:g}",
           "--out", str(tmp_path / "out"), "--mavlink-port", str(MAV_PORT), "--zenoh-port", str(ZENOH_PORT),
           "--trajectory", "circle", "--duration", f"{DUR['circle']:g}", "--autopilot", "ardupilot",
           "--link", "pymavlink", "--live-port", str(port)]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=240)
    finally:
        watcher.stop.set()
        watcher.thread.join(10)
    assert p.returncode == 0, p.stderr[-3000:]
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, p.stdout[-2000:]
    m = json.loads(lines[-1])
    print(f"ardupilot/pymavlink circle with --live: load RMSE {m['load_rmse_m'] * 100:.2f} cm, exit {m['exit']}")
    check_mission(m, p, "circle")  # the mission test's ArduPilot + pymavlink circle (module docstring)
    assert f"ws://127.0.0.1:{port}" in p.stderr  # the URL to open is printed
    assert watcher.error is None, repr(watcher.error)
    assert watcher.info.get("op") == "serverInfo"
    assert set(watcher.topics.values()) == {"/scene", "/tf", "/plots", "/health"}
    for topic in ("/scene", "/tf", "/plots", "/health"):
        t0, t1 = watcher.span[topic]
        window_s = (t1 - t0) * 1e-9  # companion clock (SITL_SPEED x wall)
        assert window_s > 15.0, (topic, window_s)  # take-off to touch-down, not a burst
        assert watcher.counts[topic] >= 0.6 * RATE_HZ * window_s, (topic, watcher.counts[topic], window_s)
        assert watcher.counts[topic] <= 1.1 * RATE_HZ * window_s + 2, (topic, watcher.counts[topic], window_s)
    track = [m for m in watcher.plots if m["phase"] == "track"]
    assert len(track) >= 0.6 * RATE_HZ * DUR["circle"]
    errs = [m["load_err_m"] for m in track]
    assert all(e is not None and math.isfinite(e) for e in errs)
    med = sorted(errs)[len(errs) // 2]
    print(f"live: load error during track: median {med * 100:.2f} cm, max {max(errs) * 100:.2f} cm")
    assert med < 0.02 and max(errs) < 0.15, (med, max(errs))  # tracking the circle: centimetres
    logged = read_log(tmp_path / "out" / "flight.mcap")["/plots"]  # the live view sent what the log holds
    by_t = dict(zip(np.round(logged["t"], 9).tolist(), logged["load_err_m"].tolist(), strict=True))
    same = [by_t.get(round(m["t"], 9)) == m["load_err_m"] for m in track]
    assert len(same) == len(track) and all(same)
    seen = set()
    for data in watcher.scenes:
        seen |= set(scene_entities(data))
    assert {"vehicle", "load", "cable", "load_ref"} <= seen, seen
    rates = [(h["link_rate_hz"], h["mocap_rate_hz"]) for h in watcher.health
             if h["link_rate_hz"] is not None and h["t"] * 1e9 >= watcher.span["/plots"][0] + 5e9]
    assert rates
    link_hz = sorted(r[0] for r in rates)[len(rates) // 2]
    mocap_hz = sorted(r[1] for r in rates)[len(rates) // 2]
    print(f"live: {watcher.counts} over {window_s:.1f} s; median link {link_hz:.1f} Hz, mocap {mocap_hz:.1f} Hz")
    assert 30.0 <= link_hz <= 50.0, link_hz  # [link] rate_hz 45
    assert 50.0 <= mocap_hz <= 110.0, mocap_hz  # paper-lab mocap 100 Hz (frames the loop stepped on)
