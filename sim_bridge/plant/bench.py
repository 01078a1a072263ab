"""Plant benchmarks (speed, accuracy, conservation): library functions, no printing.

Meant to sit behind ``companion bench`` (DESIGN §8) and to produce the numbers quoted in
`sim_bridge/plant/__init__.py`. Everything returns plain dicts of floats.

Scenarios:
  * `ideal` / `paper-lab` parameter sets (`profile_params`): default vehicle; paper-lab adds
    the 1 cm attachment offset, Δ = [0.02, -0.015, 0] N, thrust gain 0.9, 5 % sag / 120 s.
  * swinging load (`swinging_state`): cable 30° from vertical with 1.5 m/s of tangential load
    speed, quad spinning at (1, -0.5, 2) rad/s, thrust m_T g, attachment offset 1 cm.
  * tumbling in free space (`tumbling_state`, g = 0, no thrust, no drag): quad at
    (4, -3, 6) rad/s, load moving sideways at 2 m/s, offset (1, 0.5, -1) cm.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import replace

import numpy as np

from sim_bridge.plant.equilibrium import taut_state
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant
from sim_bridge.plant.state import PlantState, rotation_from_quat


def profile_params(profile: str) -> PlantParams:
    """Default vehicle for `ideal`, or with the `paper-lab` plant impairments (DESIGN §7)."""
    base = PlantParams()
    if profile == "ideal":
        return base
    if profile == "paper-lab":
        return replace(base, attachment_offset_frd=np.array([0.01, 0.0, 0.0]),
                       disturbance_frd=np.array([0.02, -0.015, 0.0]), thrust_gain=0.9,
                       battery_sag=0.05, drag_quad=0.01, drag_load=0.003)
    raise ValueError(f"profile_params: expected 'ideal' or 'paper-lab', got {profile!r}")


def swinging_state(params: PlantParams) -> PlantState:
    """Cable 30° from vertical, load swinging at 1.5 m/s, quad rolled 11.5° and spinning."""
    th = math.radians(30.0)
    q = np.array([math.sin(th), 0.0, math.cos(th)])
    return taut_state(params, p_L_ned=np.array([0.0, 0.0, -1.0]), q=q,
                      R_ned_frd=rotation_from_quat((math.cos(0.1), math.sin(0.1), 0.0, 0.0)),
                      omega_frd=np.array([1.0, -0.5, 2.0]),
                      omega_L=np.cross(q, np.array([0.0, 3.0, 0.0])))


def tumbling_state(params: PlantParams) -> PlantState:
    """Quad tumbling at (4, -3, 6) rad/s, load 2 m/s sideways relative to the cable root."""
    q = np.array([0.6, 0.0, 0.8])
    return taut_state(params, p_L_ned=np.array([0.0, 0.0, -1.0]), q=q,
                      R_ned_frd=rotation_from_quat((0.9, 0.1, -0.3, 0.2)),
                      omega_frd=np.array([4.0, -3.0, 6.0]), v_L_ned=np.array([0.1, 0.0, 0.0]),
                      omega_L=np.cross(q, np.array([0.0, 2.0, 0.0])) / params.cable_length,
                      motor_thrust_n=np.zeros(4))


def invariants(params: PlantParams, s: PlantState) -> dict[str, np.ndarray | float]:
    """Linear momentum [kg m/s], angular momentum about the system CoM [kg m²/s] (NED),
    kinetic energy [J] (+ gravity potential if g > 0; cable tension is workless)."""
    m_Q, m_L = params.m_Q, params.m_L
    c = (m_Q * s.p_Q_ned + m_L * s.p_L_ned) / (m_Q + m_L)
    P = m_Q * s.v_Q_ned + m_L * s.v_L_ned
    H = (m_Q * np.cross(s.p_Q_ned - c, s.v_Q_ned) + m_L * np.cross(s.p_L_ned - c, s.v_L_ned)
         + s.R_ned_frd @ (params.J @ s.omega_frd))
    E = (0.5 * m_Q * s.v_Q_ned @ s.v_Q_ned + 0.5 * m_L * s.v_L_ned @ s.v_L_ned
         + 0.5 * s.omega_frd @ params.J @ s.omega_frd
         - params.g * (m_Q * s.p_Q_ned[2] + m_L * s.p_L_ned[2]))
    return {"P": P, "H": H, "E": float(E)}


def conservation_drift(integrator: str, *, duration: float = 5.0, dt: float = 1e-3,
                       offset_frd: tuple[float, float, float] = (0.01, 0.005, -0.01)) -> dict:
    """Max drift of |P|, |H| and E over the free tumbling motion (g = 0, no inputs), and the
    number of steps the cable spent slack (0 expected: the spin keeps it taut)."""
    params = replace(PlantParams(g=0.0), attachment_offset_frd=np.array(offset_frd))
    plant = Plant(params, tumbling_state(params), integrator=integrator)
    ref = invariants(params, plant.state())
    worst = {"P": 0.0, "H": 0.0, "E": 0.0}
    slack_steps = 0
    for i in range(int(round(duration / dt))):
        plant.step_torque(dt, 0.0, (0.0, 0.0, 0.0))
        slack_steps += not plant.cable_taut
        if i % 10 == 9:
            now = invariants(params, plant.state())
            worst["P"] = max(worst["P"], float(np.linalg.norm(now["P"] - ref["P"])))
            worst["H"] = max(worst["H"], float(np.linalg.norm(now["H"] - ref["H"])))
            worst["E"] = max(worst["E"], abs(now["E"] - ref["E"]))
    return {"P_drift": worst["P"], "H_drift": worst["H"], "E_drift": worst["E"],
            "E0": ref["E"], "H0": float(np.linalg.norm(ref["H"])), "slack_steps": slack_steps}


def swing(integrator: str, dt: float, duration: float = 2.0) -> PlantState:
    """Final state of the swinging-load scenario under constant thrust m_T g, small torque."""
    params = replace(PlantParams(), attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
    plant = Plant(params, swinging_state(params), integrator=integrator)
    torque = (2e-4, -1e-4, 5e-5)
    for _ in range(int(round(duration / dt))):
        plant.step_torque(dt, params.m_T * params.g, torque)
    return plant.state()


def swing_accuracy(integrator: str, dt: float = 1e-3, ref_dt: float = 1e-4) -> dict:
    """Final load/quad position [m] and attitude [rad] error against rk4 at ref_dt."""
    ref = swing("rk4", ref_dt)
    got = swing(integrator, dt)
    dR = ref.R_ned_frd.T @ got.R_ned_frd
    sin_axis = 0.5 * np.array([dR[2, 1] - dR[1, 2], dR[0, 2] - dR[2, 0], dR[1, 0] - dR[0, 1]])
    return {"load_pos_err_m": float(np.linalg.norm(got.p_L_ned - ref.p_L_ned)),
            "quad_pos_err_m": float(np.linalg.norm(got.p_Q_ned - ref.p_Q_ned)),
            "att_err_rad": math.atan2(float(np.linalg.norm(sin_axis)), (np.trace(dR) - 1.0) / 2.0)}


def step_timing(profile: str, integrator: str, path: str, *, n: int = 1000,
                repeats: int = 15) -> dict:
    """Median and p99 [us] per step call (batches of n calls, 1 kHz, hover with the load)."""
    params = profile_params(profile)
    plant = Plant(params, Plant.hover_state(params, np.array([0.0, 0.0, -1.0])),
                  integrator=integrator)
    u = params.throttle_for(params.m_T * params.g / params.thrust_gain)
    f = params.m_T * params.g
    cmd = (0.0, 0.0, 0.0)
    per_call = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        if path == "rates":
            for _ in range(n):
                plant.step_rates(1e-3, cmd, u)
        else:
            for _ in range(n):
                plant.step_torque(1e-3, f, (0.0, 0.0, 0.0))
        per_call.append((time.perf_counter() - t0) / n * 1e6)
    per_call.sort()
    return {"median_us": statistics.median(per_call),
            "p99_us": per_call[min(len(per_call) - 1, int(0.99 * len(per_call)))]}


def run_all() -> dict:
    """Every benchmark above, keyed by name (a few seconds)."""
    out: dict = {}
    for integ in ("rk4", "rk2"):
        for profile in ("ideal", "paper-lab"):
            for path in ("rates", "torque"):
                out[f"step_{path}_{profile}_{integ}"] = step_timing(profile, integ, path)
        out[f"swing_accuracy_{integ}"] = swing_accuracy(integ)
        out[f"conservation_{integ}"] = conservation_drift(integ)
    return out
