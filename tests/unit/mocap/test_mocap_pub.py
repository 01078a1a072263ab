"""sim_bridge.mocap_pub without a network (a recording fake session): keys, publisher QoS,
NED/FRD -> ENU/FLU conversion against slungload_core.frames, the hanging load, occlusion, bad
input, stamps, byte equality with the companion's encoder, CPU cost."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import zenoh
from hypothesis import given
from hypothesis import strategies as st
from rosbags.typesys import Stores, get_typestore

from sim_bridge.impairments import MocapSampler
from sim_bridge.mocap_pub import MocapPublisher, body_names, p_enu_from_ned, pose_key, quat_xyzw_enu_flu_from_ned_frd
from sim_bridge.plant import Plant, PlantParams, rotation_from_quat
from slungload_core import frames
from slungload_core.cdr import encode_pose_stamped

TS = get_typestore(Stores.ROS2_HUMBLE)
PS = "geometry_msgs/msg/PoseStamped"
S = math.sqrt(0.5)
NAN = float("nan")


class FakePublisher:
    def __init__(self, key: str, **opts) -> None:
        self.key, self.opts, self.payloads, self.undeclared = key, opts, [], False
        self.matching_status = True

    def put(self, payload) -> None:
        self.payloads.append(bytes(payload))

    def undeclare(self) -> None:
        self.undeclared = True


class FakeSession:
    def __init__(self) -> None:
        self.pubs: dict[str, FakePublisher] = {}

    def declare_publisher(self, key: str, **opts) -> FakePublisher:
        self.pubs[key] = FakePublisher(key, **opts)
        return self.pubs[key]


@pytest.fixture
def session() -> FakeSession:
    return FakeSession()


def decoded(session: FakeSession, key: str) -> list:
    return [TS.deserialize_cdr(b, PS) for b in session.pubs[key].payloads]


def xyz(m) -> tuple:
    return (m.pose.position.x, m.pose.position.y, m.pose.position.z)


def xyzw(m) -> tuple:
    o = m.pose.orientation
    return (o.x, o.y, o.z, o.w)


def yaw_quat_ned(yaw: float) -> tuple:
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def same_rotation(q1, q2, tol=1e-12) -> bool:
    return abs(abs(float(np.dot(q1, q2))) - 1.0) < tol


@pytest.mark.parametrize(("index", "bodies"), [(0, ("quad", "load")), (1, ("quad1", "load1")),
                                                (12, ("quad12", "load12"))])
def test_that_vehicle_index_names_the_bodies(session, index, bodies):
    pub = MocapPublisher(session, index=index)
    assert body_names(index) == bodies
    assert (pub.quad_key, pub.load_key) == (f"mocap/{bodies[0]}/pose", f"mocap/{bodies[1]}/pose")
    assert set(session.pubs) == {pub.quad_key, pub.load_key}


def test_that_publishers_are_express_drop_real_time(session):
    MocapPublisher(session, namespace="arena/mocap")
    assert set(session.pubs) == {"arena/mocap/quad/pose", "arena/mocap/load/pose"}
    for p in session.pubs.values():
        assert p.opts == {"congestion_control": zenoh.CongestionControl.DROP,
                          "priority": zenoh.Priority.REAL_TIME, "express": True}


@pytest.mark.parametrize("ns", ["", "mo*", "a//b", "/mocap", "mocap/", "m$x", "a?b", "x#"])
def test_that_bad_namespaces_are_rejected(session, ns):
    with pytest.raises(ValueError, match="namespace expected a zenoh key prefix"):
        pose_key(ns, "quad")
    with pytest.raises(ValueError, match="namespace expected"):
        MocapPublisher(session, namespace=ns)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"frame_id": ""}, "frame_id expected a non-empty str"),
    ({"frame_id": "w\x00"}, "without NUL"),
    ({"frame_id": "x" * 256}, "<= 255 UTF-8 bytes"),
    ({"stamp_offset": float("nan")}, "stamp_offset expected finite"),
])
def test_that_bad_header_options_are_rejected(session, kwargs, match):
    with pytest.raises(ValueError, match=match):
        MocapPublisher(session, **kwargs)


@pytest.mark.parametrize("index", [-1, 1.0, True, "1"])
def test_that_bad_indices_are_rejected(session, index):
    with pytest.raises(ValueError, match="vehicle index expected an int >= 0"):
        MocapPublisher(session, index=index)


def test_that_a_vehicle_yawed_90_deg_at_ned_1_2_m3_appears_at_enu_2_1_3(session):
    pub = MocapPublisher(session)
    pub.publish(1.0, (1.0, 2.0, -3.0), yaw_quat_ned(math.pi / 2), (1.0, 2.0, -2.5))
    (m,) = decoded(session, pub.quad_key)
    assert xyz(m) == (2.0, 1.0, 3.0)
    # facing east: ENU yaw 0, the identity (FLU x along ENU x)
    assert same_rotation(xyzw(m), (0.0, 0.0, 0.0, 1.0))
    assert m.header.frame_id == "world"


def test_that_a_vehicle_facing_north_has_enu_yaw_plus_90_deg(session):
    pub = MocapPublisher(session)
    pub.publish(1.0, (0.0, 0.0, -1.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -0.5))
    (m,) = decoded(session, pub.quad_key)
    assert same_rotation(xyzw(m), (0.0, 0.0, S, S))


unit_quats = st.tuples(*[st.floats(-1, 1)] * 4).filter(lambda q: sum(v * v for v in q) > 0.1)
vec3 = st.tuples(*[st.floats(-100, 100)] * 3)


@given(q=unit_quats, p=vec3)
def test_that_the_fast_maps_equal_companion_frames(q, p):
    n = math.sqrt(sum(v * v for v in q))
    q = tuple(v / n for v in q)
    np.testing.assert_allclose(p_enu_from_ned(p), frames.p_enu_from_ned(p), rtol=0, atol=1e-12)
    ref = frames.quat_xyzw_from_wxyz(frames.quat_enu_flu_from_ned_frd(q))
    np.testing.assert_allclose(quat_xyzw_enu_flu_from_ned_frd(q), ref, rtol=0, atol=1e-15)


@given(q=unit_quats)
def test_that_the_published_quaternion_is_the_enu_flu_attitude(q):
    n = math.sqrt(sum(v * v for v in q))
    q = tuple(v / n for v in q)
    session = FakeSession()
    pub = MocapPublisher(session)
    pub.publish(0.0, (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.5))
    (m,) = decoded(session, pub.quad_key)
    x, y, z, w = xyzw(m)
    R_enu_flu = rotation_from_quat(np.array([w, x, y, z]))
    R_ned_frd = rotation_from_quat(np.array(q))
    # a body-forward vector seen in both worlds is the same physical direction
    np.testing.assert_allclose(R_enu_flu, frames.R_enu_flu_from_R_ned_frd(R_ned_frd), atol=1e-12)
    np.testing.assert_allclose(R_enu_flu @ [1, 0, 0], frames.p_enu_from_ned(R_ned_frd @ [1, 0, 0]),
                               atol=1e-12)


def test_that_the_hanging_load_appears_l_below_the_vehicle_with_identity_orientation(session):
    params = PlantParams()
    plant = Plant(params, Plant.hover_state(params, np.array([0.3, -0.2, -1.0]), yaw=0.4))
    p_q, quat, p_l = plant.pose()
    pub = MocapPublisher(session)
    pub.publish(plant.t, p_q, quat, p_l)
    (mq,), (ml,) = decoded(session, pub.quad_key), decoded(session, pub.load_key)
    assert xyz(ml) == pytest.approx((-0.2, 0.3, 1.0), abs=1e-12)
    dz = xyz(mq)[2] - xyz(ml)[2]
    assert dz == pytest.approx(params.cable_length, abs=1e-9)
    assert math.hypot(xyz(mq)[0] - xyz(ml)[0], xyz(mq)[1] - xyz(ml)[1]) < 1e-9
    assert xyzw(ml) == (0.0, 0.0, 0.0, 1.0)


def test_that_an_occluded_load_is_not_published(session):
    pub = MocapPublisher(session)
    pub.publish(0.01, (0, 0, -1), (1, 0, 0, 0), (NAN, 0, 0), load_visible=False)
    pub.publish(0.02, (0, 0, -1), (1, 0, 0, 0), (0, 0, -0.5))
    assert len(session.pubs[pub.quad_key].payloads) == 2
    assert len(session.pubs[pub.load_key].payloads) == 1
    assert (pub.published, pub.frames, pub.occluded, pub.rejected) == (3, 2, 1, 0)


@pytest.mark.parametrize(("args", "match"), [
    ((NAN, (0, 0, -1), (1, 0, 0, 0), (0, 0, -0.5)), "t_capture expected finite"),
    ((0.0, (0, NAN, -1), (1, 0, 0, 0), (0, 0, -0.5)), "non-finite pose"),
    ((0.0, (0, 0, -1), (1, 0, float("inf"), 0), (0, 0, -0.5)), "non-finite pose"),
    ((0.0, (0, 0, -1), (1, 0, 0, 0), (0, 0, NAN)), "non-finite pose"),
    ((0.0, (0, 0), (1, 0, 0, 0), (0, 0, -0.5)), "not enough values"),
    ((0.0, (0, 0, -1), (1, 0, 0), (0, 0, -0.5)), "not enough values"),
    ((0.0, (0, 0, -1), (1, 0, 0, 0), "abc"), "can't multiply"),
    ((3e9, (0, 0, -1), (1, 0, 0, 0), (0, 0, -0.5)), "int32 seconds range"),
])
def test_that_bad_frames_are_counted_not_published_not_raised(session, args, match):
    pub = MocapPublisher(session)
    pub.publish(*args)
    assert all(not p.payloads for p in session.pubs.values())
    assert (pub.rejected, pub.published, pub.frames) == (1, 0, 0)
    assert match in pub.last_error


def test_that_stamps_are_capture_time_plus_offset(session):
    pub = MocapPublisher(session, stamp_offset=1_700_000_000.0, frame_id="arena")
    pub.publish(1.25, (0, 0, -1), (1, 0, 0, 0), (0, 0, -0.5))
    for m in decoded(session, pub.quad_key) + decoded(session, pub.load_key):
        assert (m.header.stamp.sec, m.header.stamp.nanosec) == (1_700_000_001, 250_000_000)
        assert m.header.frame_id == "arena"


def test_that_payloads_equal_the_companion_encoder(session):
    pub = MocapPublisher(session)
    q = (0.9, 0.1, -0.2, 0.3)
    pub.publish(7.123456789, (1.0, 2.0, -3.0), q, (1.1, 2.2, -2.5))
    qx = quat_xyzw_enu_flu_from_ned_frd(q)
    assert session.pubs[pub.quad_key].payloads[0] == encode_pose_stamped(
        7.123456789, "world", (2.0, 1.0, 3.0), qx)
    assert session.pubs[pub.load_key].payloads[0] == encode_pose_stamped(
        7.123456789, "world", (2.2, 1.1, 2.5), (0.0, 0.0, 0.0, 1.0))


frame_ids = st.text(st.characters(blacklist_characters="\x00", blacklist_categories=("Cs",)),
                    min_size=1, max_size=30)
finite = st.floats(min_value=-1e6, max_value=1e6)


@given(frame_id=frame_ids, t=st.floats(min_value=0.0, max_value=1e6),
       p=st.tuples(finite, finite, finite), q=st.tuples(finite, finite, finite, finite))
def test_that_the_encoder_writes_rosbags_bytes(frame_id, t, p, q):
    session = FakeSession()
    pub = MocapPublisher(session, frame_id=frame_id)
    pub.publish(t, p, q, p)
    (b,) = session.pubs[pub.quad_key].payloads
    m = TS.deserialize_cdr(b, PS)
    t_ = TS.types
    ref = t_[PS](header=t_["std_msgs/msg/Header"](stamp=m.header.stamp, frame_id=frame_id),
                 pose=t_["geometry_msgs/msg/Pose"](
                     position=t_["geometry_msgs/msg/Point"](*p_enu_from_ned(p)),
                     orientation=t_["geometry_msgs/msg/Quaternion"](
                         *quat_xyzw_enu_flu_from_ned_frd(q))))
    assert b == bytes(TS.serialize_cdr(ref, PS, little_endian=True))
    assert abs(m.header.stamp.sec + m.header.stamp.nanosec * 1e-9 - t) <= 5e-10 + 2.3e-16 * t


def test_that_sampler_output_publishes_through_publish_sample(session, rng):
    sampler = MocapSampler(rate=100.0, pos_noise=0.0, att_noise_deg=0.0, latency=0.0,
                           jitter=0.0, drop=0.0, rng=rng)
    pub = MocapPublisher(session)
    for k in range(100):
        t = k * 1e-3
        if sampler.due(t):
            sampler.capture(t, (1.0, 2.0, -3.0), (1.0, 0.0, 0.0, 0.0), (1.0, 2.0, -2.5))
        for s in sampler.deliver(t):
            pub.publish_sample(s)
    stamps = [m.header.stamp.nanosec for m in decoded(session, pub.quad_key)]
    assert stamps == [k * 10_000_000 for k in range(10)]
    assert xyz(decoded(session, pub.load_key)[3]) == (2.0, 1.0, 2.5)


def test_that_close_undeclares_and_later_publishes_raise(session):
    pub = MocapPublisher(session)
    assert pub.subscribed
    pub.close()
    pub.close()
    assert all(p.undeclared for p in session.pubs.values()) and not pub.subscribed
    with pytest.raises(RuntimeError, match="is closed"):
        pub.publish(0.0, (0, 0, -1), (1, 0, 0, 0), (0, 0, -0.5))


def test_that_publish_cpu_cost_is_small(session):
    """Encode + conversion for both bodies, no network: median well under the 50 us/body
    target (the networked cost is measured in tests/sitl/test_mocap_pub.py)."""
    pub = MocapPublisher(session)
    p_q, quat = np.array([1.0, 2.0, -3.0]), np.array([0.9, 0.1, -0.2, 0.3])
    p_l = np.array([1.0, 2.0, -2.5])
    ts = []
    for k in range(3000):
        t0 = time.perf_counter()
        pub.publish(k * 0.01, p_q, quat, p_l)
        ts.append(time.perf_counter() - t0)
    med = sorted(ts)[len(ts) // 2]
    assert med < 40e-6, f"publish median {med * 1e6:.1f} us for 2 bodies"
