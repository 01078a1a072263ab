"""Issue #13: the companion's MAVLink link against a hostile or careless peer, on real sockets
(127.0.0.1) with real pymavlink frames.

- exclusive udpin binding: a second link (or a GCS through pymavlink, which sets SO_REUSEADDR)
  on the same port is refused with one line, and the first keeps its telemetry;
- udpin peers are bounded and expire: 300 one-datagram senders do not multiply the setpoints;
  the vehicle (pinned by its heartbeat) gets every one;
- a non-finite or out-of-range GUID_OPTIONS is a preflight problem in words, not a traceback;
- hostile but CRC-valid frames from the vehicle's sysid (NaN position, unknown autopilot,
  out-of-range enums, bad bytes) are counted and dropped, never the vehicle's state.
"""

from __future__ import annotations

import math
import re
import select
import socket
import threading
import time

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link.accounting import Accounting
from companion.link.config import LinkConfig
from companion.link.pymavlink_link import PymavlinkLink
from companion.link.transport import MAX_PEERS, MavlinkTransport
from companion.link.types import LinkError
from companion.link.vehicle_state import VehicleState

PX4, ARDUPILOT = mav2.MAV_AUTOPILOT_PX4, mav2.MAV_AUTOPILOT_ARDUPILOTMEGA


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _wait(pred, timeout_s: float = 2.0) -> bool:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(0.005)
    return bool(pred())


class FakeVehicle:
    """A vehicle on a UDP socket: heartbeats every ``period_s`` to the link's port, answers
    PARAM_REQUEST_READ from ``params`` and REQUEST_MESSAGE(AUTOPILOT_VERSION); counts the
    SET_ATTITUDE_TARGET frames it receives."""

    def __init__(self, port: int, autopilot: int = PX4, *, params: dict | None = None,
                 period_s: float = 0.02, sysid: int = 1) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.addr = ("127.0.0.1", port)
        self.mav = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx = mav2.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self.rx.robust_parsing = True
        self.autopilot, self.params, self.period_s = autopilot, params or {}, period_s
        self.setpoints = 0
        self.lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def send(self, msg) -> None:
        with self.lock:
            self.sock.sendto(msg.pack(self.mav), self.addr)

    def send_bytes(self, buf: bytes) -> None:
        self.sock.sendto(buf, self.addr)

    def _run(self) -> None:
        next_hb = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= next_hb:
                self.send(self.mav.heartbeat_encode(mav2.MAV_TYPE_QUADROTOR, self.autopilot, 1, 0, 4))
                next_hb = now + self.period_s
            r, _, _ = select.select([self.sock], [], [], max(0.0, next_hb - now))
            if not r:
                continue
            try:
                data = self.sock.recv(4096)
            except OSError:
                return
            for m in self.rx.parse_buffer(data) or ():
                t = m.get_type()
                if t == "SET_ATTITUDE_TARGET":
                    self.setpoints += 1
                elif t == "PARAM_REQUEST_READ":
                    name = m.param_id if isinstance(m.param_id, str) else m.param_id.decode()
                    if name in self.params:
                        self.send(self.mav.param_value_encode(name.encode(), self.params[name],
                                                              mav2.MAV_PARAM_TYPE_REAL32, 1, 0))
                elif t == "COMMAND_LONG" and m.command == mav2.MAV_CMD_REQUEST_MESSAGE \
                        and int(m.param1) == mav2.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                    self.send(self.mav.autopilot_version_encode(0, 0x010F0000, 0, 0, 0, [0] * 8, [0] * 8,
                                                                [0] * 8, 0, 0, 0))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.sock.close()


def _transport(port: int) -> MavlinkTransport:
    cfg = LinkConfig(url=f"udpin:127.0.0.1:{port}")
    tr = MavlinkTransport(cfg, VehicleState(time.monotonic, 0, 1.5), Accounting(cfg.budget_bytes_s))
    tr.open()
    return tr


def _rate(st: VehicleState, window_s: float) -> float:
    n0 = st.heartbeats
    time.sleep(window_s)
    return (st.heartbeats - n0) / window_s


# ---------------------------------------------------------------------- exclusive binding

def test_that_a_second_link_on_the_same_udpin_port_is_refused_and_the_first_keeps_its_telemetry():
    port = _free_port()
    url = f"udpin:127.0.0.1:{port}"
    a = _transport(port)
    veh = FakeVehicle(port, period_s=0.01)                 # ~100 heartbeats/s
    try:
        assert _wait(lambda: a.state.target is not None)
        before = _rate(a.state, 0.4)
        assert before > 50.0
        b = PymavlinkLink(LinkConfig(url=url))
        with pytest.raises(LinkError) as exc:
            b.connect(0.5)
        assert str(exc.value) == f"link.url {url}: port in use (another companion or GCS?)"
        # a GCS through pymavlink (SO_REUSEADDR) cannot share the port either
        with pytest.raises(OSError):
            mavutil.mavlink_connection(url).close()
        after = _rate(a.state, 0.4)
        assert after > 0.7 * before, (before, after)
    finally:
        veh.close()
        a.close()


def test_that_a_port_held_by_a_pymavlink_gcs_is_refused_in_one_line():
    port = _free_port()
    url = f"udpin:127.0.0.1:{port}"
    gcs = mavutil.mavlink_connection(url)                  # SO_REUSEADDR, as mavproxy / scripts do
    try:
        with pytest.raises(LinkError) as exc:
            PymavlinkLink(LinkConfig(url=url)).connect(0.3)
        assert str(exc.value) == f"link.url {url}: port in use (another companion or GCS?)"
    finally:
        gcs.close()


# ---------------------------------------------------------------------- udpin peers

def _drain(socks: list[socket.socket], settle_s: float = 0.15) -> dict[int, int]:
    """{socket index: SET_ATTITUDE_TARGET frames received} until settle_s passes without one."""
    got: dict[int, int] = {}
    parser = mav2.MAVLink(None)
    parser.robust_parsing = True
    index = {s.fileno(): i for i, s in enumerate(socks)}
    while True:
        r, _, _ = select.select(socks, [], [], settle_s)
        if not r:
            return got
        for s in r:
            data = s.recv(4096)
            for m in parser.parse_buffer(data) or ():
                if m.get_type() == "SET_ATTITUDE_TARGET":
                    got[index[s.fileno()]] = got.get(index[s.fileno()], 0) + 1


def test_that_udpin_peers_are_bounded_and_expire_and_the_vehicle_gets_every_setpoint():
    port = _free_port()
    tr = _transport(port)
    veh = FakeVehicle(port, period_s=0.05)
    strangers: list[socket.socket] = []
    try:
        assert _wait(lambda: tr.state.target is not None)
        tr.conn.expiry_s = 0.5                        # (5 s in service; short here)
        gcs = mav2.MAVLink(None, srcSystem=200, srcComponent=190)
        frame = gcs.heartbeat_encode(mav2.MAV_TYPE_GCS, mav2.MAV_AUTOPILOT_INVALID, 0, 0, 4).pack(gcs)
        for _ in range(300):                          # 300 one-datagram senders
            s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            s.bind(("127.0.0.1", 0))
            s.sendto(frame, ("127.0.0.1", port))
            strangers.append(s)
        assert _wait(lambda: tr.state.foreign >= 300)
        n0 = veh.setpoints
        for i in range(5):
            tr.send_setpoint(time.monotonic(), i, (1, 1), 128, 0.0, 0.0, 0.0, 0.5)
        got = _drain(strangers)
        assert _wait(lambda: veh.setpoints - n0 == 5, 1.0), veh.setpoints - n0
        assert len(got) <= MAX_PEERS - 1, len(got)    # the vehicle holds one place
        assert sum(got.values()) <= 5 * (MAX_PEERS - 1)
        assert tr.conn.refused >= 300 - (MAX_PEERS - 1)
        vehicle_addr = veh.sock.getsockname()         # strangers silent > expiry; the vehicle is not
        assert _wait(lambda: tr.conn.clients == (vehicle_addr,), 3.0), tr.conn.clients
        assert tr.conn.expired >= len(got) and tr.conn.vehicle == vehicle_addr
        n1 = veh.setpoints
        for i in range(5):
            tr.send_setpoint(time.monotonic(), 10 + i, (1, 1), 128, 0.0, 0.0, 0.0, 0.5)
        got = _drain(strangers)
        assert got == {}
        assert _wait(lambda: veh.setpoints - n1 == 5, 1.0), veh.setpoints - n1
    finally:
        veh.close()
        tr.close()
        for s in strangers:
            s.close()


# ---------------------------------------------------------------------- parameters

@pytest.mark.parametrize("value, shown", [(math.nan, "nan"), (math.inf, "inf"), (-math.inf, "-inf"),
                                          (1e30, "1e+30"), (-8.0, "-8"), (8.5, "8.5")])
def test_that_a_bad_guid_options_is_a_preflight_problem_in_words(value, shown):
    port = _free_port()
    link = PymavlinkLink(LinkConfig(url=f"udpin:127.0.0.1:{port}", command_timeout_s=0.3,
                                    command_retries=0))
    veh = FakeVehicle(port, ARDUPILOT, params={"GUID_OPTIONS": value})
    try:
        link.connect(2.0)
        problems = link.preflight()
        assert len(problems) == 1
        assert problems[0].startswith(f"GUID_OPTIONS is {shown}: set GUID_OPTIONS = 8"), problems
        with pytest.raises(LinkError, match=re.escape(f"GUID_OPTIONS is {shown}: set GUID_OPTIONS = 8")):
            link.start_offboard()
        assert all(math.isfinite(v) for v in link.vehicle_params.values())
    finally:
        link.close()
        veh.close()


def test_that_a_non_finite_px4_parameter_is_not_a_vehicle_param():
    port = _free_port()
    link = PymavlinkLink(LinkConfig(url=f"udpin:127.0.0.1:{port}", command_timeout_s=0.3,
                                    command_retries=0))
    veh = FakeVehicle(port, PX4, params={"COM_OF_LOSS_T": math.nan, "COM_OBL_RC_ACT": math.inf})
    try:
        link.connect(2.0)
        assert link.preflight() == []                 # reported (logged), not judged
        with pytest.raises(LinkError, match="COM_OF_LOSS_T is nan"):
            link.read_param("COM_OF_LOSS_T")
        assert "COM_OF_LOSS_T" not in link.vehicle_params and "COM_OBL_RC_ACT" not in link.vehicle_params
    finally:
        link.close()
        veh.close()


# ---------------------------------------------------------------------- hostile frames

def _status_finite(s) -> bool:
    xs = [s.battery_v, s.battery_remaining, s.altitude_m, *(s.p_ned or ())]
    return all(x is None or math.isfinite(x) for x in xs) and \
        (s.battery_remaining is None or 0.0 <= s.battery_remaining <= 1.0)


def test_that_hostile_frames_from_the_vehicles_sysid_are_counted_and_dropped():
    port = _free_port()
    tr = _transport(port)
    veh = FakeVehicle(port, PX4, period_s=0.05)
    st = tr.state
    try:
        assert _wait(lambda: st.target is not None)
        m = veh.mav
        veh.send(m.local_position_ned_encode(1, 1.0, 2.0, -3.0, 0.0, 0.0, 0.0))
        veh.send(m.sys_status_encode(0, 0, 0, 500, 12000, -1, 50, 0, 0, 0, 0, 0, 0))
        assert _wait(lambda: st.lpos is not None and st.sys_status is not None)
        good = st.status()
        nan, inf = math.nan, math.inf
        hostile = [
            m.local_position_ned_encode(2, nan, 2.0, -3.0, 0.0, 0.0, 0.0),
            m.local_position_ned_encode(3, 1.0, inf, -inf, 0.0, 0.0, 0.0),
            m.local_position_ned_encode(4, 1.0, 2.0, -3.0, nan, 0.0, 0.0),
            m.attitude_encode(5, nan, inf, -inf, nan, nan, nan),
            m.heartbeat_encode(250, 99, 255, 0xFFFFFFFF, 255),                 # unknown type / autopilot
            m.sys_status_encode(0, 0, 0, 500, 12000, -1, 127, 0, 0, 0, 0, 0, 0),  # 127 %
            m.battery_status_encode(0, 0, 0, 32767, [65535] * 10, -1, -1, -1, 120),
            m.extended_sys_state_encode(250, 250),
            m.command_ack_encode(65535, 250),
            m.statustext_encode(7, b"\xff\xfe\x80 bad bytes"),
            m.param_value_encode(b"\xff\x00\xfe", nan, 255, 65535, 65535),
        ]
        for msg in hostile:
            veh.send(msg)
        veh.send_bytes(b"\xfd\x09\x00\x00\x07\x01\x01\x00\x00\x00" + bytes(20))   # garbage
        veh.send(m.statustext_encode(6, b"sentinel"))
        assert _wait(lambda: any(t.text == "sentinel" for t in st.texts))
        s = st.status()
        assert _status_finite(s), s
        assert s.p_ned == good.p_ned == (1.0, 2.0, -3.0)
        assert s.battery_remaining == good.battery_remaining == 0.5
        assert s.mode == good.mode and st.autopilot == "px4"
        assert sum(st.dropped.values()) >= 5, st.dropped
        assert tr._rx is not None and tr._rx.is_alive()
        veh.send(m.local_position_ned_encode(9, 4.0, 5.0, -6.0, 0.0, 0.0, 0.0))  # still listening
        assert _wait(lambda: st.status().p_ned == (4.0, 5.0, -6.0))
    finally:
        veh.close()
        tr.close()


# ---------------------------------------------------------------------- MAVSDK backend

def test_that_the_mavsdk_backend_refuses_a_port_in_use_and_holds_its_own_exclusively():
    """MAVSDK binds with SO_REUSEADDR (a second MAVSDK or a pymavlink GCS would share the port
    and take the datagrams): the link probes first and then clears the option on its socket."""
    pytest.importorskip("mavsdk")
    from companion.link.mavsdk_link import MavsdkLink

    port = _free_port()
    url = f"udpin:127.0.0.1:{port}"
    gcs = mavutil.mavlink_connection(url)                  # SO_REUSEADDR: MAVSDK alone would share it
    try:
        with pytest.raises(LinkError) as exc:
            MavsdkLink(LinkConfig(backend="mavsdk", url=url)).connect(0.3)
        assert str(exc.value) == f"link.url {url}: port in use (another companion or GCS?)"
    finally:
        gcs.close()
    link = MavsdkLink(LinkConfig(backend="mavsdk", url=url))
    veh = FakeVehicle(port, PX4, period_s=0.05)
    try:
        link.connect(3.0)
        with pytest.raises(OSError):                       # a GCS cannot take the port now
            mavutil.mavlink_connection(url).close()
        with pytest.raises(LinkError) as exc:              # nor another companion
            MavsdkLink(LinkConfig(backend="mavsdk", url=url)).connect(0.3)
        assert str(exc.value) == f"link.url {url}: port in use (another companion or GCS?)"
        n0 = link._hb_count
        assert _wait(lambda: link._hb_count >= n0 + 5, 2.0)   # still hearing the vehicle
    finally:
        link.close()
        veh.close()


@pytest.mark.slow
def test_that_a_cli_command_on_a_port_in_use_exits_3_with_one_line():
    """`companion arm` (the same connect as status and run: cli_flight._connect, app.run)
    while a companion holds the port: exit 3, the one line, no traceback."""
    import subprocess
    import sys

    port = _free_port()
    holder = _transport(port)
    try:
        r = subprocess.run([sys.executable, "-m", "companion.cli", "arm", "--url", f"udpin:127.0.0.1:{port}",
                            "--timeout", "0.5"], capture_output=True, text=True, timeout=60)
    finally:
        holder.close()
    assert r.returncode == 3, r.stderr
    assert f"no vehicle: link.url udpin:127.0.0.1:{port}: port in use (another companion or GCS?)" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
