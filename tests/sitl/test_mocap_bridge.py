"""`companion mocap-bridge` as a real process over real zenoh on loopback.

libmotioncapture's ``mock`` backend serves static rigid bodies (``rigid_bodies`` poses, a
``frequency`` in Hz; waitForNextFrame sleeps 1/frequency): it cannot move a body, so motion
through the frame conversion is tests/unit/mocap_bridge/test_publish_path.py's, on synthetic
bodies. Here, end to end: the companion's own MocapInput connected to the bridge (complete
frames per published frame, poses in NED/FRD against the mock's known ENU/FLU poses
converted here by matrices), the stamp (receipt time minus mocap.system_latency) seen by a
raw subscriber on the epoch clock, the once-a-second report line against the rate measured
here, an untracked body named with the names tracked, the reconnect lines of a host that
refuses (Qualisys on a closed port), never answers (VICON connect blocking) or stalls (a
1 Hz mock against stall_s = 0.4 s), and SIGINT / SIGTERM -> exit 0 promptly, the worker gone.
"""

from __future__ import annotations

import os
import re
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from companion.cli import main
from companion.mocap.input import MocapInput, MocapInputConfig
from companion.mocap.zenoh_source import ZenohMocapSource, open_mocap_session

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]
REPO = Path(__file__).resolve().parents[2]

Q_QUAD = np.array([0.9, 0.1, -0.2, 0.3]) / np.linalg.norm([0.9, 0.1, -0.2, 0.3])  # (w, x, y, z) ENU<-FLU
P_QUAD_ENU = np.array([1.5, -2.25, 0.75])
P_LOAD_ENU = np.array([1.25, -2.0, -0.25])
MOCK = (f"cf1({P_QUAD_ENU[0]},{P_QUAD_ENU[1]},{P_QUAD_ENU[2]},{Q_QUAD[0]:.9f},{Q_QUAD[1]:.9f},{Q_QUAD[2]:.9f},"
        f"{Q_QUAD[3]:.9f});pl({P_LOAD_ENU[0]},{P_LOAD_ENU[1]},{P_LOAD_ENU[2]},1,0,0,0)")
T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
T_FLU_FRD = np.diag([1.0, -1.0, -1.0])
STATS = re.compile(r"(\d+\.\d) frames/s \((\d+) in all\) \| quad '(\w+)' +(\d+\.\d) Hz, (\d+) dropouts \| load '(\w+)' +(\d+\.\d) Hz, "
                   r"(\d+) dropouts")
FINAL = re.compile(r"stopped \(SIG(?:INT|TERM)\): (\d+) frames; quad '\w+' published (\d+), dropouts (\d+); "
                   r"load '\w+' published (\d+), dropouts (\d+)")


def R_of(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Bridge:
    """A `companion mocap-bridge` process; its stderr lines kept with their arrival times."""

    def __init__(self, tmp_path: Path, *args: str, toml: str = "", port: int | None = None) -> None:
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        cfg = tmp_path / f"bridge{self.port}.toml"
        cfg.write_text(f'[mocap_bridge]\nlisten = "{self.endpoint}"\n{toml}')
        self.lines: list[tuple[float, str]] = []
        self.proc = subprocess.Popen([sys.executable, "-m", "companion.cli", "mocap-bridge", "--config", str(cfg),
                                      *args], cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                                     stderr=subprocess.PIPE, text=True, start_new_session=True)
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.lines.append((time.monotonic(), line.rstrip("\n")))

    def text(self) -> str:
        return "\n".join(s for _, s in self.lines)

    def wait_line(self, pattern: str, timeout: float, n: int = 1) -> list[tuple[float, re.Match]]:
        t_end = time.monotonic() + timeout
        while True:
            hits = [(t, m) for t, s in list(self.lines) if (m := re.search(pattern, s))]
            if len(hits) >= n:
                return hits
            assert self.proc.poll() is None, f"bridge exited {self.proc.returncode}:\n{self.text()}"
            assert time.monotonic() < t_end, f"no {n} x {pattern!r} in {timeout} s:\n{self.text()}"
            time.sleep(0.02)

    def children(self) -> list[int]:
        out = []
        for task in Path(f"/proc/{self.proc.pid}/task").iterdir():
            out += [int(c) for c in (task / "children").read_text().split()]
        return out

    def interrupt(self, sig: int = signal.SIGINT) -> float:
        """SIGINT (or ``sig``); returns how long it took to exit [s] (asserts exit 0)."""
        t0 = time.monotonic()
        self.proc.send_signal(sig)
        rc = self.proc.wait(timeout=10)
        dt = time.monotonic() - t0
        self._t.join(timeout=2)
        assert rc == 0, f"exit {rc}:\n{self.text()}"
        return dt

    def kill(self) -> None:
        """SIGKILL the bridge's whole process group (its worker too), if anything is left."""
        try:
            os.killpg(self.proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self.proc.wait()


@pytest.fixture
def bridges():
    made: list[Bridge] = []
    yield made
    for b in made:
        b.kill()


def test_that_the_companion_gets_every_mock_frame_in_ned_with_the_right_stamp(tmp_path, bridges) -> None:
    latency = 0.03
    rows: list = []
    stamps: list[tuple[float, float]] = []
    port = free_port()
    ep = f"tcp/127.0.0.1:{port}"
    b = Bridge(tmp_path, "--system", "mock", "--bodies", "quad=cf1,load=pl", "--mock-bodies", MOCK,
               "--mock-rate", "100", toml=f"[mocap]\nsystem_latency = {latency}\n", port=port)
    bridges.append(b)
    b.wait_line(r"system_latency", 10)
    b.wait_line(r"connected to mock", 10)
    inp = MocapInput(MocapInputConfig(connect=(ep,)), clock=time.monotonic,
                     on_frame=lambda f, t: rows.append((f, t)))
    raw_session = open_mocap_session(connect=(ep,))
    raw = ZenohMocapSource(raw_session, clock=time.time,
                           callback=lambda s: stamps.append((s.stamp_s, s.t_arrival)) if s.body == "quad" else None)
    try:
        t_end = time.monotonic() + 10
        while not rows:
            assert time.monotonic() < t_end, f"no frame at the companion's input in 10 s:\n{b.text()}"
            time.sleep(0.01)
        t_first = rows[0][1]
        n_before = sum(1 for t, line in list(b.lines) if t < t_first and STATS.search(line))
        b.wait_line(STATS.pattern, 15, n=n_before + 4)          # 4 report lines after the first frame
        hits = b.wait_line(STATS.pattern, 1)
        children = b.children()
        assert len(children) == 1                                   # the libmotioncapture worker
        dt_exit = b.interrupt()
    finally:
        raw.close()
        raw_session.close()
        inp.close()
    text = b.text()
    final = FINAL.search(text)
    assert final, text
    n_frames, q_pub, q_drop, l_pub, l_drop = map(int, final.groups())
    print(f"\nbridge: {n_frames} frames; companion: {len(rows)} complete frames "
          f"({len(rows) / q_pub:.3f}); exit after SIGINT in {dt_exit:.2f} s")
    assert q_pub == l_pub == n_frames and q_drop == l_drop == 0
    assert n_frames > 250
    # A complete frame per mocap frame, from the first report line after the input's first frame
    # (zenoh's peer connect retries before the bridge listens: the first frames have no route).
    k0 = next(k for k, (t, _) in enumerate(hits) if t > t_first + 0.05)
    (t0, m0), (t1, m1) = hits[k0], hits[-1]
    sent = int(m1.group(2)) - int(m0.group(2))
    got = sum(1 for _, ta in rows if t0 < ta <= t1)
    print(f"complete frames {got} of {sent} published between report lines {k0} and {len(hits) - 1}: "
          f"{got / sent:.3f}; input stats {inp.stats()}")
    assert sent > 150 and 0.95 <= got / sent <= 1.02
    assert dt_exit < 2.0
    assert not Path(f"/proc/{children[0]}").exists()                # worker gone with the bridge

    # Poses: the mock's ENU/FLU, as the companion's NED/FRD.
    p_quad = np.array([f.p_quad_ned for f, _ in rows])
    p_load = np.array([f.p_load_ned for f, _ in rows])
    R_expected = T_NED_ENU @ R_of(Q_QUAD) @ T_FLU_FRD
    err_q = max(np.abs(R_of(f.quat_ned_frd) - R_expected).max() for f, _ in rows)
    err_p = max(np.abs(p_quad - T_NED_ENU @ P_QUAD_ENU).max(), np.abs(p_load - T_NED_ENU @ P_LOAD_ENU).max())
    print(f"max position error {err_p * 1e3:.4f} mm, max rotation-matrix element error {err_q:.2e}")
    assert err_p < 1e-3 and err_q < 1e-5                            # float32 in libmotioncapture

    # Stamp = receipt time - system_latency: the age on arrival (epoch clock, same host).
    ages = np.array([t - s for s, t in stamps])
    print(f"age on arrival: median {np.median(ages) * 1e3:.2f} ms, min {ages.min() * 1e3:.2f} ms "
          f"(system_latency {latency * 1e3:.0f} ms)")
    assert len(stamps) > 250
    assert latency <= ages.min() and np.median(ages) < latency + 0.01

    # The report line: once a second, the rate measured here between consecutive lines.
    t_lines = [t for t, _ in hits]
    gaps = np.diff(t_lines)
    assert np.all((gaps > 0.8) & (gaps < 1.3)), gaps
    for (t0, _), (t1, m) in zip(hits[k0:-1], hits[k0 + 1:]):
        n = sum(1 for _, ta in rows if t0 < ta <= t1)
        rate_here = n / (t1 - t0)
        rate_said = float(m.group(4))
        print(f"report {rate_said:.1f} Hz, measured here {rate_here:.1f} Hz")
        assert abs(rate_said - rate_here) < 0.1 * rate_here
        assert float(m.group(1)) == rate_said == float(m.group(7)) and m.group(5) == m.group(8) == "0"


def test_that_an_untracked_body_is_named_with_the_names_the_system_tracks(tmp_path, bridges) -> None:
    b = Bridge(tmp_path, "--system", "mock", "--bodies", "quad=cf1,load=plx", "--mock-bodies", MOCK)
    bridges.append(b)
    (_, m), = b.wait_line(r"load 'plx' .*\(NOT TRACKED by the system; it tracks: cf1, pl\)", 15)
    assert b.interrupt(signal.SIGTERM) < 2.0
    assert "stopped (SIGTERM)" in b.text()
    final = FINAL.search(b.text())
    assert final, b.text()
    n_frames, q_pub, q_drop, l_pub, l_drop = map(int, final.groups())
    assert n_frames > 50 and q_pub == n_frames and q_drop == 0 and l_pub == 0 and l_drop == n_frames


def test_that_a_refusing_host_is_retried_every_reconnect_s_and_sigint_still_exits_0(tmp_path, bridges) -> None:
    b = Bridge(tmp_path, "--system", "qualisys", "--host", "127.0.0.1", "--option", f"port={free_port()}",
               toml="reconnect_s = 0.3\n")
    bridges.append(b)
    hits = b.wait_line(r"qualisys at 127\.0\.0\.1: connect failed: .*retrying in 0\.3 s", 10, n=4)
    gaps = np.diff([t for t, _ in hits])
    print(f"\nretry spacing {gaps.min():.2f}..{gaps.max():.2f} s (reconnect_s 0.3 + a worker start)")
    assert np.all((gaps > 0.25) & (gaps < 2.0)), gaps
    b.wait_line(r"not connected", 5)
    assert b.interrupt() < 2.0


def test_that_a_silent_host_is_abandoned_and_a_stalled_one_reconnected(tmp_path, bridges) -> None:
    # VICON to a closed port: the SDK's connect never returns (and holds the GIL).
    v = Bridge(tmp_path, "--system", "vicon", "--host", "127.0.0.1",
               toml="connect_timeout_s = 0.8\nreconnect_s = 0.2\n")
    # A 1 Hz mock with stall_s 0.4: connected, then no frame in time, again and again.
    s = Bridge(tmp_path, "--system", "mock", "--mock-rate", "1", toml="stall_s = 0.4\nreconnect_s = 0.2\n")
    bridges += [v, s]
    v.wait_line(r"vicon at 127\.0\.0\.1: connect gave no answer in 0\.8 s", 10, n=2)
    v.wait_line(r"reconnecting to vicon at 127\.0\.0\.1 \(attempt [2-9]\)", 5)
    s.wait_line(r"mock: no frame for 0\.4 s \(mocap_bridge\.stall_s\): host dropped\?; retrying in 0\.2 s", 10, n=2)
    assert "connected to mock" in s.text()
    worker = v.children()
    assert v.interrupt() < 2.0 and s.interrupt() < 2.0
    assert all(not Path(f"/proc/{w}").exists() for w in worker)


def test_that_a_taken_listen_port_exits_2_naming_the_key(capsys) -> None:
    ep = f"tcp/127.0.0.1:{free_port()}"
    holder = open_mocap_session(connect=(), listen=(ep,))
    try:
        assert main(["mocap-bridge", "--system", "mock", "--listen", ep]) == 2
    finally:
        holder.close()
    err = capsys.readouterr().err
    assert f"zenoh could not listen on {ep} (mocap_bridge.listen)" in err and "Address already in use" in err
    assert main(["mocap-bridge", "--system", "mock", "--listen", "tcp/10.0.0.1:7447"]) == 2
    assert "mocap_bridge.listen: endpoint expected a loopback address" in capsys.readouterr().err


def test_that_the_worker_dies_with_a_killed_bridge(tmp_path, bridges) -> None:
    """A worker blocked in VICON's connect never writes to its pipe, so only PR_SET_PDEATHSIG
    can end it."""
    b = Bridge(tmp_path, "--system", "vicon", "--host", "127.0.0.1")
    bridges.append(b)
    b.wait_line(r"system_latency", 10)
    t_end = time.monotonic() + 5.0
    while not b.children():
        assert time.monotonic() < t_end, "no worker process"
        time.sleep(0.02)
    time.sleep(0.5)                                                 # in connect by now
    worker, = b.children()
    os.kill(b.proc.pid, signal.SIGKILL)          # the bridge alone (not its group): no clean-up of ours runs
    b.proc.wait(timeout=5)
    t_end = time.monotonic() + 3.0
    while alive(worker):
        assert time.monotonic() < t_end, "the libmotioncapture worker outlived its killed bridge"
        time.sleep(0.02)


def alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except FileNotFoundError:
        return False
