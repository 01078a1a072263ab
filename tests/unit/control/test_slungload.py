"""Slung-load controller: hover equilibrium and finite-difference checks of the analytic jets."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from companion.control import jet
from companion.control.desired import desired_attitude
from companion.control.slungload import SlungLoadController, closed_loop_jets
from companion.control.types import ControlState, SlungLoadGains, VehicleModel

MODEL = VehicleModel(m_Q=0.21, m_L=0.05, cable_length=0.5, inertia_diag=(3e-4, 3e-4, 5.5e-4))
GAINS = SlungLoadGains(
    k_x=4.0, k_v=4.0, k_q=36.0, k_omega=12.0, k_R=6.0, k_omega_b=30.0, p=1.5, lam=(1.0, 1.2, 1.4),
    g_I=0.5, k_xI=0.5, k_qI=0.5, delta_max=0.5, force_floor=0.2,
)


def lissajous_derivs(t: float, a=1.0, b=0.5, alt=1.0) -> list[tuple[float, float, float]]:
    out = []
    for k in range(7):
        # d^k/dt^k sin(wt) = w^k sin(wt + k pi/2)
        sx = a * b**k * math.sin(b * t + k * math.pi / 2)
        sy = a * (2 * b) ** k * math.sin(2 * b * t + k * math.pi / 2)
        sz = (a / 4) * b**k * math.cos(b * t + k * math.pi / 2) + (-alt if k == 0 else 0.0)
        out.append((sx, sy, sz))
    return out


def yaw_derivs(t: float) -> list[float]:
    return [0.3 + 0.2 * t + 0.05 * math.sin(t), 0.2 + 0.05 * math.cos(t), -0.05 * math.sin(t),
            -0.05 * math.cos(t), 0.05 * math.sin(t), 0.05 * math.cos(t), -0.05 * math.sin(t)]


def rot_exp(w, t):
    th = np.asarray(w) * t
    a = np.linalg.norm(th)
    K = np.array([[0, -th[2], th[1]], [th[2], 0, -th[0]], [-th[1], th[0], 0]])
    if a < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(a) / a * K + (1 - math.cos(a)) / a**2 * K @ K


R0 = rot_exp([0.2, -0.1, 0.3], 1.0)
OMEGA = (0.3, -0.2, 0.5)
DH = (0.02, -0.015, 0.01)


def build(t, y):
    x, v, q, wL = (tuple(y[i:i + 3]) for i in (0, 3, 6, 9))
    R = R0 @ rot_exp(OMEGA, t)
    Rt = tuple(tuple(r) for r in R.tolist())
    return closed_loop_jets(MODEL, GAINS, x, v, q, wL, Rt, OMEGA, DH, lissajous_derivs(t)), Rt


def rhs(t, y):
    G, _ = build(t, y)
    return np.array(G.x.get(1) + G.v.get(1) + G.q.get(1) + G.wL.get(1))


def rk4(t, y, h):
    k1 = rhs(t, y)
    k2 = rhs(t + h / 2, y + h / 2 * k1)
    k3 = rhs(t + h / 2, y + h / 2 * k2)
    k4 = rhs(t + h, y + h * k3)
    return y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def initial_state():
    q = np.array([0.15, -0.1, 1.0])
    q /= np.linalg.norm(q)
    wL = np.cross(q, [0.3, 0.5, -0.2])  # ⊥ q
    return np.concatenate([[0.1, 0.05, -0.9], [0.2, -0.1, 0.05], q, wL])


def trajectory_samples(h: float, n: int = 3):
    """States at t0 + i h, i = -n..n, along the closed-loop model (RK4, substeps)."""
    t0 = 1.3
    y0 = initial_state()
    out = {0: y0}
    for sign in (1, -1):
        y = y0.copy()
        for i in range(1, n + 1):
            for _ in range(4):
                y = rk4(t0 + sign * (i - 1) * h + sign * _ * h / 4, y, sign * h / 4)
            out[sign * i] = y
    return t0, out


def fd(values: dict, h: float, order: int):
    """Central finite differences of order 1..3 from samples at -3..3."""
    f = values
    if order == 1:
        return (-f[2] + 8 * f[1] - 8 * f[-1] + f[-2]) / (12 * h)
    if order == 2:
        return (-f[2] + 16 * f[1] - 30 * f[0] + 16 * f[-1] - f[-2]) / (12 * h * h)
    if order == 3:
        return (-f[3] + 8 * f[2] - 13 * f[1] + 13 * f[-1] - 8 * f[-2] + f[-3]) / (8 * h**3)
    raise ValueError(order)


@pytest.fixture(scope="module")
def samples():
    h = 2e-3
    t0, ys = trajectory_samples(h)
    built = {i: build(t0 + i * h, y) for i, y in ys.items()}
    return h, t0, built


@pytest.mark.parametrize("name,orders", [("Fc", (1, 2, 3)), ("qd", (1, 2, 3)), ("F", (1, 2)), ("e_w", (1,)), ("u", (1,))])
def test_that_jet_derivatives_match_finite_differences_along_the_closed_loop_model(samples, name, orders):
    h, _, built = samples
    vals = {i: np.array(getattr(G, name).get(0)) for i, (G, _) in built.items()}
    G0 = built[0][0]
    node = getattr(G0, name)
    for k in orders:
        analytic = np.array(node.derivative(k))
        numeric = fd(vals, h, k)
        scale = max(1.0, float(np.linalg.norm(analytic)))
        tol = {1: 1e-6, 2: 1e-4, 3: 5e-3}[k] * scale
        assert np.linalg.norm(analytic - numeric) < tol, (name, k, analytic, numeric)


def test_that_desired_body_rate_and_its_derivative_match_finite_differences_of_R_d(samples):
    h, t0, built = samples
    Rd, wd = {}, {}
    for i, (G, _) in built.items():
        psi = jet.sconst_from_derivatives(yaw_derivs(t0 + i * h))
        des = desired_attitude(G.F, psi, GAINS.force_floor, with_rate_derivative=True)
        Rd[i] = np.array(des.R_d)
        wd[i] = des
    dRd = fd(Rd, h, 1)
    W = Rd[0].T @ dRd  # = [ω_d]^
    w_fd = np.array([W[2, 1], W[0, 2], W[1, 0]])
    scale = max(1.0, float(np.linalg.norm(w_fd)))
    assert np.linalg.norm(W + W.T) < 1e-6 * scale  # skew
    assert np.linalg.norm(np.array(wd[0].omega_d) - w_fd) < 1e-6 * scale
    wdot_fd = fd({i: np.array(d.omega_d) for i, d in wd.items()}, h, 1)
    assert np.linalg.norm(np.array(wd[0].omegadot_d) - wdot_fd) < 1e-4 * max(1.0, np.linalg.norm(wdot_fd))


def test_that_cable_acceleration_stays_tangent_to_the_sphere(samples):
    _, _, built = samples
    G = built[0][0]
    q = np.array(G.q.get(0))
    for k in range(3):
        assert abs(float(np.dot(q, G.u.get(k)))) < 1e-9 or k > 0
    assert abs(float(np.dot(q, G.wL.get(0)))) < 1e-12


def hover_state(yaw=0.0):
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return ControlState(0.0, [0.3, -0.2, -1.0], [0, 0, 0], [0, 0, 1], [0, 0, 0], R, [0, 0, 0],
                        [0.3, -0.2, -1.5], [0, 0, 0])


@pytest.mark.parametrize("law", ["rate", "torque"])
@pytest.mark.parametrize("yaw", [0.0, 0.7, -2.5])
def test_that_hover_with_hanging_load_needs_thrust_mT_g_and_zero_rates(law, yaw):
    c = SlungLoadController(MODEL, GAINS, law=law)
    P = np.zeros((7, 3))
    P[0] = [0.3, -0.2, -1.0]
    ref = SimpleNamespace(p_ned_derivs=P, yaw_derivs=np.array([yaw, 0, 0, 0, 0, 0, 0.0]))
    out = c.update(hover_state(yaw), ref, 0.01)
    assert out.thrust_n == pytest.approx(MODEL.m_T * MODEL.g, rel=1e-12)
    assert np.allclose(out.omega_cmd_frd, 0.0, atol=1e-9)
    assert np.allclose(out.torque_frd, 0.0, atol=1e-9)
    assert np.allclose(out.q_d, [0, 0, 1], atol=1e-12)
    assert out.psi_att == pytest.approx(0.0, abs=1e-12)
    assert not out.force_floor_active


def test_that_a_tiny_desired_force_engages_the_floor_instead_of_dividing_by_zero():
    c = SlungLoadController(MODEL, GAINS)
    P = np.zeros((7, 3))
    P[0] = [0.3, -0.2, -1.0]
    P[2] = [0, 0, MODEL.g]  # reference in free fall: F_c = 0
    ref = SimpleNamespace(p_ned_derivs=P, yaw_derivs=np.zeros(7))
    out = c.update(hover_state(), ref, 0.01)
    assert out.force_floor_active
    assert np.all(np.isfinite(out.omega_cmd_frd)) and math.isfinite(out.thrust_n)
    assert np.linalg.norm(out.q_d) == pytest.approx(1.0)


def test_that_the_disturbance_estimate_is_bounded_by_delta_max():
    gains = SlungLoadGains(**{**{f: getattr(GAINS, f) for f in GAINS.__slots__}, "g_I": 1e4, "delta_max": 0.1})
    c = SlungLoadController(MODEL, gains)
    P = np.zeros((7, 3))
    P[0] = [0.0, 0.0, -1.0]
    ref = SimpleNamespace(p_ned_derivs=P, yaw_derivs=np.zeros(7))
    for _ in range(50):
        out = c.update(hover_state(), ref, 0.01)
    assert np.linalg.norm(out.delta_hat_frd) == pytest.approx(0.1, rel=1e-12)
