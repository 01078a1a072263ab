"""Faa di Bruno composition and the atan2 jet against closed-form references (no sympy)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.trajectory.jet import MAX_ORDER, atan2_jet, bell_polynomials, bell_table, compose, compose_any_order

finite = st.floats(min_value=-3.0, max_value=3.0, allow_nan=False, allow_infinity=False)
derivs6 = st.lists(finite, min_size=6, max_size=6)


def _close(got, want, rtol=1e-12, atol=1e-12):
    assert len(got) == len(want)
    for k, (g, w) in enumerate(zip(got, want)):
        assert abs(g - w) <= atol + rtol * abs(w), f"order {k}: got {g!r}, want {w!r}"


def _exp_series_derivatives(g):
    """Derivatives of exp(g(t)) by the series recurrence h_n = (1/n) sum k g_k h_{n-k}.

    Independent of Bell polynomials: works on Taylor coefficients g_k = g^(k)/k!.
    """
    n = len(g) - 1
    gc = [g[k] / math.factorial(k) for k in range(n + 1)]
    hc = [math.exp(gc[0])]
    for m in range(1, n + 1):
        hc.append(sum(k * gc[k] * hc[m - k] for k in range(1, m + 1)) / m)
    return [hc[k] * math.factorial(k) for k in range(n + 1)]


@given(derivs6)
def test_that_unrolled_bell_table_matches_the_recurrence(d):
    table = bell_polynomials(d, MAX_ORDER)
    flat = [table[n][k] for n in range(1, 7) for k in range(1, n + 1)]
    _close(bell_table(*d), flat, rtol=1e-12, atol=1e-12)


def test_that_bell_polynomials_of_ones_are_stirling_numbers_of_the_second_kind():
    # B_{n,k}(1, 1, ...) = S(n, k); row 6: 1, 31, 90, 65, 15, 1.
    table = bell_polynomials([1.0] * 6, 6)
    assert table[6][1:] == [1.0, 31.0, 90.0, 65.0, 15.0, 1.0]
    assert table[4][1:] == [1.0, 7.0, 6.0, 1.0]


@given(finite, derivs6)
def test_that_composing_exp_matches_the_series_recurrence(g0, d):
    g = [g0] + d
    f = [math.exp(g0)] * 7  # every derivative of exp is exp
    want = _exp_series_derivatives(g)
    scale = max(1.0, max(abs(w) for w in want))
    _close(compose(f, bell_table(*d)), want, rtol=1e-11, atol=1e-11 * scale)


@given(st.floats(min_value=-2.0, max_value=2.0))
def test_that_exp_of_t_squared_has_the_hermite_derivatives(t):
    # d^n/dt^n exp(t^2) = P_n(t) exp(t^2) with the polynomials below.
    e = math.exp(t * t)
    want = [
        e,
        2 * t * e,
        (4 * t**2 + 2) * e,
        (8 * t**3 + 12 * t) * e,
        (16 * t**4 + 48 * t**2 + 12) * e,
        (32 * t**5 + 160 * t**3 + 120 * t) * e,
        (64 * t**6 + 480 * t**4 + 720 * t**2 + 120) * e,
    ]
    got = compose([e] * 7, bell_table(2 * t, 2.0, 0.0, 0.0, 0.0, 0.0))
    _close(got, want, rtol=1e-12, atol=1e-12)


@given(st.floats(min_value=-3.0, max_value=3.0), st.floats(min_value=-3.0, max_value=3.0),
       st.floats(min_value=-2.0, max_value=2.0))
def test_that_sin_of_a_linear_map_has_derivatives_alpha_to_the_n(alpha, beta, t):
    u = alpha * t + beta
    f = [math.sin(u + k * math.pi / 2) for k in range(7)]
    want = [alpha**k * math.sin(u + k * math.pi / 2) for k in range(7)]
    _close(compose(f, bell_table(alpha, 0.0, 0.0, 0.0, 0.0, 0.0)), want, atol=1e-12)


@given(st.floats(min_value=-0.5, max_value=3.0))
def test_that_reciprocal_of_one_plus_t_matches_the_closed_form(t):
    # f(u) = 1/u, g(t) = 1 + t: d^n/dt^n 1/(1+t) = (-1)^n n! / (1+t)^(n+1)
    u = 1.0 + t
    f = [(-1) ** k * math.factorial(k) / u ** (k + 1) for k in range(7)]
    got = compose(f, bell_table(1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    _close(got, f, rtol=1e-12)


@given(st.floats(min_value=-1.5, max_value=1.5))
def test_that_exp_of_sin_matches_the_series_reference(t):
    # exp(sin t): compose and compose_any_order against the exp series recurrence.
    g = [math.sin(t + k * math.pi / 2) for k in range(7)]
    f = [math.exp(g[0])] * 7
    want = _exp_series_derivatives(g)
    _close(compose(f, bell_table(*g[1:])), want, rtol=1e-12, atol=1e-12)
    _close(compose_any_order(f, g), want, rtol=1e-12, atol=1e-12)


def test_that_bad_order_and_lengths_raise_value_errors():
    with pytest.raises(ValueError, match="order"):
        bell_polynomials([1.0, 2.0], 3)
    with pytest.raises(ValueError, match="f: expected"):
        compose_any_order([1.0, 2.0], [1.0, 2.0, 3.0])


@given(st.floats(min_value=0.1, max_value=3.0), st.floats(min_value=-3.0, max_value=3.0),
       st.floats(min_value=-5.0, max_value=5.0))
def test_that_the_angle_of_a_rotating_vector_is_linear(r, omega, tau):
    # (u, v) = r (cos(omega tau), sin(omega tau)) -> psi = omega tau (mod 2 pi), psi' = omega.
    u = [r * omega**k * math.cos(omega * tau + k * math.pi / 2) for k in range(7)]
    v = [r * omega**k * math.sin(omega * tau + k * math.pi / 2) for k in range(7)]
    psi = atan2_jet(u, v)
    assert abs(math.remainder(psi[0] - omega * tau, 2 * math.pi)) <= 1e-12
    _close(psi[1:], [omega, 0.0, 0.0, 0.0, 0.0, 0.0], atol=1e-12 * max(1.0, abs(omega)) ** 6)


@given(st.floats(min_value=-3.0, max_value=3.0))
def test_that_the_angle_of_one_and_tau_is_arctan_with_its_closed_form_derivatives(x):
    # (u, v) = (1, tau): psi = atan(tau), d^n psi = (n-1)! cos^n(theta) sin(n (theta + pi/2)).
    u = [1.0, 0, 0, 0, 0, 0, 0]
    v = [x, 1.0, 0, 0, 0, 0, 0]
    theta = math.atan(x)
    want = [theta] + [
        math.factorial(n - 1) * math.cos(theta) ** n * math.sin(n * (theta + math.pi / 2))
        for n in range(1, 7)
    ]
    _close(atan2_jet(u, v), want, rtol=1e-12, atol=1e-12)


@given(derivs6, derivs6, st.floats(min_value=0.1, max_value=4.0),
       st.floats(min_value=-3.0, max_value=3.0))
def test_that_angle_derivatives_are_invariant_to_scaling_and_rotation(du, dv, scale, rot):
    u = [1.0] + du
    v = [0.5] + dv
    c, s = math.cos(rot), math.sin(rot)
    u2 = [scale * (c * a - s * b) for a, b in zip(u, v)]
    v2 = [scale * (s * a + c * b) for a, b in zip(u, v)]
    base = atan2_jet(u, v)
    turned = atan2_jet(u2, v2)
    assert abs(math.remainder(turned[0] - base[0] - rot, 2 * math.pi)) <= 1e-12
    worst = max(1.0, max(abs(x) for x in base))
    _close(turned[1:], base[1:], rtol=1e-9, atol=1e-10 * worst)


@settings(max_examples=50)
@given(st.floats(min_value=-1.5, max_value=1.5))
def test_that_atan2_jet_matches_finite_differences_of_lower_orders(tau):
    # u = cos(tau) + 2, v = sin(2 tau): check psi^(1) against a central difference of psi.
    def jet(x):
        u = [math.cos(x + k * math.pi / 2) for k in range(7)]
        u[0] += 2.0
        v = [2.0**k * math.sin(2 * x + k * math.pi / 2) for k in range(7)]
        return atan2_jet(u, v)

    h = 1e-4
    lo, hi, mid = jet(tau - h), jet(tau + h), jet(tau)
    lo2, hi2 = jet(tau - 2 * h), jet(tau + 2 * h)
    for k in range(6):
        fd = (-hi2[k] + 8 * hi[k] - 8 * lo[k] + lo2[k]) / (12 * h)
        assert abs(fd - mid[k + 1]) <= 1e-6 * max(1.0, abs(mid[k + 1]), abs(mid[k])), k


def test_that_atan2_jet_rejects_the_zero_vector():
    with pytest.raises(ValueError, match="nonzero"):
        atan2_jet([0.0] * 7, [0.0] * 7)
