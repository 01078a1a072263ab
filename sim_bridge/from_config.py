"""The plant's parameters from a validated configuration (slungload_core.config.Config).

One mapping, used by the in-process simulation (``companion sim``) and by ``sim-bridge run``:
the *true* vehicle is ``cfg.plant`` (the ``[vehicle]``, ``[load]``, ``[cable]`` sections with the
``[plant.vehicle]``, ``[plant.load]``, ``[plant.cable]`` overrides on top; slungload_core.config_plant),
with the impairment, autopilot and world sections. The unprefixed sections are the companion's
model; nothing here reads them directly.
"""

from __future__ import annotations

import numpy as np

from sim_bridge.plant.params import PlantParams
from slungload_core.maths import G


def plant_params(cfg) -> PlantParams:
    """The true plant of ``cfg`` (slungload_core.config.Config): vehicle, load and cable from
    ``cfg.plant`` (model + ``[plant.*]`` overrides), the rest from impairments/autopilot/world."""
    v, load, cable = cfg.plant.vehicle, cfg.plant.load, cfg.plant.cable
    imp, ap = cfg.impairments, cfg.autopilot
    return PlantParams(
        m_Q=v.mass, m_L=load.mass, J=np.array(v.inertia), arm_length=v.arm_length,
        max_thrust=v.max_thrust, thrust_curve=v.thrust_curve, motor_time_constant=v.motor_time_constant,
        yaw_moment_coeff=v.yaw_moment_coeff, cable_length=cable.length,
        attachment_offset_frd=np.array(imp.attachment_offset), disturbance_frd=np.array(imp.disturbance_body),
        thrust_gain=imp.thrust_gain, battery_sag=imp.battery_sag, wind_ned=np.array(imp.wind),
        drag_quad=v.drag_coeff, drag_load=load.drag_coeff, rate_kp=np.array(ap.rate_kp),
        rate_ki=np.array(ap.rate_ki), rate_kd=np.array(ap.rate_kd), rate_i_limit=ap.rate_i_limit,
        idle_throttle=ap.idle_throttle, g=G,
        ground_z_ned=cfg.world.ground_z_ned if cfg.world.ground else None,
        ground_friction=cfg.world.ground_friction, landing_gear_height=cfg.world.landing_gear_height,
        cable_restitution=cfg.world.cable_restitution,
    )


def bridge_options(cfg, **cli):
    """`sim_bridge.bridge.BridgeOptions` from the config ([bridge], impairments.link_*,
    sim.seed) with the command line on top: each keyword of ``cli`` that is not None wins.

    Keywords: vehicles, personality, speed, lockstep, duration, faults, namespace,
    zenoh_listen (tuple of locators), mavlink_bind_base / mavlink_remote_base (ports of
    vehicle 0, replacing the configured ports), signing_key, truth_dir, start, seed.

    Raises:
        slungload_core.config.ConfigError: a parameter or stream the emulated autopilot does not
            have (sim_bridge.config_check), or a radio jitter larger than its latency (a
            negative delay), naming the keys.
    """
    from sim_bridge.bridge import BridgeOptions
    from sim_bridge.config_check import check_bridge
    from sim_bridge.impairments import LinkProfile
    from slungload_core.config import ConfigError

    check_bridge(cfg)
    b, imp = cfg.bridge, cfg.impairments
    if imp.link_latency_jitter > imp.link_latency:
        raise ConfigError(f"impairments.link_latency_jitter: expected <= impairments.link_latency = "
                          f"{imp.link_latency:g} s for the bridge's radio (delays are latency ± jitter), "
                          f"got {imp.link_latency_jitter:g}")
    LinkProfile(latency=imp.link_latency, jitter=imp.link_latency_jitter, loss=imp.link_loss, scope=b.link_scope)
    c = {k: v for k, v in cli.items() if v is not None}
    bind, remote = b.mavlink_bind, b.mavlink_remote
    if "mavlink_bind_base" in c:
        bind = f"{_host(bind)}:{int(c.pop('mavlink_bind_base'))}"
    if "mavlink_remote_base" in c:
        remote = f"{_host(remote)}:{int(c.pop('mavlink_remote_base'))}"
    opts = {"vehicles": b.vehicles, "personality": b.personality, "namespace": b.namespace,
            "zenoh_listen": (b.zenoh_listen,), "mavlink_bind": bind, "mavlink_remote": remote,
            "start": b.start, "seed": cfg.sim.seed, "autopilot_params": dict(b.params),
            "telemetry_rates": dict(b.telemetry_rates), "link_scope": b.link_scope}
    opts.update(c)
    return BridgeOptions(**opts)


def _host(addr: str) -> str:
    """Host part of 'host:port' (or 'udp://host:port'); 127.0.0.1 for ''."""
    s = addr[6:] if addr.startswith("udp://") else addr
    host = s.rpartition(":")[0]
    return host or "127.0.0.1"
