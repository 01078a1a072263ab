"""The companion's ZenohMocapSource against the bridge's MocapPublisher over real zenoh on
loopback (publisher in a thread at 100 Hz), with a malformed sender on the same keys; and the
session helper's refusals (port in use)."""

from __future__ import annotations

import threading
import time

import pytest

from companion.mocap.zenoh_source import ZenohMocapSource
from sim_bridge.mocap_pub import MocapPublisher
from sim_bridge.zenoh_session import ZenohSessionError, open_session

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(30)]


def wait_for(pred, timeout: float, what: str, every=None) -> None:
    """Poll ``pred`` until true (``every()`` called each round, e.g. to resend a probe)."""
    t_end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < t_end, f"timed out after {timeout} s waiting for {what}"
        if every is not None:
            every()
        time.sleep(0.001 if every is None else 0.02)


def test_that_the_source_delivers_both_vehicles_and_counts_malformed_payloads():
    port = 7453
    bridge = open_session(listen=(f"tcp/127.0.0.1:{port}",))
    src = None
    pubs = []
    try:
        pubs = [MocapPublisher(bridge, namespace="lab", index=i) for i in (0, 1)]
        src = ZenohMocapSource.open(connect=(f"tcp/127.0.0.1:{port}",), namespace="lab",
                                    maxsize=1000)
        warm: list = []

        def warm_up() -> list:
            for p in pubs:
                p.publish(-1.0, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -0.5))
            return src.drain()

        wait_for(lambda: all(p.subscribed for p in pubs), 5.0, "the source's subscription")
        # matching turns true before the route is in place: warm up until frames arrive
        wait_for(lambda: {s.body for s in warm} >= {"quad", "load", "quad1", "load1"}, 5.0,
                 "warm-up frames", every=lambda: warm.extend(warm_up()))
        time.sleep(0.05)
        src.drain()
        n0 = src.received
        frames0 = [p.frames for p in pubs]

        def run() -> None:                                   # 100 Hz for 1 s, absolute deadlines
            t0 = time.perf_counter()
            for k in range(100):
                time.sleep(max(0.0, t0 + k * 0.01 - time.perf_counter()))
                for i, p in enumerate(pubs):
                    p.publish(k * 0.01, (1.0 + i, 2.0, -3.0), (1.0, 0.0, 0.0, 0.0),
                              (1.0 + i, 2.0, -2.5), load_visible=k % 10 != 0)

        th = threading.Thread(target=run, daemon=True)
        th.start()
        bridge.put("lab/quad/pose", b"\x00\x01\x00\x00garbage")
        bridge.put("lab/load1/pose", b"\x00\x00" + b"\x00" * 82)
        th.join(timeout=10.0)
        assert not th.is_alive()
        wait_for(lambda: src.received - n0 >= 2 + 100 * 2 + 90 * 2 - 4, 20.0, "the samples")  # generous: a loaded 2-core VM
        time.sleep(0.1)
        got = src.drain()
        by_body: dict[str, list] = {}
        for s in got:
            by_body.setdefault(s.body, []).append(s)
        assert set(by_body) == {"quad", "load", "quad1", "load1"}
        assert len(by_body["quad"]) >= 99 and len(by_body["quad1"]) >= 99
        assert 88 <= len(by_body["load"]) <= 90 and 88 <= len(by_body["load1"]) <= 90
        assert all(round(s.stamp_s * 100) % 10 != 0 for s in by_body["load"])   # occluded
        assert by_body["quad1"][0].p_enu == (2.0, 2.0, 3.0)
        assert by_body["load"][0].p_enu == (2.0, 1.0, 2.5)
        assert src.malformed["truncated"] == 1 and src.malformed["encapsulation"] == 1
        assert sum(src.malformed.values()) == 2
        assert all(p.occluded == 10 and p.frames - f0 == 100 for p, f0 in zip(pubs, frames0))
    finally:
        for p in pubs:
            p.close()
        if src is not None:
            src.close()
        bridge.close()


def test_that_a_second_listener_on_the_same_port_is_refused():
    port = 7454
    first = open_session(listen=(f"tcp/127.0.0.1:{port}",))
    try:
        with pytest.raises(ZenohSessionError, match="Address already in use"):
            open_session(listen=(f"tcp/127.0.0.1:{port}",))
    finally:
        first.close()


def test_that_a_non_loopback_listener_is_refused_before_zenoh_opens():
    with pytest.raises(ValueError, match="loopback address"):
        open_session(listen=("tcp/0.0.0.0:7455",))
