"""Analytic derivatives 0..6 of sampled trajectories: finite differences, zeros, continuity."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from companion.trajectory import make_trajectory

DURATION = 20.0
BLEND = 3.0
KINDS = ("hover", "lissajous", "circle")
HEADINGS = ("tangent", 30.0)
# inside start blend, start boundary, cruise, stop boundary, inside stop blend, both ends
TIMES = (0.0, 0.45, 1.5, 2.6, BLEND, 9.0, 13.7, DURATION - BLEND, 18.2, 19.6, DURATION)


def _matrix(traj, t: float) -> np.ndarray:
    """Jet as a (7, 4) array: columns N, E, D, psi; row k = k-th time derivative."""
    ref = traj.sample(t)
    return np.column_stack([ref.p_ned_derivs, ref.yaw_derivs])


def _five_point(traj, t: float, h: float) -> np.ndarray:
    return (
        _matrix(traj, t - 2 * h) - 8 * _matrix(traj, t - h)
        + 8 * _matrix(traj, t + h) - _matrix(traj, t + 2 * h)
    ) / (12 * h)


def _assert_derivatives_match_differences(traj, t: float, h: float = 1e-4) -> None:
    """Row k+1 against a 5-point central difference of row k, k = 0..5, all columns.

    The difference D(h/2) must agree with the analytic row within 2 |D(h) - D(h/2)| (the
    Richardson estimate of its own truncation error, which must itself be < 1e-6 relative)
    plus a rounding floor of 1e-9 relative.  Stencils may straddle blend boundaries and the
    ends (the hold outside [0, T] has all derivatives zero, matching the blends).
    """
    coarse, fine, mid = _five_point(traj, t, h), _five_point(traj, t, h / 2), _matrix(traj, t)
    scale = np.maximum(1.0, np.maximum(np.abs(mid[:-1]), np.abs(mid[1:])))
    estimate = np.abs(coarse[:-1] - fine[:-1])
    assert (estimate <= 1e-6 * scale).all(), f"t={t}: FD not converged, {estimate / scale}"
    error = np.abs(fine[:-1] - mid[1:])
    bound = 2 * estimate + 1e-9 * scale
    worse = error > bound
    assert not worse.any(), (
        f"t={t}: rows/cols {np.argwhere(worse).tolist()} error {error[worse]} bound {bound[worse]}"
    )


def _traj(kind: str, heading="tangent", **kw):
    kw.setdefault("duration", DURATION)
    kw.setdefault("blend_time", BLEND)
    return make_trajectory(kind, heading=heading, **kw)


@pytest.mark.parametrize("heading", HEADINGS)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("t", TIMES)
def test_that_every_derivative_order_matches_finite_differences(kind, heading, t):
    _assert_derivatives_match_differences(_traj(kind, heading), t)


@pytest.mark.parametrize("kind", KINDS)
def test_that_the_finite_difference_check_detects_a_wrong_derivative(kind):
    # Guard against a vacuous check: scaling one analytic row by 1.001 must be caught.
    traj = _traj(kind)
    mid = _matrix(traj, 1.5)
    fine = _five_point(traj, 1.5, 5e-5)
    if kind == "hover":
        assert np.abs(mid[1:]).max() == 0.0 and np.abs(fine).max() == 0.0
        return
    for k in range(1, 7):
        wrong = mid[k] * 1.001
        assert np.abs(fine[k - 1] - wrong).max() > 1e-9 * max(1.0, np.abs(mid[k]).max()), k


@pytest.mark.parametrize("heading", HEADINGS)
@pytest.mark.parametrize("kind", KINDS)
def test_that_derivatives_1_to_6_are_zero_at_start_and_after_the_end(kind, heading):
    traj = _traj(kind, heading)
    for t in (-5.0, -1e-9, 0.0, DURATION, DURATION + 1e-9, DURATION + 100.0):
        m = _matrix(traj, t)
        assert np.abs(m[1:]).max() <= 1e-12, (t, m[1:])
    assert np.array_equal(_matrix(traj, -5.0), _matrix(traj, 0.0))
    assert np.array_equal(_matrix(traj, DURATION + 100.0), _matrix(traj, DURATION))


@pytest.mark.parametrize("kind", KINDS)
def test_that_the_stop_blend_lands_exactly_on_the_held_end_point(kind):
    traj = _traj(kind)
    just_before = _matrix(traj, DURATION - 1e-6)
    held = _matrix(traj, DURATION + 1.0)
    assert np.abs(just_before[0] - held[0]).max() <= 1e-12
    assert np.abs(just_before[1:]).max() <= 1e-8  # row k ~ (1e-6 / T_b)^(7-k) * sigma^(7)(0)


@pytest.mark.parametrize("heading", HEADINGS)
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("boundary", [0.0, BLEND, DURATION - BLEND, DURATION])
def test_that_all_orders_are_continuous_across_blend_boundaries(kind, heading, boundary):
    traj = _traj(kind, heading)
    eps = 1e-8
    left, right = _matrix(traj, boundary - eps), _matrix(traj, boundary + eps)
    at = _matrix(traj, boundary)
    scale = np.maximum(1.0, np.abs(at))
    # A jump would show as O(1); a C^0 row changes by ~ |next row| * 2 eps.
    assert (np.abs(left - right) <= 1e-6 * scale).all(), np.abs(left - right) / scale
    assert (np.abs(left - at) <= 1e-6 * scale).all()


def test_that_a_trajectory_with_no_cruise_is_still_consistent():
    traj = make_trajectory("circle", duration=6.0, blend_time=3.0)
    for t in (0.0, 1.0, 3.0, 4.4, 6.0):
        _assert_derivatives_match_differences(traj, t)


@settings(max_examples=40, deadline=None)
@given(
    kind=st.sampled_from(("lissajous", "circle")),
    a=st.floats(min_value=0.3, max_value=1.5),
    b=st.floats(min_value=0.2, max_value=1.0),
    b_sign=st.sampled_from((-1.0, 1.0)),
    radius=st.floats(min_value=0.2, max_value=1.5),
    omega=st.floats(min_value=0.3, max_value=2.5),
    blend=st.floats(min_value=1.5, max_value=5.0),
    cruise=st.floats(min_value=0.0, max_value=10.0),
    frac=st.floats(min_value=-0.05, max_value=1.05),
)
def test_that_derivatives_match_differences_for_random_parameters(
    kind, a, b, b_sign, radius, omega, blend, cruise, frac
):
    duration = 2 * blend + cruise
    t = frac * duration
    # central differences (h = 1e-4) must not straddle a blend boundary, where the 7th
    # derivative jumps (C^6 by design): keep 3h away from 0, T_b, T - T_b and T
    assume(min(abs(t - k) for k in (0.0, blend, duration - blend, duration)) > 3e-4)
    traj = make_trajectory(
        kind, a=a, b=b_sign * b, radius=radius, omega=b_sign * omega, altitude=2.0,
        duration=duration, blend_time=blend,
    )
    _assert_derivatives_match_differences(traj, t)
