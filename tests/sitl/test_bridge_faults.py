"""Faults in real `sim-bridge run` processes, judged by what the vehicle does (telemetry over
pymavlink, mocap over an independent zenoh subscriber, the bridge's ground-truth log).

  * gust (command line): the vehicle holding position (PX4 Hold) is pushed along the force
    and flies back once it stops (LOCAL_POSITION_NED);
  * mocap blackout sent at run time on ``<ns>/sim/fault``: the subscriber's stamps show a gap
    of the blackout's length;
  * link loss while a client streams OFFBOARD setpoints: PX4 leaves OFFBOARD after
    COM_OF_LOSS_T and lands (COM_OBL_RC_ACT = 4, set in the [bridge] table of a --config);
  * link loss in ArduPilot GUIDED_NOGPS (the paper-lab radio on the setpoints): the held climb
    setpoint flies on for GUID_TIMEOUT, then the vehicle levels and holds its height;
  * thrust loss under constant (hover) setpoints: the vehicle sinks at F g.

Ports: MAVLink 14702-14706 (vehicle -> client) and 14730-14734 (vehicle), zenoh 7472-7476.
Times are sim seconds (the bridge's clock: telemetry time_boot_ms, mocap stamps, truth log).
"""

from __future__ import annotations

import ast
import json
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from sim_bridge.truthlog import read_events, read_truth

pytestmark = [pytest.mark.sitl]
REPO = Path(__file__).resolve().parents[2]
G = 9.81


# ----------------------------------------------------------------------------- helpers
def start_bridge(tmp_path: Path, *args: str, remote: int, zenoh: int) -> subprocess.Popen:
    """`sim-bridge run` in its own process group, vehicle 0 on 127.0.0.1:(remote + 28) ->
    127.0.0.1:remote, zenoh on tcp/127.0.0.1:zenoh, truth log in tmp_path."""
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", "--truth-dir", str(tmp_path),
           "--mavlink-remote-base", str(remote), "--mavlink-bind-base", str(remote + 28),
           "--zenoh-listen", f"tcp/127.0.0.1:{zenoh}", *args]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def finish(p: subprocess.Popen, timeout: float, *, interrupt: bool = False) -> str:
    """Wait for the bridge to end (its --duration, or SIGINT now); its stderr. Kills the
    group if it does not end in time."""
    try:
        if interrupt and p.poll() is None:
            os.killpg(p.pid, signal.SIGINT)
        _, err = p.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        _, err = p.communicate()
        raise AssertionError(f"the bridge did not stop in {timeout} s: {err}") from None
    finally:
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    assert p.returncode == 0, err
    return err


def summary_counters(err: str) -> dict:
    """The MAVLink counters of vehicle 0 from the bridge's summary line."""
    line = next(ln for ln in err.splitlines() if ln.strip().startswith("vehicle 0:"))
    return ast.literal_eval(line.split("mavlink ", 1)[1].split("}", 1)[0] + "}")


class Client:
    """A pymavlink ground station on udpin:127.0.0.1:port: a reader thread keeping every
    LOCAL_POSITION_NED (time_boot_ms [s], x, y, z), the last HEARTBEAT, COMMAND_ACKs,
    PARAM_VALUEs and a count per message type, and a SET_ATTITUDE_TARGET streamer
    (wall-clock rate)."""

    def __init__(self, port: int, timeout_s: float = 20.0) -> None:
        self.m = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                            source_component=190)
        self.lock = threading.Lock()
        self.pos: list[tuple[float, float, float, float]] = []
        self.acks: list = []
        self.params: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.heartbeat = None
        self._sp: tuple | None = None
        self._hz = 0.0
        self._stop = threading.Event()
        hb = self.m.wait_heartbeat(timeout=timeout_s)
        if hb is None:
            self.m.close()
            raise TimeoutError(f"no HEARTBEAT on 127.0.0.1:{port} in {timeout_s} s")
        self.target = hb.get_srcSystem()
        self.heartbeat = hb
        self._threads = [threading.Thread(target=f, daemon=True) for f in (self._read, self._stream)]
        for th in self._threads:
            th.start()

    def _read(self) -> None:
        while not self._stop.is_set():
            try:
                msg = self.m.recv_match(blocking=True, timeout=0.1)
            except Exception:  # noqa: BLE001 - the socket closed at shutdown
                return
            if msg is None:
                continue
            typ = msg.get_type()
            self.counts[typ] = self.counts.get(typ, 0) + 1
            if typ == "LOCAL_POSITION_NED":
                self.pos.append((msg.time_boot_ms * 1e-3, msg.x, msg.y, msg.z))
            elif typ == "HEARTBEAT" and msg.get_srcComponent() == 1:
                self.heartbeat = msg
            elif typ == "COMMAND_ACK":
                self.acks.append(msg)
            elif typ == "PARAM_VALUE":
                self.params[msg.param_id] = msg.param_value

    def _stream(self) -> None:
        nxt = time.monotonic()
        while not self._stop.is_set():
            sp, hz = self._sp, self._hz
            if sp is None or hz <= 0.0:
                time.sleep(0.005)
                nxt = time.monotonic()
                continue
            with self.lock:
                self.m.mav.set_attitude_target_send(0, self.target, 1, 128, [1.0, 0.0, 0.0, 0.0],
                                                    *sp)
            nxt += 1.0 / hz
            time.sleep(max(0.0, nxt - time.monotonic()))

    def stream(self, hz: float, thrust: float, rates=(0.0, 0.0, 0.0)) -> None:
        """Stream body rates [rad/s, FRD] + thrust at hz (0 stops)."""
        self._sp = (rates[0], rates[1], rates[2], thrust)
        self._hz = hz

    def command(self, command: int, *params: float, timeout_s: float = 5.0):
        """COMMAND_LONG; the result of its COMMAND_ACK (None on timeout)."""
        p = list(params) + [0.0] * (7 - len(params))
        n0 = len(self.acks)
        with self.lock:
            self.m.mav.command_long_send(self.target, 1, command, 0, *p)
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            for ack in self.acks[n0:]:
                if ack.command == command:
                    return ack.result
            time.sleep(0.01)
        return None

    def param(self, name: str, timeout_s: float = 5.0) -> float:
        with self.lock:
            self.m.mav.param_request_read_send(self.target, 1, name.encode(), -1)
        end = time.monotonic() + timeout_s
        while name not in self.params:
            assert time.monotonic() < end, f"no PARAM_VALUE for {name}"
            time.sleep(0.01)
        return self.params[name]

    def wait(self, pred, timeout_s: float, what: str) -> None:
        end = time.monotonic() + timeout_s
        while not pred():
            assert time.monotonic() < end, f"timed out after {timeout_s} s waiting for {what}"
            time.sleep(0.01)

    def close(self) -> None:
        self._stop.set()
        for th in self._threads:
            th.join(timeout=2.0)
        self.m.close()


def write_config(tmp_path: Path, text: str) -> str:
    path = tmp_path / "bridge.toml"
    path.write_text(text)
    return str(path)


def px4_offboard_hover(c: Client, hz: float = 50.0) -> float:
    """Stream hover thrust (MPC_THR_HOVER) with zero rates, switch PX4 to OFFBOARD; returns
    the hover throttle."""
    u = c.param("MPC_THR_HOVER")
    c.stream(hz, u)
    time.sleep(0.8)                                     # > 1 s of sim time at --speed 2
    assert c.command(176, 1.0, 6.0) == mavutil.mavlink.MAV_RESULT_ACCEPTED
    c.wait(lambda: (c.heartbeat.custom_mode >> 16) & 0xFF == 6, 5.0, "OFFBOARD in the heartbeat")
    return u


def column_at(cols: dict, name: str, t: float) -> float:
    return float(np.interp(t, cols["t"], cols[name]))


# ----------------------------------------------------------------------------- tests
@pytest.mark.timeout(60)
def test_that_a_gust_pushes_the_holding_vehicle_along_the_force_and_it_flies_back(tmp_path):
    p = start_bridge(tmp_path, "--profile", "ideal", "--speed", "2", "--duration", "13",
                     "--fault", "gust=0.25,0,0@4:2", remote=14702, zenoh=7472)
    try:
        c = Client(14702)
        try:
            c.wait(lambda: c.pos and c.pos[-1][0] > 12.5, 20.0, "13 s of LOCAL_POSITION_NED")
        finally:
            c.close()
    finally:
        finish(p, 20.0, interrupt=True)
    t, x, y, _ = np.array(c.pos).T
    before = (t > 3.0) & (t < 4.0)
    x0, y0 = x[before].mean(), y[before].mean()
    during = (t >= 4.0) & (t <= 7.0)
    push = x[during].max() - x0
    assert push > 0.3                                          # pushed north (0.56 m in-process)
    assert np.abs(y[during] - y0).max() < 0.1 * push           # along the force only
    assert t[during][np.argmax(x[during])] > 5.0               # while the gust blew (4-6 s)
    after = t > 11.0
    assert np.abs(x[after] - x0).max() < 0.08                  # flown back by Hold
    _, cols = read_truth(tmp_path / "truth0.csv")
    on = (cols["t"] > 4.02) & (cols["t"] < 5.98)
    assert np.all(cols["f_ext_n"][on] == 0.25) and np.all(cols["f_ext_n"][~on & (cols["t"] < 3.98)] == 0.0)
    assert set(cols["mode"]) == {"AUTO.LOITER"}
    print(f"\ngust 0.25 N north for 2 s: pushed {push:.3f} m north, east {np.abs(y[during] - y0).max():.3f} m, "
          f"back to {np.abs(x[after] - x0).max():.3f} m after 5 s")


@pytest.mark.timeout(60)
def test_that_a_mocap_blackout_sent_on_the_fault_key_is_a_gap_of_its_length(tmp_path):
    import zenoh
    from rosbags.typesys import Stores, get_typestore

    p = start_bridge(tmp_path, "--profile", "ideal", "--duration", "30", remote=14703, zenoh=7473)
    stamps: list[float] = []
    ts = get_typestore(Stores.ROS2_HUMBLE)
    session = None
    try:
        cfg = zenoh.Config()                                 # written by hand, not the bridge's
        cfg.insert_json5("mode", '"peer"')
        cfg.insert_json5("listen/endpoints", "[]")
        cfg.insert_json5("connect/endpoints", '["tcp/127.0.0.1:7473"]')
        cfg.insert_json5("scouting/multicast/enabled", "false")
        deadline = time.monotonic() + 20.0
        while session is None:
            try:
                session = zenoh.open(cfg)
            except Exception:  # noqa: BLE001 - the bridge is not listening yet
                assert time.monotonic() < deadline, "cannot reach the bridge's zenoh session"
                time.sleep(0.2)

        def on_pose(s):
            m = ts.deserialize_cdr(s.payload.to_bytes(), "geometry_msgs/msg/PoseStamped")
            stamps.append(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9)

        sub = session.declare_subscriber("mocap/quad/pose", on_pose)
        pub = session.declare_publisher("mocap/sim/fault")
        while len(stamps) < 50:
            assert time.monotonic() < deadline, "no mocap frames"
            time.sleep(0.05)
        # 1) a blackout at an absolute sim time, sent a few times (the first puts may precede
        #    the route; copies of one window overlap exactly)
        t1 = stamps[-1] + 1.0
        for _ in range(5):
            pub.put(json.dumps({"kind": "mocap_blackout", "start": t1, "duration": 0.5}).encode())
            time.sleep(0.05)
        while stamps[-1] < t1 + 1.0:
            assert time.monotonic() < deadline, "mocap stopped"
            time.sleep(0.05)
        # 2) "now" (start null), sent once: the route is known to work
        n2 = len(stamps)
        pub.put(json.dumps({"kind": "mocap_blackout", "duration": 0.3}).encode())
        while len(stamps) < n2 + 100:
            assert time.monotonic() < deadline, "mocap stopped after the second blackout"
            time.sleep(0.05)
        sub.undeclare()
    finally:
        if session is not None:
            session.close()
        err = finish(p, 10.0, interrupt=True)
    st = np.array(stamps)
    gaps = np.diff(st)
    big = np.flatnonzero(gaps > 0.05)
    assert big.size == 2, gaps[big]
    g1, g2 = gaps[big]
    assert st[big[0]] < t1 <= st[big[0] + 1]
    assert g1 == pytest.approx(0.5 + 0.01, abs=0.0015)         # 50 frames withheld
    assert g2 == pytest.approx(0.3 + 0.01, abs=0.0015)
    assert np.all(np.abs(np.delete(gaps, big) - 0.01) < 0.0015)  # nothing else missing
    assert "mocap" in err
    print(f"\nzenoh fault key: blackout gaps {g1:.4f} s (0.5 s set) and {g2:.4f} s (0.3 s set)")


@pytest.mark.timeout(60)
def test_that_px4_leaves_offboard_after_com_of_loss_t_of_link_loss_and_lands(tmp_path):
    conf = write_config(tmp_path, "[bridge]\nparams = { COM_OF_LOSS_T = 0.5, COM_OBL_RC_ACT = 4, "
                                  "COM_DISARM_LAND = 1.0 }\n[trajectory]\naltitude = 3.0\n")
    t_loss = 8.0
    p = start_bridge(tmp_path, "--profile", "ideal", "--config", conf, "--speed", "2", "--duration", "17",
                     "--fault", f"link_loss@{t_loss}", remote=14704, zenoh=7474)
    c = None
    try:
        c = Client(14704)
        px4_offboard_hover(c)
        assert c.pos[-1][0] < t_loss - 1.0, "OFFBOARD too late for the planned link loss"
        err = finish(p, 20.0)                                    # runs to --duration
    finally:
        if c is not None:
            c.close()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    _, cols = read_truth(tmp_path / "truth0.csv")
    modes = [(t, d) for t, k, d in read_events(tmp_path / "truth0.csv") if k == "mode"]
    t_off = next(t for t, d in modes if d.startswith("OFFBOARD"))
    after = [(t, d.split()[0]) for t, d in modes if t > t_off]
    t_fs = after[0][0]
    assert t_off < t_loss and [m for _, m in after][:1] == ["AUTO.LAND"]
    assert "OFFBOARD" not in [m for _, m in after]             # no flapping back
    assert 0.5 - 0.1 < t_fs - t_loss < 0.5 + 0.05               # COM_OF_LOSS_T after the last setpoint
    z1, z2 = column_at(cols, "p_Q_d", t_fs + 1.0), column_at(cols, "p_Q_d", t_fs + 2.0)
    assert column_at(cols, "p_L_d", t_fs + 2.0) < -0.2        # the load still in the air
    assert z2 - z1 == pytest.approx(0.7, abs=0.15)             # descending at MPC_LAND_SPEED 0.7
    t = cols["t"]
    t_touch = t[np.argmax(cols["p_Q_d"] > -0.0501)]            # on its legs (gear 5 cm)
    t_disarm = t[np.argmax((t > t_fs) & (cols["armed"] == 0))]
    assert t_fs < t_touch < t_disarm and np.all(cols["p_Q_d"][t >= t_touch] > -0.051)
    assert 1.5 < t_disarm - t_touch < 3.0          # land detector 1 s + COM_DISARM_LAND 1 s
    n = summary_counters(err)
    assert n["rx_dropped_link_fault"] > 50 and n.get("tx_dropped_link_fault", 0) > 100
    print(f"\nPX4 link loss at {t_loss} s: left OFFBOARD for AUTO.LAND {t_fs - t_loss:.3f} s later "
          f"(COM_OF_LOSS_T 0.5), descent {z2 - z1:.2f} m/s, touchdown {t_touch:.2f} s, disarmed {t_disarm:.2f} s")


@pytest.mark.timeout(60)
def test_that_ardupilot_holds_height_after_guid_timeout_of_link_loss(tmp_path):
    conf = write_config(tmp_path, "[bridge]\npersonality = \"ardupilot\"\nparams = { GUID_TIMEOUT = 1.0 }\n"
                                  "[impairments]\n"          # paper-lab's radio on the setpoints
                                  "link_latency = 0.010\nlink_latency_jitter = 0.003\nlink_loss = 0.005\n")
    t_loss = 9.0
    p = start_bridge(tmp_path, "--profile", "ideal", "--config", conf, "--speed", "2", "--duration", "13",
                     "--fault", f"link_loss@{t_loss}", remote=14705, zenoh=7475)
    c = None
    try:
        c = Client(14705)
        assert c.heartbeat.autopilot == mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        assert c.command(176, 1.0, 20.0) == mavutil.mavlink.MAV_RESULT_ACCEPTED   # GUIDED_NOGPS
        c.stream(45.0, 0.7)                          # climb-rate thrust: 0.7 = +1.0 m/s
        assert c.pos[-1][0] < t_loss - 2.0, "GUIDED_NOGPS too late for the planned link loss"
        err = finish(p, 20.0)
    finally:
        if c is not None:
            c.close()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    _, cols = read_truth(tmp_path / "truth0.csv")
    t, vz = cols["t"], cols["v_Q_d"]
    climbing = (t > t_loss - 1.0) & (t < t_loss + 0.9)           # the held setpoint flies on
    assert -vz[climbing].mean() == pytest.approx(1.0, abs=0.1) and np.ptp(vz[climbing]) < 0.1
    held = (t > t_loss + 1.0 + 1.0) & (t < 12.9)
    assert np.abs(vz[held]).max() < 0.1                          # levelled, climb rate 0
    z = cols["p_Q_d"][held]
    assert z.max() - z.min() < 0.1
    tilt = np.degrees(2 * np.arcsin(np.hypot(cols["q_x"][held], cols["q_y"][held])))
    assert tilt.max() < 3.0
    assert set(cols["mode"][t > t_loss - 1.0]) == {"GUIDED_NOGPS"} and np.all(cols["armed"] == 1)
    n = summary_counters(err)
    delay_ms = float(err.split("radio mean delay ")[1].split(" ms")[0])
    heard = n["sp_heard"]
    assert n["link_emul_delayed"] + n["link_emul_dropped"] == heard > 100
    assert n["link_emul_dropped"] <= max(5, 0.03 * heard)        # paper-lab: 0.5 % loss
    assert delay_ms == pytest.approx(10.0, abs=0.5)              # paper-lab: 10 ms ± 3 ms
    print(f"\nArduPilot link loss at {t_loss} s: climbed on at {-vz[climbing].mean():.2f} m/s for GUID_TIMEOUT, "
          f"then |vz| <= {np.abs(vz[held]).max():.3f} m/s, height within {z.max() - z.min():.3f} m; radio "
          f"{n['link_emul_delayed']} delayed (mean {delay_ms:.2f} ms), {n['link_emul_dropped']} lost of {heard}")


@pytest.mark.timeout(60)
def test_that_thrust_loss_makes_the_vehicle_sink_under_constant_setpoints(tmp_path):
    t_f, frac = 8.0, 0.3
    conf = write_config(tmp_path, "[trajectory]\naltitude = 4.0\n")   # hover high: room to sink
    p = start_bridge(tmp_path, "--profile", "ideal", "--config", conf, "--speed", "2",
                     "--duration", str(t_f + 0.8), "--fault", f"thrust_loss={frac}@{t_f}:0.6",
                     remote=14706, zenoh=7476)
    c = None
    try:
        c = Client(14706)
        px4_offboard_hover(c)
        assert c.pos[-1][0] < t_f - 1.5, "OFFBOARD too late for the planned thrust loss"
        finish(p, 20.0)
    finally:
        if c is not None:
            c.close()
        if p.poll() is None:
            os.killpg(p.pid, signal.SIGKILL)
    _, cols = read_truth(tmp_path / "truth0.csv")
    t, z = cols["t"], cols["p_Q_d"]
    assert set(cols["mode"][(t > t_f - 1.0) & (t < t_f + 0.6)]) == {"OFFBOARD"}
    assert np.all(cols["taut"][(t > t_f - 1.0) & (t < t_f + 0.6)] == 1)   # the load in the air

    def accel(lo, hi):
        k = (t >= lo) & (t <= hi)
        return 2.0 * np.polyfit(t[k] - lo, z[k], 2)[0]          # d²z/dt² [m/s², NED: + down]

    a_before, a_during = accel(t_f - 1.0, t_f - 0.02), accel(t_f + 0.05, t_f + 0.55)
    assert abs(a_before) < 0.3
    assert a_during == pytest.approx(frac * G, rel=0.1)         # lost 30 % of m_T g
    assert column_at(cols, "p_Q_d", t_f + 0.6) - column_at(cols, "p_Q_d", t_f) > 0.4
    thrust = cols["thrust_n"]
    on = (t > t_f + 0.02) & (t < t_f + 0.58)
    assert np.all(thrust[on] < (1.0 - frac + 0.02) * thrust[(t > t_f - 0.5) & (t < t_f)].mean())
    print(f"\nthrust loss {frac}: vertical acceleration {a_before:+.3f} -> {a_during:.3f} m/s² "
          f"(expected {frac * G:.3f}), sank {column_at(cols, 'p_Q_d', t_f + 0.6) - column_at(cols, 'p_Q_d', t_f):.2f} m in 0.6 s")
