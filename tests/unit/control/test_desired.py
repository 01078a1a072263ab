"""Desired attitude (15) and ω_b^d, ω̇_b^d from force jets (companion.control.desired).

Geometry is checked on arbitrary forces and headings (orthonormal, det +1, r3^d = −F/‖F‖, b1 in
the plane of r1^d and r3^d); the rates against finite differences of R_d(t) for jets built from
an analytic F(t) = (a sin t, b cos 2t, −m g + c sin t) and ψ(t) = ψ0 + ψ1 t + ψ2 sin t.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from companion.control import jet
from companion.control.desired import desired_attitude, guarded

FLOOR = 0.2
MG = 0.26 * 9.81
I3 = np.eye(3)

fl = st.floats(min_value=-20.0, max_value=20.0, allow_nan=False)
force = st.tuples(fl, fl, fl).map(np.array)
yaw = st.floats(min_value=-7.0, max_value=7.0, allow_nan=False)


def vee(W) -> np.ndarray:
    return np.array([W[2, 1], W[0, 2], W[1, 0]])


def fd1(f, t: float, h: float):
    return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)


def Rz(psi: float) -> np.ndarray:
    c, s = math.cos(psi), math.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def des_const(F, psi: float, *, rate: bool = True, floor: float = FLOOR):
    """desired_attitude for a constant force and heading."""
    return desired_attitude(jet.VConst([tuple(F)]), jet.SConst([psi]), floor, with_rate_derivative=rate)


def assert_rotation(R, atol=1e-12):
    R = np.asarray(R)
    assert R.shape == (3, 3)
    np.testing.assert_allclose(R.T @ R, I3, rtol=0, atol=atol)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=atol)


class Analytic:
    """F(t) = (a sin t, b cos 2t, −mg + c sin t) [N, NED] and ψ(t) = ψ0 + ψ1 t + ψ2 sin t."""

    def __init__(self, a, b, c, psi0, psi1, psi2) -> None:
        self.a, self.b, self.c = a, b, c
        self.p = (psi0, psi1, psi2)

    def F_derivs(self, t: float, n: int = 7):
        out = []
        for k in range(n):
            s = math.sin(t + k * math.pi / 2)  # d^k sin t
            out.append((self.a * s, self.b * 2**k * math.cos(2 * t + k * math.pi / 2),
                        self.c * s + (-MG if k == 0 else 0.0)))
        return out

    def psi_derivs(self, t: float, n: int = 7):
        p0, p1, p2 = self.p
        out = [p2 * math.sin(t + k * math.pi / 2) for k in range(n)]
        out[0] += p0 + p1 * t
        out[1] += p1
        return out

    def desired(self, t: float, rate: bool = True):
        return desired_attitude(jet.vconst_from_derivatives(self.F_derivs(t)),
                                jet.sconst_from_derivatives(self.psi_derivs(t)), FLOOR,
                                with_rate_derivative=rate)


analytic = st.builds(
    Analytic,
    st.floats(min_value=-1.0, max_value=1.0), st.floats(min_value=-1.0, max_value=1.0),
    st.floats(min_value=-1.0, max_value=1.0), yaw,
    st.floats(min_value=-1.0, max_value=1.0), st.floats(min_value=-0.5, max_value=0.5),
)


# ----------------------------------------------------------------------------- geometry (15)


@given(force, yaw)
def test_that_R_d_is_a_rotation_with_third_column_minus_F_hat_and_first_column_in_the_heading_plane(F, psi):
    n = float(np.linalg.norm(F))
    assume(n > FLOOR)
    r3 = -F / n
    r1 = np.array([math.cos(psi), math.sin(psi), 0.0])
    assume(np.linalg.norm(np.cross(r3, r1)) > 1e-3)
    d = des_const(F, psi)
    R = np.array(d.R_d)
    assert_rotation(R)
    np.testing.assert_allclose(R[:, 2], r3, rtol=0, atol=1e-14)
    b1, b2 = R[:, 0], R[:, 1]
    assert abs(float(b1 @ np.cross(r1, r3))) < 1e-12  # b1 ∈ span(r1, r3)
    assert float(b1 @ r1) > 0  # the heading is not flipped
    assert abs(float(b2 @ r1)) < 1e-12
    assert not d.floor_active


@given(yaw)
def test_that_hover_force_gives_the_pure_yaw_rotation(psi):
    d = des_const((0.0, 0.0, -MG), psi)
    np.testing.assert_allclose(d.R_d, Rz(psi), rtol=0, atol=1e-15)
    assert d.omega_d == (0.0, 0.0, 0.0) and d.omegadot_d == (0.0, 0.0, 0.0)


@given(yaw, st.floats(min_value=-3.0, max_value=3.0), st.floats(min_value=-3.0, max_value=3.0))
def test_that_a_turning_heading_at_hover_gives_the_yaw_rate_and_acceleration(psi, dpsi, ddpsi):
    F = jet.VConst([(0.0, 0.0, -MG)])
    d = desired_attitude(F, jet.sconst_from_derivatives([psi, dpsi, ddpsi]), FLOOR, with_rate_derivative=True)
    np.testing.assert_allclose(d.omega_d, (0.0, 0.0, dpsi), rtol=0, atol=1e-14)
    np.testing.assert_allclose(d.omegadot_d, (0.0, 0.0, ddpsi), rtol=0, atol=1e-13)


# ----------------------------------------------------------------------------- ω_b^d, ω̇_b^d


@given(analytic, st.floats(min_value=-3.0, max_value=3.0))
def test_that_omega_d_and_its_derivative_match_finite_differences_of_R_d(A, t0):
    h = 1e-3
    Rd = lambda t: np.array(A.desired(t).R_d)  # noqa: E731
    wd = lambda t: np.array(A.desired(t).omega_d)  # noqa: E731
    d0 = A.desired(t0)
    R0 = np.array(d0.R_d)
    W = R0.T @ fd1(Rd, t0, h)  # = [ω_b^d]^
    np.testing.assert_allclose(W, -W.T, rtol=0, atol=1e-9)
    np.testing.assert_allclose(d0.omega_d, vee(W), rtol=0, atol=1e-9)
    np.testing.assert_allclose(d0.omegadot_d, fd1(wd, t0, h), rtol=0, atol=1e-8)
    # third column is −F/‖F‖ along the whole curve
    F0 = np.array(A.F_derivs(t0)[0])
    np.testing.assert_allclose(R0[:, 2], -F0 / np.linalg.norm(F0), rtol=0, atol=1e-15)


def test_that_omega_d_matches_finite_differences_for_a_strongly_tilting_force():
    # ‖F‖ stays ≥ 1 N but tilts by up to ~60°, with a fast heading: large, varied ω_d.
    A = Analytic(3.0, -2.5, 1.0, 0.4, 1.3, 0.5)
    h = 1e-3
    for t0 in (0.1, 0.9, 2.2):
        d0 = A.desired(t0)
        W = np.array(d0.R_d).T @ fd1(lambda t: np.array(A.desired(t).R_d), t0, h)
        assert np.linalg.norm(d0.omega_d) > 0.5
        np.testing.assert_allclose(d0.omega_d, vee(W), rtol=0, atol=1e-8)
        np.testing.assert_allclose(d0.omegadot_d, fd1(lambda t: np.array(A.desired(t).omega_d), t0, h),
                                   rtol=0, atol=1e-7)


@given(analytic, st.floats(min_value=0.0, max_value=3.0))
def test_that_the_rate_derivative_is_zero_unless_requested_and_does_not_change_the_rest(A, t0):
    with_d = A.desired(t0, rate=True)
    without = A.desired(t0, rate=False)
    assert without.omegadot_d == (0.0, 0.0, 0.0)
    assert without.R_d == with_d.R_d and without.omega_d == with_d.omega_d


@given(analytic, st.floats(min_value=0.0, max_value=3.0), st.floats(min_value=0.2, max_value=50.0))
def test_that_scaling_the_force_by_a_positive_constant_changes_nothing(A, t0, lam):
    F = jet.vconst_from_derivatives(A.F_derivs(t0))
    psi = jet.sconst_from_derivatives(A.psi_derivs(t0))
    d1 = desired_attitude(F, psi, FLOOR, with_rate_derivative=True)
    assert lam * np.linalg.norm(F.get(0)) > FLOOR  # ‖F‖ ≥ mg − 1 N: the guard stays off
    d2 = desired_attitude(jet.VSum([(lam, F)]), psi, FLOOR, with_rate_derivative=True)
    np.testing.assert_allclose(d2.R_d, d1.R_d, rtol=0, atol=1e-14)
    np.testing.assert_allclose(d2.omega_d, d1.omega_d, rtol=0, atol=1e-12)
    np.testing.assert_allclose(d2.omegadot_d, d1.omegadot_d, rtol=0, atol=1e-11)


# ----------------------------------------------------------------------------- Assumption 2 guard


def finite(d) -> bool:
    vals = [v for row in d.R_d for v in row] + list(d.omega_d) + list(d.omegadot_d)
    return all(math.isfinite(v) for v in vals)


@pytest.mark.parametrize("rate", [True, False])
def test_that_a_zero_force_engages_the_floor_and_falls_back_to_level(rate):
    Fj = jet.vconst_from_derivatives([(0.0, 0.0, 0.0), (0.3, -0.2, 0.5), (1.0, 0.4, -0.7)])
    d = desired_attitude(Fj, jet.sconst_from_derivatives([0.6, 0.1]), FLOOR, with_rate_derivative=rate)
    assert d.floor_active
    assert finite(d)
    assert_rotation(d.R_d)
    np.testing.assert_allclose(d.R_d, Rz(0.6), rtol=0, atol=1e-15)  # fallback r3 = e3 (thrust up)


@given(force, yaw, st.floats(min_value=1e-10, max_value=0.999))
def test_that_a_tiny_force_engages_the_floor_and_keeps_its_direction(F, psi, frac):
    n = float(np.linalg.norm(F))
    assume(n > 1e-3)
    r3 = -F / n
    assume(abs(r3[2]) > 0.05)  # away from the heading singularity
    Fs = F / n * FLOOR * frac
    d = des_const(Fs, psi)
    assert d.floor_active
    assert finite(d)
    assert_rotation(d.R_d)
    np.testing.assert_allclose(np.array(d.R_d)[:, 2], r3, rtol=0, atol=1e-12)


def test_that_a_force_with_no_usable_direction_falls_back_to_level():
    # below 1e-12 N the direction is noise: the guard uses the fallback (r3 = e3, thrust up)
    d = des_const((1e-13, -1e-13, 1e-13), 0.3)
    assert d.floor_active and finite(d)
    np.testing.assert_allclose(d.R_d, Rz(0.3), rtol=0, atol=1e-15)


def test_that_a_force_at_or_above_the_floor_does_not_engage_it():
    assert not des_const((0.0, 0.0, -FLOOR), 0.0).floor_active
    assert not des_const((0.0, 0.0, -1.0001 * FLOOR), 0.0).floor_active
    assert des_const((0.0, 0.0, -0.9999 * FLOOR), 0.0).floor_active


def test_that_guarded_shifts_only_the_value_to_the_floor():
    v = jet.vconst_from_derivatives([(0.01, 0.0, 0.0), (1.0, 2.0, 3.0), (4.0, 5.0, 6.0)])
    g = guarded(v, FLOOR, (0.0, 0.0, -1.0))
    np.testing.assert_allclose(g.get(0), (FLOOR, 0.0, 0.0), rtol=1e-15)
    assert g.engaged
    assert g.get(1) == v.get(1) and g.get(2) == v.get(2)
    same = guarded(v, 0.005, (0.0, 0.0, -1.0))
    assert same.get(0) == v.get(0) and not same.engaged
    z = guarded(jet.VConst([(0.0, 0.0, 0.0)]), FLOOR, (0.0, 0.0, -1.0))
    assert z.get(0) == (0.0, 0.0, -FLOOR) and z.engaged


@given(yaw, st.floats(min_value=0.5, max_value=20.0), st.sampled_from([1.0, -1.0]))
def test_that_thrust_along_the_heading_still_gives_a_finite_rotation(psi, f, sign):
    # r3^d ∥ r1^d: (15) is undefined; any valid frame with the right third column is acceptable.
    r1 = np.array([math.cos(psi), math.sin(psi), 0.0])
    F = -sign * f * r1
    d = des_const(F, psi)
    assert finite(d)
    assert_rotation(d.R_d)
    np.testing.assert_allclose(np.array(d.R_d)[:, 2], sign * r1, rtol=0, atol=1e-15)
