"""Finite-time attitude control on SO(3) (seed Theorem 1, eq. (8) and the flown rate law).

Symbols (rotations as row-major 3×3 nested tuples of floats, FRD body, NED world):
  R = R_ned_frd (measured), R_d (desired, from (15)), R_e = R_dᵀ R.
  Ψ(R_e) = Σ_i λ_i (1 − e_iᵀ R_e e_i)   — modified trace, the V₁ of the seed's figures.
  e_R = Σ_i λ_i (R_eᵀ e_i) × e_i.
  e_ωb = ω_b − R_eᵀ ω_b^d, with [ω_b^d]^ = R_dᵀ Ṙ_d.

Derivation. Ṙ_e = −[ω_d]^ R_dᵀR + R_dᵀR[ω]^ = R_e [e_ωb]^, hence
  Ψ̇ = −Σ λ_i e_iᵀ R_e (e_ωb × e_i) = Σ λ_i e_ωb · ((R_eᵀe_i) × e_i) = e_R · e_ωb.
With φ(R_e) = −k_R e_R / (e_R·e_R)^(1−1/p), 1 < p < 2, and e_ωb = φ, Ψ̇ = −k_R ‖e_R‖^(2/p);
since Ψ ≤ c‖e_R‖² near the identity, Ψ̇ ≤ −k_R (Ψ/c)^(1/p) with 1/p < 1: finite time.

Rate law (the seed's flights, §5): ω_cmd = φ(R_e) + R_eᵀ ω_b^d, so e_ωb = φ when the
autopilot's rate loop tracks ω_cmd.

Torque law (8), rederived for the physical rigid body J ω̇ = −ω × Jω + M.
Deviation: the seed prints (7) as Jω̇ = Jω × ω + M; we use the physical form. With
e_ω = e_ωb − φ, d/dt(R_eᵀ) = −[e_ωb]^ R_eᵀ gives
  J ė_ωb = −ω × Jω + M + J(e_ωb × R_eᵀω_d) − J R_eᵀ ω̇_d,
and choosing
  M = ω × Jω + J(R_eᵀ ω̇_d − e_ωb × R_eᵀ ω_d + φ̇ − k_ωb e_ω) − c e_R             (8)
gives J ė_ω = −k_ωb J e_ω − c e_R. For V = cΨ + ½ e_ωᵀ J e_ω,
  V̇ = c e_R·(e_ω + φ) − k_ωb e_ωᵀJe_ω − c e_R·e_ω = −c k_R ‖e_R‖^(2/p) − k_ωb e_ωᵀJe_ω ≤ 0.
c = j̄ k_R² [N m] (j̄ the mean principal inertia) makes the e_R coupling dimensionally a
torque; the seed leaves it unscaled.

φ̇ is analytic: ė_R = −Σ λ_i (e_ωb × R_eᵀe_i) × e_i and, with s = e_R·e_R,
  φ̇ = −k_R (ė_R s^(−β) − 2β s^(−β−1) (e_R·ė_R) e_R),  β = 1 − 1/p.
Deviation: s is regularised as s + ε², ε = 1e-5, so φ and φ̇ are finite at e_R = 0.
Why 1e-5 and not smaller: φ is not Lipschitz at 0 and φ̇ grows like ‖ė_R‖ s^(−β) as e_R → 0
off the sliding manifold. A sampled law acts as the linear law φ ≈ −k_R ε^(−2β) e_R inside
‖e_R‖ < ε; the sampled loop stops making sense where k_R ‖e_R‖^(−2β) dt ≈ 1, i.e. ‖e_R‖ ≈
(k_R dt)^(1/(2β)) ≈ 1.5e-5 for the theory profile (k_R 6, p 1.3, 1 kHz). With ε = 1e-9 a sample
that happened to land at ‖e_R‖ ≈ 3e-8 (Ψ ≈ 1e-15; circle, t = 10.801 s on one machine) gave a
φ̇ spike, a torque of 0.12 N m (ten times the usual) and Ψ = 1.6e-6 for 5 ms afterwards;
with ε = 1e-5 the theory flights keep Ψ ≤ 8e-8 after 2 s (circle 4.2e-8, Lissajous 7.9e-8),
and ideal and paper-lab, whose attitude errors are ~1e-2, fly bit-for-bit the same.
"""

from __future__ import annotations

Mat = tuple[tuple[float, float, float], tuple[float, float, float], tuple[float, float, float]]
Vec = tuple[float, float, float]

_EPS2 = 1e-10  # ε², see the module docstring


def mat_t_mul(A: Mat, B: Mat) -> Mat:
    """Aᵀ B for row-major 3×3 nested tuples (written out: faster than a generator form)."""
    (a00, a01, a02), (a10, a11, a12), (a20, a21, a22) = A
    (b00, b01, b02), (b10, b11, b12), (b20, b21, b22) = B
    return (
        (a00 * b00 + a10 * b10 + a20 * b20, a00 * b01 + a10 * b11 + a20 * b21, a00 * b02 + a10 * b12 + a20 * b22),
        (a01 * b00 + a11 * b10 + a21 * b20, a01 * b01 + a11 * b11 + a21 * b21, a01 * b02 + a11 * b12 + a21 * b22),
        (a02 * b00 + a12 * b10 + a22 * b20, a02 * b01 + a12 * b11 + a22 * b21, a02 * b02 + a12 * b12 + a22 * b22),
    )


def mat_vec(A: Mat, v: Vec) -> Vec:
    return (
        A[0][0] * v[0] + A[0][1] * v[1] + A[0][2] * v[2],
        A[1][0] * v[0] + A[1][1] * v[1] + A[1][2] * v[2],
        A[2][0] * v[0] + A[2][1] * v[1] + A[2][2] * v[2],
    )


def mat_t_vec(A: Mat, v: Vec) -> Vec:
    return (
        A[0][0] * v[0] + A[1][0] * v[1] + A[2][0] * v[2],
        A[0][1] * v[0] + A[1][1] * v[1] + A[2][1] * v[2],
        A[0][2] * v[0] + A[1][2] * v[1] + A[2][2] * v[2],
    )


def cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def attitude_error(R: Mat, R_d: Mat, lam: Vec) -> tuple[Mat, Vec, float]:
    """(R_e, e_R, Ψ) for R_e = R_dᵀ R (see module docstring)."""
    Re = mat_t_mul(R_d, R)
    l0, l1, l2 = lam
    e_R = (
        -l1 * Re[1][2] + l2 * Re[2][1],
        l0 * Re[0][2] - l2 * Re[2][0],
        -l0 * Re[0][1] + l1 * Re[1][0],
    )
    psi = l0 * (1.0 - Re[0][0]) + l1 * (1.0 - Re[1][1]) + l2 * (1.0 - Re[2][2])
    return Re, e_R, psi


def phi(e_R: Vec, k_R: float, p: float) -> Vec:
    """φ(R_e) = −k_R e_R / (e_R·e_R)^(1−1/p), with φ(0) = 0."""
    s = e_R[0] * e_R[0] + e_R[1] * e_R[1] + e_R[2] * e_R[2] + _EPS2
    f = -k_R * s ** (-(1.0 - 1.0 / p))
    return (f * e_R[0], f * e_R[1], f * e_R[2])


def rate_law(Re: Mat, e_R: Vec, omega_d: Vec, k_R: float, p: float) -> Vec:
    """ω_cmd = φ(R_e) + R_eᵀ ω_b^d [rad/s, FRD]."""
    f = phi(e_R, k_R, p)
    w = mat_t_vec(Re, omega_d)
    return (f[0] + w[0], f[1] + w[1], f[2] + w[2])


def torque_law(
    Re: Mat,
    e_R: Vec,
    omega: Vec,
    omega_d: Vec,
    omegadot_d: Vec,
    J: Vec,
    lam: Vec,
    k_R: float,
    p: float,
    k_omega_b: float,
) -> Vec:
    """Torque (8) [N m, FRD] for J ω̇ = −ω × Jω + M (module docstring)."""
    beta = 1.0 - 1.0 / p
    w_d = mat_t_vec(Re, omega_d)  # R_eᵀ ω_d
    e_wb = (omega[0] - w_d[0], omega[1] - w_d[1], omega[2] - w_d[2])
    s = e_R[0] * e_R[0] + e_R[1] * e_R[1] + e_R[2] * e_R[2] + _EPS2
    sb = s ** (-beta)
    ph = (-k_R * sb * e_R[0], -k_R * sb * e_R[1], -k_R * sb * e_R[2])
    # ė_R = −Σ λ_i (e_ωb × b_i) × e_i, b_i = R_eᵀ e_i = row i of R_e
    de = [0.0, 0.0, 0.0]
    for i in range(3):
        u = cross(e_wb, Re[i])
        # (u × e_i): e_0 → (0, u_z, −u_y); e_1 → (−u_z, 0, u_x); e_2 → (u_y, −u_x, 0)
        li = lam[i]
        if i == 0:
            de[1] -= li * u[2]
            de[2] += li * u[1]
        elif i == 1:
            de[0] += li * u[2]
            de[2] -= li * u[0]
        else:
            de[0] -= li * u[1]
            de[1] += li * u[0]
    eRde = e_R[0] * de[0] + e_R[1] * de[1] + e_R[2] * de[2]
    g2 = 2.0 * beta * eRde / s
    dphi = tuple(-k_R * sb * (de[i] - g2 * e_R[i]) for i in range(3))
    e_w = (e_wb[0] - ph[0], e_wb[1] - ph[1], e_wb[2] - ph[2])
    wd_dot = mat_t_vec(Re, omegadot_d)
    ex = cross(e_wb, w_d)
    acc = tuple(wd_dot[i] - ex[i] + dphi[i] - k_omega_b * e_w[i] for i in range(3))
    Jw = (J[0] * omega[0], J[1] * omega[1], J[2] * omega[2])
    gyro = cross(omega, Jw)
    c = (J[0] + J[1] + J[2]) / 3.0 * k_R * k_R
    return tuple(gyro[i] + J[i] * acc[i] - c * e_R[i] for i in range(3))
