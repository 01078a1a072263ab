"""The cable as a unilateral constraint: the drop test of issue #3 and the jerk's bookkeeping.

Drop: the quad level at rest, the load at rest 0.2 m inside the cable length straight under
the attachment point, cable slack; the quad holds a constant thrust f. While slack, the load
falls at g and the quad accelerates at g - f/m_Q (NED), so the gap closes at the relative
acceleration a = f/m_Q: the jerk comes at t_e = sqrt(2·0.2/a) with the radial speed
v_r = a t_e. A perfectly inelastic jerk along the line removes exactly ½ μ v_r² of kinetic
energy, μ = 1/(1/m_L + 1/m_Q + (r × n_b)·J⁻¹(r × n_b)) the reduced mass along the line
with the attachment offset's lever r (derivation in sim_bridge/plant/contact.py); the
impulse P = μ v_r is internal, so the linear momentum changes only by the external forces
(gravity, thrust) over the step. The located event sits at the hysteresis band, 1e-9 m past
the length: t_e is late by band/v_r ~ 5e-10 s, the energies off by ~5e-9 relative.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.plant import Plant, PlantParams
from sim_bridge.plant.bench import drop_state, invariants, reduced_mass_along_line
from sim_bridge.plant.equilibrium import taut_state
from sim_bridge.plant.hybrid import BAND

E3 = np.array([0.0, 0.0, 1.0])


def _analytic_drop(p: PlantParams, f: float, drop: float = 0.2) -> dict:
    a = f / p.m_Q                                     # closing acceleration of the gap
    t_e = math.sqrt(2.0 * (drop + BAND) / a)
    v_r = a * t_e
    v_L, v_Q = p.g * t_e, (p.g - a) * t_e             # NED z velocities at the jerk
    return {"t": t_e, "v_r": v_r, "K": 0.5 * (p.m_L * v_L**2 + p.m_Q * v_Q**2)}


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
@pytest.mark.parametrize("thrust", ["quad_weight", "total_weight"])
def test_that_the_dropped_load_jerks_taut_once_losing_exactly_the_inelastic_energy(
        integrator, thrust):
    p = PlantParams()
    f = (p.m_Q if thrust == "quad_weight" else p.m_T) * p.g
    plant = Plant(p, drop_state(p), integrator=integrator)
    ref = _analytic_drop(p, f)
    taut_tensions = []
    for _ in range(2000):                                         # 2 s
        plant.step_torque(1e-3, f, (0.0, 0.0, 0.0))
        if plant.cable_taut:
            taut_tensions.append(plant.state().tension_n)
    events = plant.cable_events
    assert [e.kind for e in events] == ["taut"]                  # one jerk, no chattering
    jerk = events[0]
    mu = p.m_Q * p.m_L / p.m_T
    assert jerk.t == pytest.approx(ref["t"], abs=1e-12)
    assert jerk.energy_before == pytest.approx(ref["K"], rel=1e-12)
    loss = jerk.energy_before - jerk.energy_after
    assert loss == pytest.approx(0.5 * mu * ref["v_r"] ** 2, rel=1e-9)
    assert jerk.energy_after <= jerk.energy_before
    assert jerk.impulse == pytest.approx(mu * ref["v_r"], rel=1e-9)
    assert plant.cable_taut and len(taut_tensions) == 2000 - math.floor(ref["t"] / 1e-3)
    assert min(taut_tensions) > 0.0


def test_that_linear_momentum_changes_across_the_jerk_only_by_gravity_and_thrust():
    p = PlantParams()
    f = p.m_Q * p.g
    dt = 1e-3
    plant = Plant(p, drop_state(p), integrator="rk4")
    P_prev = invariants(p, plant.state())["P"]
    worst = 0.0
    crossed = False
    for _ in range(400):
        plant.step_torque(dt, f, (0.0, 0.0, 0.0))
        P = invariants(p, plant.state())["P"]
        dP_external = (p.m_T * p.g - f) * dt * E3           # the quad stays level (r = 0)
        worst = max(worst, float(np.abs(P - P_prev - dP_external).max()))
        crossed = crossed or bool(plant.cable_events)
        P_prev = P
    assert crossed
    assert worst < 1e-15


def test_that_the_jerk_loss_includes_the_attachment_offset_lever():
    """r = (1 cm, 0, 0), n = e3: r × n_b = (0, -r_x, 0), so 1/μ gains r_x²/J_yy (1.3 %)."""
    p = replace(PlantParams(), attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
    f = p.m_Q * p.g
    plant = Plant(p, drop_state(p), integrator="rk4")
    for _ in range(300):
        plant.step_torque(1e-3, f, (0.0, 0.0, 0.0))
    jerk = plant.cable_events[0]
    v_r = _analytic_drop(p, f)["v_r"]
    mu = reduced_mass_along_line(p, E3, np.eye(3))
    assert 1.0 / mu == pytest.approx(1 / p.m_L + 1 / p.m_Q + 0.01**2 / p.J[1, 1], rel=1e-14)
    loss = jerk.energy_before - jerk.energy_after
    assert loss == pytest.approx(0.5 * mu * v_r**2, rel=1e-9)
    assert jerk.impulse == pytest.approx(mu * v_r, rel=1e-9)
    point_mass_loss = 0.5 * p.m_Q * p.m_L / p.m_T * v_r**2
    assert abs(loss - point_mass_loss) > 1e-2 * loss               # the lever term matters
    assert plant.state().omega_frd[1] < -0.1                        # and the jerk pitches it


def test_that_with_restitution_the_cable_bounces_losing_1_minus_e2_then_stays_taut():
    e = 0.5
    p = replace(PlantParams(), cable_restitution=e)
    f = p.m_Q * p.g
    plant = Plant(p, drop_state(p), integrator="rk4")
    for _ in range(2000):
        plant.step_torque(1e-3, f, (0.0, 0.0, 0.0))
    events = plant.cable_events
    v_r = _analytic_drop(p, f)["v_r"]
    mu = p.m_Q * p.m_L / p.m_T
    first = events[0]
    assert first.kind == "bounce"
    assert first.energy_before - first.energy_after == pytest.approx(
        0.5 * (1 - e * e) * mu * v_r**2, rel=1e-9)
    assert first.impulse == pytest.approx((1 + e) * mu * v_r, rel=1e-9)
    kinds = [ev.kind for ev in events]
    assert kinds == ["bounce"] * (len(kinds) - 1) + ["taut"]       # bounces, then holds
    assert 3 <= len(kinds) <= 12                                    # geometric, not Zeno
    assert all(ev.energy_after <= ev.energy_before for ev in events)
    impulses = [ev.impulse for ev in events]
    assert all(b < a for a, b in zip(impulses, impulses[1:]))       # rebounds die out
    assert plant.cable_taut


def _swing_drop(integrator: str, dt: float, *, phase: float = 0.0, duration: float = 0.6
                ) -> np.ndarray:
    """Load released 0.2 m inside the length on a cable line 30° from vertical, 1 cm
    offset, quad holding m_Q g: falls, jerks, swings. The first step is phase·dt long."""
    p = replace(PlantParams(), attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
    th = math.radians(30.0)
    q = np.array([math.sin(th), 0.0, math.cos(th)])
    s_t = taut_state(p, p_L_ned=np.array([0.0, 0.0, -1.0]), q=q)
    plant = Plant(p, replace(s_t, p_L_ned=s_t.p_L_ned - 0.2 * q, cable_taut=False,
                             tension_n=0.0), integrator=integrator)
    f = p.m_Q * p.g
    if phase:
        plant.step_torque(phase * dt, f, (0.0, 0.0, 0.0))
    while duration - plant.t > 1e-12:
        plant.step_torque(min(dt, duration - plant.t), f, (0.0, 0.0, 0.0))
    assert [e.kind for e in plant.cable_events] == ["taut"]
    s = plant.state()
    return np.concatenate([s.p_L_ned, s.v_L_ned, s.p_Q_ned, s.omega_frd])


@pytest.mark.parametrize(("integrator", "order"), [("rk4", 4), ("rk2", 2)])
def test_that_the_jerk_is_located_so_the_drop_converges_at_the_integrator_order(
        integrator, order):
    """Without event location a jerk resolved at step boundaries makes the error O(dt);
    located inside the step, the error keeps the integrator's order and does not depend
    on where the step boundaries fall (phase 0.37 of a step)."""
    ref = _swing_drop("rk4", 1.25e-4)
    err = {dt: float(np.abs(_swing_drop(integrator, dt) - ref).max()) for dt in (2e-3, 1e-3)}
    ratio = err[2e-3] / err[1e-3]
    assert 0.7 * 2**order < ratio < 1.3 * 2**order
    shifted = float(np.abs(_swing_drop(integrator, 1e-3, phase=0.37) - ref).max())
    assert shifted < 1.2 * err[1e-3] + 1e-12
