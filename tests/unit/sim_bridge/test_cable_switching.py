"""Cable switching: the jerk against its closed form in free space (property test), the
taut -> slack switch located inside the step, and no chattering or freezing at the switch.

Free space (g = 0, no thrust, ω = 0): while slack both bodies move in straight lines, so
the gap vector d(t) = d0 + u t (u = v_L - v_A, R constant) reaches |d| = l + BAND at the
positive root of a quadratic; there n = d/|d|, v_r = n·u and the jerk must remove
½ (1 - e²) μ v_r² of kinetic energy with the impulse (1 + e) μ v_r, μ the reduced mass
along the line with the lever term (sim_bridge/plant/contact.py), and conserve linear and
angular momentum (equal and opposite impulses on one line). A rebound slower than
REST_SPEED is absorbed (e -> 0).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.plant import Plant, PlantParams, PlantState, rotation_from_quat
from sim_bridge.plant.bench import invariants, reduced_mass_along_line
from sim_bridge.plant.equilibrium import taut_state
from sim_bridge.plant.impacts import BAND, REST_SPEED

unit = st.floats(-1.0, 1.0)
vec3 = st.tuples(unit, unit, unit)


def _angular_momentum_about_origin(p: PlantParams, s: PlantState) -> np.ndarray:
    return (p.m_Q * np.cross(s.p_Q_ned, s.v_Q_ned) + p.m_L * np.cross(s.p_L_ned, s.v_L_ned)
            + s.R_ned_frd @ (p.J @ s.omega_frd))


@settings(max_examples=60, deadline=None)
@given(r=vec3, quat=st.tuples(unit, unit, unit, unit), d_dir=vec3, u_perp=vec3, v_Q=vec3,
       v_out=st.floats(0.05, 3.0), dist0=st.floats(0.05, 0.45), e=st.floats(0.0, 0.9))
def test_that_the_free_space_jerk_matches_its_closed_form(r, quat, d_dir, u_perp, v_Q, v_out,
                                                          dist0, e):
    p = PlantParams(g=0.0, attachment_offset_frd=0.03 * np.array(r), cable_restitution=e)
    R = rotation_from_quat(np.array(quat) + np.array([1.5, 0.0, 0.0, 0.0]))
    n0 = np.array(d_dir) + np.array([0.0, 0.0, 1.5])
    n0 /= np.linalg.norm(n0)
    u = v_out * n0 + np.array(u_perp) - n0 * (n0 @ np.array(u_perp))   # separating
    p_Q = np.array([0.3, -0.2, -2.0])
    p_A = p_Q + R @ p.attachment_offset_frd
    s0 = PlantState(t=0.0, p_Q_ned=p_Q, v_Q_ned=np.array(v_Q), R_ned_frd=R,
                    omega_frd=np.zeros(3), p_L_ned=p_A + dist0 * n0,
                    v_L_ned=np.array(v_Q) + u, motor_thrust_n=np.zeros(4), cable_taut=False,
                    tension_n=0.0)
    # |d0 + u t| = l + BAND, d0 = dist0 n0: positive root
    L = p.cable_length + BAND
    a, b, c = u @ u, 2.0 * dist0 * (n0 @ u), dist0**2 - L * L
    t_e = (-b + math.sqrt(b * b - 4.0 * a * c)) / (2.0 * a)
    n = (dist0 * n0 + u * t_e) / L
    v_r = float(n @ u)
    mu = reduced_mass_along_line(p, n, R)
    e_eff = e if e * v_r >= REST_SPEED else 0.0
    plant = Plant(p, s0, integrator="rk4")
    before = invariants(p, s0)
    H0 = _angular_momentum_about_origin(p, s0)
    dt = 1e-3
    while not plant.cable_events:
        plant.step_torque(dt, 0.0, (0.0, 0.0, 0.0))
        assert plant.t < 20.0
    jerk = plant.cable_events[0]
    assert jerk.kind == ("bounce" if e_eff > 0.0 else "taut")
    assert jerk.t == pytest.approx(t_e, abs=1e-10)
    assert jerk.energy_before == pytest.approx(before["E"], rel=1e-12)
    assert jerk.energy_before - jerk.energy_after == pytest.approx(
        0.5 * (1.0 - e_eff**2) * mu * v_r**2, rel=1e-7, abs=1e-15)
    assert jerk.impulse == pytest.approx((1.0 + e_eff) * mu * v_r, rel=1e-7)
    after = plant.state()
    np.testing.assert_allclose(invariants(p, after)["P"], before["P"], rtol=0, atol=1e-14)
    H_scale = float(np.linalg.norm(H0)) + p.m_T * 3.0
    np.testing.assert_allclose(_angular_momentum_about_origin(p, after), H0, rtol=0,
                               atol=1e-9 * H_scale)


def _whirl(integrator: str, dt: float, phase: float = 0.0, duration: float = 1.0):
    """Load swung up from hanging at 4.5 m/s tangential (ω_L = 9 rad/s), quad at m_T g:
    the tension falls as the load climbs and goes negative at ~110° (slack, ballistic),
    then the cable jerks taut again."""
    p = PlantParams()
    s0 = taut_state(p, p_L_ned=np.array([0.0, 0.0, -1.0]), q=np.array([0.0, 0.0, 1.0]),
                    omega_L=np.array([0.0, 9.0, 0.0]))
    plant = Plant(p, s0, integrator=integrator)
    f = p.m_T * p.g
    if phase:
        plant.step_torque(phase * dt, f, (0.0, 0.0, 0.0))
    while duration - plant.t > 1e-12:
        plant.step_torque(min(dt, duration - plant.t), f, (0.0, 0.0, 0.0))
    return plant


@pytest.mark.parametrize(("integrator", "tol"), [("rk4", 1e-8), ("rk2", 2e-5)])
def test_that_going_slack_is_located_where_the_tension_crosses_zero(integrator, tol):
    """The slack time does not depend on the step size or on where the step boundaries
    fall beyond the integrator's error (a step-boundary switch would scatter by ~dt)."""
    ref = _whirl("rk4", 1e-4).cable_events
    assert [e.kind for e in ref] == ["slack", "taut"]
    for dt, phase in ((1e-3, 0.0), (1e-3, 0.37), (5e-4, 0.0)):
        events = _whirl(integrator, dt, phase).cable_events
        assert [e.kind for e in events] == ["slack", "taut"]
        assert events[0].t == pytest.approx(ref[0].t, abs=tol)
        assert events[1].t == pytest.approx(ref[1].t, abs=tol)
    slack = ref[0]
    assert slack.impulse == 0.0 and slack.energy_after == slack.energy_before


def test_that_after_going_slack_the_load_flies_inside_the_length_without_re_tautening():
    p = PlantParams()
    plant = _whirl("rk4", 1e-3, duration=0.2)
    t_slack = None
    while t_slack is None:
        plant.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
        if plant.cable_events:
            t_slack = plant.cable_events[0].t
    s = plant.state()
    d = s.p_L_ned - s.p_Q_ned
    assert np.linalg.norm(d) < p.cable_length                   # inside, moving ballistic
    assert not plant.cable_taut and s.tension_n == 0.0
    for _ in range(50):                                          # no re-taut at the boundary
        plant.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
    assert len(plant.cable_events) == 1


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_that_a_load_thrown_over_the_top_switches_twice_not_at_every_step(integrator):
    """Cable 120° from hanging, swinging on: slack at once (T < 0 at the start), ballistic,
    one jerk, then a swinging pendulum: two switches in 2 s at any step size."""
    times = []
    for dt in (1e-3, 5e-4):
        p = replace(PlantParams(), attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
        th = math.radians(120.0)
        s0 = taut_state(p, p_L_ned=np.array([0.0, 0.0, -1.0]),
                        q=np.array([math.sin(th), 0.0, math.cos(th)]),
                        omega_L=np.array([0.0, 2.0, 0.0]))
        plant = Plant(p, s0, integrator=integrator)
        switches = 0
        taut = plant.cable_taut
        for _ in range(int(round(2.0 / dt))):
            plant.step_torque(dt, p.m_T * p.g, (0.0, 0.0, 0.0))
            switches += plant.cable_taut != taut
            taut = plant.cable_taut
        assert [e.kind for e in plant.cable_events] == ["slack", "taut"]
        assert switches == 2
        times.append([e.t for e in plant.cable_events])
    assert times[0][0] == 0.0
    assert times[0][1] == pytest.approx(times[1][1], abs=1e-6)


def test_that_a_slack_cable_at_its_length_and_separating_jerks_without_stalling():
    """Slack at gap 0 exactly, separating at 0.5 m/s (g = 0): the event is located BAND
    into the first step, the step still advances by dt and the cable is taut after."""
    p = PlantParams(g=0.0)
    s_t = taut_state(p, p_L_ned=np.zeros(3), q=np.array([0.0, 0.0, 1.0]),
                     motor_thrust_n=np.zeros(4))
    s0 = replace(s_t, v_L_ned=np.array([0.0, 0.0, 0.5]), cable_taut=False)
    plant = Plant(p, s0, integrator="rk2")
    plant.step_torque(1e-3, 0.0, (0.0, 0.0, 0.0))
    assert plant.t == pytest.approx(1e-3, abs=1e-18)
    assert [e.kind for e in plant.cable_events] == ["taut"]
    assert plant.cable_events[0].t == pytest.approx(BAND / 0.5, rel=1e-6)
    s = plant.state()
    np.testing.assert_allclose(s.v_L_ned, s.v_Q_ned, atol=1e-15)      # moving together
    for _ in range(100):
        plant.step_torque(1e-3, 0.0, (0.0, 0.0, 0.0))
    assert len(plant.cable_events) == 1 and plant.cable_taut


def test_that_a_cable_at_zero_tension_in_free_fall_never_switches():
    """Everything falling together (thrust 0) keeps T = 0 up to rounding: the band keeps
    a rounding-level slack from re-tautening at every step."""
    p = PlantParams()
    s0 = taut_state(p, p_L_ned=np.array([300.0, -200.0, -50.0]), q=np.array([0.3, 0.1, 0.9]),
                    v_L_ned=np.array([12.0, -7.0, 3.0]), motor_thrust_n=np.zeros(4))
    plant = Plant(p, s0, integrator="rk2")
    for _ in range(2000):
        plant.step_torque(1e-3, 0.0, (0.0, 0.0, 0.0))
    assert len(plant.cable_events) <= 1
    assert plant._hy.overflows == 0
