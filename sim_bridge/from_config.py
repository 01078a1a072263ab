"""The plant's parameters from a validated configuration (companion.config.Config).

One mapping, used by the in-process simulation (``companion sim``) and by ``sim-bridge run``:
the vehicle, load, cable, impairment and autopilot sections describe the *true* vehicle.
"""

from __future__ import annotations

import numpy as np

from sim_bridge.plant.params import PlantParams

G = 9.81


def plant_params(cfg) -> PlantParams:
    v, imp, ap = cfg.vehicle, cfg.impairments, cfg.autopilot
    return PlantParams(
        m_Q=v.mass, m_L=cfg.load.mass, J=np.array(v.inertia), arm_length=v.arm_length,
        max_thrust=v.max_thrust, thrust_curve=v.thrust_curve, motor_time_constant=v.motor_time_constant,
        yaw_moment_coeff=v.yaw_moment_coeff, cable_length=cfg.cable.length,
        attachment_offset_frd=np.array(imp.attachment_offset), disturbance_frd=np.array(imp.disturbance_body),
        thrust_gain=imp.thrust_gain, battery_sag=imp.battery_sag, wind_ned=np.array(imp.wind),
        drag_quad=v.drag_coeff, drag_load=cfg.load.drag_coeff, rate_kp=np.array(ap.rate_kp),
        rate_ki=np.array(ap.rate_ki), rate_kd=np.array(ap.rate_kd), rate_i_limit=ap.rate_i_limit, g=G,
        ground_z_ned=cfg.world.ground_z_ned if cfg.world.ground else None,
        ground_friction=cfg.world.ground_friction, landing_gear_height=cfg.world.landing_gear_height,
        cable_restitution=cfg.world.cable_restitution,
    )
