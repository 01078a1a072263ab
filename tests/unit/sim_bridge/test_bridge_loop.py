"""The bridge loop stepped by hand (`Bridge.step`, no pacing) on real loopback sockets: motors
stop when disarmed and idle when armed, and a gust fault (command line or zenoh key) pushes
the hovering vehicle, whose hold mode brings it back. Ports: zenoh 7470-7472, MAVLink
14700-14702 / 14725-14727."""

from __future__ import annotations

import json
import time

import pytest

from sim_bridge.bridge import Bridge
from sim_bridge.faults import parse_fault
from sim_bridge.from_config import bridge_options, plant_params
from sim_bridge.plant.rate_loop import XMixer
from sim_bridge.zenoh_session import fault_key, open_session
from slungload_core.config import load_config, profile_path

ARM, FORCE = 400, 21196


def _bridge(zenoh_port: int, mav: int, overrides=None, **opts) -> Bridge:
    cfg = load_config([profile_path("ideal")], overrides)
    o = bridge_options(cfg, zenoh_listen=(f"tcp/127.0.0.1:{zenoh_port}",), mavlink_remote_base=mav,
                       mavlink_bind_base=mav + 25, speed=0.0, **opts)
    return Bridge(plant_params(cfg), cfg.impairments, o, altitude=cfg.trajectory.altitude)


def _run(b: Bridge, seconds: float, every=None) -> None:
    for _ in range(int(round(seconds / b.dt))):
        b.step()
        if every is not None and b.steps % 10 == 0:
            every(b)


def test_that_a_disarmed_vehicle_makes_no_thrust_and_spins_up_to_idle_when_armed():
    b = _bridge(7470, 14700, start="landed")
    try:
        v = b.vehicles[0]
        plant, ap = v.plant, v.autopilot
        thrust = []
        _run(b, 1.0, lambda b: thrust.append(plant.thrust_applied_n))
        assert not ap.armed and plant.quad_landed
        assert max(thrust) == 0.0 and plant.state().motor_thrust_n.tolist() == [0.0] * 4
        assert ap.command(b.t, ARM, (1.0, 0, 0, 0, 0, 0, 0)) == 0          # MAV_RESULT_ACCEPTED
        _run(b, 0.5)
        idle = 4 * XMixer(plant.params).idle_thrust_n
        assert ap.armed and plant.quad_landed
        assert plant.thrust_applied_n == pytest.approx(idle, rel=1e-3) and idle > 0.01
        assert ap.command(b.t, ARM, (0.0, FORCE, 0, 0, 0, 0, 0)) == 0
        _run(b, 1.0)
        assert not ap.armed and plant.thrust_applied_n == 0.0
    finally:
        b.close()


def test_that_the_pack_sags_only_in_flight_and_a_swap_on_the_ground_gives_a_charged_one():
    """battery_sag counts the time flown on the pack (motors on), not the bridge's time since
    start: a bridge left idle for a minute flew its first flight on a weakened pack, and a
    long-lived one (the soak) lost all its thrust after 40 min at paper-lab's 0.05 and then
    refused to arm on a flat battery. ``<ns>/sim/battery_swap`` (real zenoh) swaps the pack of
    a vehicle disarmed on the ground, both the thrust sag and the autopilot's charge; armed it
    is refused, a bad payload counted."""
    sag = 0.6  # [-] per 120 s: 10 s idle would cost 5 % of the thrust
    b = _bridge(7472, 14702, {"impairments": {"battery_sag": sag}}, start="landed")
    tool = None
    try:
        v = b.vehicles[0]
        plant, ap = v.plant, v.autopilot
        idle = 4 * XMixer(plant.params).idle_thrust_n
        flown = 0.0

        def fly(seconds: float) -> float:
            assert ap.command(b.t, ARM, (1.0, 0, 0, 0, 0, 0, 0)) == 0
            t_arm = b.t
            _run(b, seconds)
            k = 1.0 - sag * (flown + b.t - t_arm) / 120.0
            assert plant.thrust_applied_n == pytest.approx(idle * k, rel=2e-3), (flown, b.t - t_arm)
            assert ap.command(b.t, ARM, (0.0, FORCE, 0, 0, 0, 0, 0)) == 0
            d = b.t - t_arm
            _run(b, 2.0)                                                    # disarmed: no sag
            return d

        _run(b, 10.0)                                                       # idle before the first arm
        flown += fly(0.5)
        flown += fly(5.0)                                                   # the same pack goes on sagging
        assert 1.0 - sag * flown / 120.0 < 0.975
        soc = ap.battery.soc
        assert soc < 1.0
        tool = open_session(listen=(), connect=("tcp/127.0.0.1:7472",))
        key = "mocap/sim/battery_swap"
        assert ap.command(b.t, ARM, (1.0, 0, 0, 0, 0, 0, 0)) == 0           # armed: a swap is refused
        deadline = time.monotonic() + 5.0
        while b.swaps["refused"] == 0:
            assert time.monotonic() < deadline, b.swaps
            tool.put(key, b"{}")
            time.sleep(0.02)
            _run(b, 0.01)
        assert ap.command(b.t, ARM, (0.0, FORCE, 0, 0, 0, 0, 0)) == 0
        _run(b, 1.0)
        tool.put(key, b'{"vehicle": 7}')                                    # no such vehicle
        tool.put(key, b"[")
        n = b.swaps["refused"]
        tool.put(key, b'{"vehicle": 0}')
        while b.swaps["applied"] == 0:
            assert time.monotonic() < deadline + 5.0, b.swaps
            time.sleep(0.005)
            _run(b, 0.001)
        assert b.swaps["malformed"] == 2 and b.swaps["refused"] == n
        assert ap.battery.soc == 1.0 and ap.battery.consumed_mah == 0.0
        flown = 0.0
        fly(0.5)                                                            # a charged pack
    finally:
        if tool is not None:
            tool.close()
        b.close()


def test_that_a_gust_pushes_the_hovering_vehicle_along_the_force_and_hold_brings_it_back():
    b = _bridge(7471, 14701, faults=(parse_fault("gust=0.25,0,0@2:2"),))
    tool = None
    try:
        v = b.vehicles[0]
        north, force = [], []

        def log(b):
            p = v.plant.pose()[0]
            north.append((b.t, p[0], p[1]))
            force.append(v.plant.external_force_ned)

        _run(b, 2.0, log)
        x0, y0 = north[-1][1], north[-1][2]
        _run(b, 7.0, log)
        during = [(t, x, y) for t, x, y in north if 2.0 <= t <= 5.0]
        assert {f for (t, _, _), f in zip(north, force) if 2.05 < t < 3.95} == {(0.25, 0.0, 0.0)}
        assert force[-1] == (0.0, 0.0, 0.0)
        x_max = max(x for _, x, _ in during)
        assert x_max - x0 > 0.3                                      # pushed north ...
        assert max(abs(y - y0) for _, _, y in during) < 0.05 * (x_max - x0)   # ... only north
        assert abs(north[-1][1] - x0) < 0.05                         # and back after 5 s
        assert v.autopilot.mode_name == "AUTO.LOITER"
        # the same fault on the zenoh key, as a force along a direction (a probe first: the
        # first puts can precede the subscriber's route)
        tool = open_session(listen=(), connect=("tcp/127.0.0.1:7471",))
        pub = tool.declare_publisher(fault_key("mocap"))
        listener = b._fault_listener
        deadline = time.monotonic() + 5.0
        while listener.accepted == 0:
            assert time.monotonic() < deadline, "no fault message arrived"
            pub.put(b'{"kind": "load_occlusion", "duration": 0.001}')
            time.sleep(0.02)
        time.sleep(0.1)                               # every probe in flight has landed
        _run(b, 0.05)
        n = listener.accepted
        pub.put(json.dumps({"kind": "gust", "force": 0.3, "direction": [0.0, -2.0, 0.0],
                            "duration": 1.0}).encode())
        while listener.accepted == n:
            assert time.monotonic() < deadline + 5.0, "the zenoh gust never arrived"
            time.sleep(0.005)
        _run(b, 0.03)                                 # the loop reads the key every 20 ms
        t_on = b.t
        assert v.plant.external_force_ned == pytest.approx((0.0, -0.3, 0.0), abs=1e-12)
        _run(b, 0.9)
        assert v.plant.external_force_ned == pytest.approx((0.0, -0.3, 0.0), abs=1e-12)
        _run(b, 0.2)
        assert v.plant.external_force_ned == (0.0, 0.0, 0.0)
        assert b.t - t_on > 1.0
    finally:
        if tool is not None:
            tool.close()
        b.close()
