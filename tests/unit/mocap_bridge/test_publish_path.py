"""companion.mocap_bridge without a mocap system: libmotioncapture-like body tuples ->
PoseStamped bytes -> the companion's decoding and ENU/FLU -> NED/FRD conversion, against NED
values computed here independently (rotation matrices, not slungload_core.frames); the stamp
path; what counts as a dropout; the report line; the CLI's argument errors and the missing
[mocap] extra."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

from companion.cli import main
from companion.mocap_bridge.cli import parse_bodies, parse_options
from companion.mocap_bridge.publish import pose_payload
from companion.mocap_bridge.stats import BridgeStats
from slungload_core import frames
from slungload_core.cdr import decode_pose_stamped

T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # n = y_e, e = x_e, d = -z_e
T_FLU_FRD = np.diag([1.0, -1.0, -1.0])


def R_of(q_wxyz) -> np.ndarray:
    w, x, y, z = q_wxyz
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def random_body(rng) -> tuple[float, ...]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    p = rng.uniform(-5, 5, size=3)
    return (*p.tolist(), *q.tolist())


def test_that_a_moving_body_reaches_the_companion_in_ned_frd_as_the_matrices_say(rng) -> None:
    for k in range(200):
        body = random_body(rng)
        stamp = 1.7e9 + 0.01 * k
        stamp_s, frame_id, p_enu, q_xyzw = decode_pose_stamped(pose_payload(stamp, body, point=False))
        assert frame_id == "world" and abs(stamp_s - stamp) < 1e-6
        p_ned = frames.p_ned_from_enu(p_enu)
        q_ned_frd = frames.quat_ned_frd_from_enu_flu(frames.quat_wxyz_from_xyzw(q_xyzw))
        np.testing.assert_allclose(p_ned, T_NED_ENU @ np.array(body[:3]), atol=1e-12)
        R_expected = T_NED_ENU @ R_of(body[3:]) @ T_FLU_FRD
        np.testing.assert_allclose(R_of(q_ned_frd), R_expected, atol=1e-12)


def test_that_the_load_is_a_point_and_its_rotation_is_not_needed() -> None:
    stamp_s, _, p, q = decode_pose_stamped(pose_payload(5.0, (1.0, 2.0, 3.0, math.nan, 0, 0, 0), point=True))
    assert (p, q) == ((1.0, 2.0, 3.0), (0.0, 0.0, 0.0, 1.0)) and stamp_s == 5.0


@pytest.mark.parametrize("body", [None, (math.nan, 0, 0, 1, 0, 0, 0), (0, 0, math.inf, 1, 0, 0, 0),
                                  (0, 0, 0, math.nan, 0, 0, 0), (0, 0, 0, 0, 0, 0, 0)])
def test_that_missing_nan_or_zero_rotation_bodies_are_not_published(body) -> None:
    assert pose_payload(1.0, body, point=False) is None


def test_that_the_stamp_is_receipt_time_minus_the_system_latency() -> None:
    """PosePublisher.publish's arithmetic, through the encoder (ns resolution)."""
    t_wall, latency = 1_765_000_000.123456, 0.0125
    stamp_s, *_ = decode_pose_stamped(pose_payload(t_wall - latency, (0, 0, 1, 1, 0, 0, 0), point=False))
    assert abs(stamp_s - (t_wall - latency)) < 2e-6     # float64 at 1.7e9 s: ~0.2 us


def test_that_the_report_line_names_an_untracked_body_and_counts_dropouts() -> None:
    st = BridgeStats({"quad": "cf1", "load": "plx"})
    for k in range(50):
        st.add(10.0 + 0.01 * k, 10.0 + 0.01 * k + 0.0002, {"quad": True, "load": False})
    line = st.line(0.5, ("cf1", "pl"))
    assert "100.0 frames/s (50 in all)" in line and "quad 'cf1'  100.0 Hz, 0 dropouts" in line
    assert "load 'plx'    0.0 Hz, 50 dropouts (NOT TRACKED by the system; it tracks: cf1, pl)" in line
    assert "receipt spacing 10.0 ms mean, 10.0 max" in line and "receipt->put 0.20 ms median" in line
    assert st.total["load"].dropouts == 50 and st.frames == 0      # window restarted
    assert "NOT TRACKED" not in st.line(1.0, None)                 # not connected: no verdict


def test_that_bad_bodies_and_options_are_refused_naming_the_flag() -> None:
    assert parse_bodies("quad=cf1,load=pl") == {"quad": "cf1", "load": "pl"}
    assert parse_bodies("load=pl") == {"load": "pl"}
    for bad in ("quad", "drone=cf1", "quad=", "quad=a b"):
        with pytest.raises(ValueError, match="--bodies expected 'quad=NAME,load=NAME'"):
            parse_bodies(bad)
    assert parse_options(["interface_ip=10.0.0.2"]) == {"interface_ip": "10.0.0.2"}
    with pytest.raises(ValueError, match="--option expected KEY=VALUE"):
        parse_options(["interface_ip"])


def test_that_a_real_system_without_a_host_exits_2(capsys) -> None:
    assert main(["mocap-bridge", "--system", "vicon"]) == 2
    assert "--host HOST" in capsys.readouterr().err


def test_that_without_the_mocap_extra_it_exits_2_saying_what_to_install(monkeypatch, capsys) -> None:
    monkeypatch.setitem(sys.modules, "motioncapture", None)      # import of it fails
    assert main(["mocap-bridge", "--system", "mock"]) == 2
    assert "pip install 'slungload-companion[mocap]'" in capsys.readouterr().err


def test_that_the_same_name_for_both_bodies_exits_2(capsys) -> None:
    assert main(["mocap-bridge", "--system", "mock", "--bodies", "quad=a,load=a"]) == 2
    assert "same rigid body 'a'" in capsys.readouterr().err
