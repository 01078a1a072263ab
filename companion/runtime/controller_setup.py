"""From the configuration to the control step's parts: the controller's model and gains, the
controller itself, the companion's thrust → throttle belief, and the control state the law reads
from the estimator or the observer's prediction.  Used by the real-time flight
(companion.runtime.flight) and the closed-loop tools alike."""

from __future__ import annotations

import math
from collections.abc import Callable

from companion.control.quad_only import QuadOnlyController
from companion.control.slungload import SlungLoadController
from companion.control.types import ControlState, SlungLoadGains, VehicleModel
from slungload_core.config import Config, ConfigError
from slungload_core.maths import G


def vehicle_model(cfg: Config) -> VehicleModel:
    """The controller's model: nominal values from the config (not the plant's impairments)."""
    jx, jy, jz = (float(v) for v in cfg.vehicle.inertia)
    return VehicleModel(
        m_Q=cfg.vehicle.mass, m_L=cfg.load.mass, cable_length=cfg.cable.length,
        inertia_diag=(jx, jy, jz), g=G,
    )


def slungload_gains(cfg: Config) -> SlungLoadGains:
    k = cfg.gains
    l1, l2, l3 = (float(v) for v in k.lambda_)
    return SlungLoadGains(
        k_x=k.k_x, k_v=k.k_v, k_q=k.k_q, k_omega=k.k_omega, k_R=k.k_R, k_omega_b=k.k_omega_b,
        p=k.p, lam=(l1, l2, l3), g_I=k.g_I, k_xI=k.k_xI, k_qI=k.k_qI,
        delta_max=k.delta_max, delta_max_z=k.delta_max_z, e_x_max=k.e_x_max, e_v_max=k.e_v_max, g_c=k.g_c, c_max=k.c_max, force_floor=k.force_floor,
        delta_gate_x=k.delta_gate_x, delta_gate_v=k.delta_gate_v,
        delta_gate_q=k.delta_gate_q, delta_gate_omega=k.delta_gate_omega, delta_gate_hold_s=k.delta_gate_hold_s,
    )


def drag_fit_on(cfg: Config, kind: str = "slungload") -> bool:
    """Whether the slung-load law flies with the fitted drag (needs the observer's prediction)."""
    return kind == "slungload" and cfg.prediction.enabled and cfg.prediction.drag_fit


def make_controller(cfg: Config, kind: str):
    model, gains = vehicle_model(cfg), slungload_gains(cfg)
    if kind == "slungload":
        return SlungLoadController(model, gains, law=cfg.sim.control_law, drag_model=drag_fit_on(cfg))
    if kind == "quad-only":
        qo = cfg.quad_only
        return QuadOnlyController(model, gains, k_x=qo.k_x, k_v=qo.k_v, k_R=qo.k_R,
                                  k_omega_b=qo.k_omega_b, k_i=qo.k_i, i_max=qo.i_max, law=cfg.sim.control_law)
    raise ValueError(f"controller must be 'slungload' or 'quad-only', got {kind!r}")


def thrust_to_throttle(cfg: Config) -> Callable[[float], float]:
    """Newtons → normalized throttle through the *configured* curve (the companion's belief).

    With ``hover_throttle`` set, the curve is calibrated so that it holds the total mass;
    otherwise it uses ``max_thrust``. Mismatch with the true vehicle is left to Δ̄_z.
    """
    v = cfg.vehicle
    w = (v.mass + cfg.load.mass) * G
    quad = v.thrust_curve == "quadratic"
    if v.hover_throttle > 0:
        f_max = w / (v.hover_throttle**2 if quad else v.hover_throttle)
    else:
        f_max = v.max_thrust
    if quad:
        return lambda f: min(1.0, math.sqrt(max(f, 0.0) / f_max))
    return lambda f: min(1.0, max(f, 0.0) / f_max)


def estimate_control_state(e) -> ControlState:
    return ControlState.from_floats(e.t, e.p_L_ned.tolist(), e.v_L_ned.tolist(), e.q_ned.tolist(), e.omega_L_ned.tolist(),
                                    e.R_ned_frd.tolist(), e.omega_frd.tolist(), e.p_Q_ned.tolist(), e.v_Q_ned.tolist())


def predicted_control_state(p) -> ControlState:
    return ControlState.from_floats(p.t, p.p_L_ned, p.v_L_ned, p.q, p.omega_L_ned, p.R_rows(), p.omega_frd,
                                    p.p_Q_ned, p.v_Q_ned)


def check_realtime(cfg: Config) -> None:
    """Refuse a config the real-time flight (``companion run``/``track``/``sitl``) cannot honour.

    ``estimation.source = "truth"`` has the controller read the plant's state: only the
    in-process sim (``companion sim``) has one. A real vehicle or a sim-bridge is seen through
    mocap alone, over the [link] at ``link.rate_hz``, and the profiles that ask for "truth"
    (theory, ideal) are tuned for that (their gains assume the state exact, a setpoint every
    control step, no latency). Flown anyway, ``companion sitl --profile ideal --trajectory
    hover`` crashed at 45° tilt: the finite-time law at p = 1.5, k_R = 6 without prediction
    over the 45 Hz link limit-cycles at ±2 rad/s from the take-off on and diverges in
    goto_start (issue #13).

    Raises:
        ConfigError: one line naming the key and the fix.
    """
    if cfg.estimation.source == "truth":
        raise ConfigError(
            'estimation.source = "truth" (the in-process sim\'s plant state: profiles theory, ideal) has no '
            "meaning in real-time flight, which sees the vehicle through mocap; use companion sim for it, or "
            'fly --profile paper-lab / set estimation.source = "mocap"')
