"""`PymavlinkLink`: the companion's MAVLink link over pymavlink (DESIGN.md §6, issue #4 item 4).

Transport and threads: `companion.link.transport` (udpin / udpout / tcp / serial, MAVLink 2,
a receiver thread that also sends our 1 Hz heartbeat). Setpoints are sent by `submit()` in
the caller's thread, at once, under the send lock (no queue, no sender thread): the bucket
decides, the frame is packed and written, and the call returns. Commands (arm, modes,
parameters) block the calling thread until the COMMAND_ACK (or PARAM_VALUE) arrives,
resending up to `command_retries` times (COMMAND_LONG.confirmation counts the resends); an
IN_PROGRESS ack extends the wait; a refusal raises `LinkError` with the MAV_RESULT name and
the vehicle's STATUSTEXTs since the command (waited for up to 0.2 s: they may follow the ack).

Setpoints: SET_ATTITUDE_TARGET, type_mask 128 (attitude ignored; body rates and thrust used;
bit 64 never set), q = [1, 0, 0, 0], body rates FRD [rad/s] as given, thrust normalized by the
configured `ThrustCurve`, addressed to the vehicle's sysid/compid, time_boot_ms = the caller's
t [s] in ms (mod 2^32). 51 bytes a frame (64 signed). Rates are not clamped (policy belongs
to the caller; the emulator rejects |rate| > 20 rad/s).

Mode rules: PX4 OFFBOARD needs the setpoint stream first (> 1 s at >= 2 Hz; checked against
what submit() sent, with a 0.2 s margin); ArduPilot GUIDED_NOGPS is refused here unless
GUID_OPTIONS has bit 3 (otherwise ArduPilot reads thrust as a climb rate). Mode switches and
arm / disarm / kill are confirmed by the heartbeat (one is requested with
MAV_CMD_REQUEST_MESSAGE right after the ack), not only by the ack.

Cost: the time submit() spends when it sends is in `LinkStats.send_cost_*`; one that finds
no token only checks its input and asks the bucket. Pack + sendto alone:
`python -m companion.link.send_cost` (results in BENCHMARKS.md).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time

from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.hints import fix_text, hint_text
from companion.link import modes
from companion.link.accounting import Accounting
from companion.link.bucket import TokenBucket
from companion.link.config import LinkConfig
from companion.link.transport import MavlinkTransport
from companion.link.types import LinkError, LinkStats, VehicleInfo, VehicleStatus
from companion.link.vehicle_state import VehicleState

log = logging.getLogger("companion.link")
TYPE_MASK = 128                       # ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
TYPE_MASK_ATTITUDE = 7                # body rates ignored: attitude + thrust (failsafe "level")
FORCE_DISARM = 21196
GUID_THRUST_AS_THRUST = 8             # ArduPilot GUID_OPTIONS bit 3
GUID_OPTIONS_MAX = 2**24              # a bitmask sent as float32 is exact up to here
STREAM_MIN_S = 1.2                    # PX4 wants > 1 s of setpoints before OFFBOARD (+ margin)
STREAM_GAP_S = 0.5                    # >= 2 Hz
_RESULTS = {e: v.name for e, v in mav2.enums["MAV_RESULT"].items()}
_CMDS = mav2.enums["MAV_CMD"]
_IN_PROGRESS = mav2.MAV_RESULT_IN_PROGRESS


def _port(url: str) -> str:
    """The port of a pymavlink URL, or the device of a serial one (for the hints)."""
    return url.rpartition(":")[2] if url.startswith(("udp", "tcp")) else url


def _finite(*xs: float) -> bool:
    return all(x - x == 0.0 for x in xs)


def guid_options_problem(raw: float) -> str:
    """The preflight problem of an ArduPilot GUID_OPTIONS value as the vehicle sent it ("" =
    none): bit 3 must be set; NaN, inf, negative, > 2^24 or fractional is no bitmask at all."""
    if not (_finite(raw) and 0 <= raw <= GUID_OPTIONS_MAX and raw == int(raw)):
        return (f"GUID_OPTIONS is {raw:g}: set GUID_OPTIONS = {GUID_THRUST_AS_THRUST} (bit 3, "
                f"'SetAttitudeTarget interprets Thrust As Thrust'; the vehicle sent a value that "
                f"is not a bitmask) and reboot the autopilot")
    v = int(raw)
    if v & GUID_THRUST_AS_THRUST:
        return ""
    return hint_text("guid_options", "ardupilot", value=v, fixed=v | GUID_THRUST_AS_THRUST)


class PymavlinkLink:
    """MAVLink link over pymavlink (module docstring). Construct, then `connect`."""

    def __init__(self, config: LinkConfig) -> None:
        if not isinstance(config, LinkConfig) or config.backend != "pymavlink":
            raise ValueError(f"PymavlinkLink: expected a LinkConfig with backend 'pymavlink', "
                             f"got {config!r}")
        self.cfg = config
        self._clock = config.clock
        self._curve = config.thrust_curve
        self._acc = Accounting(config.budget_bytes_s)
        self._bucket = TokenBucket(config.rate_hz)
        self._state = VehicleState(config.clock, config.target_system, config.heartbeat_timeout_s)
        self._tx = MavlinkTransport(config, self._state, self._acc)
        self._cmd_lock = threading.Lock()
        self._info: VehicleInfo | None = None
        self._closed = False
        self._stream_t0 = math.inf                     # [s, clock] stream start / last frame
        self._stream_last = -math.inf
        self.vehicle_params: dict[str, float] = {}     # read by preflight()

    # ------------------------------------------------------------------ connect / close

    def connect(self, timeout_s: float) -> VehicleInfo:
        """Open the transport, wait up to timeout_s [s] for an autopilot heartbeat, start the
        1 Hz heartbeat and the receiver, and ask for AUTOPILOT_VERSION (<= 1 s)."""
        if self._info is not None:
            return self._info
        if self._closed:
            raise LinkError("connect: the link is closed")
        if not (isinstance(timeout_s, (int, float)) and timeout_s > 0):
            raise ValueError(f"connect: timeout_s expected > 0, got {timeout_s!r}")
        t_end = time.monotonic() + timeout_s
        self._tx.open()
        st = self._state
        target = st.target if st.wait(lambda: st.target is not None, timeout_s) else None
        if target is None:
            sig = self._tx.mav.signing
            hint = (f"; {st.bad} undecodable frames (signing: {sig.badsig_count} bad signatures,"
                    f" {sig.reject_count} unsigned rejected: does the vehicle sign with this key?)"
                    if self.cfg.signing_key is not None else
                    f"; {st.bad} undecodable frames" if st.bad else "")
            self.close()
            raise LinkError(f"connect: no autopilot heartbeat on {self.cfg.url} within "
                            f"{timeout_s:g} s ({self._acc.bytes_in} bytes received{hint}): "
                            + fix_text("no_heartbeat", url=self.cfg.url, port=_port(self.cfg.url)))
        sysid, compid = target
        if self.cfg.source_system == 0:
            self._tx.set_source_system(sysid)
        self._info = VehicleInfo(st.autopilot, sysid, compid, None, st.mav_type,
                                 self._tx.mav.srcSystem, self.cfg.source_component)
        self._request(mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        if st.autopilot == "ardupilot":                 # ArduPilot streams on request only
            for stream, hz in ((mav2.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
                               (mav2.MAV_DATA_STREAM_POSITION, 10)):
                msg = self._tx.mav.request_data_stream_encode(sysid, compid, stream, hz, 1)
                self._tx.send(msg, self._clock())
        st.wait(lambda: st.version is not None, max(0.0, min(1.0, t_end - time.monotonic())))
        self._info = VehicleInfo(st.autopilot, sysid, compid, st.firmware, st.mav_type,
                                 self._tx.mav.srcSystem, self.cfg.source_component)
        log.info("link: connected to %s sysid %d compid %d (firmware %s) on %s", st.autopilot,
                 sysid, compid, st.firmware, self.cfg.url)
        return self._info

    @property
    def info(self) -> VehicleInfo | None:
        return self._info

    def close(self) -> None:
        """Stop the receiver and close the transport (idempotent). Warns if the vehicle is
        still armed: it then flies on its own failsafes (PX4 COM_OF_LOSS_T, GUID_TIMEOUT)."""
        if self._closed:
            return
        self._closed = True
        if self._info is not None and self._state.hb is not None:
            s = self._state.status()
            if s.armed:
                log.warning("link: closing while the vehicle is ARMED (mode %s, %s): it is now "
                            "on its own failsafes", s.mode, s.landed_state)
        self._tx.close()

    def __enter__(self) -> "PymavlinkLink":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _vehicle(self, what: str) -> VehicleInfo:
        """The connected vehicle (LinkError if not connected)."""
        if self._info is None or self._closed:
            raise LinkError(f"{what}: not connected (call connect() first)")
        return self._info

    def _target(self, what: str) -> tuple[int, int]:
        info = self._vehicle(what)
        return info.sysid, info.compid

    # ------------------------------------------------------------------ setpoints

    def will_send(self, t: float) -> bool:
        """Would `submit(t, ...)` send now (a token is there)?"""
        return self._bucket.ready(t)

    def thrust_norm(self, thrust_n: float) -> float:
        """The normalized thrust submit() would send for thrust_n [N]."""
        return self._curve.to_norm(thrust_n)

    def submit(self, t: float, omega_frd: tuple[float, float, float], thrust_n: float) -> bool:
        """Send a body-rate + thrust setpoint now if the rate budget has a token, else drop it
        (returns False; nothing is kept). t [s] companion clock, omega_frd [rad/s] FRD,
        thrust_n [N] total. Non-finite input raises LinkError and sends nothing."""
        wx, wy, wz = omega_frd
        if not _finite(wx, wy, wz, thrust_n, t):
            self._acc.rejected += 1
            raise LinkError(f"submit: non-finite setpoint t={t!r} omega_frd={tuple(omega_frd)!r} "
                            f"thrust_n={thrust_n!r} (not sent)")
        return self._send_setpoint("submit", t, TYPE_MASK, (wx, wy, wz), thrust_n, (1.0, 0.0, 0.0, 0.0))

    def submit_attitude(self, t: float, quat_ned_frd: tuple[float, float, float, float],
                        thrust_n: float) -> bool:
        """An attitude + thrust setpoint (type_mask 7: rates ignored), under the same rate
        budget as `submit`; for the failsafe "level at hover thrust" when mocap is lost (the
        companion can no longer close the attitude loop itself)."""
        qw, qx, qy, qz = quat_ned_frd
        if not _finite(qw, qx, qy, qz, thrust_n, t) or abs(qw * qw + qx * qx + qy * qy + qz * qz - 1.0) > 1e-3:
            self._acc.rejected += 1
            raise LinkError(f"submit_attitude: non-finite or non-unit setpoint q={tuple(quat_ned_frd)!r} "
                            f"thrust_n={thrust_n!r} (not sent)")
        return self._send_setpoint("submit_attitude", t, TYPE_MASK_ATTITUDE, (0.0, 0.0, 0.0), thrust_n,
                                   (qw, qx, qy, qz))

    def _send_setpoint(self, what: str, t: float, type_mask: int, rates: tuple, thrust_n: float,
                       q: tuple) -> bool:
        """The one SET_ATTITUDE_TARGET path: token, pack, send, stream timing, accounting."""
        c0 = time.perf_counter()
        if self._info is None or self._closed:
            raise LinkError(f"{what}: not connected (call connect() first)")
        if not self._bucket.take(t):
            self._acc.suppressed += 1
            return False
        info, u = self._info, self._curve.to_norm(thrust_n)
        now = self._clock()
        n = self._tx.send_setpoint(now, int(t * 1000.0) & 0xFFFFFFFF, (info.sysid, info.compid),
                                   type_mask, rates[0], rates[1], rates[2], u, q)
        if now - self._stream_last > STREAM_GAP_S:
            self._stream_t0 = now
        self._stream_last = now
        self._acc.setpoint(t, n, time.perf_counter() - c0)
        return True

    # ------------------------------------------------------------------ commands

    def _command(self, command: int, params: tuple, what: str) -> None:
        """COMMAND_LONG with ack wait and retries; LinkError on refusal or silence."""
        sysid, compid = self._target(what)
        st, cfg, acc = self._state, self.cfg, self._acc
        p = tuple(float(x) for x in params) + (0.0,) * (7 - len(params))
        name = _CMDS[command].name if command in _CMDS else str(command)
        with self._cmd_lock:
            text0, ack = st.text_seq, None
            for attempt in range(cfg.command_retries + 1):
                seq = st.ack_seq
                msg = self._tx.mav.command_long_encode(sysid, compid, command, attempt & 0xFF, *p)
                self._tx.send(msg, self._clock())
                if attempt:
                    acc.retries += 1
                else:
                    acc.commands += 1
                for _ in range(50):                   # IN_PROGRESS extends the wait
                    got = st.wait(lambda: self._ack(seq, command), cfg.command_timeout_s)  # noqa: B023 - called at once
                    if not got:
                        break
                    seq, ack = got
                    acc.acks += 1
                    if ack.result != _IN_PROGRESS:
                        break
                if ack is not None and ack.result != _IN_PROGRESS:
                    break
            if ack is None or ack.result == _IN_PROGRESS:
                raise LinkError(f"{what}: no COMMAND_ACK for {name} from vehicle {sysid} after "
                                f"{cfg.command_retries + 1} tries of {cfg.command_timeout_s:g} s")
            if ack.result == mav2.MAV_RESULT_ACCEPTED:
                if command in (mav2.MAV_CMD_DO_SET_MODE, mav2.MAV_CMD_COMPONENT_ARM_DISARM):
                    self._request(mav2.MAVLINK_MSG_ID_HEARTBEAT)   # status() sees it at once
                return
            # The reason may follow the ack, in several STATUSTEXTs (PX4: one per failed check,
            # then "Arming denied: ..."): collect until 50 ms pass without one (0.5 s at most).
            st.wait(lambda: st.text_seq > text0, 0.2)
            n, give_up = st.text_seq, time.monotonic() + 0.5
            while time.monotonic() < give_up and st.wait(lambda: st.text_seq > n, 0.05):  # noqa: B023 - called at once
                n = st.text_seq
            texts = st.texts_since(text0)[-3:]
            result = _RESULTS.get(ack.result, str(ack.result))
            said = " | ".join(x.text for x in texts)
            raise LinkError(f"{what}: vehicle refused {name} with {result}"
                            + (f"; it says: {said}" if said else ""),
                            result=result, statustext=texts[-1].text if texts else "")

    def _request(self, msg_id: int) -> None:
        """MAV_CMD_REQUEST_MESSAGE, fire and forget (its ack is ignored)."""
        sysid, compid = self._target("request")
        msg = self._tx.mav.command_long_encode(sysid, compid, mav2.MAV_CMD_REQUEST_MESSAGE, 0,
                                               msg_id, 0, 0, 0, 0, 0, 0)
        self._tx.send(msg, self._clock())

    def _ack(self, seq: int, command: int):
        st = self._state
        for s, m in reversed(st.acks):
            if s <= seq:
                return None
            if m.command == command:
                return s, m
        return None

    def read_param(self, name: str) -> float:
        """PARAM_REQUEST_READ `name` (retries as commands); the decoded value. A non-finite
        value (a broken or hostile vehicle) is LinkError "<name> is nan: ..." and is not put
        into `vehicle_params`."""
        v = self._read_param_raw(name)
        if not _finite(v):
            raise LinkError(f"read_param: {name} is {v:g}: the vehicle sent a value that is not a "
                            f"number; set {name} on the vehicle and read it again")
        self.vehicle_params[name] = v
        return v

    def _read_param_raw(self, name: str) -> float:
        """The value the vehicle sent for `name`, as sent (NaN / inf too)."""
        sysid, compid = self._target("read_param")
        st, cfg = self._state, self.cfg
        st.wanted_params.add(name)
        with self._cmd_lock:
            for _ in range(cfg.command_retries + 1):
                seq = st.param_seq
                msg = self._tx.mav.param_request_read_encode(sysid, compid, name.encode(), -1)
                self._tx.send(msg, self._clock())
                got = st.wait(lambda: name in st.params and st.params[name][3] > seq,  # noqa: B023 - called at once
                              cfg.command_timeout_s)
                if got:
                    return st.params[name][0]
        raise LinkError(f"read_param: no PARAM_VALUE for {name} after {cfg.command_retries + 1} "
                        f"tries of {cfg.command_timeout_s:g} s")

    def _verify_mode(self, custom_mode: int, what: str) -> None:
        st = self._state
        if not st.wait(lambda: st.hb is not None and st.hb.custom_mode == custom_mode,
                       self.cfg.mode_timeout_s):
            raise LinkError(f"{what}: accepted, but the heartbeat still shows mode "
                            f"{self.status().mode!r} after {self.cfg.mode_timeout_s:g} s")

    def _verify_armed(self, armed: bool, what: str) -> None:
        st = self._state
        if not st.wait(lambda: st.hb is not None and bool(st.hb.base_mode & 128) == armed,
                       self.cfg.mode_timeout_s):
            raise LinkError(f"{what}: accepted, but the heartbeat still shows "
                            f"{'dis' if armed else ''}armed after {self.cfg.mode_timeout_s:g} s")

    def arm(self) -> None:
        """Arm (400 p1 = 1), confirmed by heartbeat; LinkError with the ack result and the
        STATUSTEXT if refused."""
        self._command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, (1.0,), "arm")
        self._verify_armed(True, "arm")

    def disarm(self) -> None:
        """Disarm (400 p1 = 0): autopilots refuse this in the air (use kill)."""
        self._command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, (0.0,), "disarm")
        self._verify_armed(False, "disarm")

    def kill(self) -> None:
        """Force disarm (400 p1 = 0, p2 = 21196): the motors stop, also in the air."""
        self._command(mav2.MAV_CMD_COMPONENT_ARM_DISARM, (0.0, float(FORCE_DISARM)), "kill")
        self._verify_armed(False, "kill")

    def set_mode(self, name: str) -> None:
        """Switch to a mode by normalized name ("hold", "land", "external", or one of the
        autopilot's own, `companion.link.modes`); confirmed by heartbeat."""
        info = self._vehicle(f"set_mode({name!r})")
        params, cm = modes.mode_command(info.autopilot, name)
        self._command(mav2.MAV_CMD_DO_SET_MODE, params, f"set_mode({name!r})")
        self._verify_mode(cm, f"set_mode({name!r})")

    def start_offboard(self, *, require_stream: bool = True) -> None:
        """PX4 OFFBOARD / ArduPilot GUIDED_NOGPS (module docstring). require_stream=False skips
        the local PX4 stream check (the vehicle then judges)."""
        ap = self._vehicle("start_offboard").autopilot
        if ap == "px4" and require_stream:
            now = self._clock()
            age, dur = now - self._stream_last, now - self._stream_t0
            if age > STREAM_GAP_S or dur < STREAM_MIN_S:
                streamed = f"{max(0.0, dur):.2f} s" if age <= STREAM_GAP_S else "nothing recently"
                raise LinkError("start_offboard: " + hint_text("px4_stream_first", "px4", streamed=streamed,
                                                               min_s=STREAM_MIN_S))
        if ap == "ardupilot":
            problem = self._guid_options_problem()
            if problem:
                raise LinkError("start_offboard: " + problem)
        params, cm = modes.mode_command(ap, "external")
        self._command(mav2.MAV_CMD_DO_SET_MODE, params, "start_offboard")
        self._verify_mode(cm, "start_offboard")

    def _guid_options_problem(self) -> str:
        try:
            raw = self._read_param_raw("GUID_OPTIONS")
        except LinkError as e:
            return hint_text("guid_options_unread", "ardupilot", error=e)
        problem = guid_options_problem(raw)
        if _finite(raw):
            self.vehicle_params["GUID_OPTIONS"] = raw
        return problem

    def preflight(self) -> list[str]:
        """Problems that forbid flight, each a sentence naming the fix ([] = none).
        ArduPilot: GUID_OPTIONS bit 3. PX4: reads COM_OF_LOSS_T / COM_OBL_RC_ACT into
        `vehicle_params` (reported, not judged)."""
        info = self._vehicle("preflight")
        out = []
        s = self.status()
        if not s.link_alive:
            out.append(hint_text("heartbeat_lost", info.autopilot, age=s.heartbeat_age_s, url=self.cfg.url,
                                 port=_port(self.cfg.url)))
        if info.autopilot == "ardupilot":
            problem = self._guid_options_problem()
            if problem:
                out.append(problem)
        else:
            for name in ("COM_OF_LOSS_T", "COM_OBL_RC_ACT"):
                try:
                    self.read_param(name)
                except LinkError as e:
                    log.warning("preflight: %s", e)
            log.info("preflight: PX4 offboard loss after COM_OF_LOSS_T=%s s, action "
                     "COM_OBL_RC_ACT=%s", self.vehicle_params.get("COM_OF_LOSS_T"),
                     self.vehicle_params.get("COM_OBL_RC_ACT"))
        return out

    # ------------------------------------------------------------------ observation

    def status(self) -> VehicleStatus:
        return self._state.status()

    def stats(self) -> LinkStats:
        st = self._state
        return dataclasses.replace(self._acc.snapshot(self._clock()), rx_dropped=sum(st.dropped.values()),
                                   peers_refused=getattr(self._tx.conn, "refused", 0))
