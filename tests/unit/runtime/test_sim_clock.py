"""`SimClock` on real zenoh (loopback, port 7480-7481): the companion's clock follows the
simulator's ``<ns>/sim/clock`` ticks, stands still with a stalled simulator (no faster than
``hold_s`` past the last tick), and runs on by itself only after ``dead_after_wall_s``."""

from __future__ import annotations

import struct
import time

import pytest

from companion.mocap.zenoh_source import open_mocap_session
from companion.runtime.clock import SimClock
from sim_bridge.zenoh_session import open_session

SPEED = 2.0


def _pair(port: int):
    bridge = open_session(listen=(f"tcp/127.0.0.1:{port}",))
    companion = open_mocap_session(connect=(f"tcp/127.0.0.1:{port}",))
    return bridge, companion


def _tick(pub, t: float) -> None:
    pub.put(struct.pack("<d", t))


def _run_ticks(pub, clock, t0: float, seconds: float) -> float:
    """Ticks every 10 ms wall at SPEED from sim time t0 for ``seconds`` wall; the last tick."""
    t = t0
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        t += 0.01 * SPEED
        _tick(pub, t)
        time.sleep(0.01)
    return t


def _until_ticks(clock, n: int, pub) -> None:
    deadline = time.monotonic() + 5.0
    while clock.ticks < n:
        assert time.monotonic() < deadline, "no clock tick arrived"
        _tick(pub, 0.0)
        time.sleep(0.01)


def test_that_a_stalled_simulator_stalls_the_clock_and_it_does_not_run_ahead():
    """A 0.9 s wall stall of the bridge (the soak saw 0.78 s at load 4): the clock stays within
    hold_s of the last tick the whole time, and goes on with the ticks afterwards. With the old
    0.5 s dead-after it ran 0.4 s x speed ahead and then stood still until the world caught up."""
    bridge, companion = _pair(7480)
    clock = SimClock(companion, speed=SPEED)
    try:
        pub = bridge.declare_publisher("mocap/sim/clock")
        _until_ticks(clock, 1, pub)
        t_last = _run_ticks(pub, clock, 0.0, 0.3)
        time.sleep(0.05)
        ahead = []
        end = time.monotonic() + 0.9                       # the simulator stalls
        while time.monotonic() < end:
            ahead.append(clock() - t_last)
            time.sleep(0.01)
        assert max(ahead) <= clock.hold_s + 1e-9, max(ahead)
        t_last = _run_ticks(pub, clock, t_last, 0.2)        # and resumes
        time.sleep(0.03)
        assert clock() == pytest.approx(t_last, abs=clock.hold_s + 0.02 * SPEED)
    finally:
        clock.close()
        companion.close()
        bridge.close()


def test_that_a_dead_simulator_lets_the_clock_run_on_at_speed():
    """No tick for longer than dead_after_wall_s: the clock runs on at speed x wall (continuously,
    from last tick + hold), so the companion's timeouts still expire."""
    bridge, companion = _pair(7481)
    clock = SimClock(companion, speed=SPEED, dead_after_wall_s=0.3)
    try:
        pub = bridge.declare_publisher("mocap/sim/clock")
        _until_ticks(clock, 1, pub)
        t_last = _run_ticks(pub, clock, 0.0, 0.2)
        time.sleep(0.02)
        w0 = time.monotonic()
        time.sleep(0.8)
        el = time.monotonic() - w0 + 0.02
        v = clock()
        expected = t_last + clock.hold_s + SPEED * (el - 0.3)
        assert v == pytest.approx(expected, abs=0.05 * SPEED)
        assert v > t_last + 0.5 * SPEED
    finally:
        clock.close()
        companion.close()
        bridge.close()
