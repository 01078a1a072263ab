"""The mocap key styles (companion.mocap.zenoh_source): key expressions built per style, keys
parsed back to body names, zenoh's own matching of each style's subscription against every
style's keys (an intersect test, no session), the rmw_zenoh constants against rosbags, and the
MocapInputConfig / [mocap] refusals."""

from __future__ import annotations

import pytest
import zenoh
from rosbags.typesys import Stores, get_typestore

from companion.mocap.input import MocapInputConfig
from companion.mocap.zenoh_source import (
    HUMBLE_TYPE_HASH,
    KEY_STYLES,
    NAMED_POSE_ARRAY_DDS,
    POSE_STAMPED_DDS,
    POSE_STAMPED_RIHS01,
    body_of,
    key_expr,
    rmw_zenoh_attachment,
    rmw_zenoh_key,
)

JAZZY_NPA_HASH = "RIHS01_" + "ab" * 32       # any RIHS01 chunk: the subscription takes '*'


def published_keys(namespace: str, domain_id: int) -> dict[str, list[str]]:
    """Keys a sender of each style puts on (rmw_zenoh: a Humble- and a Jazzy-style hash)."""
    ns = namespace
    return {
        "ros2dds": [f"{ns}/quad/pose", f"{ns}/load/pose"],
        "rmw_zenoh": [rmw_zenoh_key(domain_id, f"/{ns}/quad/pose"),
                      rmw_zenoh_key(domain_id, f"/{ns}/load/pose", type_hash=HUMBLE_TYPE_HASH)],
        "named_poses": [f"{ns}/poses"],
        "rmw_zenoh_named_poses": [
            rmw_zenoh_key(domain_id, f"/{ns}/poses", NAMED_POSE_ARRAY_DDS, JAZZY_NPA_HASH),
            rmw_zenoh_key(domain_id, f"/{ns}/poses", NAMED_POSE_ARRAY_DDS, HUMBLE_TYPE_HASH)],
    }


def test_that_the_key_expressions_are_the_documented_layouts():
    assert key_expr("ros2dds", "mocap") == "mocap/*/pose"
    assert key_expr("rmw_zenoh", "mocap", 0) == \
        "0/mocap/*/pose/geometry_msgs::msg::dds_::PoseStamped_/*"
    assert key_expr("rmw_zenoh", "lab/arena", 42) == \
        "42/lab/arena/*/pose/geometry_msgs::msg::dds_::PoseStamped_/*"
    assert key_expr("named_poses", "mocap") == "mocap/poses"
    assert key_expr("rmw_zenoh_named_poses", "mocap", 7) == \
        "7/mocap/poses/motion_capture_tracking_interfaces::msg::dds_::NamedPoseArray_/*"
    assert rmw_zenoh_key(0, "/mocap/quad/pose") == (
        "0/mocap/quad/pose/geometry_msgs::msg::dds_::PoseStamped_/RIHS01_"
        "10f3786d7d40fd2b54367835614bff85d4ad3b5dab62bf8bca0cc232d73b4cd8")
    assert rmw_zenoh_key(3, "/mocap/quad/pose/", type_hash=HUMBLE_TYPE_HASH) == \
        "3/mocap/quad/pose/geometry_msgs::msg::dds_::PoseStamped_/TypeHashNotSupported"


def test_that_the_pose_stamped_type_hash_is_what_rosbags_computes_for_humble_and_jazzy_types():
    for store in (Stores.ROS2_HUMBLE, Stores.ROS2_JAZZY):
        assert get_typestore(store).hash_rihs01("geometry_msgs/msg/PoseStamped") == \
            POSE_STAMPED_RIHS01
    assert POSE_STAMPED_DDS == "geometry_msgs::msg::dds_::PoseStamped_"


@pytest.mark.parametrize("ns, dom", [("mocap", 0), ("lab/arena", 232)])
def test_that_each_style_matches_its_own_keys_and_none_of_the_others(ns, dom):
    keys = published_keys(ns, dom)
    for style in KEY_STYLES:
        sub = zenoh.KeyExpr(key_expr(style, ns, dom))
        for other, ks in keys.items():
            for k in ks:
                assert sub.intersects(zenoh.KeyExpr(k)) == (other == style), (style, k)


def test_that_a_different_domain_id_or_namespace_is_not_matched():
    sub = zenoh.KeyExpr(key_expr("rmw_zenoh", "mocap", 0))
    assert not sub.intersects(zenoh.KeyExpr(rmw_zenoh_key(1, "/mocap/quad/pose")))
    assert not sub.intersects(zenoh.KeyExpr(rmw_zenoh_key(0, "/lab/quad/pose")))
    assert not sub.intersects(zenoh.KeyExpr(rmw_zenoh_key(0, "/mocap/quad/pose", "geometry_msgs::msg::dds_::PointStamped_")))
    assert not zenoh.KeyExpr(key_expr("ros2dds", "mocap")).intersects(zenoh.KeyExpr("mocap/a/b/pose"))


def test_that_body_of_parses_pose_stamped_keys_and_refuses_others():
    assert body_of("mocap/quad/pose", "ros2dds", "mocap") == "quad"
    assert body_of("lab/x/load1/pose", "ros2dds", "lab/x") == "load1"
    for k in published_keys("mocap", 5)["rmw_zenoh"]:
        assert body_of(k, "rmw_zenoh", "mocap", 5) in ("quad", "load")
    for bad in ("mocap/quad/pose/x", "mocap//pose", "mocap/quad/twist", "other/quad/pose",
                "mocap/poses", "5/mocap/quad/pose/" + POSE_STAMPED_DDS + "/h"):
        assert body_of(bad, "ros2dds", "mocap") is None, bad
    for bad in ("mocap/quad/pose", "4/mocap/quad/pose/" + POSE_STAMPED_DDS + "/h",
                "5/mocap/quad/pose/" + POSE_STAMPED_DDS, "5/mocap/quad/pose/" + POSE_STAMPED_DDS + "/",
                "5/mocap/quad/pose/std_msgs::msg::dds_::String_/h"):
        assert body_of(bad, "rmw_zenoh", "mocap", 5) is None, bad
    assert body_of("mocap/poses", "named_poses", "mocap") is None   # names are in the payload


def test_that_unknown_styles_and_domain_ids_are_refused_naming_the_key():
    with pytest.raises(ValueError, match="key_style expected one of"):
        key_expr("dds", "mocap")
    for bad in (-1, 233, True, 1.0):
        with pytest.raises(ValueError, match=r"domain_id expected an int in \[0, 232\]"):
            key_expr("rmw_zenoh", "mocap", bad)
    with pytest.raises(ValueError, match=r"MocapInputConfig\.key_style: expected one of"):
        MocapInputConfig(key_style="rmw")
    with pytest.raises(ValueError, match=r"MocapInputConfig\.domain_id: expected an int in"):
        MocapInputConfig(domain_id=300)
    with pytest.raises(ValueError, match=r"\[mocap\] MocapInputConfig\.key_style"):
        MocapInputConfig.from_mapping({"key_style": "zenoh"})
    cfg = MocapInputConfig.from_mapping({"key_style": "rmw_zenoh_named_poses", "domain_id": 9})
    assert (cfg.key_style, cfg.domain_id) == ("rmw_zenoh_named_poses", 9)


def test_that_the_config_file_keys_reach_the_mocap_input_config():
    from companion.runtime.app import mocap_config
    from slungload_core.config import ConfigError, load_config

    m = mocap_config(load_config(overrides={"mocap": {"key_style": "rmw_zenoh", "domain_id": 12}}))
    assert (m.key_style, m.domain_id) == ("rmw_zenoh", 12)
    d = mocap_config(load_config())
    assert (d.key_style, d.domain_id) == ("ros2dds", 0)
    with pytest.raises(ConfigError, match=r"mocap\.key_style"):
        load_config(overrides={"mocap": {"key_style": "dds"}})


def test_that_the_attachment_is_rmw_zenohs_33_byte_layout():
    a = rmw_zenoh_attachment(7, 1_700_000_000_123_456_789, bytes(range(16)))
    assert len(a) == 33
    assert a[:8] == (7).to_bytes(8, "little")
    assert a[8:16] == (1_700_000_000_123_456_789).to_bytes(8, "little")
    assert a[16] == 16 and a[17:] == bytes(range(16))
    assert len(rmw_zenoh_attachment(1, 2, bytes(24))) == 41   # Humble's 24-byte gid
