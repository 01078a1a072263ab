"""Finite-time attitude laws (companion.control.attitude): Ψ, e_R, φ, rate law and torque law (8).

Independent references: numpy implementations of the definitions in the module docstring,
smooth rotation curves R(t) = R0 exp(t[a]^) exp(t²[b]^) with closed-form body rates, finite
differences of Ψ and φ along them, and an RK4 simulation of the rigid body
J ω̇ = −ω × Jω + M under the torque law, where V = cΨ + ½ e_ωᵀJe_ω must decrease at exactly the
rate the docstring derives, V̇ = −c k_R ‖e_R‖^(2/p) − k_ωb e_ωᵀJe_ω.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from companion.control import attitude

LAM = (1.0, 1.2, 1.4)
J = np.array([2.5e-4, 3.2e-4, 5.5e-4])
K_R, P_EXP, K_WB = 4.0, 1.5, 30.0
C_V = float(J.mean()) * K_R**2  # the docstring's c = j̄ k_R²
I3 = np.eye(3)

# ----------------------------------------------------------------------------- helpers

ang = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False)
rotvec = st.tuples(ang, ang, ang).map(np.array)  # |angle| up to ~5.2 rad: all of SO(3)
rate = st.tuples(*[st.floats(min_value=-2.0, max_value=2.0)] * 3).map(np.array)
lam_st = st.tuples(*[st.floats(min_value=0.1, max_value=5.0)] * 3).filter(
    lambda l: min(abs(l[0] - l[1]), abs(l[1] - l[2]), abs(l[0] - l[2])) > 1e-3
)


def hat(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def vee(W) -> np.ndarray:
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def expm(w, t: float = 1.0) -> np.ndarray:
    th = np.asarray(w, dtype=float) * t
    a = float(np.linalg.norm(th))
    K = hat(th)
    if a < 1e-12:
        return I3 + K
    return I3 + math.sin(a) / a * K + (1 - math.cos(a)) / a**2 * (K @ K)


def tup(M) -> tuple:
    M = np.asarray(M, dtype=float)
    if M.ndim == 1:
        return tuple(M.tolist())
    return tuple(tuple(r) for r in M.tolist())


class Curve:
    """R(t) = R0 exp(t[a]^) exp(t²[b]^): body rate ω = exp(−t²[b]^) a + 2t b, and ω̇ closed form."""

    def __init__(self, rv0, a, b) -> None:
        self.R0, self.a, self.b = expm(rv0), np.asarray(a, float), np.asarray(b, float)

    def R(self, t: float) -> np.ndarray:
        return self.R0 @ expm(self.a, t) @ expm(self.b, t * t)

    def omega(self, t: float) -> np.ndarray:
        return expm(self.b, -t * t) @ self.a + 2 * t * self.b

    def omegadot(self, t: float) -> np.ndarray:
        return -2 * t * np.cross(self.b, expm(self.b, -t * t) @ self.a) + 2 * self.b


def fd1(f, t: float, h: float):
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def ref_error(R: np.ndarray, Rd: np.ndarray, lam) -> tuple[np.ndarray, np.ndarray, float]:
    """(R_e, e_R, Ψ) straight from the definitions, in numpy."""
    Re = Rd.T @ R
    e_R = sum(lam[i] * np.cross(Re.T @ I3[i], I3[i]) for i in range(3))
    psi = sum(lam[i] * (1.0 - I3[i] @ Re @ I3[i]) for i in range(3))
    return Re, e_R, float(psi)


def ref_phi(e_R: np.ndarray, k_R=K_R, p=P_EXP) -> np.ndarray:
    s = float(e_R @ e_R)
    return -k_R * e_R / s ** (1.0 - 1.0 / p) if s > 0 else np.zeros(3)


def ref_phidot(Re, e_R, e_wb, lam=LAM, k_R=K_R, p=P_EXP) -> np.ndarray:
    """φ̇ from the docstring: ė_R = −Σ λ_i (e_ωb × R_eᵀe_i) × e_i,
    φ̇ = −k_R (ė_R s^(−β) − 2β s^(−β−1) (e_R·ė_R) e_R), s = e_R·e_R, β = 1 − 1/p."""
    de = -sum(lam[i] * np.cross(np.cross(e_wb, Re.T @ I3[i]), I3[i]) for i in range(3))
    s = float(e_R @ e_R)
    beta = 1.0 - 1.0 / p
    return -k_R * (de * s**-beta - 2 * beta * s ** (-beta - 1) * float(e_R @ de) * e_R)


def err(R, Rd, lam=LAM):
    return attitude.attitude_error(tup(R), tup(Rd), lam)


# ----------------------------------------------------------------------------- small helpers


@given(rotvec, rotvec, rate)
def test_that_matrix_helpers_match_numpy(a, b, v):
    A, B = expm(a), expm(b) * 1.7
    np.testing.assert_allclose(attitude.mat_t_mul(tup(A), tup(B)), A.T @ B, rtol=0, atol=1e-14)
    np.testing.assert_allclose(attitude.mat_vec(tup(B), tup(v)), B @ v, rtol=0, atol=1e-14)
    np.testing.assert_allclose(attitude.mat_t_vec(tup(B), tup(v)), B.T @ v, rtol=0, atol=1e-14)
    np.testing.assert_allclose(attitude.cross(tup(v), tup(a)), np.cross(v, a), rtol=0, atol=1e-14)


def test_that_the_curve_helper_has_the_stated_body_rate():
    c = Curve([0.3, -0.4, 0.2], [0.5, -1.0, 0.7], [0.4, 0.3, -0.6])
    for t in (0.0, 0.3, -0.8):
        W = c.R(t).T @ fd1(c.R, t, 1e-3)
        np.testing.assert_allclose(vee(W), c.omega(t), atol=1e-10)
        np.testing.assert_allclose(fd1(c.omega, t, 1e-3), c.omegadot(t), atol=1e-10)


# ----------------------------------------------------------------------------- Ψ and e_R


@given(rotvec, rotvec, lam_st)
def test_that_attitude_error_matches_the_definitions(r, rd, lam):
    R, Rd = expm(r), expm(rd)
    Re, e_R, psi = err(R, Rd, lam)
    Re_ref, e_ref, psi_ref = ref_error(R, Rd, lam)
    np.testing.assert_allclose(Re, Re_ref, rtol=0, atol=1e-14)
    np.testing.assert_allclose(e_R, e_ref, rtol=0, atol=1e-13)
    assert psi == pytest.approx(psi_ref, abs=1e-13)


@given(rotvec, rotvec, lam_st)
def test_that_psi_is_nonnegative_and_bounded_by_the_rotation_angle(r, rd, lam):
    # Ψ = Σ λ_i (1 − R_ii) and Σ (1 − R_ii) = 3 − tr R_e = 2(1 − cos θ):
    # λ_min 2(1 − cos θ) ≤ Ψ ≤ λ_max 2(1 − cos θ), so Ψ = 0 only at R_e = I.
    R, Rd = expm(r), expm(rd)
    _, _, psi = err(R, Rd, lam)
    gap = 3.0 - float(np.trace(Rd.T @ R))
    assert psi >= min(lam) * gap - 1e-12
    assert psi <= max(lam) * gap + 1e-12
    assert psi >= -1e-13  # roundoff of R_dᵀR only


@given(rotvec, lam_st)
def test_that_psi_is_positive_away_from_the_identity(rd, lam):
    Rd = expm(rd)
    for axis_angle in ([1e-3, 0, 0], [0, 0.5, 0], [0.3, -0.2, 2.0], [0, 0, math.pi]):
        _, _, psi = err(Rd @ expm(axis_angle), Rd, lam)
        theta = float(np.linalg.norm(axis_angle))
        assert psi >= min(lam) * 2 * (1 - math.cos(theta)) * (1 - 1e-9) > 0


@given(rotvec)
def test_that_errors_vanish_at_the_identity(rd):
    Rd = expm(rd)
    Re, e_R, psi = err(Rd, Rd)
    np.testing.assert_allclose(Re, I3, atol=1e-14)
    assert np.linalg.norm(e_R) < 1e-14
    assert abs(psi) < 1e-14
    _, e0, psi0 = err(I3, I3)
    assert e0 == (0.0, 0.0, 0.0) and psi0 == 0.0


@pytest.mark.parametrize("i", [0, 1, 2])
@pytest.mark.parametrize("theta", [0.1, 1.0, 2.5, -1.3])
def test_that_a_principal_axis_rotation_gives_the_closed_form(i, theta):
    # R_e = exp(θ[e_i]^): Ψ = (λ_j + λ_k)(1 − cos θ), e_R = (λ_j + λ_k) sin θ e_i
    j, k = (i + 1) % 3, (i + 2) % 3
    _, e_R, psi = err(expm(theta * I3[i]), I3)
    assert psi == pytest.approx((LAM[j] + LAM[k]) * (1 - math.cos(theta)), rel=1e-13)
    np.testing.assert_allclose(e_R, (LAM[j] + LAM[k]) * math.sin(theta) * I3[i], rtol=1e-13, atol=1e-15)


@pytest.mark.parametrize("i", [0, 1, 2])
def test_that_the_half_turns_about_principal_axes_are_the_other_critical_points(i):
    # The modified trace has four critical points: I and the π rotations about e_i (Ψ > 0 there).
    j, k = (i + 1) % 3, (i + 2) % 3
    Re = -I3.copy()
    Re[i, i] = 1.0
    _, e_R, psi = err(Re, I3)
    assert e_R == (0.0, 0.0, 0.0)
    assert psi == pytest.approx(2 * (LAM[j] + LAM[k]), rel=1e-15)


@given(rotvec, rate, rate, rotvec, rate, rate)
def test_that_psi_dot_equals_e_R_dot_e_omega_b_along_smooth_curves(r0, a, b, rd0, ad, bd):
    Rc, Dc = Curve(r0, a, b), Curve(rd0, ad, bd)
    t0, h = 0.2, 1e-3
    psi = lambda t: err(Rc.R(t), Dc.R(t))[2]  # noqa: E731
    Re, e_R, _ = err(Rc.R(t0), Dc.R(t0))
    e_wb = Rc.omega(t0) - np.array(Re).T @ Dc.omega(t0)  # e_ωb = ω_b − R_eᵀ ω_b^d
    assert fd1(psi, t0, h) == pytest.approx(float(np.dot(e_R, e_wb)), abs=1e-8)


# ----------------------------------------------------------------------------- φ


def test_that_phi_of_zero_is_zero():
    assert attitude.phi((0.0, 0.0, 0.0), K_R, P_EXP) == (0.0, 0.0, 0.0)


@given(
    st.tuples(*[st.floats(min_value=-3.0, max_value=3.0)] * 3).map(np.array),
    st.floats(min_value=1.05, max_value=1.95),
    st.floats(min_value=0.1, max_value=20.0),
)
def test_that_phi_has_norm_k_R_abs_e_R_to_the_2_over_p_minus_1_and_opposes_e_R(e_R, p, k_R):
    n = float(np.linalg.norm(e_R))
    assume(n > 1e-3)
    ph = np.array(attitude.phi(tup(e_R), k_R, p))
    # away from 0 the regularisation s + ε² changes ‖φ‖ by a relative β ε²/‖e_R‖² at most
    rel = (1.0 - 1.0 / p) * attitude._EPS2 / (n * n) + 1e-12
    assert np.linalg.norm(ph) == pytest.approx(k_R * n ** (2.0 / p - 1.0), rel=rel)
    np.testing.assert_allclose(np.cross(ph, e_R), 0.0, atol=1e-12 * max(1.0, np.linalg.norm(ph)) * n)
    assert float(ph @ e_R) == pytest.approx(-k_R * n ** (2.0 / p), rel=rel)  # φ·e_R < 0


def test_that_phi_is_continuous_at_zero():
    # ‖φ‖ = k_R ‖e_R‖^(2/p − 1) → 0; the ε regularisation only makes it smaller.
    for n in (1e-4, 1e-8, 1e-12, 1e-16):
        ph = attitude.phi((n, 0.0, 0.0), K_R, P_EXP)
        assert np.linalg.norm(ph) <= K_R * n ** (2.0 / P_EXP - 1.0) * (1 + 1e-9)
        assert all(math.isfinite(v) for v in ph)


# ----------------------------------------------------------------------------- rate law


@given(rotvec, rotvec, rate)
def test_that_the_rate_law_is_phi_plus_the_feedforward(r, rd, wd):
    Re, e_R, _ = err(expm(r), expm(rd))
    w = np.array(attitude.rate_law(Re, e_R, tup(wd), K_R, P_EXP))
    np.testing.assert_allclose(w - np.array(Re).T @ wd, attitude.phi(e_R, K_R, P_EXP), rtol=0, atol=1e-13)


@given(rotvec, rotvec, rate, rate)
def test_that_tracking_the_rate_command_gives_psi_dot_minus_k_R_abs_e_R_to_the_2_over_p(r0, rd0, ad, bd):
    # R(τ) = R(t0) exp(τ[ω_cmd]^), R_d(τ) a smooth curve: dΨ/dτ at 0 = −k_R ‖e_R‖^(2/p).
    Dc = Curve(rd0, ad, bd)
    t0, h = 0.3, 1e-4
    R0 = expm(r0)
    Re, e_R, _ = err(R0, Dc.R(t0))
    n = float(np.linalg.norm(e_R))
    assume(n > 0.05)
    w_cmd = np.array(attitude.rate_law(Re, e_R, tup(Dc.omega(t0)), K_R, P_EXP))
    psi = lambda t: err(R0 @ expm(w_cmd, t - t0), Dc.R(t))[2]  # noqa: E731
    assert fd1(psi, t0, h) == pytest.approx(-K_R * n ** (2.0 / P_EXP), rel=1e-7, abs=1e-9)


def test_that_the_rate_law_drives_psi_to_zero_in_finite_time_while_tracking_a_moving_R_d():
    Dc = Curve([0.2, 0.1, -0.3], [0.6, -0.4, 0.3], [0.2, 0.1, 0.3])
    k_R, p = 2.0, 1.5
    R = expm([1.2, -0.6, 0.4])

    def f(t, R):
        Re, e_R, _ = err(R, Dc.R(t))
        return R @ hat(attitude.rate_law(Re, e_R, tup(Dc.omega(t)), k_R, p))

    h, t = 2e-3, 0.0
    psis, rates = [], []
    for _ in range(600):
        Re, e_R, psi = err(R, Dc.R(t))
        psis.append(psi)
        rates.append(-k_R * float(np.dot(e_R, e_R)) ** (1.0 / p))
        k1 = f(t, R)
        k2 = f(t + h / 2, R + h / 2 * k1)
        k3 = f(t + h / 2, R + h / 2 * k2)
        k4 = f(t + h, R + h * k3)
        R = R + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        t += h
    psis, rates = np.array(psis), np.array(rates)
    live = np.nonzero(psis > 1e-3 * psis[0])[0][:-3]  # before the finite-time convergence
    assert len(live) > 100
    dpsi = (-psis[live + 2] + 8 * psis[live + 1] - 8 * psis[live - 1] + psis[live - 2]) / (12 * h)
    np.testing.assert_allclose(dpsi[2:], rates[live][2:], rtol=1e-5, atol=1e-7)
    assert np.all(np.diff(psis[: live[-1]]) < 0)
    assert psis[-1] < 1e-8  # finite time: converged well before t = 1.2 s


# ----------------------------------------------------------------------------- torque law (8)


def torque(R, Rd, w, wd, wdd, k_wb=K_WB, lam=LAM, Jd=J):
    Re, e_R, _ = attitude.attitude_error(tup(R), tup(Rd), lam)
    return np.array(attitude.torque_law(Re, e_R, tup(w), tup(wd), tup(wdd), tup(Jd), lam, K_R, P_EXP, k_wb))


@pytest.mark.parametrize("yaw", [0.0, 0.8, -2.9])
def test_that_hover_needs_zero_torque(yaw):
    Rd = expm([0.0, 0.0, yaw])
    M = torque(Rd, Rd, np.zeros(3), np.zeros(3), np.zeros(3))
    assert np.linalg.norm(M) < 1e-12


@given(rotvec, rate, rate)
def test_that_perfect_tracking_needs_exactly_the_inverse_dynamics_torque(rd, wd, wdd):
    # R = R_d, ω = ω_d: every error term is zero and M = J ω̇_d + ω_d × J ω_d.
    Rd = expm(rd)
    M = torque(Rd, Rd, wd, wd, wdd)
    expected = J * wdd + np.cross(wd, J * wd)
    np.testing.assert_allclose(M, expected, rtol=0, atol=1e-10 * max(1.0, np.linalg.norm(expected)))


def recovered_phidot(R, Rd, w, wd, wdd) -> tuple[np.ndarray, tuple]:
    """The φ̇ inside torque_law, recovered from M by inverting (8)."""
    Re, e_R, _ = err(R, Rd)
    Re_n, e_Rn = np.array(Re), np.array(e_R)
    M = torque(R, Rd, w, wd, wdd)
    w_d = Re_n.T @ wd
    e_wb = w - w_d
    e_w = e_wb - ref_phi(e_Rn)
    acc = (M - np.cross(w, J * w) + C_V * e_Rn) / J
    return acc - Re_n.T @ wdd + np.cross(e_wb, w_d) + K_WB * e_w, (Re_n, e_Rn, e_wb)


@given(rotvec, rotvec, rate, rate, rate)
def test_that_the_analytic_phi_dot_matches_finite_differences_of_phi(r0, rd0, w, ad, bd):
    Dc = Curve(rd0, ad, bd)
    t0, h = 0.1, 1e-4
    R0 = expm(r0)
    _, e_R, _ = err(R0, Dc.R(t0))
    assume(np.linalg.norm(e_R) > 0.2)
    phi_t = lambda t: ref_phi(np.array(err(R0 @ expm(w, t - t0), Dc.R(t))[1]))  # noqa: E731
    numeric = fd1(phi_t, t0, h)
    inside, (Re, e_Rn, e_wb) = recovered_phidot(R0, Dc.R(t0), w, Dc.omega(t0), Dc.omegadot(t0))
    formula = ref_phidot(Re, e_Rn, e_wb)
    scale = max(1.0, float(np.linalg.norm(numeric)))
    np.testing.assert_allclose(formula, numeric, rtol=0, atol=2e-7 * scale)
    np.testing.assert_allclose(inside, numeric, rtol=0, atol=2e-7 * scale)


def lyapunov(R, Rd, w, wd):
    Re, e_R, psi = ref_error(R, Rd, LAM)
    e_wb = w - Re.T @ wd
    e_w = e_wb - ref_phi(e_R)
    V = C_V * psi + 0.5 * float(e_w @ (J * e_w))
    Vdot = -C_V * K_R * float(e_R @ e_R) ** (1.0 / P_EXP) - K_WB * float(e_w @ (J * e_w))
    return V, Vdot


def simulate(desired, R, w, h=2e-4, n=900):
    """RK4 of Ṙ = R[ω]^, J ω̇ = −ω × Jω + M(t) under torque_law; returns V and predicted V̇."""

    def f(t, R, w):
        Rd, wd, wdd = desired(t)
        M = torque(R, Rd, w, wd, wdd)
        return R @ hat(w), (M - np.cross(w, J * w)) / J

    t = 0.0
    Vs, Vdots, orth = [], [], 0.0
    for _ in range(n):
        Rd, wd, _ = desired(t)
        V, Vdot = lyapunov(R, Rd, w, wd)
        Vs.append(V)
        Vdots.append(Vdot)
        orth = max(orth, float(np.linalg.norm(R.T @ R - I3)))
        k1 = f(t, R, w)
        k2 = f(t + h / 2, R + h / 2 * k1[0], w + h / 2 * k1[1])
        k3 = f(t + h / 2, R + h / 2 * k2[0], w + h / 2 * k2[1])
        k4 = f(t + h, R + h * k3[0], w + h * k3[1])
        R = R + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        w = w + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
        t += h
    return np.array(Vs), np.array(Vdots), h, orth


RD0 = expm([0.3, -0.2, 0.5])
W_CONST = np.array([0.4, -0.3, 0.6])
MOVING = Curve([0.3, -0.2, 0.5], [0.5, -0.4, 0.3], [0.3, 0.2, -0.4])
DESIRED = {
    "constant": lambda t: (RD0, np.zeros(3), np.zeros(3)),
    "constant_rate": lambda t: (RD0 @ expm(W_CONST, t), W_CONST, np.zeros(3)),
    "accelerating": lambda t: (MOVING.R(t), MOVING.omega(t), MOVING.omegadot(t)),
}


@pytest.mark.parametrize("case", sorted(DESIRED))
def test_that_the_torque_law_makes_V_decrease_at_the_derived_rate(case):
    # start ~1 rad off with a tumbling rate; stop before the finite-time convergence (t = 0.18 s)
    R0 = RD0 @ expm([0.8, -0.5, 0.3])
    w0 = np.array([1.0, -2.0, 0.5])
    Vs, Vdots, h, orth = simulate(DESIRED[case], R0, w0)
    assert orth < 1e-9
    assert np.all(np.diff(Vs) < 0), np.max(np.diff(Vs))
    Vfd = (-Vs[4:] + 8 * Vs[3:-1] - 8 * Vs[1:-3] + Vs[:-4]) / (12 * h)
    np.testing.assert_allclose(Vfd, Vdots[2:-2], rtol=1e-5, atol=1e-6 * float(np.max(np.abs(Vdots))))
    assert Vs[-1] < 0.05 * Vs[0]
