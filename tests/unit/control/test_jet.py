"""Lazy Taylor jets (companion.control.jet): every node against closed forms and exact identities.

A jet holds normalised coefficients c[k] = x^(k)(t0)/k!. Polynomial inputs make most checks
exact: the jet of a product of polynomials must be the polynomial product (numpy.polynomial),
and truncated-series identities (y² s = 1 for y = s^(-1/2), ...) must hold order by order.
Analytic (non-polynomial) checks use ODEs with known solutions and finite differences.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given
from hypothesis import strategies as st
from numpy.polynomial import polynomial as P

from companion.control import jet

# ----------------------------------------------------------------------------- helpers

coef = st.floats(min_value=-2.0, max_value=2.0, allow_nan=False, allow_infinity=False)
vec = st.tuples(coef, coef, coef)
vpoly = st.lists(vec, min_size=1, max_size=5)  # vector polynomial coefficients c_0..c_n
spoly = st.lists(coef, min_size=1, max_size=5)


def vcoeffs(node: jet.Node, n: int) -> np.ndarray:
    """Coefficients 0..n-1 of a vector jet as an (n, 3) array."""
    return np.array([node.get(k) for k in range(n)], dtype=float)


def scoeffs(node: jet.Node, n: int) -> np.ndarray:
    return np.array([node.get(k) for k in range(n)], dtype=float)


def comp(c: list, i: int) -> np.ndarray:
    """Component i of a vector polynomial as a numpy coefficient array (low order first)."""
    return np.array([v[i] for v in c], dtype=float)


def padded(a: np.ndarray, n: int) -> np.ndarray:
    out = np.zeros(n)
    out[: min(n, len(a))] = a[:n]
    return out


def cauchy(a: np.ndarray, b: np.ndarray, n: int) -> np.ndarray:
    """Truncated product of two scalar series (first n coefficients)."""
    return padded(P.polymul(a[:n], b[:n]), n)


def fd(f, t: float, h: float, order: int):
    """Central finite differences of orders 1..3, all with error O(h^4)."""
    if order == 1:
        return (-f(t + 2 * h) + 8 * f(t + h) - 8 * f(t - h) + f(t - 2 * h)) / (12 * h)
    if order == 2:
        return (-f(t + 2 * h) + 16 * f(t + h) - 30 * f(t) + 16 * f(t - h) - f(t - 2 * h)) / (12 * h * h)
    if order == 3:
        return (
            -f(t + 3 * h) + 8 * f(t + 2 * h) - 13 * f(t + h) + 13 * f(t - h) - 8 * f(t - 2 * h) + f(t - 3 * h)
        ) / (8 * h**3)
    raise ValueError(order)


def hat(w) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def expm_so3(w, t: float) -> np.ndarray:
    th = np.asarray(w, dtype=float) * t
    a = float(np.linalg.norm(th))
    K = hat(th)
    if a < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(a) / a * K + (1 - math.cos(a)) / a**2 * (K @ K)


E1 = jet.VConst([(1.0, 0.0, 0.0)])
E3 = jet.VConst([(0.0, 0.0, 1.0)])


# ----------------------------------------------------------------------------- leaves


@given(st.lists(vec, min_size=1, max_size=7))
def test_that_vconst_from_derivatives_round_trips_through_derivative(derivs):
    node = jet.vconst_from_derivatives(derivs)
    for k, d in enumerate(derivs):
        np.testing.assert_allclose(node.derivative(k), d, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(node.get(k), np.array(d) / math.factorial(k), rtol=1e-14, atol=0)
    assert node.get(len(derivs)) == (0.0, 0.0, 0.0)
    assert node.get(len(derivs) + 3) == (0.0, 0.0, 0.0)


@given(st.lists(coef, min_size=1, max_size=7))
def test_that_sconst_from_derivatives_round_trips_through_derivative(derivs):
    node = jet.sconst_from_derivatives(derivs)
    for k, d in enumerate(derivs):
        assert node.derivative(k) == pytest.approx(d, rel=1e-14, abs=1e-14)
    assert node.get(len(derivs) + 2) == 0.0


def test_that_derivative_scales_the_coefficient_by_k_factorial():
    # x(t) = t^5 e1 (+ 2 t^3 as scalar): 5th derivative 120, 3rd derivative 12.
    v = jet.VConst([(0.0, 0, 0)] * 5 + [(1.0, -2.0, 0.5)])
    assert v.derivative(5) == pytest.approx((120.0, -240.0, 60.0), rel=1e-15)
    assert v.derivative(4) == (0.0, 0.0, 0.0)
    s = jet.SConst([0.0, 0.0, 0.0, 2.0])
    assert s.derivative(3) == pytest.approx(12.0, rel=1e-15)
    assert isinstance(s.derivative(3), float)
    assert v.derivative(0) == (0.0, 0.0, 0.0)


# ----------------------------------------------------------------------------- linear


@given(vpoly, vpoly, coef, coef, vec)
def test_that_vsum_is_the_weighted_sum_with_the_constant_at_order_zero_only(a, b, wa, wb, const):
    node = jet.VSum([(wa, jet.VConst(a)), (wb, jet.VConst(b))], const=const)
    n = max(len(a), len(b)) + 2
    A = np.array([padded(comp(a, i), n) for i in range(3)]).T
    B = np.array([padded(comp(b, i), n) for i in range(3)]).T
    expected = wa * A + wb * B
    expected[0] += const
    np.testing.assert_allclose(vcoeffs(node, n), expected, rtol=1e-14, atol=1e-14)


@given(vpoly, st.integers(min_value=1, max_value=4))
def test_that_deriv_is_the_polynomial_derivative(a, m):
    node = jet.Deriv(jet.VConst(a), m)
    n = len(a) + 1
    for i in range(3):
        expected = padded(P.polyder(comp(a, i), m), n) if len(a) > m else np.zeros(n)
        np.testing.assert_allclose(vcoeffs(node, n)[:, i], expected, rtol=1e-14, atol=1e-13)


def test_that_deriv_of_a_scalar_jet_is_scalar():
    s = jet.SConst([1.0, 2.0, 3.0, 4.0])  # 1 + 2t + 3t² + 4t³
    d = jet.Deriv(s, 1)
    assert [d.get(k) for k in range(4)] == [2.0, 6.0, 12.0, 0.0]
    d2 = jet.Deriv(s, 2)
    assert [d2.get(k) for k in range(3)] == [6.0, 24.0, 0.0]


# ----------------------------------------------------------------------------- Integral (state)


@given(vec)
def test_that_integral_of_minus_itself_gives_the_exponential_series(x0):
    # x' = -x  =>  x(t) = x0 e^{-t},  c_k = x0 (-1)^k / k!
    x = jet.Integral(tuple(x0))
    x.d = jet.VSum([(-1.0, x)])
    for k in range(12):
        np.testing.assert_allclose(x.get(k), np.array(x0) * (-1) ** k / math.factorial(k), rtol=1e-13, atol=1e-16)
        np.testing.assert_allclose(x.derivative(k), np.array(x0) * (-1) ** k, rtol=1e-12, atol=1e-14)


@given(vec, vec)
def test_that_a_second_order_state_pair_gives_cos_and_sin(x0, v0):
    # x'' = -x  =>  x(t) = x0 cos t + v0 sin t
    x = jet.Integral(tuple(x0))
    v = jet.Integral(tuple(v0))
    x.d = v
    v.d = jet.VSum([(-1.0, x)])
    x0a, v0a = np.array(x0), np.array(v0)
    for k in range(12):
        # d^k/dt^k (x0 cos t + v0 sin t) at 0 = x0 cos(kπ/2) + v0 sin(kπ/2)
        expected = x0a * round(math.cos(k * math.pi / 2)) + v0a * round(math.sin(k * math.pi / 2))
        np.testing.assert_allclose(x.derivative(k), expected, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(v.derivative(k), x.derivative(k + 1), rtol=1e-12, atol=1e-12)


@given(st.floats(min_value=-1.5, max_value=1.5))
def test_that_a_nonlinear_self_dependent_state_resolves_order_by_order(x0):
    # x' = x² (as the e1 component of u' = (u·u) e1): x(t) = x0/(1 - x0 t), c_k = x0^{k+1}.
    u = jet.Integral((x0, 0.0, 0.0))
    u.d = jet.Scale(jet.Dot(u, u), E1)
    for k in range(10):
        c = u.get(k)
        assert c[0] == pytest.approx(x0 ** (k + 1), rel=1e-12, abs=1e-300)
        assert c[1] == 0.0 and c[2] == 0.0


def test_that_nodes_compute_only_the_orders_they_are_asked_for():
    x = jet.Integral((1.0, 0.0, 0.0))
    x.d = jet.VSum([(-1.0, x)])
    y = jet.Integral((0.0, 1.0, 0.0))
    y.d = jet.VSum([(2.0, y)])
    c = jet.Cross(x, y)
    c.get(2)
    assert len(x.c) == 3 and len(y.c) == 3 and len(c.c) == 3
    c.get(1)  # memoised: nothing recomputed or extended
    assert len(x.c) == 3


# ----------------------------------------------------------------------------- products


@given(vpoly, vpoly)
def test_that_cross_is_the_polynomial_cross_product(a, b):
    node = jet.Cross(jet.VConst(a), jet.VConst(b))
    n = len(a) + len(b) + 1
    ax, ay, az = (comp(a, i) for i in range(3))
    bx, by, bz = (comp(b, i) for i in range(3))
    expected = np.array(
        [
            padded(P.polysub(P.polymul(ay, bz), P.polymul(az, by)), n),
            padded(P.polysub(P.polymul(az, bx), P.polymul(ax, bz)), n),
            padded(P.polysub(P.polymul(ax, by), P.polymul(ay, bx)), n),
        ]
    ).T
    np.testing.assert_allclose(vcoeffs(node, n), expected, rtol=1e-13, atol=1e-13)


@given(vpoly, vpoly, st.floats(min_value=-1.0, max_value=1.0))
def test_that_cross_and_dot_series_evaluate_to_the_product_of_the_values(a, b, t):
    ca, cb = jet.VConst(a), jet.VConst(b)
    n = len(a) + len(b)
    tt = t ** np.arange(n)
    va = tt[: len(a)] @ np.array(a)
    vb = tt[: len(b)] @ np.array(b)
    np.testing.assert_allclose(tt @ vcoeffs(jet.Cross(ca, cb), n), np.cross(va, vb), rtol=1e-12, atol=1e-12)
    assert tt @ scoeffs(jet.Dot(ca, cb), n) == pytest.approx(float(va @ vb), rel=1e-12, abs=1e-12)


@given(vpoly, vpoly)
def test_that_dot_is_the_polynomial_inner_product(a, b):
    node = jet.Dot(jet.VConst(a), jet.VConst(b))
    n = len(a) + len(b) + 1
    expected = sum(padded(P.polymul(comp(a, i), comp(b, i)), n) for i in range(3))
    np.testing.assert_allclose(scoeffs(node, n), expected, rtol=1e-13, atol=1e-13)


@given(spoly, vpoly, coef)
def test_that_scale_is_the_polynomial_product_times_the_weight(s, v, w):
    node = jet.Scale(jet.SConst(s), jet.VConst(v), w)
    n = len(s) + len(v) + 1
    expected = np.array([w * padded(P.polymul(np.array(s), comp(v, i)), n) for i in range(3)]).T
    np.testing.assert_allclose(vcoeffs(node, n), expected, rtol=1e-13, atol=1e-13)


# ----------------------------------------------------------------------------- Power


@pytest.mark.parametrize("alpha", [-0.5, 0.5, 2.0, -1.0, 1.0 / 3.0, -1.5])
@given(s0=st.floats(min_value=0.1, max_value=5.0), s1=st.floats(min_value=-3.0, max_value=3.0))
def test_that_power_of_a_linear_jet_is_the_binomial_series(alpha, s0, s1):
    # (s0 + s1 t)^α = s0^α Σ_k binom(α, k) (s1/s0)^k t^k
    y = jet.Power(jet.SConst([s0, s1]), alpha)
    r = s1 / s0
    binom = 1.0
    for k in range(10):
        expected = s0**alpha * binom * r**k
        assert y.get(k) == pytest.approx(expected, rel=1e-11, abs=1e-12 * s0**alpha)
        binom *= (alpha - k) / (k + 1)


@st.composite
def positive_spoly(draw):
    """A scalar polynomial with s_0 bounded away from zero (Power needs s_0 > 0)."""
    s = draw(spoly)
    s0 = draw(st.floats(min_value=0.2, max_value=4.0))
    return [s0] + s[1:]


N_POW = 8
ONE = np.eye(1, N_POW)[0]  # the series of the constant 1


@given(positive_spoly())
def test_that_power_minus_one_times_s_is_one_to_all_orders(s):
    y = scoeffs(jet.Power(jet.SConst(s), -1.0), N_POW)
    one = cauchy(y, padded(np.array(s), N_POW), N_POW)
    np.testing.assert_allclose(one, ONE, rtol=0, atol=1e-9 * max(1, max(abs(y))))


@given(positive_spoly())
def test_that_power_two_is_the_polynomial_square(s):
    y = scoeffs(jet.Power(jet.SConst(s), 2.0), N_POW)
    sa = padded(np.array(s), N_POW)
    np.testing.assert_allclose(y, cauchy(sa, sa, N_POW), rtol=1e-12, atol=1e-10)


@given(positive_spoly())
def test_that_power_one_half_squares_back_to_s(s):
    y = scoeffs(jet.Power(jet.SConst(s), 0.5), N_POW)
    scale = max(1, max(abs(y)) ** 2)
    np.testing.assert_allclose(cauchy(y, y, N_POW), padded(np.array(s), N_POW), rtol=0, atol=1e-9 * scale)


@given(positive_spoly())
def test_that_power_minus_one_half_squared_times_s_is_one(s):
    y = scoeffs(jet.Power(jet.SConst(s), -0.5), N_POW)
    yy = cauchy(y, y, N_POW)
    scale = max(1.0, float(max(abs(yy))))
    np.testing.assert_allclose(cauchy(yy, padded(np.array(s), N_POW), N_POW), ONE, rtol=0, atol=1e-9 * scale)


def test_that_power_derivatives_match_finite_differences_of_a_nonlinear_s():
    # s(t) = 2 + sin t + 0.3 t² (as a jet about t0 = 0.4), y = s^(-0.5)
    t0 = 0.4
    sd = [2 + math.sin(t0) + 0.3 * t0**2, math.cos(t0) + 0.6 * t0, -math.sin(t0) + 0.6, -math.cos(t0)]
    y = jet.Power(jet.sconst_from_derivatives(sd), -0.5)
    f = lambda t: (2 + math.sin(t) + 0.3 * t * t) ** -0.5  # noqa: E731
    for k, h, tol in ((1, 1e-3, 1e-11), (2, 1e-3, 1e-8), (3, 1e-2, 1e-6)):
        assert y.derivative(k) == pytest.approx(fd(f, t0, h, k), abs=tol)
    assert y.get(0) == pytest.approx(f(t0), rel=1e-15)


# ----------------------------------------------------------------------------- normalize


@st.composite
def nonzero_vpoly(draw):
    c = draw(vpoly)
    assume(np.linalg.norm(c[0]) > 0.3)
    return c


N_NORM = 7


@given(nonzero_vpoly(), st.sampled_from([1.0, -1.0, 2.5]))
def test_that_normalize_has_unit_norm_to_all_orders(c, w):
    n = jet.normalize(jet.VConst(c), w)
    nn = scoeffs(jet.Dot(n, n), N_NORM)
    scale = max(1.0, float(np.max(np.abs(vcoeffs(n, N_NORM)))) ** 2)
    np.testing.assert_allclose(nn, np.eye(1, N_NORM)[0] * w * w, rtol=0, atol=1e-10 * scale)


@given(nonzero_vpoly(), st.sampled_from([1.0, -1.0]))
def test_that_normalize_stays_parallel_to_its_input_to_all_orders(c, w):
    v = jet.VConst(c)
    n = jet.normalize(v, w)
    par = vcoeffs(jet.Cross(n, v), N_NORM)
    scale = max(1.0, float(np.max(np.abs(vcoeffs(n, N_NORM)))))
    np.testing.assert_allclose(par, 0.0, atol=1e-10 * scale)
    # and points along w·v at t0
    assert float(np.dot(n.get(0), c[0])) * w > 0


def test_that_normalize_derivatives_match_finite_differences():
    def v(t):
        return np.array([math.sin(t) + 1.0, math.cos(2 * t), 0.5 * t**2 - 1.0])

    t0 = 0.7
    derivs = [
        v(t0),
        [math.cos(t0), -2 * math.sin(2 * t0), t0],
        [-math.sin(t0), -4 * math.cos(2 * t0), 1.0],
        [-math.cos(t0), 8 * math.sin(2 * t0), 0.0],
    ]
    n = jet.normalize(jet.vconst_from_derivatives(derivs), -1.0)
    f = lambda t: -v(t) / np.linalg.norm(v(t))  # noqa: E731
    np.testing.assert_allclose(n.get(0), f(t0), rtol=0, atol=1e-15)
    for k, h, tol in ((1, 1e-3, 1e-11), (2, 1e-3, 1e-8), (3, 1e-2, 1e-5)):
        np.testing.assert_allclose(n.derivative(k), fd(f, t0, h, k), rtol=0, atol=tol)


# ----------------------------------------------------------------------------- Heading


@given(st.floats(min_value=-4.0, max_value=4.0), st.floats(min_value=-3.0, max_value=3.0))
def test_that_heading_of_a_linear_angle_is_the_closed_form(a, b):
    # ψ = a + b t: d^k/dt^k (cos ψ, sin ψ) = b^k (cos(ψ + kπ/2), sin(ψ + kπ/2))
    r1 = jet.Heading(jet.SConst([a, b]))
    for k in range(10):
        d = r1.derivative(k)
        scale = max(1.0, abs(b) ** k)
        assert d[0] == pytest.approx(b**k * math.cos(a + k * math.pi / 2), abs=1e-12 * scale)
        assert d[1] == pytest.approx(b**k * math.sin(a + k * math.pi / 2), abs=1e-12 * scale)
        assert d[2] == 0.0


@given(spoly)
def test_that_heading_obeys_r1_dot_equals_psi_dot_e3_cross_r1_to_all_orders(psi):
    p = jet.SConst(psi)
    r1 = jet.Heading(p)
    lhs = vcoeffs(jet.Deriv(r1), 8)
    rhs = vcoeffs(jet.Scale(jet.Deriv(p), jet.Cross(E3, r1)), 8)
    scale = max(1.0, float(np.max(np.abs(lhs))))
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-11 * scale)
    unit = scoeffs(jet.Dot(r1, r1), 8)
    np.testing.assert_allclose(unit, np.eye(1, 8)[0], rtol=0, atol=1e-11 * scale**2)


def test_that_heading_of_a_polynomial_angle_matches_finite_differences():
    psi = lambda t: 0.3 - 1.1 * t + 0.7 * t**2 + 0.4 * t**3  # noqa: E731
    r1 = jet.Heading(jet.SConst([0.3, -1.1, 0.7, 0.4]))  # about t0 = 0
    f = lambda t: np.array([math.cos(psi(t)), math.sin(psi(t)), 0.0])  # noqa: E731
    np.testing.assert_allclose(r1.get(0), f(0.0), atol=1e-15)
    for k, h, tol in ((1, 1e-3, 1e-10), (2, 1e-3, 1e-7), (3, 1e-2, 1e-4)):
        np.testing.assert_allclose(r1.derivative(k), fd(f, 0.0, h, k), rtol=0, atol=tol)


# ----------------------------------------------------------------------------- Rotating


@given(vec, vec, vec)
def test_that_rotating_has_the_derivatives_of_R0_exp_t_omega_hat_u(rv0, w_b, u_b):
    R0 = expm_so3(rv0, 1.0)
    u_b, w_b = np.array(u_b), np.array(w_b)
    node = jet.Rotating(tuple(R0 @ u_b), tuple(R0 @ w_b))
    W = hat(w_b)
    Wk = np.eye(3)
    for k in range(10):
        expected = R0 @ Wk @ u_b  # d^k/dt^k R0 exp(t W) u_b at t = 0
        scale = max(1.0, float(np.linalg.norm(w_b)) ** k * float(np.linalg.norm(u_b)))
        np.testing.assert_allclose(node.derivative(k), expected, rtol=0, atol=1e-12 * scale)
        Wk = Wk @ W


def test_that_rotating_series_sums_to_the_rotated_vector():
    R0 = expm_so3([0.3, -0.5, 0.2], 1.0)
    w_b, u_b = np.array([0.7, -0.4, 1.1]), np.array([0.2, 0.5, -1.0])
    node = jet.Rotating(tuple(R0 @ u_b), tuple(R0 @ w_b))
    t = 0.4
    series = sum(np.array(node.get(k)) * t**k for k in range(30))
    np.testing.assert_allclose(series, R0 @ expm_so3(w_b, t) @ u_b, rtol=0, atol=1e-14)
    # and agrees with the generic state construction u' = w × u
    u = jet.Integral(tuple(R0 @ u_b))
    u.d = jet.Cross(jet.VConst([tuple(R0 @ w_b)]), u)
    np.testing.assert_allclose(vcoeffs(u, 10), vcoeffs(node, 10), rtol=1e-14, atol=1e-16)
