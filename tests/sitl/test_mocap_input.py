"""companion.mocap.input.MocapInput over real zenoh on loopback.

1. The bridge's MocapPublisher in a thread at 100 Hz plus a second zenoh session injecting
   garbage, NaN, bad quaternions, jumps, old and future stamps and an unknown body on the
   same keys: every bad sample counted by its reason, every good frame delivered, at the
   publisher's rate, equal to the published truth; latency and per-sample cost measured.
2. A real `sim-bridge run` process (ideal profile, hovering): frames at 100 Hz, equal to the
   bridge's ground-truth log, the load a cable length below the vehicle.

Ports: zenoh 7460-7463, MAVLink 14750/14760.
"""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from companion.mocap.input import MocapInput, MocapInputConfig
from sim_bridge.mocap_pub import MocapPublisher
from sim_bridge.truthlog import read_truth
from sim_bridge.zenoh_session import open_session
from slungload_core.cdr import encode_pose_stamped, pose_stamped_layout

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]
REPO = Path(__file__).resolve().parents[2]
CABLE = 1.0                                             # [m] the in-thread test's geometry


def wait_for(pred, timeout: float, what: str, every=None, period: float = 0.01) -> None:
    t_end = time.monotonic() + timeout
    while not pred():
        assert time.monotonic() < t_end, f"timed out after {timeout} s waiting for {what}"
        if every is not None:
            every()
        time.sleep(period)


def pct(xs, q: float) -> float:
    return float(np.percentile(np.asarray(xs), q))


class Recorder:
    """on_frame: keeps (frame, t_arrival, latency [s] arrival -> callback)."""

    def __init__(self) -> None:
        self.rows: list = []

    def __call__(self, frame, t_arrival) -> None:
        self.rows.append((frame, t_arrival, time.monotonic() - t_arrival))


def raw_pose(stamp: float, p, q) -> bytes:
    """PoseStamped bytes without the encoder's finiteness check (for NaN payloads)."""
    st, fid = pose_stamped_layout("world")
    sec = math.floor(stamp)
    return st.pack(b"\x00\x01\x00\x00", sec, round((stamp - sec) * 1e9), len(fid), fid, *p, *q)


def truth_at(k: int):
    """The published NED truth of frame k: a slow circle, yawing, the load CABLE below."""
    a = 0.02 * k
    p_quad = (1.0 + 0.5 * math.cos(a), 2.0 + 0.5 * math.sin(a), -3.0)
    h = 0.5 * a
    quat = (math.cos(h / 2), 0.0, 0.0, math.sin(h / 2))
    p_load = (p_quad[0], p_quad[1], p_quad[2] + CABLE)
    return p_quad, quat, p_load


INJECT = ("garbage", "nan", "bad_quat", "jump", "old", "future", "ghost")
EXPECT = {"malformed": 10, "non_finite": 10, "bad_quaternion": 10, "jump": 10,
          "non_monotonic_stamp": 10, "future_stamp": 10, "unknown_body": 10, "stale": 0,
          "bad_stamp": 0, "implausible_position": 0, "rival_track": 0}


def test_that_bad_samples_are_counted_by_reason_while_good_frames_flow_at_100_hz():
    bridge = open_session(listen=("tcp/127.0.0.1:7462",))
    attacker = open_session(listen=("tcp/127.0.0.1:7463",))
    rec = Recorder()
    mi = pub = None
    try:
        pub = MocapPublisher(bridge)
        cfg = MocapInputConfig(connect=("tcp/127.0.0.1:7462", "tcp/127.0.0.1:7463"))
        mi = MocapInput(cfg, clock=time.monotonic, on_frame=rec)
        epoch = time.monotonic() - 5000.0               # the mocap host's clock: +5000 s
        stamp_of = lambda: time.monotonic() - epoch     # noqa: E731
        p0 = truth_at(0)
        wait_for(lambda: mi.stats()["frames"] >= 5, 5.0, "warm-up frames",
                 every=lambda: pub.publish(stamp_of(), *p0))
        probe = encode_pose_stamped(1.0, "world", (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
        wait_for(lambda: mi.stats()["rejected"]["unknown_body"] > 0, 5.0, "the attacker's link",
                 every=lambda: attacker.put("mocap/probe/pose", probe), period=0.02)
        time.sleep(0.1)
        s0 = mi.stats()
        n0 = len(rec.rows)

        n_frames = 300
        published: list = []

        def inject(kind: str, last_stamp: float, k: int) -> None:
            key = "mocap/quad/pose"
            pq, qq, _ = truth_at(k)
            wire_p = (pq[1], pq[0], -pq[2])             # NED -> ENU, by hand
            s = last_stamp + 0.004                     # between two good frames
            if kind == "garbage":
                payload = bytes(range(37))
            elif kind == "nan":
                payload = raw_pose(s, (math.nan, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
            elif kind == "bad_quat":
                payload = encode_pose_stamped(s, "world", wire_p, (0.0, 0.0, 0.5, 0.5))
            elif kind == "jump":
                payload = encode_pose_stamped(s, "world", (wire_p[0] + 3.0, wire_p[1], wire_p[2]),
                                              (0.0, 0.0, 0.0, 1.0))
            elif kind == "old":
                payload = encode_pose_stamped(last_stamp - 0.2, "world", wire_p,
                                              (0.0, 0.0, 0.0, 1.0))
                key = "mocap/load/pose"
            elif kind == "future":
                payload = encode_pose_stamped(last_stamp + 1.0, "world", wire_p,
                                              (0.0, 0.0, 0.0, 1.0))
            else:
                payload = probe
                key = "mocap/ghost/pose"
            attacker.put(key, payload)

        def run() -> None:                              # 100 Hz, absolute deadlines
            t0 = time.perf_counter()
            n_inj = 0
            for k in range(n_frames):
                time.sleep(max(0.0, t0 + k * 0.01 - time.perf_counter()))
                s = stamp_of()
                pq, qq, pl = truth_at(k)
                pub.publish(s, pq, qq, pl)
                published.append((s, pq, qq, pl))
                if k % 4 == 2 and n_inj < 70:
                    time.sleep(0.002)
                    inject(INJECT[n_inj % 7], s, k)
                    n_inj += 1

        th = threading.Thread(target=run, daemon=True)
        th.start()
        th.join(timeout=20.0)
        assert not th.is_alive()
        wait_for(lambda: len(rec.rows) - n0 >= n_frames, 3.0, "all frames")
        time.sleep(0.1)
        s1 = mi.stats()
    finally:
        if mi is not None:
            mi.close()
        if pub is not None:
            pub.close()
        attacker.close()
        bridge.close()

    d = lambda key: s1[key] - s0[key]                   # noqa: E731
    rejected = {r: s1["rejected"][r] - s0["rejected"][r] for r in s1["rejected"]}
    assert rejected == EXPECT
    assert d("frames") == n_frames and d("incomplete") == 0 and d("late") == 0
    assert {b: s1["accepted"][b] - s0["accepted"][b] for b in ("quad", "load")} == \
        {"quad": n_frames, "load": n_frames}
    assert d("relocations") == d("stamp_resets") == d("clock_steps") == 0
    assert s1["callback_errors"] == s1["consumer_errors"] == 0

    rows = rec.rows[n0:]
    t_arr = np.array([r[1] for r in rows])
    rate = (len(rows) - 1) / (t_arr[-1] - t_arr[0])
    assert rate == pytest.approx(100.0, rel=0.01)
    for (frame, _, _), (_stamp, pq, qq, pl) in zip(rows, published):
        np.testing.assert_allclose(frame.p_quad_ned, pq, rtol=0, atol=1e-12)
        np.testing.assert_allclose(frame.quat_ned_frd, qq, rtol=0, atol=1e-12)
        np.testing.assert_allclose(frame.p_load_ned, pl, rtol=0, atol=1e-12)
        np.testing.assert_allclose(frame.p_load_ned - frame.p_quad_ned, [0, 0, CABLE], atol=1e-12)
    # capture times on the companion clock: the stamps' spacing, never after arrival
    t_cap = np.array([r[0].t_capture for r in rows])
    stamps = np.array([p[0] for p in published])
    assert np.max(np.abs(np.diff(t_cap) - np.diff(stamps))) < 1e-3
    assert np.all(t_cap <= t_arr + 1e-9) and np.all(t_arr - t_cap < cfg.max_age_s)

    lat = [r[2] for r in rows]
    proc = s1["proc_s"]
    print(f"\nmocap input, {len(rows)} frames at {rate:.2f} Hz with {sum(EXPECT.values())} bad "
          f"samples: arrival->on_frame p50 {pct(lat, 50) * 1e6:.0f} us, p99 "
          f"{pct(lat, 99) * 1e6:.0f} us, max {max(lat) * 1e6:.0f} us; per-sample cost p50 "
          f"{proc['p50'] * 1e6:.1f} us, p99 {proc['p99'] * 1e6:.1f} us, max "
          f"{proc['max'] * 1e6:.0f} us (n {proc['n']}); capture->arrival p50 "
          f"{pct(t_arr - t_cap, 50) * 1e6:.0f} us, max {np.max(t_arr - t_cap) * 1e6:.0f} us")
    assert pct(lat, 99) < 0.005
    assert proc["p99"] < 0.002


def start_bridge(tmp_path: Path, *args: str, zenoh_port: int) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "sim_bridge.cli", "run", "--truth-dir", str(tmp_path),
           "--mavlink-bind-base", "14750", "--mavlink-remote-base", "14760",
           "--zenoh-listen", f"tcp/127.0.0.1:{zenoh_port}", *args]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True)


def stop(p: subprocess.Popen) -> tuple[int, str]:
    if p.poll() is None:
        os.killpg(p.pid, signal.SIGINT)
    try:
        _, err = p.communicate(timeout=5.0)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        _, err = p.communicate()
    return p.returncode, err


def test_that_frames_from_a_sim_bridge_process_match_its_ground_truth(tmp_path):
    rec = Recorder()
    p = start_bridge(tmp_path, "--profile", "ideal", "--start", "hover", "--duration", "30",
                     zenoh_port=7460)
    mi = None
    try:
        mi = MocapInput(MocapInputConfig(connect=("tcp/127.0.0.1:7460",)), clock=time.monotonic,
                        on_frame=rec)
        wait_for(lambda: len(rec.rows) >= 20 or p.poll() is not None, 20.0, "the bridge's frames")
        assert p.poll() is None, p.communicate()[1]
        n0 = len(rec.rows)
        s0 = mi.stats()
        time.sleep(3.0)
        rows = rec.rows[n0:]
        s = mi.stats()
        offset = s["offset_s"]
    finally:
        if mi is not None:
            mi.close()
        rc, err = stop(p)
    assert rc == 0, err
    # Steady state (after the first 20 frames): nothing rejected, incomplete or late. Before
    # it, while the clock sync converges, the first frames of a zero-latency stream are at
    # times held as `future_stamp` (16-18 samples in 1 of 3-4 runs, the code before issue #13
    # too; noted on issue #13): bounded here to 0.2 s of both bodies at 100 Hz.
    rej = {k: v - s0["rejected"][k] for k, v in s["rejected"].items()}
    assert sum(rej.values()) == 0 and s["incomplete"] == s0["incomplete"] and s["late"] == s0["late"], rej
    assert sum(s0["rejected"].values()) - s0["rejected"]["future_stamp"] == 0, s0["rejected"]
    assert s0["rejected"]["future_stamp"] <= 40, s0["rejected"]
    t_arr = np.array([r[1] for r in rows])
    rate = (len(rows) - 1) / (t_arr[-1] - t_arr[0])
    assert rate == pytest.approx(100.0, rel=0.01)

    meta, cols = read_truth(tmp_path / "truth0.csv")
    ell = meta["cable_length"]
    stamps = np.array([r[0].t_capture for r in rows]) - offset       # back on the bridge's clock
    assert cols["t"][0] - 1e-3 <= stamps[0] and stamps[-1] <= cols["t"][-1] + 1e-3
    for name, idx in (("p_Q", "p_quad_ned"), ("p_L", "p_load_ned")):
        got = np.array([getattr(r[0], idx) for r in rows])
        want = np.stack([np.interp(stamps, cols["t"], cols[f"{name}_{ax}"]) for ax in "ned"], 1)
        err = np.max(np.linalg.norm(got - want, axis=1))
        assert err < 1e-3, f"{name}: max error {err:.2e} m against the truth log"
    rel = np.array([r[0].p_load_ned - r[0].p_quad_ned for r in rows])
    np.testing.assert_allclose(np.linalg.norm(rel, axis=1), ell, atol=0.01)
    assert np.all(rel[:, 2] > 0.95 * ell)                              # hanging below
    lat = [r[2] for r in rows]
    print(f"\nsim-bridge process: {len(rows)} frames at {rate:.2f} Hz, arrival->on_frame p50 "
          f"{pct(lat, 50) * 1e6:.0f} us p99 {pct(lat, 99) * 1e6:.0f} us; per-sample cost p50 "
          f"{s['proc_s']['p50'] * 1e6:.1f} us p99 {s['proc_s']['p99'] * 1e6:.1f} us")
    assert pct(lat, 99) < 0.005
