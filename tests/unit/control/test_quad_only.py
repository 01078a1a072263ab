"""Quad-only baseline (companion.control.quad_only): equilibrium, error signs, closed form, feedforward."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.control.quad_only import QuadOnlyController
from companion.control.types import ControlState, SlungLoadGains, VehicleModel

MODEL = VehicleModel(m_Q=0.21, m_L=0.05, cable_length=0.5, inertia_diag=(2.5e-4, 3.2e-4, 5.5e-4))
GAINS = SlungLoadGains(
    k_x=4.0, k_v=4.0, k_q=36.0, k_omega=12.0, k_R=6.0, k_omega_b=30.0, p=1.5, lam=(1.0, 1.2, 1.4),
    g_I=0.5, k_xI=0.5, k_qI=0.5, delta_max=0.5, force_floor=0.2,
)
KX, KV, KR, KWB = 3.0, 2.5, 5.0, 25.0
M_T, G, ELL = MODEL.m_T, MODEL.g, MODEL.cable_length
E3 = np.array([0.0, 0.0, 1.0])

fl = st.floats(min_value=-2.0, max_value=2.0, allow_nan=False)
v3 = st.tuples(fl, fl, fl).map(np.array)


def controller(law: str = "rate") -> QuadOnlyController:
    return QuadOnlyController(MODEL, GAINS, k_x=KX, k_v=KV, k_R=KR, k_omega_b=KWB, law=law)


def Rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def ref_at(x_L_d, yaw: float = 0.0, a_d=(0.0, 0.0, 0.0)) -> SimpleNamespace:
    P = np.zeros((7, 3))
    P[0], P[2] = x_L_d, a_d
    Y = np.zeros(7)
    Y[0] = yaw
    return SimpleNamespace(p_ned_derivs=P, yaw_derivs=Y)


def state(p_Q, v_Q=(0.0, 0.0, 0.0), R=None, omega=(0.0, 0.0, 0.0), p_L=None, v_L=(0.0, 0.0, 0.0),
          q=(0.0, 0.0, 1.0), omega_L=(0.0, 0.0, 0.0)) -> ControlState:
    p_Q = np.asarray(p_Q, float)
    p_L = p_Q + ELL * E3 if p_L is None else p_L
    return ControlState(0.0, p_L, v_L, q, omega_L, np.eye(3) if R is None else R, omega, p_Q, v_Q)


# ----------------------------------------------------------------------------- equilibrium


@pytest.mark.parametrize("law", ["rate", "torque"])
@pytest.mark.parametrize("yaw", [0.0, 0.9, -2.6])
@pytest.mark.parametrize("x_L_d", [(0.0, 0.0, -1.0), (1.3, -0.4, -2.2)])
def test_that_hover_under_the_reference_needs_thrust_mT_g_and_zero_rates(law, yaw, x_L_d):
    x_L_d = np.array(x_L_d)
    out = controller(law).update(state(x_L_d - ELL * E3, R=Rz(yaw)), ref_at(x_L_d, yaw), 0.01)
    assert out.thrust_n == pytest.approx(M_T * G, rel=1e-12)
    np.testing.assert_allclose(out.F_ned, -M_T * G * E3, rtol=0, atol=1e-12)
    np.testing.assert_allclose(out.omega_cmd_frd, 0.0, atol=1e-9)
    np.testing.assert_allclose(out.torque_frd, 0.0, atol=1e-9)
    np.testing.assert_allclose(out.omega_d_frd, 0.0, atol=1e-12)
    np.testing.assert_allclose(out.R_d_ned_frd, Rz(yaw), rtol=0, atol=1e-12)
    assert out.psi_att == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(out.e_x, 0.0, atol=1e-15)
    assert not out.force_floor_active


# ----------------------------------------------------------------------------- error signs


@pytest.mark.parametrize("law", ["rate", "torque"])
@pytest.mark.parametrize("delta", [0.05, 0.3])
def test_that_a_vehicle_displaced_plus_x_tilts_the_force_toward_minus_x(law, delta):
    x_L_d = np.array([0.2, 0.1, -1.5])
    out = controller(law).update(state(x_L_d - ELL * E3 + [delta, 0, 0]), ref_at(x_L_d), 0.01)
    np.testing.assert_allclose(out.F_ned, [-M_T * KX * delta, 0.0, -M_T * G], rtol=1e-12, atol=1e-12)
    thrust_dir = -np.asarray(out.R_d_ned_frd)[:, 2]  # thrust acts along −r3^d
    assert thrust_dir[0] < 0 and abs(thrust_dir[1]) < 1e-12
    assert out.thrust_n == pytest.approx(M_T * G, rel=1e-12)  # level vehicle: f = −F·e3
    w = out.omega_cmd_frd
    assert w[1] > 0 and abs(w[0]) < 1e-9 and abs(w[2]) < 1e-9  # pitch nose-up (FRD +y)
    if law == "torque":
        assert out.torque_frd[1] > 0 and abs(out.torque_frd[0]) < 1e-9


def test_that_a_vehicle_displaced_plus_y_rolls_left():
    x_L_d = np.array([0.0, 0.0, -1.5])
    out = controller().update(state(x_L_d - ELL * E3 + [0, 0.2, 0]), ref_at(x_L_d), 0.01)
    assert out.F_ned[1] == pytest.approx(-M_T * KX * 0.2, rel=1e-12)
    assert out.omega_cmd_frd[0] < 0 and abs(out.omega_cmd_frd[1]) < 1e-9


def test_that_a_vehicle_below_its_reference_asks_for_more_thrust():
    x_L_d = np.array([0.0, 0.0, -1.5])
    out = controller().update(state(x_L_d - ELL * E3 + [0, 0, 0.1]), ref_at(x_L_d), 0.01)  # NED: +z is down
    assert out.thrust_n == pytest.approx(M_T * (G + KX * 0.1), rel=1e-12)


def test_that_a_velocity_error_is_damped():
    x_L_d = np.array([0.0, 0.0, -1.5])
    out = controller().update(state(x_L_d - ELL * E3, v_Q=(0.4, -0.2, 0.0)), ref_at(x_L_d), 0.01)
    np.testing.assert_allclose(out.F_ned, [-M_T * KV * 0.4, M_T * KV * 0.2, -M_T * G], rtol=1e-12, atol=1e-12)


# ----------------------------------------------------------------------------- closed form


@given(v3, v3, v3, v3, st.floats(min_value=-3.0, max_value=3.0), v3)
def test_that_the_force_is_the_vehicle_pd_law_with_total_mass(x_L_d, dx, dv, a_d, yaw, rv):
    # F = m_T(−k_x e_x − k_v e_v + ẍ_Q^d − g e3), e_x = x_Q − (x_L^d − ℓ e3); f = −F·R e3
    a = np.linalg.norm(rv) * 0.5
    K = np.array([[0, -rv[2], rv[1]], [rv[2], 0, -rv[0]], [-rv[1], rv[0], 0]]) * 0.5
    R = np.eye(3) + (math.sin(a) / a * K + (1 - math.cos(a)) / a**2 * K @ K if a > 1e-9 else K)
    p_Q = x_L_d - ELL * E3 + dx
    out = controller().update(state(p_Q, v_Q=dv, R=R), ref_at(x_L_d, yaw, a_d * 0.5), 0.01)
    F = M_T * (-KX * dx - KV * dv + a_d * 0.5 - G * E3)
    np.testing.assert_allclose(out.F_ned, F, rtol=0, atol=1e-12)
    assert out.thrust_n == pytest.approx(-float(F @ R[:, 2]), abs=1e-12)


@given(v3, v3, v3)
def test_that_the_load_state_does_not_enter_the_command(dp_L, v_L, w):
    # The baseline treats the load as a disturbance: only diagnostics see it.
    x_L_d = np.array([0.1, -0.3, -1.2])
    p_Q = x_L_d - ELL * E3 + [0.05, -0.02, 0.01]
    q = np.array([0.2, -0.1, 1.0]) / np.linalg.norm([0.2, -0.1, 1.0])
    wL = np.cross(q, w)
    c = controller("torque")
    base = c.update(state(p_Q, R=Rz(0.2), omega=(0.1, 0.0, -0.1)), ref_at(x_L_d), 0.01)
    swung = c.update(state(p_Q, R=Rz(0.2), omega=(0.1, 0.0, -0.1), p_L=x_L_d + dp_L, v_L=v_L, q=q, omega_L=wL),
                     ref_at(x_L_d), 0.01)
    for name in ("thrust_n", "omega_cmd_frd", "torque_frd", "F_ned", "R_d_ned_frd", "omega_d_frd"):
        np.testing.assert_array_equal(getattr(swung, name), getattr(base, name))
    np.testing.assert_allclose(swung.e_x, dp_L, atol=1e-15)  # diagnostics: load error
    np.testing.assert_allclose(swung.e_q, np.cross(E3, q), atol=1e-15)  # e_q = q^d × q, q^d = e3
    np.testing.assert_allclose(swung.e_omega, wL, atol=1e-15)
    np.testing.assert_array_equal(swung.q_d, E3)
    np.testing.assert_array_equal(swung.delta_hat_frd, np.zeros(3))


def test_that_an_unknown_law_is_rejected_naming_it():
    with pytest.raises(ValueError, match="'pid'"):
        QuadOnlyController(MODEL, GAINS, k_x=KX, k_v=KV, k_R=KR, k_omega_b=KWB, law="pid")


# ----------------------------------------------------------------------------- feedforward


def reference_derivs(t: float):
    """x_L^d(t) = (sin 0.8t, 0.5 sin 1.6t, −1.5 + 0.3 cos 0.8t), derivatives 0..6; ψ = 0.4 + 0.3 t."""
    out = []
    for k in range(7):
        ph = k * math.pi / 2
        out.append([0.8**k * math.sin(0.8 * t + ph), 0.5 * 1.6**k * math.sin(1.6 * t + ph),
                    0.3 * 0.8**k * math.cos(0.8 * t + ph) + (-1.5 if k == 0 else 0.0)])
    return np.array(out)


def ref_t(t: float) -> SimpleNamespace:
    return SimpleNamespace(p_ned_derivs=reference_derivs(t), yaw_derivs=np.array([0.4 + 0.3 * t, 0.3, 0, 0, 0, 0, 0.0]))


def model_rhs(t, y):
    """The closed-loop model the controller's jets assume: ẍ_Q = ẍ_Q^d − k_x e_x − k_v e_v."""
    D = reference_derivs(t)
    xd = D[0] - ELL * E3
    return np.concatenate([y[3:], D[2] - KX * (y[:3] - xd) - KV * (y[3:] - D[1])])


def rk4(t, y, h):
    k1 = model_rhs(t, y)
    k2 = model_rhs(t + h / 2, y + h / 2 * k1)
    k3 = model_rhs(t + h / 2, y + h / 2 * k2)
    k4 = model_rhs(t + h, y + h * k3)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_that_the_desired_rate_matches_finite_differences_of_R_d_along_the_model():
    t0, h, sub = 0.7, 1e-3, 8
    y0 = np.concatenate([reference_derivs(t0)[0] - ELL * E3 + [0.3, -0.2, 0.15], [0.4, 0.1, -0.3]])
    ys = {0: y0}
    for sgn in (1, -1):
        y = y0.copy()
        for i in range(1, 3):
            for j in range(sub):
                y = rk4(t0 + sgn * ((i - 1) * h + j * h / sub), y, sgn * h / sub)
            ys[sgn * i] = y
    c = controller()
    outs = {i: c.update(state(y[:3], v_Q=y[3:], R=Rz(0.3)), ref_t(t0 + i * h), 0.01) for i, y in ys.items()}
    Rd = {i: np.asarray(o.R_d_ned_frd) for i, o in outs.items()}
    dRd = (-Rd[2] + 8 * Rd[1] - 8 * Rd[-1] + Rd[-2]) / (12 * h)
    W = Rd[0].T @ dRd
    w_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
    assert np.linalg.norm(w_fd) > 0.1  # a non-trivial check
    np.testing.assert_allclose(outs[0].omega_d_frd, w_fd, rtol=0, atol=1e-8)
    # flying at R = R_d, the rate law commands exactly the feedforward ω_b^d
    on = c.update(state(y0[:3], v_Q=y0[3:], R=Rd[0]), ref_t(t0), 0.01)
    assert on.psi_att == pytest.approx(0.0, abs=1e-14)
    np.testing.assert_allclose(on.omega_cmd_frd, outs[0].omega_d_frd, rtol=0, atol=1e-9)
    # and the force's own derivative: Ḟ = m_T (d/dt of the model acceleration)
    F = {i: np.asarray(o.F_ned) for i, o in outs.items()}
    F_fd = (-F[2] + 8 * F[1] - 8 * F[-1] + F[-2]) / (12 * h)
    D0 = reference_derivs(t0)
    acc = model_rhs(t0, y0)[3:]
    F_dot = M_T * (D0[3] - KX * (y0[3:] - D0[1]) - KV * (acc - D0[2]))
    np.testing.assert_allclose(F_fd, F_dot, rtol=0, atol=1e-8)
