"""`sim_bridge.from_config.bridge_options`: the config's [bridge] section, the radio and the seed
become BridgeOptions; command-line values that are given win, those left out (None) do not."""

from __future__ import annotations

import pytest

from sim_bridge.bridge import vehicle_address
from sim_bridge.from_config import bridge_options
from slungload_core.config import ConfigError, load_config


def test_that_the_file_sets_the_options_and_given_flags_override_them():
    cfg = load_config(overrides={
        "bridge": {"personality": "ardupilot", "namespace": "arena", "mavlink_bind": "127.0.0.2:15000",
                   "mavlink_remote": "", "params": {"GUID_OPTIONS": 8}, "telemetry_rates": {"ATTITUDE": 20},
                   "start": "landed", "vehicles": 2, "link_scope": "all"},
        "sim": {"seed": 7}})
    o = bridge_options(cfg, personality=None, namespace=None, seed=None, start=None)
    assert (o.personality, o.namespace, o.mavlink_bind, o.mavlink_remote, o.start, o.vehicles, o.seed) == \
        ("ardupilot", "arena", "127.0.0.2:15000", "", "landed", 2, 7)
    assert o.autopilot_params == {"GUID_OPTIONS": 8.0} and o.telemetry_rates == {"ATTITUDE": 20.0}
    assert o.link_scope == "all" and o.zenoh_listen == ("tcp/127.0.0.1:7447",)
    o = bridge_options(cfg, personality="px4", namespace="lab", seed=3, vehicles=1, mavlink_bind_base=14600,
                       mavlink_remote_base=14601, zenoh_listen=("tcp/127.0.0.1:7999",))
    assert (o.personality, o.namespace, o.seed, o.vehicles) == ("px4", "lab", 3, 1)
    assert (o.mavlink_bind, o.mavlink_remote, o.zenoh_listen) == \
        ("127.0.0.2:14600", "127.0.0.1:14601", ("tcp/127.0.0.1:7999",))


def test_that_vehicle_i_gets_port_plus_i():
    assert vehicle_address("127.0.0.1:14580", 2) == "127.0.0.1:14582"
    assert vehicle_address("udp://10.1.2.3:14540", 1) == "10.1.2.3:14541"
    assert vehicle_address("", 3) == ""
    with pytest.raises(ValueError, match="port"):
        vehicle_address("127.0.0.1:65535", 1)


def test_that_a_radio_jitter_beyond_its_latency_is_refused_naming_the_keys():
    cfg = load_config(overrides={"impairments": {"link_latency": 0.001, "link_latency_jitter": 0.003}})
    with pytest.raises(ConfigError, match=r"impairments\.link_latency_jitter: expected <= "
                                          r"impairments\.link_latency = 0\.001 s"):
        bridge_options(cfg)
