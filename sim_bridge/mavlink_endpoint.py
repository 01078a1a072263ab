"""`VehicleEndpoint`: the MAVLink side of one emulated vehicle, over UDP, like PX4 SITL.

Networking (DESIGN.md §6): vehicle i binds 127.0.0.1:(14580 + i) and sends to
127.0.0.1:(14540 + i); it also answers whoever sends to it (every source address it hears
from is added to the destinations, up to `max_peers`). So MAVSDK `udpin://0.0.0.0:14540`
and pymavlink / MAVProxy `udpin:127.0.0.1:14540` connect as to PX4 SITL; a client that
talks first (pymavlink `udpout:127.0.0.1:14580`) is answered too. Both addresses are
"host:port" strings (``bind``, ``remote``; ``remote=""`` sends only to peers).

Codec: pymavlink's generated dialect (common for PX4, ardupilotmega for ArduPilot), own
frame splitting per datagram so that every bad frame is classified. Sent as sysid
`autopilot.sysid`, compid 1 (MAV_COMP_ID_AUTOPILOT1), MAVLink 2.

What it handles (everything else valid is counted `rx_ignored`):
  HEARTBEAT (counted), COMMAND_LONG / COMMAND_INT (always acked: REQUEST_MESSAGE,
  REQUEST_AUTOPILOT_CAPABILITIES, SET_MESSAGE_INTERVAL, GET_HOME_POSITION here, the rest
  by the autopilot; unknown -> UNSUPPORTED), SET_MODE, SET_ATTITUDE_TARGET,
  SET_POSITION_TARGET_LOCAL_NED, PARAM_REQUEST_LIST / _READ / PARAM_SET (PARAM_VALUE
  replies, PX4 bytewise or ArduPilot C-cast integers), REQUEST_DATA_STREAM (ArduPilot),
  TIMESYNC. Telemetry: `sim_bridge.autopilot.telemetry`; STATUSTEXT for what the autopilot
  prints.

Request floods (issue #13): every message that is answered (PARAM_REQUEST_READ, PARAM_SET,
COMMAND_LONG / COMMAND_INT, SET_MODE, TIMESYNC, REQUEST_DATA_STREAM) passes a token bucket
per peer and message kind, `REQUEST_BURST` deep and refilled at `REQUEST_RATE_HZ` per second
of loop time; PARAM_REQUEST_LIST one of `LIST_BURST`, `LIST_RATE_HZ` per peer, and a list
asked for while one is being sent joins it (the rest of that list, then what it had sent
already: each value once; ``param_list_joined``) instead of queueing another. What is over
the limit is dropped and counted ``rx_rate_limited``. Sources beyond the first `max_peers`
share one bucket set (the buckets stay bounded). So 9000 list requests cost one or two lists,
not 36 s of 8000 PARAM_VALUE/s.

Bad input never raises out of poll(): counted in `counters` as ``rx_bad_<reason>``
(magic, truncated, length, crc, incompat_flags, unknown_msgid, unsigned, signature,
malformed), ``rx_wrong_target`` (commands / setpoints for another system or
component: ignored, not acked), ``cmd_unsupported``; setpoint contents are judged by the
autopilot (``sp_reject_<reason>`` in its counters). Each reason is logged (python logging,
logger "sim_bridge.mavlink_endpoint") at most once per 5 s of loop time.

Radio emulation (optional, `link`: a `sim_bridge.impairments.LinkProfile`): the uplink's
latency, jitter and loss on the setpoints (or on everything), `sim_bridge.radio`; ``sp_heard``
counts setpoint messages on arrival, before the radio (what lockstep waits for).

Signing (optional, `signing_key` 32 bytes): outgoing frames are signed; incoming
COMMAND_LONG, COMMAND_INT, SET_MODE, SET_ATTITUDE_TARGET, SET_POSITION_TARGET_LOCAL_NED
and PARAM_SET must carry a valid signature (other messages, e.g. GCS heartbeats, may be
unsigned). Signing timestamps need the wall clock (MAVLink: 10 us since 2015-01-01): it
is read once, at construction, and advanced with the loop time t.

Cost: poll() and send_telemetry() run every 1 kHz step, so with nothing received (one
poll(0), no recvfrom) or nothing due (one comparison) they return at once; the work is in
the datagrams and the default streams (~150 msg/s). Figures: BENCHMARKS.md (SITL bridge).
"""

from __future__ import annotations

import logging
import math
import select
import socket
import time

from pymavlink.dialects.v20 import ardupilotmega, common

from sim_bridge.autopilot.paramproto import ParamProtocol
from sim_bridge.autopilot.telemetry import Telemetry
from sim_bridge.impairments import LinkProfile
from sim_bridge.mavlink_frames import split_frames, udp_address
from sim_bridge.radio import Radio

log = logging.getLogger("sim_bridge.mavlink_endpoint")
_LOG_EVERY = 5.0                     # [s] of loop time between log lines of one reason
_MAX_DATAGRAMS = 64                  # per poll(): bounded work per step
_PARAMS_PER_CALL = 8                 # PARAM_VALUEs sent per send_telemetry() when listing
REQUEST_BURST, REQUEST_RATE_HZ = 100, 50.0   # per peer and message kind: requests answered
LIST_BURST, LIST_RATE_HZ = 3, 1.0             # per peer: PARAM_REQUEST_LIST accepted
_SIGNING_EPOCH = 1420070400.0        # 2015-01-01 00:00:00 UTC
COMP_ID = 1


class VehicleEndpoint:
    """MAVLink over UDP for one `EmulatedAutopilot` (module docstring).

    Args:
        autopilot: the vehicle's EmulatedAutopilot (its sysid and personality are used).
        index: vehicle index i: default bind 127.0.0.1:(14580 + i), remote 127.0.0.1:(14540 + i).
        bind, remote: "host:port" overrides ("" remote: answer peers only).
        signing_key: 32-byte MAVLink 2 signing key, or None (no signing).
        rates: stream rates [Hz] by message name (`telemetry.DEFAULT_RATES`), 0 disables.
        max_peers: most learned peer addresses kept.
        link, rng, link_step: radio emulation (module docstring), its numpy Generator
            (needed when the link is active) and the loop step [s] poll() is called at.
    """

    def __init__(self, autopilot, *, index: int = 0, bind: str | None = None,
                 remote: str | None = None, signing_key: bytes | None = None,
                 rates: dict | None = None, max_peers: int = 8,
                 link: LinkProfile | None = None, rng=None, link_step: float = 1e-3) -> None:
        if not (isinstance(index, int) and 0 <= index < 1000):
            raise ValueError(f"VehicleEndpoint.index: expected an int in [0, 1000), got {index!r}")
        self.ap = autopilot
        self.d = ardupilotmega if autopilot.personality == "ardupilot" else common
        self.bind_addr = udp_address(f"127.0.0.1:{14580 + index}" if bind is None else bind, "bind")
        self.remote_addr = udp_address(f"127.0.0.1:{14540 + index}" if remote is None else remote,
                                 "remote")
        if self.bind_addr is None:
            raise ValueError("VehicleEndpoint.bind: expected 'host:port', got ''")
        self.counters: dict[str, int] = {"rx_datagrams": 0, "rx_msgs": 0, "tx_msgs": 0}
        self.drop_link = False  # set by the bridge's link_loss fault: drop all traffic both ways
        self._radio = (Radio(link, rng, link_step, self.counters)
                       if link is not None and link.active else None)
        self._dests: list[tuple[str, int]] = [self.remote_addr] if self.remote_addr else []
        self._max_peers = max_peers
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(self.bind_addr)
        except OSError as e:
            self._sock.close()
            raise OSError(e.errno, f"VehicleEndpoint: cannot bind {self.bind_addr}: {e}") from None
        self._sock.setblocking(False)
        self._poller = select.poll()          # poll(0) is cheaper than a failing recvfrom
        self._poller.register(self._sock, select.POLLIN)
        self._mav = self.d.MAVLink(self, srcSystem=autopilot.sysid, srcComponent=COMP_ID)
        self.telemetry = Telemetry(self.d, autopilot, rates)
        self.params = ParamProtocol(autopilot, self.d, self._send, self._bad)
        self._home_sent = -1
        self._last_plant = None              # for messages requested during poll()
        self._log_t: dict[str, float] = {}
        self._now = 0.0
        self._protected = {self.d.MAVLINK_MSG_ID_COMMAND_LONG, self.d.MAVLINK_MSG_ID_COMMAND_INT,
                           self.d.MAVLINK_MSG_ID_SET_MODE, self.d.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
                           self.d.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
                           self.d.MAVLINK_MSG_ID_PARAM_SET}
        self._sign_base = 0
        if signing_key is not None:
            if not (isinstance(signing_key, (bytes, bytearray)) and len(signing_key) == 32):
                raise ValueError(f"VehicleEndpoint.signing_key: expected 32 bytes, got "
                                 f"{type(signing_key).__name__} of length "
                                 f"{len(signing_key) if hasattr(signing_key, '__len__') else '?'}")
            s = self._mav.signing
            s.secret_key = bytes(signing_key)
            s.sign_outgoing = True
            s.link_id = index & 0xFF
            s.allow_unsigned_callback = lambda mav, msg_id: msg_id not in self._protected
            self._sign_base = int((time.time() - _SIGNING_EPOCH) * 1e5)
            s.timestamp = self._sign_base
        d = self.d
        self._handlers = {
            d.MAVLINK_MSG_ID_HEARTBEAT: self._on_heartbeat,
            d.MAVLINK_MSG_ID_COMMAND_LONG: self._on_command_long,
            d.MAVLINK_MSG_ID_COMMAND_INT: self._on_command_int,
            d.MAVLINK_MSG_ID_SET_MODE: self._on_set_mode,
            d.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET: self._on_attitude_target,
            d.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED: self._on_position_target,
            d.MAVLINK_MSG_ID_PARAM_REQUEST_LIST: self._on_param_list,
            d.MAVLINK_MSG_ID_PARAM_REQUEST_READ: self._on_param_read,
            d.MAVLINK_MSG_ID_PARAM_SET: self._on_param_set,
            d.MAVLINK_MSG_ID_REQUEST_DATA_STREAM: self._on_data_stream,
            d.MAVLINK_MSG_ID_TIMESYNC: self._on_timesync,
        }
        self._sp_ids = {d.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
                        d.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED}
        self._limits: dict[int, tuple[float, float]] = {   # msgid -> (burst, rate [1/s])
            mid: (float(REQUEST_BURST), REQUEST_RATE_HZ) for mid in (
                d.MAVLINK_MSG_ID_PARAM_REQUEST_READ, d.MAVLINK_MSG_ID_PARAM_SET,
                d.MAVLINK_MSG_ID_COMMAND_LONG, d.MAVLINK_MSG_ID_COMMAND_INT, d.MAVLINK_MSG_ID_SET_MODE,
                d.MAVLINK_MSG_ID_TIMESYNC, d.MAVLINK_MSG_ID_REQUEST_DATA_STREAM)}
        self._limits[d.MAVLINK_MSG_ID_PARAM_REQUEST_LIST] = (float(LIST_BURST), LIST_RATE_HZ)
        self._buckets: dict[tuple, list[float]] = {}     # (peer, msgid) -> [tokens, t]
        self._src: tuple[str, int] | None = None          # source of the datagram being handled

    # ------------------------------------------------------------------ bookkeeping

    def _count(self, key: str) -> None:
        self.counters[key] = self.counters.get(key, 0) + 1

    def _bad(self, key: str, detail: str = "") -> None:
        """Count `key` and log it (at most once per 5 s of loop time per key)."""
        self._count(key)
        if self._now - self._log_t.get(key, -math.inf) >= _LOG_EVERY:
            self._log_t[key] = self._now
            log.warning("vehicle %d: %s %s (%d so far)", self.ap.sysid, key, detail,
                        self.counters[key])

    def write(self, buf: bytes) -> None:
        """pymavlink's file interface: send one frame to every destination."""
        for addr in self._dests:
            try:
                self._sock.sendto(buf, addr)
            except OSError as e:
                self._bad("tx_error", f"to {addr}: {e}")
        self.counters["tx_msgs"] += 1

    def _send(self, msg) -> None:
        if self.drop_link:                        # fault injection: the radio is down
            self.counters["tx_dropped_link_fault"] = self.counters.get("tx_dropped_link_fault", 0) + 1
            return
        try:
            self._mav.send(msg)
        except Exception as e:  # noqa: BLE001 - a builder bug must not stop the loop
            self._bad("tx_encode_error", f"{msg.get_type()}: {e!r}")

    def close(self) -> None:
        """Close the socket (idempotent)."""
        if self._sock.fileno() >= 0:
            self._poller.unregister(self._sock)
        self._sock.close()

    @property
    def peers(self) -> list[tuple[str, int]]:
        return list(self._dests)

    @property
    def link_mean_delay_s(self) -> float:
        """Mean delay [s] the radio emulation applied to what it delivered (nan if none)."""
        return math.nan if self._radio is None else self._radio.mean_delay_s

    # ------------------------------------------------------------------ receive

    def poll(self, t: float) -> None:
        """Drain the socket (non-blocking, at most 64 datagrams) and dispatch, then hand on
        what the radio emulation delivers by t. Never raises."""
        try:
            if self._poller.poll(0):
                self._receive(t)
            radio = self._radio
            if radio is not None and radio.due(t):
                self._now = t
                for handler, msg in radio.deliver(t):
                    try:
                        handler(t, msg)
                    except Exception as e:  # noqa: BLE001 - a handler bug must not stop the loop
                        self._bad("rx_internal_error", repr(e))
        except Exception as e:  # noqa: BLE001 - nothing received may stop the loop (counted, logged)
            self._bad("rx_internal_error", repr(e))

    def _allow(self, mid: int, t: float) -> bool:
        """Token bucket of (this datagram's peer, mid) (module docstring): True if answered."""
        src = self._src
        peer = src if src is not None and src in self._dests else None
        burst, rate = self._limits[mid]
        b = self._buckets.get((peer, mid))
        if b is None:
            b = self._buckets[(peer, mid)] = [burst, t]
        elif t > b[1]:
            b[0] = min(burst, b[0] + (t - b[1]) * rate)
            b[1] = t
        if b[0] >= 1.0:
            b[0] -= 1.0
            return True
        return False

    def _receive(self, t: float) -> None:
        self._now = t
        sock = self._sock
        for _ in range(_MAX_DATAGRAMS):
            try:
                data, addr = sock.recvfrom(4096)
            except BlockingIOError:
                return
            except OSError as e:                 # e.g. ECONNREFUSED from an ICMP error
                self._bad("rx_os_error", str(e))
                return
            self.counters["rx_datagrams"] += 1
            if self.drop_link:                    # fault injection: lost on the way in
                self._count("rx_dropped_link_fault")
                continue
            if addr not in self._dests and len(self._dests) < self._max_peers:
                self._dests.append(addr)
                log.info("vehicle %d: new peer %s:%d", self.ap.sysid, addr[0], addr[1])
            self._src = addr
            try:
                self._datagram(t, data)
            except Exception as e:  # noqa: BLE001 - a handler bug must not stop the loop
                self._bad("rx_internal_error", repr(e))
            finally:
                self._src = None

    def _datagram(self, t: float, data: bytes) -> None:
        for frame, signed in split_frames(data, self._bad):
            self._frame(t, frame, signed)

    def _frame(self, t: float, frame: bytearray, signed: bool) -> None:
        try:
            msg = self._mav.decode(frame)
        except self.d.MAVError as e:
            text = str(e)
            if "CRC" in text:
                reason = "crc"
            elif "signature" in text:
                reason = "signature" if signed else "unsigned"
            elif "length" in text:
                reason = "length"
            else:
                reason = "malformed"
            return self._bad("rx_bad_" + reason, text[:80])
        if isinstance(msg, self.d.MAVLink_unknown):
            return self._bad("rx_bad_unknown_msgid", str(msg.get_msgId()))
        self.counters["rx_msgs"] += 1
        mid = msg.get_msgId()
        handler = self._handlers.get(mid)
        if handler is None:
            self._count("rx_ignored")
            return
        if mid in self._limits and not self._allow(mid, t):
            return self._bad("rx_rate_limited", msg.get_type())
        setpoint = mid in self._sp_ids
        if setpoint:
            self._count("sp_heard")
        radio = self._radio
        if radio is not None and radio.carries(setpoint):
            radio.send(t, handler, msg)
            return
        handler(t, msg)

    def _for_us(self, target_system: int, target_component: int, *, broadcast: bool) -> bool:
        ok_sys = target_system == self.ap.sysid or (broadcast and target_system == 0)
        if ok_sys and target_component in (0, COMP_ID):
            return True
        self._bad("rx_wrong_target", f"for {target_system}/{target_component}")
        return False

    # ------------------------------------------------------------------ handlers

    def _on_heartbeat(self, t: float, msg) -> None:
        self._count("rx_heartbeat")

    def _ack(self, command: int, result: int, msg) -> None:
        self._send(self.d.MAVLink_command_ack_message(command, result, 0, 0, msg.get_srcSystem(),
                                                      msg.get_srcComponent()))
        self._count(f"cmd_{command}_result_{result}")

    def _on_command_long(self, t: float, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component, broadcast=True):
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                 msg.param7)
            self._command(t, msg.command, p, msg)

    def _on_command_int(self, t: float, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component, broadcast=True):
            p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7, msg.y * 1e-7,
                 msg.z)
            self._command(t, msg.command, p, msg)

    def _command(self, t: float, command: int, p: tuple, msg) -> None:
        d, replies = self.d, []
        if command == d.MAV_CMD_REQUEST_MESSAGE:
            m = self.telemetry.build(int(p[0]) if math.isfinite(p[0]) else -1, t, self._last_plant)
            result = d.MAV_RESULT_ACCEPTED if m is not None else d.MAV_RESULT_UNSUPPORTED
            replies = [m] if m is not None else []
        elif command == d.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            result = d.MAV_RESULT_ACCEPTED
            replies = [self.telemetry.autopilot_version()]
        elif command == d.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = math.isfinite(p[0]) and self.telemetry.set_interval(int(p[0]), p[1])
            result = d.MAV_RESULT_ACCEPTED if ok else d.MAV_RESULT_UNSUPPORTED
        elif command == d.MAV_CMD_GET_HOME_POSITION:
            m = self.telemetry.build(d.MAVLINK_MSG_ID_HOME_POSITION, t, self._last_plant)
            result = d.MAV_RESULT_ACCEPTED if m is not None else d.MAV_RESULT_TEMPORARILY_REJECTED
            replies = [m] if m is not None else []
        else:
            result = self.ap.command(t, command, p)
            if result == d.MAV_RESULT_UNSUPPORTED:
                self._bad("cmd_unsupported", f"command {command}")
        self._ack(command, result, msg)
        for m in replies:
            self._send(m)

    def _on_set_mode(self, t: float, msg) -> None:
        if msg.target_system != self.ap.sysid:
            return self._bad("rx_wrong_target", f"SET_MODE for {msg.target_system}")
        command, result = self.ap.set_mode_message(t, msg.base_mode, msg.custom_mode)
        self._ack(command, result, msg)

    def _on_attitude_target(self, t: float, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component, broadcast=False):
            self._count("sp_rx")
            self.ap.attitude_target(t, msg.type_mask, msg.q, (msg.body_roll_rate,
                                    msg.body_pitch_rate, msg.body_yaw_rate), msg.thrust)

    def _on_position_target(self, t: float, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component, broadcast=False):
            self._count("sp_rx")
            self.ap.position_target_local(t, msg.coordinate_frame, msg.type_mask,
                                          (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz), msg.yaw)

    def _on_param_list(self, t: float, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component, broadcast=True):
            self.params.on_list()

    def _on_param_read(self, t: float, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component, broadcast=True):
            self.params.on_read(msg)

    def _on_param_set(self, t: float, msg) -> None:
        if self._for_us(msg.target_system, msg.target_component, broadcast=True):
            self.params.on_set(t, msg)

    def _on_data_stream(self, t: float, msg) -> None:
        if self.ap.personality != "ardupilot":
            self._count("rx_ignored")
            return
        if self._for_us(msg.target_system, msg.target_component, broadcast=True):
            hz = float(msg.req_message_rate) if msg.start_stop else 0.0
            self.telemetry.set_group_rate(msg.req_stream_id, hz)

    def _on_timesync(self, t: float, msg) -> None:
        if msg.tc1 == 0:
            self._send(self.d.MAVLink_timesync_message(int(t * 1e9), msg.ts1))

    # ------------------------------------------------------------------ send

    def send_telemetry(self, t: float, plant) -> None:
        """Send what is due at t: streams, STATUSTEXT, PARAM_VALUE list, HOME_POSITION."""
        self._last_plant = plant
        ap = self.ap
        if t < self.telemetry.next_any and not self.params.queue and not ap.pending_texts \
                and ap.home_version == self._home_sent:
            return
        self._now = t
        if self._sign_base:
            s = self._mav.signing
            s.timestamp = max(s.timestamp, self._sign_base + int(t * 1e5))
        if ap.pending_texts:
            for severity, text in ap.pop_statustexts():
                log.info("vehicle %d STATUSTEXT %d: %s", ap.sysid, severity, text)
                self._send(self.d.MAVLink_statustext_message(severity, text.encode()[:50], 0, 0))
        if ap.home_version != self._home_sent and ap.home is not None and ap.snapshot is not None:
            self._home_sent = ap.home_version
            self._send(self.telemetry.build(self.d.MAVLINK_MSG_ID_HOME_POSITION, t, plant))
        if self.params.queue:
            self.params.drain(_PARAMS_PER_CALL)
        if t >= self.telemetry.next_any:
            self.telemetry.due(t, plant, self._send)
