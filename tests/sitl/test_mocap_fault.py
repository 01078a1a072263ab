"""The run-time fault key over real zenoh sessions on loopback: a tool session sends faults on
``<namespace>/sim/fault``; the bridge session's FaultListener delivers parsed dicts and counts
malformed ones by reason."""

from __future__ import annotations

import json
import time

import pytest

from sim_bridge.zenoh_session import FaultListener, fault_key, open_session, publish_fault

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(30)]
PORT = 7452


def wait_for(pred, timeout: float, what: str, every=None) -> None:
    """Poll ``pred`` until true (``every()`` called each round, e.g. to resend a probe)."""
    t_end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < t_end, f"timed out after {timeout} s waiting for {what}"
        if every is not None:
            every()
        time.sleep(0.001 if every is None else 0.02)


@pytest.fixture
def sessions():
    bridge = open_session(listen=(f"tcp/127.0.0.1:{PORT}",))
    tool = None
    try:
        tool = open_session(listen=(), connect=(f"tcp/127.0.0.1:{PORT}",))
        yield bridge, tool
    finally:
        if tool is not None:
            tool.close()
        bridge.close()
        assert bridge.is_closed() and (tool is None or tool.is_closed())


def test_that_the_fault_key_delivers_parsed_faults_and_counts_bad_ones(sessions):
    bridge, tool = sessions
    listener = FaultListener(bridge, "arena")
    try:
        probe = tool.declare_publisher(fault_key("arena"))
        # matching_status turns true before the subscriber's route is in place (the first put
        # can be lost): resend a probe fault until one arrives.
        wait_for(lambda: listener.accepted, 5.0, "a probe fault",
                 every=lambda: probe.put(b'{"kind": "probe"}'))
        time.sleep(0.05)
        assert {f["kind"] for f in listener.drain()} == {"probe"}
        n0, a0 = listener.received, listener.accepted
        t0 = time.perf_counter()
        publish_fault(tool, {"kind": "gust", "duration": 1.5, "force": 0.4,
                             "direction": [1.0, 0.0, 0.0], "vehicle": 1}, namespace="arena")
        wait_for(lambda: listener.accepted == a0 + 1, 5.0, "the first fault")
        latency_ms = (time.perf_counter() - t0) * 1e3
        publish_fault(tool, {"kind": "mocap_blackout", "duration": 0.5}, namespace="arena")
        probe.put(b'{"kind": "thrust_loss", "duration": NaN}')
        probe.put(b"not json")
        probe.put(json.dumps({"kind": "gust", "duration": -1}).encode())
        tool.put("mocap/sim/fault", b'{"kind": "gust"}')          # another namespace: not ours
        wait_for(lambda: listener.received == n0 + 5, 5.0, "five fault payloads")
        time.sleep(0.05)
        faults = listener.drain()
        assert faults == [{"kind": "gust", "duration": 1.5, "force": 0.4,
                           "direction": [1.0, 0.0, 0.0], "vehicle": 1},
                          {"kind": "mocap_blackout", "duration": 0.5}]
        rej = listener.rejected
        assert (rej["non_finite"], rej["json"], rej["duration"]) == (1, 1, 1)
        assert sum(rej.values()) == 3 and listener.received == n0 + 5 and listener.drain() == []
        print(f"\nfault key: first fault delivered {latency_ms:.2f} ms after publish_fault")
        probe.undeclare()
    finally:
        listener.close()
