"""The C^6 smoothstep and the time warp tau(t)."""

from __future__ import annotations

import math
from fractions import Fraction

import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.trajectory.timewarp import (
    SMOOTHSTEP_ORDER,
    TimeWarp,
    _s_derivative_coefficients,
    _sigma_coefficients,
    smoothstep,
)

unit = st.floats(min_value=0.0, max_value=1.0)


def _exact_poly_derivative_at(coeffs, lowest, k, s):
    """k-th derivative at s (Fraction) of sum c_i s^(lowest + i), exactly."""
    total = Fraction(0)
    for i, c in enumerate(coeffs):
        power = lowest + i
        if power >= k:
            total += c * Fraction(math.perm(power, k)) * s ** (power - k)
    return total


def test_that_sigma_is_degree_13_with_derivatives_1_to_6_zero_at_both_ends_exactly():
    coeffs = _sigma_coefficients(SMOOTHSTEP_ORDER)
    lowest = SMOOTHSTEP_ORDER + 1
    assert lowest + len(coeffs) - 1 == 13
    assert _exact_poly_derivative_at(coeffs, lowest, 0, Fraction(0)) == 0
    assert _exact_poly_derivative_at(coeffs, lowest, 0, Fraction(1)) == 1
    for k in range(1, 7):
        for end in (Fraction(0), Fraction(1)):
            assert _exact_poly_derivative_at(coeffs, lowest, k, end) == 0, (k, end)
    # and it is not C^7 (the order is exactly 6): the 7th derivative is nonzero at the ends
    assert _exact_poly_derivative_at(coeffs, lowest, 7, Fraction(0)) != 0


def test_that_the_integral_of_sigma_over_the_blend_is_one_half():
    rows = _s_derivative_coefficients(SMOOTHSTEP_ORDER)
    assert math.fsum(rows[0]) == pytest.approx(0.5, abs=1e-15)
    assert math.fsum(rows[1]) == pytest.approx(1.0, abs=1e-13)  # S' = sigma, sigma(1) = 1


@given(unit)
def test_that_sigma_is_symmetric_and_monotone(s):
    assert smoothstep(s) + smoothstep(1.0 - s) == pytest.approx(1.0, abs=1e-15)
    assert 0.0 <= smoothstep(s) <= 1.0 + 1e-15
    ds = 1e-3
    if s + ds <= 1.0:
        assert smoothstep(s + ds) >= smoothstep(s)


def _tau(warp, t):
    return warp.jet(t)[1]


def _five_point(f, t, h):
    """Five-point central difference of each entry of the tuple-valued f at t."""
    a, b, c, d = f(t - 2 * h), f(t - h), f(t + h), f(t + 2 * h)
    return [(a[k] - 8 * b[k] + 8 * c[k] - d[k]) / (12 * h) for k in range(len(a))]


@pytest.mark.parametrize("t", [-0.1, 0.0, 0.4, 1.0, 1.7, 2.0, 5.0, 8.0, 8.3, 9.1, 10.0, 10.2])
def test_that_tau_derivatives_match_central_differences(t):
    # Outside [0, T] the warp is held (jet() clamps), so stencils across 0 and T are valid:
    # tau is C^7 there with derivatives 1..7 zero.  Tolerance: the Richardson estimate
    # |D(h) - D(h/2)| of the truncation error (itself asserted tiny) plus a rounding floor.
    warp = TimeWarp(10.0, 2.0)
    h = 1e-4

    def f(x):
        return _tau(warp, x)

    coarse, fine, mid = _five_point(f, t, h), _five_point(f, t, h / 2), f(t)
    for k in range(6):
        scale = max(1.0, abs(mid[k]), abs(mid[k + 1]))
        estimate = abs(coarse[k] - fine[k])
        assert estimate <= 1e-6 * scale, (t, k, estimate)
        error = abs(fine[k] - mid[k + 1])
        assert error <= 2 * estimate + 1e-10 * scale, (t, k, fine[k], mid[k + 1])


def test_that_tau_reaches_the_cruise_line_and_the_end_value():
    warp = TimeWarp(10.0, 2.0)
    assert _tau(warp, 2.0)[0] == pytest.approx(1.0, abs=1e-15)  # T_b / 2
    assert _tau(warp, 5.0) == (4.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    assert warp.jet(5.0)[0] is True
    assert warp.jet(1.0)[0] is False
    assert _tau(warp, 10.0)[0] == pytest.approx(8.0, abs=1e-15)
    assert _tau(warp, 10.0)[1:] == (0.0,) * 6
    assert _tau(warp, 0.0) == (0.0,) * 7


@pytest.mark.parametrize("boundary", [2.0, 8.0])
def test_that_tau_is_continuous_in_all_orders_across_blend_boundaries(boundary):
    warp = TimeWarp(10.0, 2.0)
    eps = 1e-9
    left, right = _tau(warp, boundary - eps), _tau(warp, boundary + eps)
    for k in range(7):
        assert abs(left[k] - right[k]) <= 1e-6, (k, left[k], right[k])


def test_that_a_blend_only_warp_without_cruise_is_smooth_at_midpoint():
    warp = TimeWarp(4.0, 2.0)
    left, right = _tau(warp, 2.0 - 1e-9), _tau(warp, 2.0 + 1e-9)
    for k in range(7):
        assert abs(left[k] - right[k]) <= 1e-6, k
    assert _tau(warp, 4.0)[0] == pytest.approx(2.0, abs=1e-15)


@pytest.mark.parametrize(
    "duration, blend_time",
    [(3.0, 2.0), (0.0, 0.0), (10.0, -1.0), (math.inf, 1.0), (10.0, math.nan)],
)
def test_that_bad_warp_arguments_raise(duration, blend_time):
    with pytest.raises(ValueError, match="blend_time"):
        TimeWarp(duration, blend_time)


def test_that_zero_blend_time_is_the_identity_warp_between_held_ends():
    warp = TimeWarp(10.0, 0.0)
    assert warp.jet(0.0) == (False, (0.0,) * 7)
    assert warp.jet(3.5) == (True, (3.5, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    assert warp.jet(10.0) == (False, (10.0,) + (0.0,) * 6)
    assert warp.jet(-1.0) == warp.jet(0.0) and warp.jet(11.0) == warp.jet(10.0)
