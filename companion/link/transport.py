"""`MavlinkTransport`: the pymavlink side of `PymavlinkLink`: the connection (udpin /
udpout / tcp / serial via `pymavlink.mavutil`), MAVLink 2 framing with the ardupilotmega
dialect (a superset of common), optional signing, the receiver thread and our heartbeat.

Receiver thread ("link-rx"): reads what the vehicle sends and hands decoded messages to
`VehicleState`. UDP datagrams holding one frame of an id `VehicleState` does not use
(ATTITUDE / ATTITUDE_QUATERNION at 50 Hz each, ...) are counted and skipped undecoded:
decoding them would hold the GIL, time a submit() could have to wait for.
It also sends the 1 Hz HEARTBEAT (MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID,
MAV_STATE_ACTIVE); over udpin only once a peer is known.

udpin (`UdpServer`, not pymavlink's `mavudp`): the port is bound exclusively (no SO_REUSEADDR /
SO_REUSEPORT: with pymavlink's SO_REUSEADDR a second process on the port, e.g. `companion
status` during a flight, received the vehicle's datagrams instead of the flying companion);
a port in use is `LinkError` "link.url <url>: port in use (another companion or GCS?)". The
peers (the addresses frames are sent to) are bounded and expire: at most MAX_PEERS, a peer
silent for PEER_EXPIRY_S [s, wall] is dropped, a new one beyond the bound is refused
(counted in `UdpServer.refused`: its datagrams are still read, nothing is sent to it); the
vehicle's address (the latest that sent the target's HEARTBEAT) is pinned: never expired,
never refused, never displaced by strangers.

Sending: `send(msg)` packs and writes with pymavlink's `MAVLink.send`; `send_setpoint(...)`
has pymavlink pack (and sign) SET_ATTITUDE_TARGET (`pack_setpoint`: the same `MAVLink` object,
so one seq and one signing timestamp for every frame the link sends) and, over UDP, writes
straight to the socket. Both hold the send lock and account every byte (`Accounting.out`).
"""

from __future__ import annotations

import logging
import math
import select as _select
import socket
import threading
import time
from typing import Any

from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.accounting import Accounting
from companion.link.config import LinkConfig, parse_url
from companion.link.exclusive import bind_udp_exclusive
from companion.link.types import LinkError
from companion.link.vehicle_state import VehicleState

log = logging.getLogger("companion.link")
# ids VehicleState reads: HEARTBEAT, SYS_STATUS, PARAM_VALUE, LOCAL_POSITION_NED,
# GLOBAL_POSITION_INT, COMMAND_ACK, BATTERY_STATUS, AUTOPILOT_VERSION, EXTENDED_SYS_STATE,
# STATUSTEXT
WANTED = frozenset((0, 1, 22, 32, 33, 77, 147, 148, 245, 253))
_SIGNING_EPOCH = 1420070400.0        # MAVLink signing time: 10 us units since 2015-01-01
MAX_PEERS = 8                        # udpin peers frames are sent to (the vehicle included)
PEER_EXPIRY_S = 5.0                  # [s, wall] a udpin peer silent this long is dropped
_EXPIRE_EVERY_S = 0.25               # [s, wall] how often the receiver looks for silent peers
_UDP_MAX = 65535


class UdpServer:
    """udpin endpoint bound exclusively, with bounded, expiring peers (module docstring).
    Offers what `MavlinkTransport` and pymavlink's `MAVLink.send` use of a `mavudp`: ``port``
    (the socket), ``udp_server``, ``clients``, ``select``, ``recv``, ``write``, ``close``.
    Peer times are wall clock (`time.monotonic`) [s]."""

    udp_server = True

    def __init__(self, url: str, host: str, port: int) -> None:
        sock = bind_udp_exclusive(url, host, port)  # no SO_REUSEADDR / SO_REUSEPORT
        sock.setblocking(False)
        self.port = sock
        self.fd = sock.fileno()
        self.expiry_s = PEER_EXPIRY_S
        self.max_peers = MAX_PEERS
        self.peers: dict[tuple[str, int], float] = {}     # address -> last datagram [s, wall]
        self.vehicle: tuple[str, int] | None = None       # pinned
        self.last_addr: tuple[str, int] | None = None     # sender of the last datagram
        self.refused = 0                                  # datagrams of strangers beyond the bound
        self.expired = 0                                  # peers dropped for silence
        self.clients: tuple[tuple[str, int], ...] = ()    # the peers, for the send loops

    def select(self, timeout: float) -> bool:
        """Is a datagram waiting (within timeout [s])?"""
        try:
            r, _, _ = _select.select([self.fd], [], [], timeout)
        except (OSError, ValueError):            # closed at shutdown
            return False
        return bool(r)

    def recv(self, n: int = _UDP_MAX) -> bytes:
        try:
            data, addr = self.port.recvfrom(_UDP_MAX)
        except (BlockingIOError, InterruptedError, ConnectionRefusedError):
            return b""
        self.last_addr = addr
        peers = self.peers
        if addr in peers:
            peers[addr] = time.monotonic()
        elif len(peers) < self.max_peers or self._make_room(time.monotonic()):
            peers[addr] = time.monotonic()
            self.clients = tuple(peers)
        else:
            self.refused += 1
        return data

    def _make_room(self, now: float) -> bool:
        self.expire(now)
        return len(self.peers) < self.max_peers

    def expire(self, now: float) -> None:
        """Drop the peers (not the vehicle) silent for more than expiry_s at now [s, wall]."""
        stale = [a for a, t in self.peers.items() if now - t > self.expiry_s and a != self.vehicle]
        for a in stale:
            del self.peers[a]
        if stale:
            self.expired += len(stale)
            self.clients = tuple(self.peers)

    def pin(self, addr: tuple[str, int]) -> None:
        """The vehicle is at addr: keep it a peer (displacing the stalest stranger if full)."""
        if addr == self.vehicle:
            return
        peers = self.peers
        self.vehicle = addr                    # a former address is an ordinary peer now
        if addr not in peers and len(peers) >= self.max_peers:
            del peers[min(peers, key=peers.__getitem__)]
        peers[addr] = time.monotonic()
        self.clients = tuple(peers)

    def write(self, buf: bytes) -> None:
        for addr in self.clients:
            try:
                self.port.sendto(buf, addr)
            except OSError as e:               # e.g. ECONNREFUSED from an earlier datagram
                log.debug("link write %s: %r", addr, e)

    def close(self) -> None:
        self.port.close()


def pack_setpoint(mav: mav2.MAVLink, time_boot_ms: int, target: tuple[int, int], type_mask: int,
                  wx: float, wy: float, wz: float, thrust: float,
                  q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)) -> bytes:
    """One SET_ATTITUDE_TARGET frame packed by pymavlink for ``mav`` (MAVLink 2; signed by
    pymavlink when ``mav.signing.sign_outgoing``, which advances the signing timestamp).
    Advances ``mav.seq`` and its packet / byte counters as `MAVLink.send` does; the caller
    writes the bytes. Body rates FRD [rad/s], thrust normalized [0, 1], ``q`` (w, x, y, z)
    NED<-FRD (used by the vehicle only when type_mask lets it), target (sysid, compid)."""
    buf = mav.set_attitude_target_encode(time_boot_ms, target[0], target[1], type_mask, q,
                                         wx, wy, wz, thrust).pack(mav)
    mav.seq = (mav.seq + 1) % 256
    mav.total_packets_sent += 1
    mav.total_bytes_sent += len(buf)
    return buf


def receive(mav: mav2.MAVLink, st: VehicleState, data: bytes, udp: bool = True) -> list[str] | None:
    """Hand one datagram (``udp``) or chunk of a stream to ``st``: None if it was skipped
    undecoded (a UDP datagram of exactly one MAVLink 2 frame of an id not in WANTED), else
    `VehicleState.on_message`'s outcome for each message pymavlink decoded ("" = used or
    ignored as intended, else the reason it was dropped). Never raises for any bytes."""
    n = len(data)
    if udp and n >= 12 and data[0] == 0xFD and n == 12 + data[1] + (13 if data[2] & 1 else 0) and \
            (data[7] | data[8] << 8 | data[9] << 16) not in WANTED:
        return None                               # one frame, not needed: skip the decode
    try:
        msgs = mav.parse_buffer(data) or ()
    except Exception as e:  # noqa: BLE001 - pymavlink's own errors on hostile bytes (robust_parsing is on)
        log.debug("link rx: parse: %r", e)
        st.bad += 1
        return ["parse error"]
    return [st.on_message(m) for m in msgs]


class MavlinkTransport:
    """Connection, receiver thread and heartbeat (module docstring)."""

    def __init__(self, cfg: LinkConfig, state: VehicleState, acc: Accounting) -> None:
        self.cfg, self.state, self.acc = cfg, state, acc
        self.clock = cfg.clock
        self.lock = threading.Lock()
        self.conn: Any = None                      # the mavutil connection (pymavlink is untyped)
        self.mav: Any = None                       # its mavlink2 MAVLink packer/parser
        self._udp: tuple[Any, bool] | None = None  # (socket, is_server) for the fast path
        self._stop = threading.Event()
        self._rx: threading.Thread | None = None

    def open(self) -> None:
        """Open the connection and start the receiver (LinkError if it cannot open)."""
        cfg = self.cfg
        kind, host, port = parse_url(cfg.url)
        src = cfg.source_system or 255
        conn: Any
        if kind == "udpin":
            conn = UdpServer(cfg.url.strip(), host, port)
        else:
            try:
                conn = mavutil.mavlink_connection(host if kind == "serial" else cfg.url,
                                                  baud=cfg.baud, source_system=src,
                                                  source_component=cfg.source_component, retries=0)
            except Exception as e:  # noqa: BLE001 - any failure to open is a LinkError (OSError, SerialException, ...)
                raise LinkError(f"cannot open {cfg.url!r}: {e}") from None
        mav = mav2.MAVLink(conn, srcSystem=src, srcComponent=cfg.source_component)
        mav.robust_parsing = True
        conn.mav, conn.first_byte, conn.WIRE_PROTOCOL_VERSION = mav, False, "2.0"
        if cfg.signing_key is not None:
            s = mav.signing
            s.secret_key = bytes(cfg.signing_key)
            s.sign_outgoing = True
            s.link_id = cfg.source_component & 0xFF
            s.timestamp = int((max(time.time(), _SIGNING_EPOCH) - _SIGNING_EPOCH) * 1e5)
        self.conn, self.mav = conn, mav
        if isinstance(conn, UdpServer):
            self._udp = (conn.port, True)
        elif isinstance(conn, mavutil.mavudp):      # udpout: resolve once, not per frame
            h, p = conn.destination_addr
            conn.destination_addr = (socket.gethostbyname(h), p)
            conn.resolved_destination_addr = conn.destination_addr[0]
            self._udp = (conn.port, False)
        self._rx = threading.Thread(target=self._rx_loop, name="link-rx", daemon=True)
        self._rx.start()

    def close(self) -> None:
        self._stop.set()
        if self._rx is not None and self._rx is not threading.current_thread():
            self._rx.join(timeout=2.0)
        if self.conn is not None:
            try:
                self.conn.close()
            except Exception as e:  # noqa: BLE001 - close never raises (e.g. already closed by the OS)
                log.debug("link close: %r", e)

    def set_source_system(self, sysid: int) -> None:
        with self.lock:
            self.mav.srcSystem = sysid

    # ------------------------------------------------------------------ send

    def _write(self, buf: bytes) -> None:
        """Write one packed frame (UDP: straight to the socket, as mavutil would)."""
        if self._udp is None:
            self.conn.write(buf)
            return
        sock, server = self._udp
        if server:
            self.conn.write(buf)                    # every peer (bounded, expiring)
            return
        try:
            sock.sendto(buf, self.conn.destination_addr)
        except OSError as e:                        # e.g. ECONNREFUSED: the frame is lost
            self.state.bad += 1
            log.debug("link write: %r", e)

    def send(self, msg, now: float) -> int:
        """Pack (pymavlink) and write one message; returns the frame size [B]."""
        mav = self.mav
        with self.lock:
            b0 = mav.total_bytes_sent
            mav.send(msg)
            n = mav.total_bytes_sent - b0
            self.acc.out(now, n)
        return n

    def send_setpoint(self, now: float, time_boot_ms: int, target: tuple[int, int],
                      type_mask: int, wx: float, wy: float, wz: float, thrust: float,
                      q: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)) -> int:
        """Pack and write one SET_ATTITUDE_TARGET; returns the frame size [B]."""
        with self.lock:
            buf = pack_setpoint(self.mav, time_boot_ms, target, type_mask, wx, wy, wz, thrust, q)
            self._write(buf)
            self.acc.out(now, len(buf))
        return len(buf)

    def _heartbeat(self, now: float) -> None:
        conn = self.conn
        if getattr(conn, "udp_server", False) and not conn.clients:
            return                                # udpin: nobody to send to yet
        self.send(self.mav.heartbeat_encode(mav2.MAV_TYPE_ONBOARD_CONTROLLER,
                                            mav2.MAV_AUTOPILOT_INVALID, 0, 0,
                                            mav2.MAV_STATE_ACTIVE), now)
        self.acc.heartbeats_sent += 1

    # ------------------------------------------------------------------ receive

    def _rx_loop(self) -> None:
        conn, mav, st, acc, clock = self.conn, self.mav, self.state, self.acc, self.clock
        udp = self._udp is not None
        server = conn if isinstance(conn, UdpServer) else None
        next_hb = -math.inf
        next_expiry = time.monotonic()
        while not self._stop.is_set():
            try:
                now = clock()
                if now >= next_hb:
                    self._heartbeat(now)
                    next_hb = now + 1.0 if now - next_hb > 1.0 else next_hb + 1.0
                if server is not None and time.monotonic() >= next_expiry:
                    next_expiry = time.monotonic() + _EXPIRE_EVERY_S
                    server.expire(next_expiry - _EXPIRE_EVERY_S)
                if not conn.select(min(0.05, max(0.001, next_hb - now))):
                    continue
                for _ in range(64):
                    data = conn.recv(4096)
                    if not data:
                        break
                    acc.inbound(len(data))
                    n_hb = st.heartbeats
                    receive(mav, st, data, udp)
                    if server is not None and st.heartbeats != n_hb and server.last_addr is not None:
                        server.pin(server.last_addr)     # the target's heartbeat came from there
                    acc.heartbeats_received = st.heartbeats
            except Exception as e:  # noqa: BLE001 - the receiver must not die (socket closed at shutdown, a bad frame)
                if self._stop.is_set():
                    return
                st.bad += 1
                log.debug("link rx: %r", e)
                time.sleep(0.001)
