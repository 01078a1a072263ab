"""Plant physics: hover equilibrium, DESIGN eqs (3) and (5), attachment offset, pendulum
period, slack and re-taut. Analytic references are derived in each test's docstring."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from sim_bridge.plant import Plant, PlantParams
from sim_bridge.plant.bench import invariants
from sim_bridge.plant.dynamics import I_TENSION, make_derivative
from sim_bridge.plant.equilibrium import taut_state
from sim_bridge.plant.state import rotation_from_quat

E3 = np.array([0.0, 0.0, 1.0])
INTEGRATORS = ("rk4", "rk2")


def _pack(s) -> list:
    return (s.p_Q_ned.tolist() + s.v_Q_ned.tolist() + s.quat_wxyz.tolist()
            + s.omega_frd.tolist() + s.p_L_ned.tolist() + s.v_L_ned.tolist())


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_that_hover_with_m_T_g_and_zero_torque_stays_put_for_2_s(integrator):
    p = PlantParams()
    s0 = Plant.hover_state(p, np.array([1.0, -2.0, -1.0]), yaw=0.7)
    assert s0.tension_n == pytest.approx(p.m_L * p.g, rel=1e-15)
    assert s0.motor_thrust_n.sum() == pytest.approx(p.m_T * p.g, rel=1e-15)
    plant = Plant(p, s0, integrator=integrator)
    for _ in range(2000):
        plant.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
    s = plant.state()
    assert s.t == pytest.approx(2.0, abs=1e-9)
    for name in ("p_Q_ned", "v_Q_ned", "omega_frd", "p_L_ned", "v_L_ned"):
        assert np.abs(getattr(s, name) - getattr(s0, name)).max() < 1e-9, name
    assert np.abs(s.R_ned_frd - s0.R_ned_frd).max() < 1e-9
    assert s.cable_taut
    assert s.tension_n == pytest.approx(p.m_L * p.g, rel=1e-9)


def test_that_hover_through_the_rate_loop_and_30ms_motors_stays_put():
    p = PlantParams()
    s0 = Plant.hover_state(p, np.array([0.0, 0.0, -1.0]))
    plant = Plant(p, s0, integrator="rk2")
    u = p.throttle_for(p.m_T * p.g)
    for _ in range(2000):
        plant.step_rates(1e-3, (0.0, 0.0, 0.0), u)
    s = plant.state()
    assert np.abs(s.p_Q_ned - s0.p_Q_ned).max() < 1e-9
    assert np.abs(s.p_L_ned - s0.p_L_ned).max() < 1e-9
    assert np.abs(s.omega_frd).max() < 1e-9
    assert plant.thrust_applied_n == pytest.approx(p.m_T * p.g, rel=1e-12)
    assert not plant.saturated


unit = st.floats(-1.0, 1.0)
vec3 = st.tuples(unit, unit, unit)


@settings(max_examples=60, deadline=None)
@given(qv=vec3, quat=st.tuples(unit, unit, unit, unit), w=vec3, wl=vec3, vl=vec3, delta=vec3,
       f=st.floats(0.0, 6.0), m=vec3)
def test_that_accelerations_match_design_eqs_3_and_5_at_random_states(qv, quat, w, wl, vl,
                                                                       delta, f, m):
    """While taut (T > 0), with r = 0, no drag:
    (3) m_T(v̇_L - g e3) = -m_Q l|ω_L|² q + Π∥_q(F + RΔ) and
    (5) ω̇_L = -(1/(m_Q l)) q × Π⊥_q(F + RΔ), F = -f R e3 (1), ω̇_L = q × (a_L - a_Q)/l."""
    q = np.array(qv) + np.array([0.0, 0.0, 1.5])
    q /= np.linalg.norm(q)
    qq = np.array(quat) + np.array([1.2, 0.0, 0.0, 0.0])
    p = PlantParams(m_Q=0.37, m_L=0.11, cable_length=0.8,
                    disturbance_frd=0.3 * np.array(delta))
    omega_L = 3.0 * np.array(wl)
    omega_L -= q * (q @ omega_L)
    s = taut_state(p, p_L_ned=np.array([0.2, 0.1, -1.0]), q=q, R_ned_frd=rotation_from_quat(qq),
                   omega_frd=5.0 * np.array(w), v_L_ned=np.array(vl), omega_L=omega_L)
    d = make_derivative(p)(_pack(s), f, *(0.01 * np.array(m)).tolist(), True)
    a_Q, a_L = np.array(d[3:6]), np.array(d[16:19])
    R = s.R_ned_frd
    F = -f * R @ E3                                                      # (1)
    FD = F + R @ p.disturbance_frd
    l, m_Q, m_T = p.cable_length, p.m_Q, p.m_T
    a_L_design = p.g * E3 + (-m_Q * l * (omega_L @ omega_L) * q + q * (q @ FD)) / m_T   # (3)
    perp = -np.cross(q, np.cross(q, FD))
    wdot_L_design = -np.cross(q, perp) / (m_Q * l)                                       # (5)
    wdot_L = np.cross(q, a_L - a_Q) / l
    T_design = p.m_L / m_T * (m_Q * l * omega_L @ omega_L - q @ FD)
    assume(T_design > 1e-9)                  # (3), (5) hold while taut; slack tested below
    assert np.abs(a_L - a_L_design).max() < 1e-11
    assert np.abs(wdot_L - wdot_L_design).max() < 1e-11
    assert d[I_TENSION] == pytest.approx(T_design, rel=1e-12, abs=1e-13)


@settings(max_examples=40, deadline=None)
@given(qv=vec3, quat=st.tuples(unit, unit, unit, unit), w=vec3, wl=vec3, r=vec3, f=st.floats(0, 6))
def test_that_with_an_offset_newton_euler_and_the_constraint_hold(qv, quat, w, wl, r, f):
    """Residuals of the module's equations with r != 0, from numpy: load and quad Newton,
    Euler J ω̇ = -ω × Jω + M + r × Rᵀ T n, and n·(a_L - p̈_A) + |ḋ|²/l = 0 (C̈ = 0).
    """
    q = np.array(qv) + np.array([0.0, 0.0, 1.5])
    q /= np.linalg.norm(q)
    p = PlantParams(J=np.array([[3e-4, 1e-5, -2e-5], [1e-5, 3.2e-4, 0.0], [-2e-5, 0.0, 5e-4]]),
                    attachment_offset_frd=0.03 * np.array(r) + np.array([0.0, 0.0, 1e-3]),
                    disturbance_frd=np.array([0.02, -0.015, 0.01]))
    R = rotation_from_quat(np.array(quat) + np.array([1.2, 0.0, 0.0, 0.0]))
    wl_ = 3.0 * np.cross(q, np.array(wl))
    s = taut_state(p, p_L_ned=np.zeros(3), q=q, R_ned_frd=R, omega_frd=6.0 * np.array(w),
                   omega_L=wl_)
    M = np.array([1e-3, -2e-3, 5e-4])
    d = make_derivative(p)(_pack(s), f, *M.tolist(), True)
    T = max(d[I_TENSION], 0.0)
    a_Q, wd, a_L = np.array(d[3:6]), np.array(d[10:13]), np.array(d[16:19])
    rr, om, J = p.attachment_offset_frd, s.omega_frd, p.J
    p_A = s.p_Q_ned + R @ rr
    n = (s.p_L_ned - p_A) / np.linalg.norm(s.p_L_ned - p_A)
    assert np.linalg.norm(s.p_L_ned - p_A) == pytest.approx(p.cable_length, rel=1e-14)
    np.testing.assert_allclose(p.m_L * a_L, p.m_L * p.g * E3 - T * n, atol=1e-12)
    np.testing.assert_allclose(p.m_Q * a_Q, p.m_Q * p.g * E3 - f * R @ E3
                               + R @ p.disturbance_frd + T * n, atol=1e-12)
    np.testing.assert_allclose(J @ wd, -np.cross(om, J @ om) + M + np.cross(rr, R.T @ (T * n)),
                               atol=1e-12)
    if d[I_TENSION] > 0.0:
        ddot = s.v_L_ned - s.v_Q_ned - R @ np.cross(om, rr)
        pA_dd = a_Q + R @ np.cross(wd, rr) + R @ np.cross(om, np.cross(om, rr))
        assert n @ (a_L - pA_dd) + ddot @ ddot / p.cable_length == pytest.approx(0.0, abs=1e-10)


def test_that_a_forward_attachment_offset_pitches_the_nose_down_as_derived():
    """Level, at rest, f = m_T g, M = 0, r = (r_x, 0, 0): torque r × (T e3) = (0, -r_x T, 0),
    α_y = -r_x T/J_y; the attachment point then accelerates down by r_x² T/J_y, so the
    constraint a_Lz = a_Az gives T = m_T g / (m_Q (1/m_L + 1/m_Q + r_x²/J_y)) < m_L g."""
    rx = 0.01
    p = PlantParams(attachment_offset_frd=np.array([rx, 0.0, 0.0]))
    s = taut_state(p, p_L_ned=np.zeros(3), q=E3)
    d = make_derivative(p)(_pack(s), p.m_T * p.g, 0.0, 0.0, 0.0, True)
    Jy = p.J[1, 1]
    T = p.m_T * p.g / (p.m_Q * (1 / p.m_L + 1 / p.m_Q + rx * rx / Jy))
    assert d[I_TENSION] == pytest.approx(T, rel=1e-13)
    assert d[11] == pytest.approx(-rx * T / Jy, rel=1e-13)
    assert d[10] == pytest.approx(0.0, abs=1e-14) and d[12] == pytest.approx(0.0, abs=1e-14)


def test_that_the_offset_hover_needs_a_counter_torque_and_holds_with_it():
    """hover_state balances M = -r × Rᵀ(m_L g e3) = (0, r_x m_L g, 0) with the front motors
    (1, 3); with that torque the state stays put, without it the nose drops."""
    rx = 0.01
    p = PlantParams(attachment_offset_frd=np.array([rx, 0.0, 0.0]))
    s0 = Plant.hover_state(p, np.array([0.0, 0.0, -1.0]))
    m1, m2, m3, m4 = s0.motor_thrust_n
    a = p.arm_length / math.sqrt(2.0)
    assert m1 == pytest.approx(m3) and m2 == pytest.approx(m4) and m1 > m2
    assert a * (m1 - m2 + m3 - m4) == pytest.approx(rx * p.m_L * p.g, rel=1e-12)
    held = Plant(p, s0, integrator="rk4")
    free = Plant(p, s0, integrator="rk4")
    for _ in range(1000):
        held.step_torque(1e-3, p.m_T * p.g, (0.0, rx * p.m_L * p.g, 0.0))
        free.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
    sh, sf = held.state(), free.state()
    assert np.abs(sh.p_Q_ned - s0.p_Q_ned).max() < 1e-9
    assert np.abs(sh.omega_frd).max() < 1e-9
    assert sf.omega_frd[1] < -1.0                        # pitching nose-down, FRD y
    rates = Plant(p, s0, integrator="rk2")              # the preloaded rate integrator holds it
    for _ in range(1000):
        rates.step_rates(1e-3, (0.0, 0.0, 0.0), p.throttle_for(p.m_T * p.g))
    assert np.abs(rates.state().omega_frd).max() < 1e-9
    assert rates.rate_integrator[1] == pytest.approx(rx * p.m_L * p.g / p.J[1, 1], rel=1e-9)


def _period_from_zero_crossings(t: np.ndarray, x: np.ndarray) -> float:
    idx = np.nonzero((x[:-1] < 0.0) & (x[1:] >= 0.0))[0]
    tc = t[idx] - x[idx] * (t[idx + 1] - t[idx]) / (x[idx + 1] - x[idx])
    return float(np.mean(np.diff(tc)))


@pytest.mark.parametrize(("integrator", "rel_tol"), [("rk4", 5e-7), ("rk2", 1e-5)])
def test_that_the_small_oscillation_period_matches_the_two_body_pendulum(integrator, rel_tol):
    """r = 0, level quad, constant thrust f = m_T g: the total external force is zero, so the
    CoM is fixed, and d = p_L - p_Q obeys μ d̈ = μ (f/m_Q) e3 - T n (μ = m_Q m_L/m_T): a
    pendulum in gravity f/m_Q = m_T g/m_Q, i.e. T₀ = 2π sqrt(m_Q l/(m_T g)) (also from (5)).
    Amplitude θ₀ = 0.02 rad adds the factor (1 + θ₀²/16)."""
    p = PlantParams()
    th0 = 0.02
    s0 = taut_state(p, p_L_ned=np.zeros(3), q=np.array([math.sin(th0), 0.0, math.cos(th0)]))
    plant = Plant(p, s0, integrator=integrator)
    ts, xs = [], []
    for _ in range(4000):
        plant.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
        s = plant.state()
        ts.append(s.t)
        xs.append(s.q[0])
    period = _period_from_zero_crossings(np.array(ts), np.array(xs))
    expected = 2 * math.pi * math.sqrt(p.m_Q * p.cable_length / (p.m_T * p.g)) * (1 + th0**2 / 16)
    assert period == pytest.approx(expected, rel=rel_tol)
    assert np.abs(plant.state().R_ned_frd - np.eye(3)).max() < 1e-12


def test_that_a_load_thrown_up_goes_slack_and_flies_free():
    """Load 0.2 m above the quad's level (cable pointing up) moving up at 1 m/s: the taut
    tension (m_L/m_T)(m_Q l|ω_L|² - q·F) is negative (q·F > 0), so the cable goes slack and
    the load follows the free parabola p_L(t) = p0 + v0 t + g t² e3 / 2."""
    p = PlantParams()
    q = np.array([0.9, 0.0, -0.4])
    s0 = taut_state(p, p_L_ned=np.zeros(3), q=q, v_L_ned=np.array([0.0, 0.0, -1.0]),
                    omega_L=np.cross(q, np.array([0.0, 0.0, -1.0])) / p.cable_length)
    assert s0.tension_n == 0.0
    plant = Plant(p, s0, integrator="rk4")
    for _ in range(100):
        plant.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
        assert not plant.cable_taut
    s = plant.state()
    assert s.tension_n == 0.0 and not s.cable_taut
    t = s.t
    np.testing.assert_allclose(s.p_L_ned, s0.p_L_ned + s0.v_L_ned * t + 0.5 * p.g * t * t * E3,
                               atol=1e-12)


@pytest.mark.parametrize("offset", [(0.0, 0.0, 0.0), (0.01, -0.005, 0.002)])
def test_that_the_re_taut_jerk_conserves_momentum_and_restores_the_cable(offset):
    """g = 0, no inputs. Slack start: load 0.3 m from the attachment point, moving away at
    2 m/s (and 0.1 m/s sideways). The re-taut impulse acts along the cable line, so linear
    momentum is unchanged; it is perfectly inelastic, so kinetic energy drops; afterwards
    |p_L - p_A| = l and the cable stays taut. Angular momentum about the CoM jumps only by the
    O(dt) error of resolving the event at the step boundary (the position projection of a
    gap of up to |v_r| dt; event location is issue #3) and is then conserved."""
    p = PlantParams(g=0.0, attachment_offset_frd=np.array(offset))
    s_t = taut_state(p, p_L_ned=np.zeros(3), q=E3, motor_thrust_n=np.zeros(4))
    s0 = replace(s_t, p_L_ned=s_t.p_L_ned - 0.2 * E3, v_L_ned=np.array([0.1, 0.0, 2.0]),
                 cable_taut=False, tension_n=0.0)
    plant = Plant(p, s0, integrator="rk4")
    inv0 = invariants(p, s0)
    inv_jerk = None
    for _ in range(300):
        plant.step_torque(1e-3, 0.0, (0.0, 0.0, 0.0))
        if plant.cable_taut and inv_jerk is None:
            inv_jerk = invariants(p, plant.state())
        assert plant.cable_taut == (inv_jerk is not None)
    s = plant.state()
    inv = invariants(p, s)
    np.testing.assert_allclose(inv["P"], inv0["P"], atol=1e-15)
    assert np.linalg.norm(inv_jerk["H"] - inv0["H"]) < 1e-3 * np.linalg.norm(inv0["H"])
    np.testing.assert_allclose(inv["H"], inv_jerk["H"], atol=1e-13)
    assert inv["E"] < 0.9 * inv0["E"]
    p_A = s.p_Q_ned + s.R_ned_frd @ p.attachment_offset_frd
    assert np.linalg.norm(s.p_L_ned - p_A) == pytest.approx(p.cable_length, abs=1e-12)
    assert s.tension_n > 0.0


@pytest.mark.parametrize("integrator", INTEGRATORS)
def test_that_attitude_kinematics_6_give_the_exact_rotation_for_a_principal_axis_spin(integrator):
    """Ṙ = R[ω]^ (6) with constant ω = w e3 (a principal axis, torque-free, r = 0 so the
    cable exerts no torque): R(t) = R0 Rz(w t); positive FRD yaw turns the nose north->east."""
    p = PlantParams()
    w = 3.0
    s0 = replace(Plant.hover_state(p, np.array([0.0, 0.0, -1.0])), omega_frd=np.array([0, 0, w]))
    plant = Plant(p, s0, integrator=integrator)
    for _ in range(500):
        plant.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
    th = w * 0.5
    Rz = np.array([[math.cos(th), -math.sin(th), 0.0], [math.sin(th), math.cos(th), 0.0],
                   [0.0, 0.0, 1.0]])
    tol = 1e-12 if integrator == "rk4" else 1e-6
    assert np.abs(plant.state().R_ned_frd - Rz).max() < tol
    assert (plant.state().R_ned_frd @ np.array([1.0, 0.0, 0.0]))[1] > 0.9    # nose east-ish
