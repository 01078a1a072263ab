"""Hostile and careless input to the bridge (issue #13 items 1 and 4), on the real objects over
loopback: fault messages on the zenoh key that once killed the loop, pacing that ignored a stop,
`sim-bridge run` numbers that were accepted silently, and request floods that turned into
tens of seconds of PARAM_VALUE. Ports: free ones picked by the OS (no fixed numbers)."""

from __future__ import annotations

import json
import math
import socket
import threading
import time

import pytest
from pymavlink.dialects.v20 import common

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.bridge import Bridge
from sim_bridge.cli import _build_parser
from sim_bridge.from_config import bridge_options, plant_params
from sim_bridge.mavlink_endpoint import VehicleEndpoint
from sim_bridge.plant import Plant, PlantParams
from sim_bridge.zenoh_session import fault_key, open_session
from slungload_core.config import load_config, profile_path


def _free_port(kind=socket.SOCK_DGRAM, n: int = 1) -> int:
    """A port p with p .. p + n - 1 free now (the OS's pick, re-checked for the run of n)."""
    for _ in range(50):
        with socket.socket(socket.AF_INET, kind) as s:
            s.bind(("127.0.0.1", 0))
            p = s.getsockname()[1]
        if p + n >= 65000:
            continue
        socks = []
        try:
            for k in range(n):
                s = socket.socket(socket.AF_INET, kind)
                socks.append(s)
                s.bind(("127.0.0.1", p + k))
            return p
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port run")


def _bridge(**opts) -> tuple[Bridge, int]:
    cfg = load_config([profile_path("ideal")])
    zp = _free_port(socket.SOCK_STREAM)
    mav = _free_port(n=1)
    o = bridge_options(cfg, zenoh_listen=(f"tcp/127.0.0.1:{zp}",), mavlink_remote_base=mav,
                       mavlink_bind_base=_free_port(), **opts)
    return Bridge(plant_params(cfg), cfg.impairments, o, altitude=cfg.trajectory.altitude), zp


# --------------------------------------------------------------------------- fault messages

HUGE = str(10 ** 400)
HOSTILE_FAULTS = [  # (payload, the reason it is counted under)
    ('{"kind": "link_loss", "start": %s, "duration": 1}' % HUGE, "start"),
    ('{"kind": "link_loss", "duration": %s}' % HUGE, "duration"),
    ('{"kind": "link_loss", "start": 1e308, "duration": 1e308}', "start"),
    ('{"kind": "link_loss", "start": 1e400}', "non_finite"),
    ('{"kind": "link_loss", "start": -1e308}', "start"),
    ('{"kind": "link_loss", "start": NaN}', "non_finite"),
    ('{"kind": "link_loss", "start": true}', "start"),
    ('{"kind": "link_loss", "start": "3"}', "start"),
    ('{"kind": "gust", "value": [1e308, 1e308, 0]}', "value"),
    ('{"kind": "gust", "force": 1e308, "direction": [1, 0, 0]}', "value"),
    ('{"kind": "gust", "value": "abc"}', "value"),
    ('{"kind": "gust", "value": {"a": 1}}', "value"),
    ('{"kind": "thrust_loss", "value": [[1]]}', "value"),
    ('{"kind": "thrust_loss", "value": %s}' % HUGE, "value"),
    ('{"kind": "mocap_blackout", "value": 1}', "value"),
    ('{"kind": "link_loss", "vehicle": [0]}', "vehicle"),
    ('{"kind": "link_loss", "vehicle": 7}', "vehicle"),
    ('{"kind": "link_loss", "vehicle": %s}' % HUGE, "vehicle"),
    ('{"kind": "link_loss", "colour": "red"}', "unknown_key"),
    ('{"kind": "meteor"}', "kind"),
    ('{"kind": "link_loss", "duration": -1}', "duration"),
    ('[1, 2]', "not_object"),
    ('\xff\xfe', "utf8"),
]


def test_that_hostile_fault_messages_on_the_zenoh_key_are_dropped_and_counted_by_reason():
    """Real zenoh puts to a real Bridge's subscriber; the loop keeps stepping, every payload is
    counted under its reason, none becomes a fault, and a good one still works after them."""
    b, zp = _bridge(speed=0.0)
    tool = None
    try:
        v = b.vehicles[0]
        tool = open_session(listen=(), connect=(f"tcp/127.0.0.1:{zp}",))
        pub = tool.declare_publisher(fault_key("mocap"))
        listener = b._fault_listener
        deadline = time.monotonic() + 5.0
        while listener.accepted == 0:        # the first puts can precede the subscriber's route
            assert time.monotonic() < deadline, "no fault message arrived"
            pub.put(b'{"kind": "load_occlusion", "duration": 0.001}')
            time.sleep(0.02)
        time.sleep(0.1)
        for _ in range(40):
            b.step()
        n_probe = len(v.faults.faults)
        base = b.fault_stats()
        got0 = listener.received
        for payload, _ in HOSTILE_FAULTS:
            pub.put(payload.encode("utf-8", "surrogateescape") if payload != "\xff\xfe" else b"\xff\xfe")
        while listener.received < got0 + len(HOSTILE_FAULTS):
            assert time.monotonic() < deadline + 5.0, "the hostile payloads never arrived"
            time.sleep(0.005)
        for _ in range(40):
            b.step()                                  # the loop reads the key every 20 ms
        stats = b.fault_stats()
        want: dict[str, int] = {}
        for _, reason in HOSTILE_FAULTS:
            want[reason] = want.get(reason, 0) + 1
        got = {k: stats["rejected"].get(k, 0) - base["rejected"].get(k, 0) for k in want}
        assert got == want
        assert sum(stats["rejected"].values()) - sum(base["rejected"].values()) == len(HOSTILE_FAULTS)
        assert len(v.faults.faults) == n_probe                    # none of them became a fault
        assert stats["applied"] == base["applied"]
        acc = listener.accepted              # (most of the hostile ones pass the listener's form check)
        pub.put(json.dumps({"kind": "gust", "value": [0.2, 0, 0], "duration": 0.5}).encode())
        while listener.accepted == acc:
            assert time.monotonic() < deadline + 10.0, "the good gust never arrived"
            time.sleep(0.005)
        for _ in range(40):
            b.step()
        assert v.plant.external_force_ned == pytest.approx((0.2, 0.0, 0.0))
        assert b.fault_stats()["applied"] == base["applied"] + 1
        assert all(math.isfinite(c) for c in v.plant.pose()[0])
    finally:
        if tool is not None:
            tool.close()
        b.close()


# --------------------------------------------------------------------------- pacing and CLI

def test_that_a_very_slow_bridge_stops_at_once_when_asked():
    """--speed is refused below 0.01 at the command line, but the loop itself never sleeps more
    than 0.1 s at a time: at 1e-9 x (one step = 11 days) stop() still ends run() at once."""
    b, _ = _bridge(speed=1e-9)
    out: dict = {}
    th = threading.Thread(target=lambda: out.update(b.run()), daemon=True)
    th.start()
    time.sleep(0.3)
    t0 = time.monotonic()
    b.stop()
    th.join(2.0)
    waited = time.monotonic() - t0
    assert not th.is_alive(), "run() ignored stop()"
    assert waited < 1.0 and out["sim_time_s"] <= 0.002   # (0.1 s to see the stop, then close(): zenoh)


@pytest.mark.parametrize("args,option", [
    (["--speed", "-1"], "--speed"), (["--speed", "nan"], "--speed"), (["--speed", "inf"], "--speed"),
    (["--speed", "1e-9"], "--speed"), (["--speed", "1000"], "--speed"), (["--speed", "fast"], "--speed"),
    (["--duration", "nan"], "--duration"), (["--duration", "-5"], "--duration"),
    (["--duration", "0"], "--duration"),
    (["--slip-after", "nan"], "--slip-after"), (["--slip-after", "-3"], "--slip-after"),
    (["--slip-after", "inf"], "--slip-after"),
    (["--vehicles", "0"], "--vehicles"), (["--vehicles", "101"], "--vehicles"),
    (["--seed", "-1"], "--seed"), (["--seed", HUGE], "--seed"),
    (["--mavlink-bind-base", "0"], "--mavlink-bind-base"),
    (["--mavlink-remote-base", "70000"], "--mavlink-remote-base"),
])
def test_that_out_of_range_numbers_are_refused_by_argparse_naming_the_option(capsys, args, option):
    with pytest.raises(SystemExit) as e:
        _build_parser().parse_args(["run", *args])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err, err


@pytest.mark.parametrize("args,key,value", [
    (["--speed", "0"], "speed", 0.0), (["--speed", "0.01"], "speed", 0.01), (["--speed", "100"], "speed", 100.0),
    (["--duration", "inf"], "duration", math.inf), (["--duration", "2.5"], "duration", 2.5),
    (["--slip-after", "50"], "slip_after", 50.0), (["--vehicles", "100"], "vehicles", 100),
    (["--seed", "0"], "seed", 0), (["--mavlink-bind-base", "14580"], "mavlink_bind_base", 14580),
])
def test_that_the_edges_of_the_documented_ranges_are_accepted(args, key, value):
    assert getattr(_build_parser().parse_args(["run", *args]), key) == value


# --------------------------------------------------------------------------- request floods

class _Link:
    """A VehicleEndpoint stepped by hand (loop time t, 1 ms steps) and one client socket that
    is both its remote and its only peer; replies counted by message id from the v2 header."""

    def __init__(self) -> None:
        self.client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client.bind(("127.0.0.1", 0))
        self.client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.client.setblocking(False)
        cport = self.client.getsockname()[1]
        pp = PlantParams()
        self.plant = Plant(pp, Plant.hover_state(pp, [0.0, 0.0, -1.0]), integrator="rk2")
        self.ap = EmulatedAutopilot("px4", pp, airborne=True)
        self.ep = VehicleEndpoint(self.ap, bind=f"127.0.0.1:{_free_port()}", remote=f"127.0.0.1:{cport}")
        self.to = self.ep.bind_addr
        self.mav = common.MAVLink(None, srcSystem=255, srcComponent=190)
        self.t = 0.0
        self.rx: list[tuple[float, int]] = []      # (loop time, msgid)

    def frame(self, msg) -> bytes:
        return bytes(msg.pack(self.mav))

    def step(self, n: int = 1) -> None:
        for _ in range(n):
            self.t += 1e-3
            self.ep.poll(self.t)
            d = self.ap.step(self.t, 1e-3, self.plant)          # as Bridge._step_vehicle
            if d.motors_on:
                self.plant.step_rates(1e-3, d.omega_cmd_frd, d.thrust_norm)
            self.ep.send_telemetry(self.t, self.plant)
            while True:
                try:
                    d = self.client.recv(4096)
                except BlockingIOError:
                    break
                if d[:1] == b"\xfd" and len(d) >= 10:
                    self.rx.append((self.t, d[7] | d[8] << 8 | d[9] << 16))

    def count(self, msgid: int, t0: float, t1: float) -> int:
        return sum(1 for t, m in self.rx if m == msgid and t0 <= t < t1)

    def close(self) -> None:
        self.ep.close()
        self.client.close()


def test_that_a_flood_of_9000_param_list_requests_sends_at_most_two_lists():
    """9000 PARAM_REQUEST_LIST in 180 ms of loop time (real UDP, drained 64 per step as the
    bridge does): once they have stopped, the next second carries at most 2 lists' worth of
    PARAM_VALUE (it carried 8000 per second for 36 s), the excess is counted, and the
    streams keep their rates."""
    link = _Link()
    try:
        n_params = len(link.ap.params)
        req = link.frame(common.MAVLink_param_request_list_message(1, 1))
        link.step(200)
        for _ in range(90):
            for _ in range(100):
                link.client.sendto(req, link.to)
            link.step(2)
        t_end = link.t
        link.step(1000)
        after = link.count(common.MAVLINK_MSG_ID_PARAM_VALUE, t_end, t_end + 1.0)
        total = link.count(common.MAVLINK_MSG_ID_PARAM_VALUE, 0.0, 10.0)
        limited = link.ep.counters.get("rx_rate_limited", 0)
        assert link.ep.counters["rx_datagrams"] == 9000
        assert after <= 2 * n_params, (after, n_params)
        assert total <= 4 * n_params, (total, n_params)
        assert limited >= 9000 - 4, link.ep.counters
        att = link.count(common.MAVLINK_MSG_ID_ATTITUDE, t_end, t_end + 1.0)
        assert 45 <= att <= 55, att
        # a new request a while later is served in full
        link.step(3000)
        t_new = link.t
        link.client.sendto(req, link.to)
        link.step(500)
        assert link.count(common.MAVLINK_MSG_ID_PARAM_VALUE, t_new, t_new + 1.0) == n_params
    finally:
        link.close()


@pytest.mark.parametrize("kind", ["param_read", "request_message", "timesync", "param_set"])
def test_that_a_flood_of_single_requests_gets_a_bounded_number_of_replies(kind):
    """2000 requests of one kind in 40 ms of loop time from one peer: at most the burst (100)
    plus 50 per second are answered, the rest counted rx_rate_limited."""
    link = _Link()
    try:
        msg = {"param_read": common.MAVLink_param_request_read_message(1, 1, b"MPC_TILTMAX_AIR", -1),
               "request_message": common.MAVLink_command_long_message(
                   1, 1, common.MAV_CMD_REQUEST_MESSAGE, 0, common.MAVLINK_MSG_ID_ATTITUDE, 0, 0, 0, 0, 0, 0),
               "timesync": common.MAVLink_timesync_message(0, 123),
               "param_set": common.MAVLink_param_set_message(1, 1, b"MPC_TILTMAX_AIR", 30.0,
                                                             common.MAV_PARAM_TYPE_REAL32)}[kind]
        data = link.frame(msg)
        link.step(100)
        t0 = link.t
        for _ in range(20):
            for _ in range(100):
                link.client.sendto(data, link.to)
            link.step(2)
        link.step(200)
        replies = sum(1 for t, m in link.rx if t >= t0 and m in (
            common.MAVLINK_MSG_ID_PARAM_VALUE, common.MAVLINK_MSG_ID_COMMAND_ACK, common.MAVLINK_MSG_ID_TIMESYNC))
        if kind == "request_message":          # the ack counts, the ATTITUDE it asks for is a stream too
            replies = link.count(common.MAVLINK_MSG_ID_COMMAND_ACK, t0, 10.0)
        assert link.ep.counters["rx_datagrams"] == 2000
        assert replies <= 100 + 50 * 0.3, replies
        assert replies >= 100                                     # the burst is served
        assert link.ep.counters.get("rx_rate_limited", 0) == 2000 - replies
    finally:
        link.close()


def test_that_a_home_altitude_out_of_range_is_denied_and_the_position_streams_go_on():
    """Found by the bridge_mavlink fuzz target: DO_SET_HOME with alt 1e38 m was accepted, and from
    then on HOME_POSITION and GLOBAL_POSITION_INT could not be encoded (int32 mm): the position
    stream stopped for the rest of the flight."""
    link = _Link()
    try:
        link.step(200)
        for alt in (1e38, -3e6):
            link.client.sendto(link.frame(common.MAVLink_command_long_message(
                1, 1, common.MAV_CMD_DO_SET_HOME, 0, 0, 0, 0, 0, 47.397742, 8.545594, alt)), link.to)
        link.step(10)
        t0 = link.t
        link.step(1000)
        assert link.ep.counters.get(f"cmd_{common.MAV_CMD_DO_SET_HOME}_result_{common.MAV_RESULT_DENIED}") == 2
        assert link.ep.counters.get("tx_encode_error", 0) == 0
        assert link.count(common.MAVLINK_MSG_ID_GLOBAL_POSITION_INT, t0, t0 + 1.0) >= 9
    finally:
        link.close()
