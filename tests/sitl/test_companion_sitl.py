"""Issue #4: whole missions through a real `sim-bridge` process (`companion sitl`): from the
ground, take off, track, land, disarm — scored against the bridge's ground truth; and the
faults, each judged by what the simulated vehicle physically did.

The flights run at ``SITL_SPEED`` x real time (bridge and companion clock together; default 3)
so the suite stays within its budget; the figures in BENCHMARKS.md are from speed-1 flights.
"""

from __future__ import annotations

import json
import os
import signal
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.truthlog import read_truth

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

SPEED = float(os.environ.get("SITL_SPEED", "3"))
VENV_BIN = Path(sys.executable).parent
BAR = {"circle": 0.030, "lissajous": 0.020}
DUR = {"circle": 26.0, "lissajous": 40.0}  # the RMS windows start at 20 s / 30 s of tracking


def _ports(i: int) -> tuple[int, int]:
    return 14800 + 2 * i, 7480 + i


def sitl(tmp_path: Path, i: int, *args: str, timeout: float = 240.0) -> tuple[dict, subprocess.CompletedProcess]:
    mav, zen = _ports(i)
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "companion"), "sitl", "--json", "--no-plots", "--speed", f"{SPEED:g}", "--out", str(out),
           "--mavlink-port", str(mav), "--zenoh-port", str(zen), *args]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no metrics printed (exit {p.returncode}):\n{p.stdout[-2000:]}\n{p.stderr[-4000:]}"
    return json.loads(lines[-1]), p


def landed_and_disarmed(m: dict) -> None:
    vf = m["vehicle_final"]
    assert not vf["armed"], m
    assert vf["p_Q_d"] > -0.10, f"vehicle not on the ground at the end: z = {vf['p_Q_d']:.3f} m NED"


CASES = [("px4", "pymavlink"), ("px4", "mavsdk"), ("ardupilot", "pymavlink")]
# the circle on every autopilot x link; the 40 s Lissajous (the main job's flight, `dev.py sitl`)
# on PX4 + pymavlink only: its other two pairs cost 44 s of suite time and fly the same law
# through the same links as their circles. Two circles fly in other tests, the same missions
# with the same assertions (`check_mission`) and more besides, one flight less each in the
# suite: PX4 + pymavlink in test_garbage_nan_and_jumping_mocap_are_dropped_and_counted_while_flying
# (hostile mocap), ArduPilot + pymavlink in tests/sitl/test_live_view.py (--live, watched).
MISSIONS = [("px4", "mavsdk", "circle"), ("px4", "pymavlink", "lissajous")]


def check_mission(m: dict, p: subprocess.CompletedProcess, traj: str) -> None:
    """A mission from the ground: completed, the load within the bar, landed and disarmed, the
    control step's p99 within a generous bound."""
    assert m["exit"] == "completed", (m["exit"], p.stderr[-3000:])
    assert m["load_rmse_m"] <= BAR[traj], m["load_rmse_m"]
    landed_and_disarmed(m)
    assert m["timing"]["compute_s"]["p99"] < 0.005  # generous here; the bar is benchmarked (BENCHMARKS.md)


@pytest.mark.parametrize("autopilot,link,traj", MISSIONS)
def test_mission_from_the_ground_meets_the_accuracy_bar(tmp_path, autopilot, link, traj):
    i = CASES.index((autopilot, link)) * 2 + (traj == "lissajous")
    m, p = sitl(tmp_path, i, "--trajectory", traj, "--autopilot", autopilot, "--link", link,
                "--duration", str(DUR[traj]))
    print(f"{autopilot}/{link} {traj}: load RMSE {m['load_rmse_m'] * 100:.2f} cm, exit {m['exit']}")  # pytest -rP
    check_mission(m, p, traj)


def test_arducopter_without_guid_options_bit3_is_refused_before_arming(tmp_path):
    m, p = sitl(tmp_path, 6, "--trajectory", "hover", "--autopilot", "ardupilot", "--no-guid-fix",
                "--duration", "10")
    assert m["code"] == 4 and m["exit"].startswith("preflight refused")
    assert "GUID_OPTIONS" in m["exit"] and "8" in m["exit"]  # names the parameter and the value to set
    _, truth = read_truth(tmp_path / "out" / "truth" / "truth0.csv")
    assert not truth["armed"].any()  # never armed


def _events(out: Path) -> list[tuple[float, str, str]]:
    from companion.runtime.flightlog_read import read_log

    ev = read_log(out / "flight.mcap")["/event"]
    return list(zip(ev["t"], ev["kind"], ev["text"]))


def _truth(tmp_path: Path):
    return read_truth(tmp_path / "out" / "truth" / "truth0.csv")[1]


def _max_tilt_deg(truth) -> float:
    qx, qy = truth["q_x"], truth["q_y"]
    return float(np.degrees(np.arccos(np.clip(1 - 2 * (qx**2 + qy**2), -1, 1))).max())


def test_mocap_blackout_mid_track_levels_then_recovers_and_lands(tmp_path):
    """A blackout longer than safety.blackout_coast_s (0.6 s; shorter ones are flown through:
    test_companion_sitl_outages.py): coasted, then level, then the vehicle-only brake and landing."""
    m, p = sitl(tmp_path, 7, "--trajectory", "circle", "--duration", "20", "--fault", "mocap_blackout@19:0.9")
    kinds = [k for _, k, _ in _events(tmp_path / "out")]
    assert "coast" in kinds and "mocap_lost" in kinds and "mocap_back" in kinds and "autoland" not in kinds, kinds
    assert m["exit"] == "landed early: mocap outage", m["exit"]
    landed_and_disarmed(m)
    truth = _truth(tmp_path)
    assert _max_tilt_deg(truth) < 45.0
    assert m["counters"]["level_steps"] >= 20  # ~0.3 s of level-attitude setpoints at 100 Hz


def test_link_loss_lets_the_vehicle_failsafe_act_and_is_reported(tmp_path):
    m, p = sitl(tmp_path, 8, "--trajectory", "circle", "--duration", "20", "--fault", "link_loss@19:3")
    assert m["exit"].startswith("vehicle_failsafe"), m["exit"]
    kinds = [k for _, k, _ in _events(tmp_path / "out")]
    assert "link_lost" in kinds and "vehicle_failsafe" in kinds, kinds
    landed_and_disarmed(m)
    truth = _truth(tmp_path)
    assert "AUTO.LAND" in set(truth["mode"])  # PX4's COM_OBL_RC_ACT failsafe landed it


def test_bridge_killed_mid_flight_companion_exits_nonzero_within_2_s(tmp_path):
    mav, zen = _ports(9)
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "companion"), "sitl", "--json", "--no-plots", "--speed", "1", "--out", str(out),
           "--mavlink-port", str(mav), "--zenoh-port", str(zen), "--trajectory", "hover", "--duration", "30"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:  # wait until it is flying the slung-load phases
            log = out / "flight.mcap"
            if (out / "bridge.pid").exists() and log.exists() and log.stat().st_size > 200_000:
                break
            time.sleep(0.2)
        pid = int((out / "bridge.pid").read_text())
        os.kill(pid, signal.SIGKILL)
        t_kill = time.monotonic()
        stdout, stderr = proc.communicate(timeout=30)
        waited = time.monotonic() - t_kill
    finally:
        if proc.poll() is None:
            proc.kill()
    m = json.loads([ln for ln in stdout.splitlines() if ln.startswith("{")][-1])
    assert proc.returncode != 0 and waited < 2.0, (proc.returncode, waited)
    assert "sim-bridge exited" in m["exit"] or "vehicle lost" in m["exit"], m["exit"]


def test_garbage_nan_and_jumping_mocap_are_dropped_and_counted_while_flying(tmp_path):
    """The PX4 + pymavlink circle of test_mission_from_the_ground_meets_the_accuracy_bar (its
    duration, all its assertions: `check_mission`) with a second mocap source publishing
    garbage, NaN and jumping poses mid-track."""

    from sim_bridge.zenoh_session import open_session
    from slungload_core.cdr import encode_pose_stamped

    mav, zen = _ports(10)
    attacker_port = 7499
    sess = open_session(listen=(f"tcp/127.0.0.1:{attacker_port}",), connect=())
    stop = threading.Event()
    sent = {"garbage": 0, "nan": 0, "jump": 0}

    def attack():
        pub = sess.declare_publisher("mocap/quad/pose")
        k = 0
        time.sleep(8.0)  # wall: flying by then at speed 2-3 (take-off is ~15 s simulated)
        while not stop.is_set() and k < 90:  # 4.5 s wall, ending well before the landing (~50 s simulated)
            k += 1
            now = time.monotonic()
            if k % 3 == 0:
                pub.put(b"\x00\x01garbage")
                sent["garbage"] += 1
            elif k % 3 == 1:
                ok = encode_pose_stamped(now, "map", (1.2345, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))
                pub.put(ok.replace(struct.pack("<d", 1.2345), struct.pack("<d", float("nan"))))
                sent["nan"] += 1
            else:
                pub.put(encode_pose_stamped(now, "map", (50.0, 50.0, 1.0), (0.0, 0.0, 0.0, 1.0)))
                sent["jump"] += 1
            time.sleep(0.05)

    th = threading.Thread(target=attack, daemon=True)
    th.start()
    try:
        m, p = sitl(tmp_path, 10, "--trajectory", "circle", "--autopilot", "px4", "--link", "pymavlink",
                    "--duration", str(DUR["circle"]), "--mocap-also", f"tcp/127.0.0.1:{attacker_port}")
    finally:
        stop.set()
        th.join(2)
        sess.close()
    rej = m["mocap_stats"]["rejected"]
    assert sent["garbage"] > 20 and rej["malformed"] >= 0.9 * sent["garbage"], (sent, rej)
    assert rej["non_finite"] >= 0.9 * sent["nan"], (sent, rej)
    assert rej["jump"] + rej.get("stale", 0) + rej.get("future_stamp", 0) + rej.get("non_monotonic_stamp", 0) \
        >= 0.9 * sent["jump"], (sent, rej)
    print(f"px4/pymavlink circle under hostile mocap: load RMSE {m['load_rmse_m'] * 100:.2f} cm, "
          f"exit {m['exit']}")  # pytest -rP
    check_mission(m, p, "circle")
