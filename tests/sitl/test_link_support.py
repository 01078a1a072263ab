"""Shared pieces of the link SITL tests (no tests here): an emulated vehicle on the link
tests' ports, a counting UDP relay, and the companion-side link config.

Ports (14600-14649 is the link tests' range, but the MAVLink suites' SimVehicle(index=20..28)
bind 14600-14608, so those are left alone): slot k (0..15) uses
  link (udpin)           127.0.0.1:(14609 + k)
  vehicle endpoint bind  127.0.0.1:(14625 + k)
  relay (both sides)     127.0.0.1:(14641 + i)   for the i-th of RELAY_SLOTS
so no two tests share a port, and none clashes with the other suites.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link import LinkConfig, ThrustCurve
from sim_bridge.mavlink_endpoint import VehicleEndpoint
from tests.sitl._harness import SimVehicle

LINK_BASE, VEHICLE_BASE, RELAY_BASE = 14609, 14625, 14641
RELAY_SLOTS = (4, 9, 14)


def relay_port(slot: int) -> int:
    if slot not in RELAY_SLOTS:
        raise ValueError(f"relay_port: slot {slot} has no relay port (RELAY_SLOTS {RELAY_SLOTS})")
    return RELAY_BASE + RELAY_SLOTS.index(slot)


def vehicle(personality: str, slot: int, *, relay: bool = False, signing_key: bytes | None = None,
            **kw) -> SimVehicle:
    """A SimVehicle (not started) whose endpoint binds VEHICLE_BASE + slot and sends to the
    link's port (or to the relay's)."""
    v = SimVehicle(personality, network=False, **kw)
    remote = relay_port(slot) if relay else LINK_BASE + slot
    v.ep = VehicleEndpoint(v.ap, bind=f"127.0.0.1:{VEHICLE_BASE + slot}",
                           remote=f"127.0.0.1:{remote}", signing_key=signing_key)
    return v


def link_config(v: SimVehicle, slot: int, **kw) -> LinkConfig:
    """LinkConfig on the slot's port, with the vehicle's true thrust curve."""
    curve = ThrustCurve.from_max_thrust(v.pp.max_thrust, v.pp.thrust_curve)
    backend = kw.pop("backend", "pymavlink")
    url = f"udpin:127.0.0.1:{LINK_BASE + slot}"
    return LinkConfig(backend=backend, url=url, thrust_curve=curve, **kw)


def hover_n(v: SimVehicle) -> float:
    """Thrust [N] that holds the vehicle and its load."""
    return v.pp.m_T * v.pp.g


class Relay:
    """UDP relay vehicle <-> link on relay_port(slot) that records every datagram going to
    the vehicle: (arrival monotonic time, size, msgid of the first frame), and decodes the
    SET_ATTITUDE_TARGETs (their yaw rates and thrusts, in order). `drop[msgid] = n` loses
    the next n datagrams of that message id on the way to the vehicle; `hold[msgid] = [n, d]`
    lets n more datagrams of that id through to the link, then delays the next one by d s."""

    def __init__(self, slot: int) -> None:
        self.vehicle_addr = ("127.0.0.1", VEHICLE_BASE + slot)
        self.link_addr = ("127.0.0.1", LINK_BASE + slot)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", relay_port(slot)))
        self.to_vehicle: list[tuple[float, int, int]] = []
        self.setpoints: list[tuple[float, float, float]] = []   # (t_arrival, yaw rate, thrust)
        self.bytes_to_link = 0
        self.drop: dict[int, int] = {}
        self.hold: dict[int, list] = {}
        self.dropped = 0
        self._mav = mav2.MAVLink(None)
        self._mav.robust_parsing = True
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="relay", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            if not select.select([self.sock], [], [], 0.05)[0]:
                continue
            try:
                data, addr = self.sock.recvfrom(4096)
            except OSError:
                return
            if addr == self.vehicle_addr:
                self.bytes_to_link += len(data)
                held = self.hold.get(int.from_bytes(data[7:10], "little") if data[:1] == b"\xfd" else -1)
                if held is not None and held[0] == 0:
                    held[0] = -1
                    threading.Timer(held[1], self.sock.sendto, (data, self.link_addr)).start()
                    continue
                if held is not None:
                    held[0] -= 1
                self.sock.sendto(data, self.link_addr)
                continue
            t = time.monotonic()
            msgid = int.from_bytes(data[7:10], "little") if data[:1] == b"\xfd" else -1
            self.to_vehicle.append((t, len(data), msgid))
            if self.drop.get(msgid, 0) > 0:
                self.drop[msgid] -= 1
                self.dropped += 1
                continue
            self.sock.sendto(data, self.vehicle_addr)
            if msgid == mav2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET:
                for m in self._mav.parse_buffer(data) or ():
                    if m.get_type() == "SET_ATTITUDE_TARGET":
                        self.setpoints.append((t, m.body_yaw_rate, m.thrust))

    def frames(self, msgid: int) -> list[tuple[float, int, int]]:
        return [f for f in self.to_vehicle if f[2] == msgid]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self.sock.close()


def stream(link, seconds: float, thrust_n: float, rates=(0.0, 0.0, 0.0), period_s: float = 0.01,
           on_step=None, until=None) -> tuple[int, int]:
    """Offer a setpoint every period_s for `seconds` of wall time (or until `until()` holds,
    checked every 10 offers), as the 100 Hz control loop does (absolute schedule); returns
    (offers, sent)."""
    t0 = time.monotonic()
    n = sent = 0
    while True:
        target = t0 + n * period_s
        now = time.monotonic()
        if target - t0 >= seconds or (until is not None and n % 10 == 0 and until()):
            return n, sent
        if target > now:
            time.sleep(target - now)
        t = time.monotonic()
        r = on_step(n) if on_step is not None else rates
        sent += bool(link.submit(t, r, thrust_n))
        n += 1


def finite_gaps(ts: list[float]) -> list[float]:
    return [b - a for a, b in zip(ts, ts[1:]) if math.isfinite(b - a)]
