"""`sim-bridge run` as a real process under hostile input (issue #13 items 1 and 4): a flood of
9000 PARAM_REQUEST_LIST over real UDP and fault messages that once killed it, on the real
zenoh key; the bridge keeps its streams, answers the flood with about one list, counts what it
dropped and stops cleanly on SIGTERM. Ports: free ones picked by the OS."""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common

from sim_bridge.zenoh_session import fault_key, open_session

pytestmark = [pytest.mark.sitl, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[2]
PARAM_VALUE, ATTITUDE = common.MAVLINK_MSG_ID_PARAM_VALUE, common.MAVLINK_MSG_ID_ATTITUDE
N_PARAMS_PX4 = 31


def _free_port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.timeout(60)
def test_that_a_request_flood_and_hostile_fault_messages_neither_stop_nor_swamp_the_bridge():
    client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    client.bind(("127.0.0.1", 0))
    client.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    client.setblocking(False)
    remote, bind, zp = client.getsockname()[1], _free_port(), _free_port(socket.SOCK_STREAM)
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", "--profile", "ideal", "--speed", "1",
           "--mavlink-bind-base", str(bind), "--mavlink-remote-base", str(remote),
           "--zenoh-listen", f"tcp/127.0.0.1:{zp}"]
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    rx: list[tuple[float, int]] = []

    def drain() -> None:
        while True:
            try:
                d = client.recv(4096)
            except BlockingIOError:
                return
            if d[:1] == b"\xfd" and len(d) >= 10:
                rx.append((time.monotonic(), d[7] | d[8] << 8 | d[9] << 16))

    def listen(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            drain()
            time.sleep(0.002)

    def count(msgid: int, t0: float, t1: float) -> int:
        return sum(1 for t, m in rx if m == msgid and t0 <= t < t1)

    tool = None
    try:
        deadline = time.monotonic() + 20.0
        while not any(m == ATTITUDE for _, m in rx):
            assert p.poll() is None and time.monotonic() < deadline, p.stderr.read() if p.poll() is not None else ""
            listen(0.05)
        tool = open_session(listen=(), connect=(f"tcp/127.0.0.1:{zp}",))
        pub = tool.declare_publisher(fault_key("mocap"))
        for _ in range(10):              # (the first puts can precede the route: several)
            pub.put(('{"kind": "link_loss", "start": %d}' % 10 ** 400).encode())
            pub.put(b'{"kind": "gust", "value": [1e308, 0, 0]}')
            listen(0.05)
        t_base = time.monotonic()
        listen(1.0)
        base = count(ATTITUDE, t_base, t_base + 1.0)
        mav = common.MAVLink(None, srcSystem=255, srcComponent=190)
        req = bytes(common.MAVLink_param_request_list_message(1, 1).pack(mav))
        sent = 0
        for _ in range(90):
            for _ in range(100):
                client.sendto(req, ("127.0.0.1", bind))
                sent += 1
            drain()
            time.sleep(0.001)
        t_end = time.monotonic()
        listen(1.0)
        assert p.poll() is None, "the bridge died"
        after = count(PARAM_VALUE, t_end, t_end + 1.0)
        total = count(PARAM_VALUE, t_base, t_end + 1.0)
        att = count(ATTITUDE, t_end, t_end + 1.0)
        os.killpg(p.pid, signal.SIGTERM)
        t_kill = time.monotonic()
        _, err = p.communicate(timeout=10)
        stopped_s = time.monotonic() - t_kill
    finally:
        if tool is not None:
            tool.close()
        client.close()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
            p.communicate()
    assert p.returncode == 0, err
    assert stopped_s < 3.0
    assert after <= 2 * N_PARAMS_PX4, (after, total)
    assert total <= 4 * N_PARAMS_PX4, total
    assert base >= 40 and att >= 0.8 * base, (base, att)
    limited = re.search(r"'rx_rate_limited': (\d+)", err)
    assert limited is not None and int(limited.group(1)) >= 1000, err[-2000:]
    line = re.search(r"faults: (\d+) received, (\d+) applied, rejected (.*)", err)
    assert line is not None, err[-2000:]
    assert int(line.group(1)) >= 2 and int(line.group(2)) == 0
    for reason in ("start", "value"):            # the 10**400 start, the 1e308 N gust
        n = re.search(rf"'{reason}': (\d+)", line.group(3))
        assert n is not None and int(n.group(1)) >= 1, line.group(0)
