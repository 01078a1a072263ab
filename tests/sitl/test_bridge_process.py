"""`sim-bridge run` as a real process: status, MAVLink, mocap, truth log, speed, shutdown.

Each test starts the bridge in its own process group on its own ports with a hard timeout
and kills the group on the way out.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from sim_bridge.truthlog import read_truth

pytestmark = pytest.mark.sitl
REPO = Path(__file__).resolve().parents[2]


def start_bridge(tmp_path, *args, port_base: int, zenoh_port: int):
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", "--truth-dir", str(tmp_path),
           "--mavlink-bind-base", str(port_base + 40), "--mavlink-remote-base", str(port_base),
           "--zenoh-listen", f"tcp/127.0.0.1:{zenoh_port}", *args]
    p = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         start_new_session=True)
    return p


def stop(p, sig=signal.SIGINT, timeout=5.0):
    if p.poll() is None:
        os.killpg(p.pid, sig)
    try:
        out, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        out, err = p.communicate()
        raise
    return p.returncode, out, err


def heartbeats(port: int, n: int, timeout: float = 10.0):
    m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    try:
        got = []
        deadline = time.monotonic() + timeout
        while len(got) < n and time.monotonic() < deadline:
            msg = m.recv_match(type="HEARTBEAT", blocking=True, timeout=1.0)
            if msg is not None:
                got.append(msg)
        return got
    finally:
        m.close()


@pytest.mark.timeout(60)
def test_that_the_bridge_starts_speaks_mavlink_logs_truth_and_stops_cleanly_on_sigint(tmp_path):
    p = start_bridge(tmp_path, "--duration", "30", port_base=14700, zenoh_port=7481)
    try:
        hb = heartbeats(14700, 2)
        assert len(hb) == 2 and hb[0].autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        assert hb[0].get_srcSystem() == 1
        time.sleep(1.0)
        t0 = time.monotonic()
        rc, out, err = stop(p)
        assert time.monotonic() - t0 < 2.0
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert rc == 0, err
    assert err.splitlines()[0].startswith("sim-bridge: 1 vehicle(s), px4")
    assert "stopped at t =" in err
    meta, cols = read_truth(tmp_path / "truth0.csv")
    assert cols["t"].size > 100 and meta["cable_length"] == 0.5
    # hovering in hold with the load about l below the vehicle
    dz = cols["p_L_d"][-1] - cols["p_Q_d"][-1]
    assert dz == pytest.approx(0.5, abs=0.05)


@pytest.mark.timeout(60)
def test_that_speed_10_runs_ten_times_faster_than_the_wall_clock(tmp_path):
    t0 = time.monotonic()
    p = start_bridge(tmp_path, "--duration", "20", "--speed", "10", port_base=14710, zenoh_port=7482)
    rc, out, err = stop(p, sig=0, timeout=30) if False else (p.wait(timeout=30), None, p.stderr.read())
    wall = time.monotonic() - t0
    assert rc == 0, err
    assert "stopped at t = 20.00 s" in err
    assert wall < 20.0 / 10 * 2.5 + 2.0  # 2 s of flight at 10x plus start-up, generous


@pytest.mark.timeout(60)
def test_that_three_vehicles_fly_at_once_on_their_own_ports_and_names(tmp_path):
    p = start_bridge(tmp_path, "--duration", "30", "--vehicles", "3", port_base=14720, zenoh_port=7483)
    try:
        ids = []
        for k in range(3):
            hb = heartbeats(14720 + k, 1)
            assert hb, f"no heartbeat from vehicle {k}"
            ids.append(hb[0].get_srcSystem())
        assert ids == [1, 2, 3]
        from companion.mocap.zenoh_source import ZenohMocapSource

        src = ZenohMocapSource.open(connect=("tcp/127.0.0.1:7483",), namespace="mocap")
        try:
            seen = set()
            deadline = time.monotonic() + 5.0
            while time.monotonic() < deadline and len(seen) < 6:
                s = src.get(timeout=0.5)
                if s is not None:
                    seen.add(s.body)
        finally:
            src.close()
        assert seen == {"quad", "load", "quad1", "load1", "quad2", "load2"}
        time.sleep(1.5)  # fly a little before stopping
        rc, out, err = stop(p)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert rc == 0, err
    assert "stopped at t =" in err, err
    for k in range(3):
        _, cols = read_truth(tmp_path / f"truth{k}.csv")
        assert cols["t"].size > 50, err
        assert cols["p_Q_n"][-1] == pytest.approx(1.5 * k, abs=0.1)


def test_that_a_bad_fault_spec_is_refused_before_starting(tmp_path):
    r = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "run", "--fault", "blackout@3"], cwd=REPO,
                       capture_output=True, text=True, timeout=30)
    assert r.returncode == 2 and "expected one of" in r.stderr


def _stopped_at(err: str) -> float:
    line = next(ln for ln in err.splitlines() if "stopped at t =" in ln)
    return float(line.split("stopped at t =")[1].split("s")[0])


@pytest.mark.timeout(60)
def test_that_lockstep_waits_for_the_companion_and_runs_fast_when_it_answers(tmp_path):
    import threading

    # no companion: every mocap frame waits for a setpoint (0.2 s timeout), so sim time crawls
    p = start_bridge(tmp_path, "--lockstep", "--duration", "5", port_base=14740, zenoh_port=7484)
    time.sleep(3.0)
    rc, _, err = stop(p)
    assert rc == 0, err
    assert _stopped_at(err) < 0.3
    # a companion streaming setpoints: the flight runs much faster than real time
    done = threading.Event()

    def companion():
        m = mavutil.mavlink_connection("udpin:127.0.0.1:14741", source_system=255, source_component=191)
        m.recv_match(type="HEARTBEAT", blocking=True, timeout=10)
        while not done.is_set():
            m.mav.set_attitude_target_send(0, 1, 1, 128, [1, 0, 0, 0], 0.0, 0.0, 0.0, 0.6)
            time.sleep(0.0005)
        m.close()

    th = threading.Thread(target=companion, daemon=True)
    th.start()
    t0 = time.monotonic()
    p = start_bridge(tmp_path, "--lockstep", "--duration", "3", port_base=14741, zenoh_port=7485)
    try:
        rc = p.wait(timeout=40)
        err = p.stderr.read()
    finally:
        done.set()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert rc == 0, err
    assert _stopped_at(err) == pytest.approx(3.0, abs=0.01)
    assert time.monotonic() - t0 < 25.0  # 300 frames; without answers it would take 60 s


@pytest.mark.timeout(60)
def test_that_a_mocap_blackout_fault_withholds_frames_for_its_duration(tmp_path):
    from companion.mocap.zenoh_source import ZenohMocapSource

    p = start_bridge(tmp_path, "--duration", "30", "--fault", "mocap_blackout@3:1", port_base=14750, zenoh_port=7486)
    try:
        time.sleep(1.0)
        src = ZenohMocapSource.open(connect=("tcp/127.0.0.1:7486",), namespace="mocap")
        stamps = []
        deadline = time.monotonic() + 6.0
        while time.monotonic() < deadline:
            s = src.get(timeout=0.2)
            if s is not None and s.body == "quad":
                stamps.append(s.stamp_s)
        src.close()
        rc, _, err = stop(p)
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    st = [x for x in stamps if 2.0 <= x <= 5.0]
    assert st, "no frames around the blackout"
    inside = [x for x in st if 3.0 <= x < 4.0]
    assert inside == []
    gaps = [b - a for a, b in zip(st, st[1:])]
    assert max(gaps) == pytest.approx(1.0, abs=0.05)
