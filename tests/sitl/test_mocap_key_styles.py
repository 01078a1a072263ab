"""The mocap key styles over real zenoh on loopback, no mocks: one sender session puts, at
100 Hz, the same two-body truth in EVERY style's layout at once (ros2dds PoseStamped per body;
rmw_zenoh PoseStamped with a Jazzy RIHS01 hash chunk for the first half and Humble's
TypeHashNotSupported for the second, each with rmw_zenoh's attachment; a motion_capture_tracking
NamedPoseArray with an extra body and the load's orientation NaN, under ros2dds and under
rmw_zenoh). Four real `MocapInput`s, one per ``key_style``, each receive exactly their own
style's payloads (the others' keys give 0 samples), assemble every frame, and convert it to
the NED truth.

Ports: zenoh 7541.
"""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest

from companion.mocap.input import MocapInput, MocapInputConfig
from companion.mocap.zenoh_source import (
    HUMBLE_TYPE_HASH,
    KEY_STYLES,
    NAMED_POSE_ARRAY_DDS,
    POSE_STAMPED_RIHS01,
    open_mocap_session,
    rmw_zenoh_attachment,
    rmw_zenoh_key,
)
from slungload_core import frames
from slungload_core.cdr import encode_named_pose_array, encode_pose_stamped

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]
PORT = 7541
DOMAIN = 17                                  # a ROS_DOMAIN_ID other than the default 0
NS = "mocap"
N = 100                                      # frames per style, 100 Hz
NPA_HASH = "RIHS01_" + "5a" * 32             # the NamedPoseArray's (any RIHS01: '*')


def truth_at(k: int):
    """NED truth of frame k: a slow circle, yawing and pitched a little, load 1 m below."""
    a = 0.03 * k
    p_quad = np.array([1.0 + 0.5 * math.cos(a), 2.0 + 0.5 * math.sin(a), -3.0])
    yaw, pitch = 0.4 * a, 0.1
    q_yaw = np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])
    q_pitch = np.array([math.cos(pitch / 2), 0.0, math.sin(pitch / 2), 0.0])
    w1, x1, y1, z1 = q_yaw
    w2, x2, y2, z2 = q_pitch
    quat = np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])
    return p_quad, quat, p_quad + np.array([0.0, 0.0, 1.0])


def wire(p_ned, quat_ned_frd=None):
    """NED/FRD truth -> what a ROS driver sends: ENU position, (x, y, z, w) ENU<-FLU."""
    p = tuple(float(v) for v in frames.p_enu_from_ned(p_ned))
    if quat_ned_frd is None:
        return p, (0.0, 0.0, 0.0, 1.0)
    q = frames.quat_xyzw_from_wxyz(frames.quat_enu_flu_from_ned_frd(quat_ned_frd))
    return p, tuple(float(v) for v in q)


class Sender:
    """Puts one capture in every style's layout; counts the payloads put per style."""

    def __init__(self, session) -> None:
        self.s = session
        self.seq = 0
        self.put = dict.fromkeys(KEY_STYLES, 0)
        self.gid_jazzy, self.gid_humble = bytes(range(16)), bytes(range(24))

    def _rmw_put(self, key: str, payload: bytes, humble: bool) -> None:
        self.seq += 1
        gid = self.gid_humble if humble else self.gid_jazzy
        self.s.put(key, payload, attachment=rmw_zenoh_attachment(self.seq, time.time_ns(), gid))

    def capture(self, stamp: float, k: int, humble: bool) -> None:
        pq, qq, pl = truth_at(k)
        (pq_enu, q_enu), (pl_enu, _) = wire(pq, qq), wire(pl)
        quad = encode_pose_stamped(stamp, "world", pq_enu, q_enu)
        load = encode_pose_stamped(stamp, "world", pl_enu, (0.0, 0.0, 0.0, 1.0))
        self.s.put(f"{NS}/quad/pose", quad)
        self.s.put(f"{NS}/load/pose", load)
        self.put["ros2dds"] += 2
        h = HUMBLE_TYPE_HASH if humble else POSE_STAMPED_RIHS01
        self._rmw_put(rmw_zenoh_key(DOMAIN, f"/{NS}/quad/pose", type_hash=h), quad, humble)
        self._rmw_put(rmw_zenoh_key(DOMAIN, f"/{NS}/load/pose", type_hash=h), load, humble)
        self.put["rmw_zenoh"] += 2
        npa = encode_named_pose_array(stamp, "world", [
            ("quad", pq_enu, q_enu), ("cf7", (9.0, 9.0, 1.0), (0.0, 0.0, 0.0, 1.0)),
            ("load", pl_enu, (math.nan,) * 4)])            # a point body: no orientation
        self.s.put(f"{NS}/poses", npa)
        self.put["named_poses"] += 1
        self._rmw_put(rmw_zenoh_key(DOMAIN, f"/{NS}/poses", NAMED_POSE_ARRAY_DDS,
                                    HUMBLE_TYPE_HASH if humble else NPA_HASH), npa, humble)
        self.put["rmw_zenoh_named_poses"] += 1


def wait_for(pred, timeout: float, what: str, every=None, must: bool = True) -> None:
    """Poll ``pred``; on timeout fail (``must``) or return and let the counts say what's missing."""
    t_end = time.monotonic() + timeout
    while not pred():
        if time.monotonic() >= t_end:
            assert not must, f"timed out after {timeout} s waiting for {what}"
            return
        if every is not None:
            every()
        time.sleep(0.02)


def test_that_each_key_style_receives_its_own_layout_only_and_converts_it_to_ned():
    pub = open_mocap_session(connect=(), listen=(f"tcp/127.0.0.1:{PORT}",))
    inputs: dict[str, MocapInput] = {}
    rows: dict[str, list] = {s: [] for s in KEY_STYLES}
    try:
        for style in KEY_STYLES:
            # staleness and clock steps are test_mocap_input's subject; here a loaded 2-core
            # machine (a delivery 5 ms faster than the window's fastest is held as a clock
            # step, clocksync.py) must not turn a late or an early sample into a lost frame
            cfg = MocapInputConfig(connect=(f"tcp/127.0.0.1:{PORT}",), key_style=style,
                                   domain_id=DOMAIN, namespace=NS, max_age_s=0.5,
                                   clock_step_tol_s=0.25)
            inputs[style] = MocapInput(cfg, clock=time.monotonic,
                                       on_frame=lambda f, t, r=rows[style]: r.append((f, t)))
        snd = Sender(pub)
        epoch = time.monotonic() - 7000.0                 # the mocap host's clock
        wait_for(lambda: all(mi.stats()["frames"] >= 3 for mi in inputs.values()), 10.0,
                 "warm-up frames in every style",
                 every=lambda: snd.capture(time.monotonic() - epoch, 0, False))
        time.sleep(0.1)
        for r in rows.values():
            r.clear()
        s0 = {s: mi.stats() for s, mi in inputs.items()}
        put0 = dict(snd.put)
        published: list = []

        def run() -> None:                                 # 100 Hz, absolute deadlines
            t0 = time.perf_counter()
            for k in range(1, N + 1):
                time.sleep(max(0.0, t0 + k * 0.01 - time.perf_counter()))
                stamp = time.monotonic() - epoch
                snd.capture(stamp, k, humble=k > N // 2)
                published.append(k)

        th = threading.Thread(target=run, daemon=True)
        th.start()
        th.join(timeout=20.0)
        assert not th.is_alive()
        wait_for(lambda: all(len(r) >= N for r in rows.values()), 5.0, "all frames", must=False)
        time.sleep(0.1)
        s1 = {s: mi.stats() for s, mi in inputs.items()}
    finally:
        for mi in inputs.values():
            mi.close()
        pub.close()

    sent = {s: snd.put[s] - put0[s] for s in KEY_STYLES}
    assert sent == {"ros2dds": 2 * N, "rmw_zenoh": 2 * N, "named_poses": N,
                    "rmw_zenoh_named_poses": N}
    for style in KEY_STYLES:
        a, b = s0[style], s1[style]
        # exactly its own samples: any other style's key would show as extra received (or,
        # for a body name not ours, as unknown_body)
        assert {k: b["received"][k] - a["received"][k] for k in ("quad", "load")} == \
            {"quad": N, "load": N}, style
        assert b["frames"] - a["frames"] == N and b["incomplete"] == a["incomplete"], \
            (style, {r: n for r, n in b["rejected"].items() if n}, b["clock_steps"], b["late"])
        rejected = {r: b["rejected"][r] - a["rejected"][r] for r in b["rejected"]}
        named = style.endswith("named_poses")
        assert rejected == {r: (N if named and r == "unknown_body" else 0) for r in rejected}, \
            (style, rejected)                              # cf7, not one of ours
        assert {k: b["accepted"][k] - a["accepted"][k] for k in ("quad", "load")} == \
            {"quad": N, "load": N}, style
        got = rows[style]
        assert len(got) == N, style
        err_p = err_q = err_l = 0.0
        for (frame, _t), k in zip(got, published, strict=True):
            pq, qq, pl = truth_at(k)
            err_p = max(err_p, float(np.max(np.abs(frame.p_quad_ned - pq))))
            sign = 1.0 if float(np.dot(frame.quat_ned_frd, qq)) >= 0 else -1.0
            err_q = max(err_q, float(np.max(np.abs(sign * frame.quat_ned_frd - qq))))
            err_l = max(err_l, float(np.max(np.abs(frame.p_load_ned - pl))))
        proc = b["proc_s"]
        print(f"\n{style}: {len(got)} frames, max |error| position {err_p:.1e} m, "
              f"quaternion {err_q:.1e}, load {err_l:.1e} m; per-sample cost p50 "
              f"{proc['p50'] * 1e6:.1f} us, p99 {proc['p99'] * 1e6:.1f} us (decode not included)")
        assert err_p < 1e-12 and err_q < 1e-12 and err_l < 1e-12, style
