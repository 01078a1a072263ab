"""`MavsdkLink`: the same `Link` over MAVSDK (PX4 only), for PX4 users who prefer it.

MAVSDK here is pip `mavsdk` >= 4: the C++ library through ctypes, in-process, with its own
threads (no mavsdk_server, no gRPC, no asyncio). So the calls are used directly:
Action.arm / disarm / kill / hold / land, Offboard.set_attitude_rate / start, Telemetry's
subscriptions cached in plain attributes (armed, called on every vehicle heartbeat, which
also gives the heartbeat age; flight mode; landed state; battery; position; STATUSTEXT:
~15 callbacks a second on MAVSDK's thread), so `status()` is a cheap Python snapshot
that a 100 Hz loop may call every step.
Deviation from the brief's asyncio-thread design: unnecessary with this API, since
`set_attitude_rate` is a native call that packs and sends one frame and returns, and
latest-wins holds by construction: MAVSDK keeps one setpoint, not a queue.

Setpoints: Offboard.set_attitude_rate(AttitudeRate(roll_deg_s, pitch_deg_s, yaw_deg_s,
thrust_value)); MAVSDK takes DEGREES per second (converted here from rad/s FRD) and sends
SET_ATTITUDE_TARGET type_mask 128 at once. MAVSDK also resends the last setpoint on its own
every 50 ms when none is set for 50 ms (20 Hz: the stream never stops while offboard is
set up, until close()), and sends its own 1 Hz heartbeat and time_boot_ms.

Bytes (`LinkStats.estimated_bytes` True): MAVSDK's traffic is not visible to Python, so it
is modelled: every set and every 50 ms resend is one 51-byte frame, a heartbeat is 21 bytes
a second, a command 45 bytes; parameter and version requests MAVSDK makes on its own are
not counted. bytes_in is 0 (not observable).

Port (udpin): MAVSDK binds its UDP server with SO_REUSEADDR, so a second MAVSDK or a pymavlink
GCS on the same port would share it, and the last one bound receives the vehicle's datagrams
(the first loses its telemetry). So before MAVSDK binds, the port is probed with an exclusive
bind (in use: `LinkError` "link.url <url>: port in use (another companion or GCS?)"), and
once it is bound, SO_REUSEADDR is cleared on MAVSDK's socket (found in /proc/self/fd; Linux),
which makes later binds of the port fail (`_make_exclusive`; a warning if it cannot).

Not supported (clear errors): ArduPilot (preflight and start_offboard name the pymavlink
backend), MAVLink signing (refused by `LinkConfig`), modes other than hold / land /
offboard (use the pymavlink backend). Retries and ack timeouts are MAVSDK's own.
"""

from __future__ import annotations

import logging
import math
import os
import socket
import threading
import time
from collections import deque
from typing import Any

from companion.hints import fix_text, hint_text
from companion.link import modes
from companion.link.accounting import SETPOINT_BYTES, Accounting, MavsdkTrafficModel
from companion.link.bucket import TokenBucket
from companion.link.config import LinkConfig, mavsdk_url
from companion.link.exclusive import bind_udp_exclusive, port_in_use
from companion.link.types import LinkError, LinkStats, StatusText, VehicleInfo, VehicleStatus
from companion.link.vehicle_state import MAX_TEXTS

log = logging.getLogger("companion.link")
_mlog = logging.getLogger("companion.link.mavsdk")
STREAM_MIN_S = 1.2
WATCHDOG_S = 0.8                         # [s] no submit() this long with offboard on -> stop MAVSDK's resend
_DEG = 180.0 / math.pi
# MAVSDK Telemetry.FlightMode -> normalized name (`companion.link.modes`)
_FLIGHT_MODES = {0: "unknown", 1: "ready", 2: "takeoff", 3: "hold", 4: "mission", 5: "rtl",
                 6: "land", 7: "offboard", 8: "follow_target", 9: "manual", 10: "altctl",
                 11: "posctl", 12: "acro", 13: "stabilized", 14: "rattitude"}
_LANDED = {0: "undefined", 1: "on_ground", 2: "in_air", 3: "takeoff", 4: "landing"}
_LOG_LEVELS = {0: logging.DEBUG, 1: logging.INFO, 2: logging.WARNING, 3: logging.ERROR}
_log_hooked = False


def _hook_mavsdk_log() -> None:
    """Route MAVSDK's console log into python logging (it would print to stdout, which the
    CLI's --json output owns). Process-wide, once."""
    global _log_hooked
    if _log_hooked:
        return
    from mavsdk import log_subscribe

    def on_log(level, message, file, line) -> bool:
        _mlog.log(_LOG_LEVELS.get(int(level), logging.INFO), "%s", message)
        return True

    log_subscribe(on_log)
    _log_hooked = True


def _finite(*xs: float) -> bool:
    return all(x - x == 0.0 for x in xs)


def _udp_server(url: str) -> tuple[str, int] | None:
    """(host, port) MAVSDK's UDP server of a MAVSDK URL binds, or None (not a UDP server)."""
    scheme, _, rest = url.partition("://")
    host, sep, port = rest.rpartition(":")
    if scheme not in ("udpin", "udp") or not sep or not port.isdigit():
        return None
    return host or "0.0.0.0", int(port)


def _refuse_if_in_use(config_url: str, host: str, port: int) -> None:
    """LinkError if host:port cannot be bound exclusively now (another socket has it)."""
    bind_udp_exclusive(config_url, host, port).close()


def _make_exclusive(host: str, port: int) -> int:
    """Clear SO_REUSEADDR / SO_REUSEPORT on this process's UDP sockets bound to host:port
    (MAVSDK's): a later bind of the port by anyone then fails. Returns how many were found."""
    found = 0
    try:
        fds = [int(n) for n in os.listdir("/proc/self/fd")]
    except OSError:
        return 0
    for fd in fds:
        try:
            if not os.readlink(f"/proc/self/fd/{fd}").startswith("socket:"):
                continue
            s = socket.socket(fileno=os.dup(fd))
        except OSError:
            continue
        try:
            if s.family == socket.AF_INET and s.type == socket.SOCK_DGRAM and s.getsockname() == (host, port):
                s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 0)
                if hasattr(socket, "SO_REUSEPORT"):
                    s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 0)
                found += 1
        except OSError:
            pass
        finally:
            s.close()                  # the duplicate only; MAVSDK's descriptor stays open
    return found


class MavsdkLink:
    """`Link` over MAVSDK (module docstring). Construct, then `connect`."""

    def __init__(self, config: LinkConfig) -> None:
        if not isinstance(config, LinkConfig) or config.backend != "mavsdk":
            raise ValueError(f"MavsdkLink: expected a LinkConfig with backend 'mavsdk', "
                             f"got {config!r}")
        self.cfg = config
        self._clock = config.clock
        self._curve = config.thrust_curve
        self._acc = Accounting(config.budget_bytes_s, estimated=True)
        self._bucket = TokenBucket(config.rate_hz)
        self._lock = threading.Lock()            # accounting + model of MAVSDK's resends
        # MAVSDK objects, made by connect (mavsdk has no type information)
        self._mavsdk: Any = None
        self._system: Any = None
        self._tel: Any = None
        self._action: Any = None
        self._offboard: Any = None
        self._info: VehicleInfo | None = None
        self._closed = False
        self._hb_t = -math.inf
        self._hb_count = 0
        self._texts: deque[StatusText] = deque(maxlen=MAX_TEXTS)
        self._text_seq = 0
        self._model = MavsdkTrafficModel(self._acc)
        self._stream_t0 = math.inf
        self._AttitudeRate: Any = None
        self._Attitude: Any = None
        self._cache: dict[str, Any] = {}         # telemetry written by MAVSDK's callbacks
        self._offboard_on = False
        self.watchdog_trips = 0

    # ------------------------------------------------------------------ connect / close

    def connect(self, timeout_s: float) -> VehicleInfo:
        """Add the connection, wait up to timeout_s [s] for an autopilot (of target_system if
        set), create the plugins; MAVSDK starts its own heartbeat."""
        if self._info is not None:
            return self._info
        if self._closed:
            raise LinkError("connect: the link is closed")
        if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
            raise ValueError(f"connect: timeout_s expected > 0, got {timeout_s!r}")
        _hook_mavsdk_log()
        from mavsdk import Configuration, ConnectionResult, Mavsdk
        from mavsdk.plugins.action import Action
        from mavsdk.plugins.offboard.offboard import Attitude, AttitudeRate, Offboard
        from mavsdk.plugins.telemetry import Telemetry
        self._AttitudeRate = AttitudeRate
        self._Attitude = Attitude
        cfg = self.cfg
        src = cfg.source_system or 1
        self._mavsdk = Mavsdk(Configuration.create_manual(src, cfg.source_component, True))
        url = mavsdk_url(cfg.url, cfg.baud)
        server = _udp_server(url)
        if server is not None:
            try:
                _refuse_if_in_use(cfg.url, *server)
            except LinkError:
                self.close()
                raise
        res = self._mavsdk.add_any_connection(url)
        if res != ConnectionResult.SUCCESS:
            self.close()
            if server is not None and res == ConnectionResult.BIND_ERROR:
                raise port_in_use(cfg.url)
            raise LinkError(f"connect: MAVSDK cannot open {url!r}: {ConnectionResult(res).name}")
        if server is not None and not _make_exclusive(*server):
            log.warning("link (mavsdk): MAVSDK's socket on %s:%d not found: another process could "
                        "bind the port too and take the vehicle's datagrams", *server)
        system = self._find_system(timeout_s)
        if system is None:
            self.close()
            raise LinkError(f"connect: no autopilot heartbeat on {url} within {timeout_s:g} s: "
                            + fix_text("no_heartbeat", url=self.cfg.url, port=url.rpartition(":")[2]))
        self._system = system
        self._tel, self._action, self._offboard = Telemetry(system), Action(system), Offboard(system)
        tel = self._tel
        self._cache.update(armed=bool(tel.armed()), mode=int(tel.flight_mode()),
                           landed=int(tel.landed_state()), battery=tel.battery(),
                           position=tel.position())
        tel.subscribe_armed(self._on_heartbeat)
        tel.subscribe_status_text(self._on_text)
        for name, sub in (("mode", tel.subscribe_flight_mode), ("landed", tel.subscribe_landed_state),
                          ("battery", tel.subscribe_battery), ("position", tel.subscribe_position)):
            sub(self._setter(name))
        self._hb_t = self._clock()
        self._model.start(self._hb_t)
        ap = {1: "px4", 2: "ardupilot"}.get(int(system.autopilot_type()), "unknown")
        ids = system.component_ids()
        self._info = VehicleInfo(ap, system.get_system_id(), ids[0] if ids else 1,
                                 self._firmware(system), 0, src, cfg.source_component)
        if cfg.source_system == 0 and src != self._info.sysid:
            log.info("link (mavsdk): sending as sysid %d (MAVSDK needs the id before it sees "
                     "the vehicle %d; set source_system to match)", src, self._info.sysid)
        log.info("link (mavsdk): connected to %s sysid %d on %s", ap, self._info.sysid, url)
        threading.Thread(target=self._watchdog, name="mavsdk-watchdog", daemon=True).start()
        return self._info

    def _watchdog(self) -> None:
        """MAVSDK's Offboard plugin resends the last setpoint every 50 ms by itself, so a
        companion loop that hangs would never trip PX4's offboard-loss failsafe
        (COM_OF_LOSS_T). If offboard is on and no submit() came for ``WATCHDOG_S`` (companion
        clock) while the vehicle is still in OFFBOARD, stop the plugin (MAVSDK then puts PX4 in
        Hold), as PX4's own offboard-loss failsafe would have. A mode the vehicle is in for
        another reason (LAND) is left alone."""
        while not self._closed:
            time.sleep(0.05)
            if not self._offboard_on:
                continue
            with self._lock:
                idle = self._clock() - self._model.last_set
            if idle > WATCHDOG_S:
                self._offboard_on = False
                if self._mode() != "offboard":  # e.g. LAND by the companion or a failsafe: leave it
                    continue
                self.watchdog_trips += 1
                log.error("link (mavsdk): no setpoint from the companion for %.2f s: stopping MAVSDK's "
                          "offboard resend so the vehicle's offboard-loss failsafe can act", idle)
                try:
                    self._offboard.stop()
                except Exception as e:  # noqa: BLE001 - the failsafe goal is met either way
                    log.warning("link (mavsdk): offboard.stop() failed: %r", e)

    def _find_system(self, timeout_s: float):
        want = self.cfg.target_system
        end = time.monotonic() + timeout_s
        if not want:
            return self._mavsdk.first_autopilot(timeout_s)
        while time.monotonic() < end:
            for s in self._mavsdk.get_systems():
                if s.get_system_id() == want and s.has_autopilot():
                    return s
            time.sleep(0.05)
        return None

    @staticmethod
    def _firmware(system) -> str | None:
        from mavsdk.plugins.info import Info
        try:
            v = Info(system).get_version()
        except Exception as e:  # noqa: BLE001 - mavsdk's InfoError (not yet received) or a gRPC error: no version
            log.debug("link (mavsdk): no version: %r", e)
            return None
        return f"{v.flight_sw_major}.{v.flight_sw_minor}.{v.flight_sw_patch}"

    def _setter(self, key: str):
        cache = self._cache

        def on_update(value, *_):               # MAVSDK thread
            cache[key] = value
        return on_update

    def _on_heartbeat(self, armed, *_):          # MAVSDK thread
        self._cache["armed"] = bool(armed)
        self._hb_t = self._clock()
        self._hb_count += 1

    def _on_text(self, st, *_):                  # MAVSDK thread
        self._texts.append(StatusText(self._clock(), int(st.type), str(st.text)))
        self._text_seq += 1

    @property
    def info(self) -> VehicleInfo | None:
        return self._info

    def close(self) -> None:
        """Destroy the MAVSDK instance (idempotent); warns if the vehicle is still armed."""
        if self._closed:
            return
        self._closed = True
        if self._tel is not None:
            try:
                if self._cache.get("armed"):
                    log.warning("link (mavsdk): closing while the vehicle is ARMED (mode %s): it "
                                "is now on its own failsafes", self._mode())
            except Exception as e:  # noqa: BLE001 - close never raises; the warning is best effort
                log.debug("link (mavsdk) close: %r", e)
        if self._mavsdk is not None:
            self._mavsdk.destroy()

    def __enter__(self) -> "MavsdkLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _require(self, what: str) -> VehicleInfo:
        """The connected vehicle (LinkError if not connected)."""
        if self._info is None or self._closed:
            raise LinkError(f"{what}: not connected (call connect() first)")
        return self._info

    def _require_px4(self, what: str) -> None:
        info = self._require(what)
        if info.autopilot != "px4":
            raise LinkError(f"{what}: " + hint_text("mavsdk_px4_only", autopilot=info.autopilot))

    # ------------------------------------------------------------------ setpoints

    def will_send(self, t: float) -> bool:
        return self._bucket.ready(t)

    def thrust_norm(self, thrust_n: float) -> float:
        """The normalized thrust submit() would send for thrust_n [N]."""
        return self._curve.to_norm(thrust_n)

    def submit(self, t: float, omega_frd: tuple[float, float, float], thrust_n: float) -> bool:
        """As `PymavlinkLink.submit`: send now if a token is there (MAVSDK AttitudeRate in
        deg/s), else drop; non-finite input raises LinkError and sends nothing."""
        c0 = time.perf_counter()
        wx, wy, wz = omega_frd
        if not _finite(wx, wy, wz, thrust_n, t):
            self._acc.rejected += 1
            raise LinkError(f"submit: non-finite setpoint t={t!r} omega_frd={tuple(omega_frd)!r} "
                            f"thrust_n={thrust_n!r} (not sent)")
        if self._info is None or self._closed:
            raise LinkError("submit: not connected (call connect() first)")
        if not self._bucket.take(t):
            self._acc.suppressed += 1
            return False
        u = self._curve.to_norm(thrust_n)
        try:
            self._offboard.set_attitude_rate(self._AttitudeRate(wx * _DEG, wy * _DEG, wz * _DEG, u))
        except Exception as e:  # noqa: BLE001 - any MAVSDK failure (OffboardError: no system, ...) is a LinkError
            raise LinkError(f"submit: MAVSDK set_attitude_rate failed: {e}") from None
        now = self._clock()
        with self._lock:
            if now - self._model.last_set > 0.5:
                self._stream_t0 = now
            self._model.setpoint(now)
            self._acc.setpoint(t, SETPOINT_BYTES, time.perf_counter() - c0)
        return True

    def submit_attitude(self, t: float, quat_ned_frd, thrust_n: float) -> bool:
        """As `PymavlinkLink.submit_attitude` (MAVSDK Attitude in degrees, ZYX Euler)."""
        import math

        qw, qx, qy, qz = quat_ned_frd
        if not _finite(qw, qx, qy, qz, thrust_n, t):
            self._acc.rejected += 1
            raise LinkError(f"submit_attitude: non-finite setpoint q={tuple(quat_ned_frd)!r} (not sent)")
        if not self._bucket.take(t):
            self._acc.suppressed += 1
            return False
        roll = math.atan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
        pitch = math.asin(max(-1.0, min(1.0, 2 * (qw * qy - qz * qx))))
        yaw = math.atan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        try:
            self._offboard.set_attitude(self._Attitude(roll * _DEG, pitch * _DEG, yaw * _DEG,
                                                       self._curve.to_norm(thrust_n)))
        except Exception as e:  # noqa: BLE001 - any MAVSDK failure is a LinkError
            raise LinkError(f"submit_attitude: MAVSDK set_attitude failed: {e}") from None
        with self._lock:
            self._model.setpoint(self._clock())
            self._acc.setpoint(t, SETPOINT_BYTES, 0.0)
        return True

    # ------------------------------------------------------------------ commands

    def _call(self, what: str, fn) -> None:
        text0 = self._text_seq
        with self._lock:
            self._model.command(self._clock())
        try:
            fn()
        except Exception as e:  # noqa: BLE001 - ActionError / OffboardError / gRPC: reported as a LinkError below
            result = getattr(getattr(e, "result", None), "name", type(e).__name__)
            end = time.monotonic() + 0.2
            while self._text_seq == text0 and time.monotonic() < end:
                time.sleep(0.01)
            texts = list(self._texts)[-(self._text_seq - text0):] if self._text_seq > text0 else []
            said = " | ".join(x.text for x in texts[-3:])
            raise LinkError(f"{what}: MAVSDK {result}" + (f"; vehicle says: {said}" if said else ""),
                            result=result, statustext=texts[-1].text if texts else "") from None
        with self._lock:
            self._acc.acks += 1

    def _verify_mode(self, name: str, what: str) -> None:
        end = time.monotonic() + self.cfg.mode_timeout_s
        while time.monotonic() < end:
            if self._mode() == name:
                return
            time.sleep(0.02)
        raise LinkError(f"{what}: accepted, but the vehicle reports mode {self._mode()!r} after "
                        f"{self.cfg.mode_timeout_s:g} s")

    def _verify_armed(self, armed: bool, what: str) -> None:
        end = time.monotonic() + self.cfg.mode_timeout_s
        while bool(self._cache.get("armed")) != armed:
            if time.monotonic() > end:
                raise LinkError(f"{what}: accepted, but the vehicle still reports "
                                f"{'dis' if armed else ''}armed after {self.cfg.mode_timeout_s:g} s")
            time.sleep(0.01)

    def arm(self) -> None:
        """Action.arm, then wait for a heartbeat that shows it (<= 1 s: MAVSDK cannot ask)."""
        self._require("arm")
        self._call("arm", self._action.arm)
        self._verify_armed(True, "arm")

    def disarm(self) -> None:
        self._require("disarm")
        self._call("disarm", self._action.disarm)
        self._verify_armed(False, "disarm")

    def kill(self) -> None:
        """MAVSDK Action.kill: force disarm (400 p1 = 0, p2 = 21196)."""
        self._require("kill")
        self._call("kill", self._action.kill)
        self._verify_armed(False, "kill")

    def start_offboard(self, *, require_stream: bool = True) -> None:
        """PX4 OFFBOARD via Offboard.start() (needs submit() for > 1 s first)."""
        self._require_px4("start_offboard")
        if require_stream:
            dur = self._clock() - self._stream_t0
            if not dur >= STREAM_MIN_S:
                raise LinkError("start_offboard: " + hint_text("px4_stream_first", "px4",
                                                               streamed=f"{max(0.0, dur):.2f} s",
                                                               min_s=STREAM_MIN_S))
        self._call("start_offboard", self._offboard.start)
        self._verify_mode("offboard", "start_offboard")
        self._offboard_on = True

    def set_mode(self, name: str) -> None:
        """"hold" (Action.hold), "land" (Action.land), "offboard"/"external" (start_offboard)."""
        self._require_px4(f"set_mode({name!r})")
        n = name.strip().lower()
        if n in ("offboard", "external"):
            return self.start_offboard()
        fn = {"hold": self._action.hold, "land": self._action.land}.get(n)
        if fn is None:
            raise LinkError(f"set_mode({name!r}): the MAVSDK backend switches to hold, land and "
                            f"offboard only; use backend='pymavlink' for other modes")
        self._call(f"set_mode({name!r})", fn)
        self._verify_mode(n, f"set_mode({name!r})")

    def preflight(self) -> list[str]:
        """[] for PX4 with a live link; ArduPilot is refused (the MAVSDK backend is PX4-only)."""
        info = self._require("preflight")
        out = []
        if info.autopilot != "px4":
            out.append(hint_text("mavsdk_px4_only", autopilot=info.autopilot))
        age = self._clock() - self._hb_t
        if age > self.cfg.heartbeat_timeout_s:
            out.append(hint_text("heartbeat_lost", info.autopilot, age=age, url=self.cfg.url,
                                 port=self.cfg.url.rpartition(":")[2]))
        return out

    # ------------------------------------------------------------------ observation

    def _mode(self) -> str:
        return _FLIGHT_MODES.get(int(self._cache.get("mode", 0)), "unknown")

    def status(self) -> VehicleStatus:
        """Snapshot of the cached telemetry. custom_mode is PX4's number for the mode MAVSDK
        reports (MAVSDK does not pass the raw one on); base_mode only carries the armed bit."""
        self._require("status")
        c, now = self._cache, self._clock()
        mode = self._mode()
        try:
            cm = modes.mode_command("px4", mode)[1]
        except ValueError:
            cm = 0
        armed = bool(c.get("armed"))
        bat, pos = c["battery"], c["position"]
        v, rem, alt = bat.voltage_v, bat.remaining_percent, pos.relative_altitude_m
        age = now - self._hb_t
        return VehicleStatus(
            armed=armed, mode=mode, custom_mode=cm, base_mode=128 if armed else 0,
            landed_state=_LANDED.get(int(c.get("landed", 0)), "undefined"),
            battery_v=v if math.isfinite(v) else None,
            battery_remaining=rem / 100.0 if math.isfinite(rem) else None,
            heartbeat_age_s=age, link_alive=age <= self.cfg.heartbeat_timeout_s, failsafe=None,
            altitude_m=alt if math.isfinite(alt) else None, p_ned=None,
            statustexts=tuple(self._texts))

    def stats(self) -> LinkStats:
        now = self._clock()
        with self._lock:
            self._model.advance(now)
            self._acc.heartbeats_received = self._hb_count
            return self._acc.snapshot(now)
