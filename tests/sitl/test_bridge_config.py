"""`sim-bridge run --config FILE` with a [bridge] section, as real processes: the file chooses
the personality, start state, namespace, addresses, parameter overrides and stream rates;
command-line flags override it; a bad entry is refused before anything starts, naming the
file and the key. Ports: MAVLink 14708-14709 / 14736-14737, zenoh 7477-7478."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from sim_bridge.truthlog import read_truth
from tests.sitl.test_bridge_faults import REPO, Client, finish

pytestmark = [pytest.mark.sitl]
ARDUPILOT_FILE = """
[bridge]
personality = "ardupilot"
start = "landed"
namespace = "arena/sim"
zenoh_listen = "tcp/127.0.0.1:7477"
mavlink_bind = "127.0.0.1:14736"
mavlink_remote = "127.0.0.1:14708"
params = { GUID_OPTIONS = 8, DISARM_DELAY = 0, ANGLE_MAX = 2500 }
telemetry_rates = { ATTITUDE = 10, LOCAL_POSITION_NED = 5, GLOBAL_POSITION_INT = 0 }
"""


def run_bridge(tmp_path: Path, text: str, *args: str) -> subprocess.Popen:
    conf = tmp_path / "bridge.toml"
    conf.write_text(text)
    return subprocess.Popen([sys.executable, "-m", "sim_bridge.cli", "run", "--profile", "ideal",
                             "--config", str(conf), "--truth-dir", str(tmp_path), *args],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)


def first_pose(namespace: str, port: int, timeout_s: float = 10.0) -> tuple[str, tuple]:
    """(key, ENU position) of the first quad pose on <namespace>/quad/pose (rosbags decode)."""
    import zenoh
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("connect/endpoints", f'["tcp/127.0.0.1:{port}"]')
    cfg.insert_json5("scouting/multicast/enabled", "false")
    got: list = []
    s = zenoh.open(cfg)
    try:
        s.declare_subscriber(f"{namespace}/*/pose", lambda m: got.append(
            (str(m.key_expr), ts.deserialize_cdr(m.payload.to_bytes(), "geometry_msgs/msg/PoseStamped"))))
        end = time.monotonic() + timeout_s
        while not any(k.endswith("/quad/pose") for k, _ in got):
            assert time.monotonic() < end, f"no pose on {namespace}/quad/pose"
            time.sleep(0.02)
    finally:
        s.close()
    key, msg = next((k, m) for k, m in got if k.endswith("/quad/pose"))
    p = msg.pose.position
    return key, (p.x, p.y, p.z)


@pytest.mark.timeout(60)
def test_that_the_bridge_section_of_a_config_file_sets_up_the_vehicle(tmp_path):
    p = run_bridge(tmp_path, ARDUPILOT_FILE, "--duration", "30")
    c = None
    try:
        c = Client(14708)                                         # the file's remote address
        assert c.heartbeat.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert c.heartbeat.get_srcSystem() == 1
        assert not c.heartbeat.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED   # landed start
        assert (c.param("GUID_OPTIONS"), c.param("DISARM_DELAY"), c.param("ANGLE_MAX")) == (8, 0, 2500)
        key, enu = first_pose("arena/sim", 7477)
        assert key == "arena/sim/quad/pose" and enu[2] == pytest.approx(0.05, abs=1e-6)   # on its legs
        n0 = dict(c.counts)
        time.sleep(2.0)
        hz = {k: (c.counts.get(k, 0) - n0.get(k, 0)) / 2.0
              for k in ("ATTITUDE", "LOCAL_POSITION_NED", "GLOBAL_POSITION_INT", "HEARTBEAT")}
        assert hz["ATTITUDE"] == pytest.approx(10.0, abs=1.5)       # the file's rates
        assert hz["LOCAL_POSITION_NED"] == pytest.approx(5.0, abs=1.0)
        assert hz["GLOBAL_POSITION_INT"] == 0.0 and hz["HEARTBEAT"] == pytest.approx(1.0, abs=0.5)
        time.sleep(0.5)
        assert c.command(400, 1.0) == mavutil.mavlink.MAV_RESULT_ACCEPTED    # arm in STABILIZE
        time.sleep(0.6)
        assert c.command(400, 0.0) == mavutil.mavlink.MAV_RESULT_ACCEPTED    # landed: disarm
        time.sleep(0.6)
        finish(p, 10.0, interrupt=True)
    finally:
        if c is not None:
            c.close()
        if p.poll() is None:
            p.kill()
    _, cols = read_truth(tmp_path / "truth0.csv")
    armed = cols["armed"] == 1
    on = np.flatnonzero(armed)
    assert on.size > 30 and np.all(np.diff(on) == 1)              # armed once, for ~0.6 s
    idle = cols["thrust_n"][on[-10:]]
    assert np.all(cols["thrust_n"][: on[0]] == 0.0)               # disarmed: motors off, 0 N
    assert np.all(idle > 0.01) and np.ptp(idle) < 1e-4            # armed: idle (15 mN)
    assert np.all(cols["thrust_n"][on[-1] + 60:] == 0.0)           # disarmed again: stopped
    assert np.all(cols["p_Q_d"] == cols["p_Q_d"][0])              # never left the ground
    print(f"\n[bridge] file: ardupilot landed, rates {hz} (set ATTITUDE 10, LOCAL_POSITION_NED 5, GPI 0), "
          f"thrust disarmed 0 N, armed idle {idle.mean() * 1e3:.2f} mN")


@pytest.mark.timeout(60)
def test_that_command_line_flags_override_the_file(tmp_path):
    text = ARDUPILOT_FILE.replace("params = { GUID_OPTIONS = 8, DISARM_DELAY = 0, ANGLE_MAX = 2500 }\n", "")
    p = run_bridge(tmp_path, text, "--duration", "30", "--autopilot", "px4", "--start", "hover",
                   "--namespace", "lab", "--zenoh-listen", "tcp/127.0.0.1:7478",
                   "--mavlink-remote-base", "14709", "--mavlink-bind-base", "14737")
    c = None
    try:
        c = Client(14709)
        assert c.heartbeat.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
        assert c.heartbeat.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED    # hover start
        key, enu = first_pose("lab", 7478)
        assert key == "lab/quad/pose" and enu[2] == pytest.approx(1.5, abs=0.05)
        n0 = c.counts.get("LOCAL_POSITION_NED", 0)
        time.sleep(2.0)
        assert (c.counts["LOCAL_POSITION_NED"] - n0) / 2.0 == pytest.approx(5.0, abs=1.0)   # the file's
        err = finish(p, 10.0, interrupt=True)
    finally:
        if c is not None:
            c.close()
        if p.poll() is None:
            p.kill()
    first = err.splitlines()[0]
    assert "px4" in first and "127.0.0.1:14737->127.0.0.1:14709" in first and "as lab/<body>/pose" in first


@pytest.mark.parametrize("entry, message", [
    ("params = { COM_OF_LOSS_T = 0.5 }", r"bridge\.params\.COM_OF_LOSS_T: expected a parameter of the "
                                        r"ardupilot personality"),
    ("params = { GUID_TIMEOUT = 9 }", r"bridge\.params\.GUID_TIMEOUT: expected a finite number in \[0\.1, 5\]"),
    ("telemetry_rates = { VFR_HUD = 4 }", r"bridge\.telemetry_rates\.VFR_HUD: expected one of the emulated"),
    ("telemetry_rates = { ATTITUDE = 1000 }", r"bridge\.telemetry_rates\.ATTITUDE: expected a rate in \[0, 250\] Hz"),
    ("mavlink_remote = \"localhost\"", r"bridge\.mavlink_remote: expected a string, a UDP address"),
    ("persona = \"px4\"", r"unknown key bridge\.persona; did you mean 'personality'\?"),
])
def test_that_a_bad_bridge_entry_is_refused_naming_the_file_and_the_key(tmp_path, entry, message):
    import re

    conf = tmp_path / "bad.toml"
    conf.write_text(f"[bridge]\npersonality = \"ardupilot\"\n{entry}\n")
    r = subprocess.run([sys.executable, "-m", "sim_bridge.cli", "run", "--config", str(conf)],
                       cwd=REPO, capture_output=True, text=True, timeout=30)
    assert r.returncode == 2
    assert re.search(re.escape(str(conf)) + ": " + message, r.stderr), r.stderr


PLANT_FILE = """
[bridge]
zenoh_listen = "tcp/127.0.0.1:7490"
mavlink_bind = "127.0.0.1:14791"
mavlink_remote = "127.0.0.1:14790"

[plant.vehicle]
mass = 0.252                         # true vehicle 20 % heavier than the model's 0.21 kg

[plant.cable]
length = 0.55
"""


@pytest.mark.timeout(60)
def test_that_the_plant_tables_of_a_config_file_are_the_bridges_true_vehicle(tmp_path):
    p = run_bridge(tmp_path, PLANT_FILE, "--duration", "3")     # hover start: holds itself
    finish(p, 30.0)
    meta, cols = read_truth(tmp_path / "truth0.csv")
    assert (meta["m_Q"], meta["m_L"], meta["cable_length"]) == (0.252, 0.05, 0.55)
    p_Q = np.column_stack([cols["p_Q_n"], cols["p_Q_e"], cols["p_Q_d"]])
    p_L = np.column_stack([cols["p_L_n"], cols["p_L_e"], cols["p_L_d"]])
    assert np.linalg.norm(p_L - p_Q, axis=1) == pytest.approx(0.55, abs=1e-3)      # the plant's cable
    late = cols["t"] > 1.0
    thrust = float(np.mean(cols["thrust_n"][late]))
    assert thrust == pytest.approx((0.252 + 0.05) * 9.81, abs=0.05)              # holds the true weight
    print(f"\n[bridge] [plant.vehicle] mass 0.252, [plant.cable] length 0.55: truth meta {meta['m_Q']}, "
          f"{meta['cable_length']}; hover thrust {thrust:.3f} N")
