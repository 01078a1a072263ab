"""SITL acceptance of the mocap path (issue #3): "a zenoh subscriber decoding the CDR with
rosbags sees both bodies at 100 Hz ± 1 %, ENU, the load about ℓ below the vehicle".

A publisher PROCESS (this file run as a script) runs the bridge's mocap pipeline in real time:
a 1 kHz loop, one MocapSampler (100 Hz, no impairments) and one MocapPublisher per vehicle
(two: index 0 and 1) on a zenoh session listening on tcp/127.0.0.1:7451, publishing a known
motion (`truth`: a slow circle with a yaw ramp, the load hanging ℓ below) for 5 s. In this
process, an independent subscriber (hand-built zenoh config, rosbags decoding) and the
companion's ZenohMocapSource check keys, rates from stamps and from arrival times, jitter,
frames and geometry. Measured figures are printed (run with -s to see them).

By hand:  PYTHONPATH=. .venv/bin/python tests/sitl/test_mocap_pubsub.py --port 7451 --duration 5
(it prints READY, waits for a line on stdin, publishes, prints a JSON summary).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import selectors
import signal
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
PORT = 7451
DURATION = 5.0          # [s]
RATE = 100.0            # [Hz]
VEHICLES = 2


def cable_length() -> float:
    from sim_bridge.plant import PlantParams
    return PlantParams().cable_length


def truth(i: int, t: float, l: float):
    """True state of vehicle i at t [s]: (p_quad_ned, quat_ned_frd (w,x,y,z), p_load_ned)."""
    r, w = 0.3, 0.4
    cx, cy, d = 2.0 * i, -1.0 * i, -1.5 - 0.1 * i
    yaw = 0.3 + 0.5 * t + i
    p_q = (cx + r * math.cos(w * t), cy + r * math.sin(w * t), d)
    return p_q, (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)), (p_q[0], p_q[1], d + l)


# ----------------------------------------------------------------------------- publisher process
def run_publisher(port: int, duration: float, vehicles: int) -> int:
    from sim_bridge.impairments import MocapSampler
    from sim_bridge.mocap_pub import MocapPublisher
    from sim_bridge.zenoh_session import open_session

    l = cable_length()
    session = open_session(listen=(f"tcp/127.0.0.1:{port}",))
    pubs = []
    try:
        pubs = [MocapPublisher(session, index=i) for i in range(vehicles)]
        samplers = [MocapSampler(rate=RATE, pos_noise=0.0, att_noise_deg=0.0, latency=0.0,
                                 jitter=0.0, drop=0.0, rng=np.random.default_rng(i))
                    for i in range(vehicles)]
        print("READY", flush=True)
        sys.stdin.readline()                               # the subscribers are declared
        t_wait = time.monotonic() + 5.0
        while not all(p.subscribed for p in pubs):
            if time.monotonic() > t_wait:
                print(json.dumps({"error": "no subscriber matched"}), flush=True)
                return 2
            time.sleep(0.01)
        dt, n = 1e-3, int(round(duration * 1e3))
        cost, cpu, late = [], [], []
        thread_time = time.thread_time
        t0 = time.perf_counter()
        for k in range(n):
            target = t0 + k * dt
            now = time.perf_counter()
            if target > now:
                time.sleep(target - now)
            late.append(time.perf_counter() - target)
            t = k * dt
            for i in range(vehicles):
                s = samplers[i]
                if s.due(t):
                    s.capture(t, *truth(i, t, l))
                if s.pending(t):
                    for smp in s.deliver(t):
                        a, c = time.perf_counter(), thread_time()
                        pubs[i].publish_sample(smp)
                        cpu.append(thread_time() - c)
                        cost.append(time.perf_counter() - a)
        wall = time.perf_counter() - t0
        time.sleep(0.3)                                    # let the last samples leave
        cost_us, cpu_us, late_ms = np.array(cost) * 1e6, np.array(cpu) * 1e6, np.array(late) * 1e3
        print(json.dumps({
            "frames": [p.frames for p in pubs], "published": [p.published for p in pubs],
            "rejected": [p.rejected for p in pubs], "wall_s": wall, "t0_monotonic": t0,
            "publish_us_median": float(np.median(cost_us)),
            "publish_us_p99": float(np.percentile(cost_us, 99)),
            "publish_us_max": float(cost_us.max()),
            "publish_cpu_us_median": float(np.median(cpu_us)),
            "publish_cpu_us_p99": float(np.percentile(cpu_us, 99)),
            "loop_late_ms_p99": float(np.percentile(late_ms, 99)),
            "loop_late_ms_max": float(late_ms.max())}), flush=True)
        return 0
    finally:
        for p in pubs:
            p.close()
        session.close()


# ----------------------------------------------------------------------------- test side
@dataclass
class Flight:
    raw: list            # (key, payload bytes, arrival perf_counter [s]) in arrival order
    src: list            # ZenohMocapSource samples
    src_malformed: dict
    summary: dict
    l: float


def _readline(proc: subprocess.Popen, timeout: float) -> str:
    sel = selectors.DefaultSelector()
    sel.register(proc.stdout, selectors.EVENT_READ)
    try:
        if not sel.select(timeout):
            raise TimeoutError(f"publisher printed nothing in {timeout} s")
        return proc.stdout.readline().strip()
    finally:
        sel.close()


def _independent_config(port: int):
    """A subscriber config written by hand (not via the code under test)."""
    import zenoh
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", "[]")
    cfg.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


@pytest.fixture(scope="module")
def flight() -> Flight:
    import zenoh

    from companion.mocap.zenoh_source import ZenohMocapSource, open_mocap_session

    env = dict(os.environ,
               PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen(
        [sys.executable, __file__, "--port", str(PORT), "--duration", str(DURATION),
         "--vehicles", str(VEHICLES)], cwd=ROOT, env=env, text=True, start_new_session=True,
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    raw = src_session = sub = src = None
    got: list = []
    try:
        line = _readline(proc, 30.0)
        if line != "READY":
            proc.kill()
            pytest.fail(f"publisher said {line!r}; stderr: {proc.communicate(timeout=5)[1]}")
        raw = zenoh.open(_independent_config(PORT))
        sub = raw.declare_subscriber(
            "mocap/*/pose", lambda s: got.append((str(s.key_expr), s.payload.to_bytes(),
                                                  time.perf_counter())))
        src_session = open_mocap_session(connect=(f"tcp/127.0.0.1:{PORT}",))
        src = ZenohMocapSource(src_session, maxsize=100_000)
        t_end = time.monotonic() + 10.0
        while not (list(raw.info.peers_zid()) and list(src_session.info.peers_zid())):
            assert time.monotonic() < t_end, "subscriber sessions did not connect in 10 s"
            time.sleep(0.02)
        time.sleep(0.3)                        # declarations reach the publisher
        proc.stdin.write("GO\n")
        proc.stdin.flush()
        out, err = proc.communicate(timeout=DURATION + 30.0)
        assert proc.returncode == 0, f"publisher exit {proc.returncode}: {out}\n{err}"
        time.sleep(0.2)
        summary = json.loads(out.strip().splitlines()[-1])
        return Flight(list(got), src.drain(), src.malformed, summary, cable_length())
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5)
        if src is not None:
            src.close()
        if sub is not None:
            sub.undeclare()
        for s in (src_session, raw):
            if s is not None:
                s.close()


def by_key(flight: Flight) -> dict[str, list]:
    """key -> [(rosbags message, arrival [s])] (rosbags decodes: independent of our codec)."""
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_HUMBLE)
    out: dict[str, list] = {}
    for key, payload, t_arr in flight.raw:
        m = ts.deserialize_cdr(payload, "geometry_msgs/msg/PoseStamped")
        out.setdefault(key, []).append((m, t_arr))
    return out


def stamp(m) -> float:
    return m.header.stamp.sec + m.header.stamp.nanosec * 1e-9


KEYS = {0: ("mocap/quad/pose", "mocap/load/pose"), 1: ("mocap/quad1/pose", "mocap/load1/pose")}
pytestmark = [pytest.mark.sitl, pytest.mark.timeout(90)]


def test_that_both_bodies_of_both_vehicles_arrive_on_their_own_keys(flight):
    """Every frame published; on loopback at most 1 % may be dropped (express, drop on
    congestion: a starved zenoh tx thread drops rather than blocks the loop)."""
    msgs = by_key(flight)
    assert set(msgs) == {k for ks in KEYS.values() for k in ks}
    n_frames = flight.summary["frames"]
    assert n_frames == [int(DURATION * RATE)] * VEHICLES and flight.summary["rejected"] == [0, 0]
    assert flight.summary["published"] == [2 * n for n in n_frames]
    for i, keys in KEYS.items():
        for key in keys:
            st = np.array([stamp(m) for m, _ in msgs[key]])
            assert len(st) >= 0.99 * n_frames[i], f"{key}: {len(st)} of {n_frames[i]}"
            k = np.diff(st) * RATE                 # frames between consecutive arrivals
            assert np.all(np.abs(k - np.round(k)) < 1e-4) and np.all(np.round(k) >= 1), \
                f"{key}: stamps not increasing on the 10 ms grid"


def test_that_rates_are_100_hz_within_1_percent_from_stamps_and_arrivals(flight):
    """Rates as the acceptance item states them; the arrival-period jitter and the
    capture-to-arrival latency (both processes read the same CLOCK_MONOTONIC: perf_counter)
    are printed. Their tails measure the shared machine's scheduling as much as our code, so
    only the medians are held tight; a batching or bursting path fails them."""
    lines = []
    t0 = flight.summary["t0_monotonic"]
    for key, rows in sorted(by_key(flight).items()):
        st = np.array([stamp(m) for m, _ in rows])
        arr = np.array([a for _, a in rows])
        n = len(rows)
        rate_stamp = (n - 1) / (st[-1] - st[0])
        rate_arr = (n - 1) / (arr[-1] - arr[0])
        consecutive = np.isclose(np.diff(st), 1.0 / RATE, atol=1e-6)
        jitter = np.abs(np.diff(arr)[consecutive] - 1.0 / RATE) * 1e3
        age = (arr - (t0 + st)) * 1e3
        lines.append(f"{key:18s} n={n} rate stamps {rate_stamp:.3f} Hz arrivals {rate_arr:.3f} Hz; "
                     f"period jitter p50 {np.median(jitter):.3f} p99 "
                     f"{np.percentile(jitter, 99):.3f} max {jitter.max():.3f} ms; "
                     f"capture->arrival p50 {np.median(age):.3f} p99 "
                     f"{np.percentile(age, 99):.3f} ms")
        assert abs(rate_stamp / RATE - 1) < 0.01 and abs(rate_arr / RATE - 1) < 0.01, lines[-1]
        assert np.median(jitter) < 0.5 and np.median(age) < 2.0 and age.min() > 0, lines[-1]
    s = flight.summary
    lines.append(f"publisher loop lateness p99 {s['loop_late_ms_p99']:.3f} ms, max "
                 f"{s['loop_late_ms_max']:.3f} ms; wall {s['wall_s']:.3f} s for {DURATION} s")
    print("\n" + "\n".join(lines))


def test_that_poses_are_world_enu_body_flu_with_the_load_l_below(flight):
    from slungload_core import frames
    msgs = by_key(flight)
    for i, (kq, kl) in KEYS.items():
        loads = {stamp(m): m for m, _ in msgs[kl]}
        assert len(loads) >= 0.99 * len(msgs[kq])
        for mq, _ in msgs[kq]:
            t = stamp(mq)
            p_q, quat, p_l = truth(i, t, flight.l)
            pq = (mq.pose.position.x, mq.pose.position.y, mq.pose.position.z)
            o = mq.pose.orientation
            assert mq.header.frame_id == "world"
            np.testing.assert_allclose(pq, frames.p_enu_from_ned(p_q), atol=1e-12)
            np.testing.assert_allclose(
                (o.x, o.y, o.z, o.w),
                frames.quat_xyzw_from_wxyz(frames.quat_enu_flu_from_ned_frd(quat)), atol=1e-15)
            # ENU sanity without frames.py: up is +z, east is NED y, heading = 90° - yaw_ned
            assert pq[2] == pytest.approx(-p_q[2]) and pq[0] == pytest.approx(p_q[1])
            yaw_enu = math.atan2(2 * (o.w * o.z + o.x * o.y), 1 - 2 * (o.y ** 2 + o.z ** 2))
            yaw_ned = 2 * math.atan2(quat[3], quat[0])
            assert math.remainder(yaw_enu - (math.pi / 2 - yaw_ned), 2 * math.pi) == \
                pytest.approx(0, abs=1e-9)
            ml = loads.get(t)
            if ml is None:
                continue
            pl = (ml.pose.position.x, ml.pose.position.y, ml.pose.position.z)
            assert ml.header.frame_id == "world"
            np.testing.assert_allclose(pl, frames.p_enu_from_ned(p_l), atol=1e-12)
            assert pq[2] - pl[2] == pytest.approx(flight.l, abs=1e-12)
            assert math.hypot(pq[0] - pl[0], pq[1] - pl[1]) < 1e-12
            lo = ml.pose.orientation
            assert (lo.x, lo.y, lo.z, lo.w) == (0.0, 0.0, 0.0, 1.0)


def test_that_the_companion_source_decodes_the_same_stream(flight):
    msgs = by_key(flight)
    assert sum(flight.src_malformed.values()) == 0
    src: dict[str, list] = {}
    for s in flight.src:
        src.setdefault(s.key, []).append(s)
    assert set(src) == set(msgs)
    for key, rows in msgs.items():
        ref = {round(stamp(m) * RATE): m for m, _ in rows}
        assert len(src[key]) >= 0.99 * DURATION * RATE
        common = 0
        for s in src[key]:
            assert s.frame_id == "world" and s.body == key.split("/")[1]
            m = ref.get(round(s.stamp_s * RATE))
            if m is not None:
                common += 1
                assert s.stamp_s == pytest.approx(stamp(m), abs=1e-9)
                assert s.p_enu == (m.pose.position.x, m.pose.position.y, m.pose.position.z)
                o = m.pose.orientation
                assert s.q_enu_flu_xyzw == (o.x, o.y, o.z, o.w)
        assert common >= 0.98 * DURATION * RATE
        t_arr = np.array([s.t_arrival for s in src[key]])
        assert abs((len(t_arr) - 1) / (t_arr[-1] - t_arr[0]) / RATE - 1) < 0.01


def test_that_publish_costs_stay_bounded_per_body(flight):
    """CPU time of the loop thread inside publish(), a generous bound (3x the ~50 us measured on
    a quiet machine: other jobs inflate even CPU time through cache misses); wall time printed."""
    s = flight.summary
    print(f"\npublish() for 2 bodies over loopback: CPU median {s['publish_cpu_us_median']:.1f} us "
          f"p99 {s['publish_cpu_us_p99']:.1f} us; wall median {s['publish_us_median']:.1f} us, "
          f"p99 {s['publish_us_p99']:.1f} us, max {s['publish_us_max']:.1f} us")
    assert s["publish_cpu_us_median"] / 2 < 150.0


if __name__ == "__main__":
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--port", type=int, default=PORT)
    ap.add_argument("--duration", type=float, default=DURATION)
    ap.add_argument("--vehicles", type=int, default=VEHICLES)
    a = ap.parse_args()
    sys.exit(run_publisher(a.port, a.duration, a.vehicles))
