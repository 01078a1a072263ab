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
  * cable drop (`cable_drop`): the load released at rest 0.2 m inside the cable length
    straight under the quad, which holds its own weight m_Q g (so it hovers until the jerk);
    analytic jerk time sqrt(2 (0.2 m + BAND) / g) and loss ½ (1 - e²) μ v_r², μ the reduced
    mass along the line (with the attachment offset's lever term).
  * lift-off (`liftoff`): landed start on the ground z = 0, thrust ramped to 1.3 m_T g in
    2 s (ideal actuators), then a PD on the load height holds it 1 m up.
"""

from __future__ import annotations

import math
import statistics
import time
from dataclasses import replace

import numpy as np

from sim_bridge.plant.equilibrium import taut_state
from sim_bridge.plant.impacts import BAND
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
                repeats: int = 15, start: str = "hover") -> dict:
    """Median and p99 [us] per step call (batches of n calls, 1 kHz): ``start`` "hover"
    (with the load, cable taut) or "landed" (on the ground z = 0 at 80 % of the quad's
    weight: both bodies resting, cable slack)."""
    params = profile_params(profile)
    if start == "landed":
        params = replace(params, ground_z_ned=0.0)
        plant = Plant(params, Plant.landed_state(params, (0.0, 0.0)), integrator=integrator)
        f = 0.8 * params.m_Q * params.g
    else:
        plant = Plant(params, Plant.hover_state(params, np.array([0.0, 0.0, -1.0])),
                      integrator=integrator)
        f = params.m_T * params.g
    u = params.throttle_for(f / params.thrust_gain)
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


def _drop_params(offset_frd=(0.0, 0.0, 0.0), restitution: float = 0.0) -> PlantParams:
    return replace(PlantParams(), attachment_offset_frd=np.array(offset_frd, dtype=float),
                   cable_restitution=restitution)


def drop_state(params: PlantParams, *, drop: float = 0.2) -> PlantState:
    """Quad level at rest 1.5 m up, load at rest `drop` [m] above the taut position straight
    under the attachment point, cable slack."""
    taut = taut_state(params, p_L_ned=np.array([0.0, 0.0, -1.0]), q=np.array([0.0, 0.0, 1.0]))
    return replace(taut, p_L_ned=taut.p_L_ned - np.array([0.0, 0.0, drop]), cable_taut=False,
                   tension_n=0.0)


def reduced_mass_along_line(params: PlantParams, n_ned, R_ned_frd) -> float:
    """μ = 1/(1/m_L + 1/m_Q + (r × n_b)·J⁻¹(r × n_b)) [kg], n_b = Rᵀ n (`contact.py`)."""
    e = np.cross(params.attachment_offset_frd, np.asarray(R_ned_frd).T @ np.asarray(n_ned))
    return 1.0 / (1.0 / params.m_L + 1.0 / params.m_Q + float(e @ np.linalg.solve(params.J, e)))


def cable_drop(integrator: str = "rk4", dt: float = 1e-3, *, duration: float = 2.0,
               offset_frd=(0.0, 0.0, 0.0), restitution: float = 0.0) -> dict:
    """Drop scenario (module docstring): events, measured vs analytic jerk time and loss."""
    params = _drop_params(offset_frd, restitution)
    plant = Plant(params, drop_state(params), integrator=integrator)
    f = params.m_Q * params.g
    for _ in range(int(round(duration / dt))):
        plant.step_torque(dt, f, (0.0, 0.0, 0.0))
    ev = plant.cable_events
    drop = 0.2 + BAND                         # the switch is located at the hysteresis band
    v_r = math.sqrt(2.0 * params.g * drop)
    mu = reduced_mass_along_line(params, np.array([0.0, 0.0, 1.0]), np.eye(3))
    first = ev[0] if ev else None
    return {"events": len(ev), "kinds": [e.kind for e in ev],
            "t_jerk": first.t if first else math.nan, "t_jerk_analytic": math.sqrt(2.0 * drop / params.g),
            "loss_j": first.energy_before - first.energy_after if first else math.nan,
            "loss_analytic_j": float(0.5 * (1.0 - restitution**2) * mu * v_r * v_r),
            "energy_before_j": first.energy_before if first else math.nan,
            "impulse_ns": first.impulse if first else math.nan}


def liftoff(integrator: str = "rk2", dt: float = 1e-3, duration: float = 5.0) -> dict:
    """Lift-off scenario (module docstring): events and the final hover."""
    params = replace(PlantParams(), ground_z_ned=0.0)
    plant = Plant(params, Plant.landed_state(params, (0.0, 0.0)), integrator=integrator)
    W = params.m_T * params.g
    lifted = False
    for _ in range(int(round(duration / dt))):
        lifted = lifted or (plant.cable_taut and not plant.load_on_ground)
        if not lifted:
            f = 1.3 * W * min(1.0, plant.t / 2.0)
        else:
            s = plant.state(exact_tension=False)
            f = W + params.m_T * (4.0 * (s.p_L_ned[2] + 1.0) + 4.0 * s.v_L_ned[2])
        plant.step_torque(dt, min(max(f, 0.0), params.max_thrust), (0.0, 0.0, 0.0))
    s = plant.state()
    jerk = [e for e in plant.cable_events if e.kind == "taut"]
    return {"cable_events": len(plant.cable_events), "ground_events": len(plant.ground_events),
            "loss_j": jerk[0].energy_before - jerk[0].energy_after if jerk else math.nan,
            "loss_analytic_j": jerk[0].energy_before * params.m_L / params.m_T if jerk
            else math.nan, "final_load_z_m": float(s.p_L_ned[2]), "tension_n": s.tension_n}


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
