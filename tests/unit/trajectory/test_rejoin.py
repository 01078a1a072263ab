"""The re-join after a mocap outage (companion.trajectory.segment.Rejoin) and the smoothstep's
derivative jet it is built on (companion.trajectory.timewarp.sigma_jet)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.trajectory import make_trajectory
from companion.trajectory.segment import (
    REJOIN_DERIVATIVE_MAX,
    REJOIN_EXCURSION_MAX,
    REJOIN_M,
    Rejoin,
    Shifted,
    rejoin_bound,
)
from companion.trajectory.timewarp import _s_jet, sigma_jet

G = np.array([0.0, 0.0, 9.81])
T0 = 25.0  # [s] caller's clock: the circle started at 10 s, 15 s in (cruise)


def circle():
    return Shifted(make_trajectory("circle", duration=40.0, blend_time=4.0), 10.0)


def jet(traj, t):
    return traj.sample(t).p_ned_derivs


def test_sigma_jet_matches_the_warp_table_and_its_own_differences():
    for s in (0.05, 0.3, 0.5, 0.72, 0.97):
        j = sigma_jet(s)
        np.testing.assert_allclose(j[:6], _s_jet(s)[1:], rtol=1e-12, atol=1e-12)  # σ..σ^(5) = S'..S^(6)
        h = 1e-6
        fd = (sigma_jet(s + h)[5] - sigma_jet(s - h)[5]) / (2 * h)  # σ^(6), which the table lacks
        assert fd == pytest.approx(j[6], rel=1e-5, abs=1e-3 * abs(j[5]) * h / 1e-6)
    assert sigma_jet(0.0) == (0.0,) * 7 and sigma_jet(1.0) == (1.0,) + (0.0,) * 6
    assert sigma_jet(-1.0) == sigma_jet(0.0) and sigma_jet(2.0) == sigma_jet(1.0)


@settings(max_examples=30, deadline=None)
@given(st.lists(st.floats(-0.2, 0.2), min_size=12, max_size=12), st.floats(1.0, 3.0))
def test_rejoin_starts_at_the_loads_state_and_ends_on_the_base_with_every_derivative(offs, T):
    base = circle()
    b = jet(base, T0)
    d = np.reshape(offs, (4, 3)) * [[1.0], [1.0], [5.0], [20.0]]  # m, m/s, m/s², m/s³
    state = b[:4] + d
    rj = Rejoin(base, T0, *state[:2], T, state[2], state[3])
    r = jet(rj, T0)
    np.testing.assert_allclose(r[:4], state, atol=1e-12)  # position .. jerk: the load's own
    np.testing.assert_allclose(r[4:], b[4:], atol=1e-9)  # orders 4..6: the base's (no step)
    np.testing.assert_array_equal(jet(rj, T0 + T + 1e-9), jet(base, T0 + T + 1e-9))  # the base from t0 + T
    np.testing.assert_allclose(jet(rj, T0 + T), jet(base, T0 + T), atol=1e-6)  # (t0 + T rounds either way)
    # ... and approaching it every derivative 0..6 converges (at least linearly: σ^(j), j ≤ 6,
    # vanish at 1; the 6th goes as σ^(7)·ε, the lower ones faster)
    gap3, gap6 = (np.abs(jet(rj, T0 + T - eps) - jet(base, T0 + T - eps)).max(axis=1) for eps in (1e-3, 1e-6))
    assert np.all(gap6 <= 2e-3 * gap3 + 1e-7), (gap3, gap6)


def test_rejoin_derivatives_match_finite_differences():
    base = circle()
    b = jet(base, T0)
    rj = Rejoin(base, T0, b[0] + [0.03, -0.02, 0.01], b[1] + [0.1, 0.0, -0.05], 1.5,
                b[2] + [0.2, 0.1, 0.0], b[3] + [1.0, 0.0, 0.5])
    h = 1e-4
    for t in (T0 + 0.2, T0 + 0.75, T0 + 1.3):
        fd = (jet(rj, t - 2 * h) - 8 * jet(rj, t - h) + 8 * jet(rj, t + h) - jet(rj, t + 2 * h)) / (12 * h)
        np.testing.assert_allclose(fd[:6], jet(rj, t)[1:], rtol=1e-6, atol=1e-6)


def test_rejoin_without_acceleration_and_jerk_keeps_the_bases():
    base = circle()
    b = jet(base, T0)
    rj = Rejoin(base, T0, b[0] + 0.05, b[1] - 0.1, 1.5)
    r = jet(rj, T0)
    np.testing.assert_allclose(r[0], b[0] + 0.05, atol=1e-12)
    np.testing.assert_allclose(r[1], b[1] - 0.1, atol=1e-12)
    np.testing.assert_allclose(r[2:], b[2:], atol=1e-12)
    assert rj.t_end == T0 + 1.5 and rj.duration == base.duration and rj.kind == "circle"
    np.testing.assert_array_equal(rj.sample(T0 + 0.4).yaw_derivs, base.sample(T0 + 0.4).yaw_derivs)  # the heading kept running


def cable_near(base, t, tilt):
    """A cable direction ``tilt`` [rad] off the one the base reference's acceleration wants."""
    u = jet(base, t)[2] - G
    q = -u / np.linalg.norm(u)
    off = np.cross(q, [0.0, 0.0, 1.0])
    q = q + tilt * off / np.linalg.norm(off)
    return q / np.linalg.norm(q)


@pytest.mark.parametrize("jerk", [False, True])
def test_from_load_puts_the_laws_cable_where_the_cable_is(jerk):
    """q^d = −(a − g e3)/‖a − g e3‖ of the reference at t0 is the measured cable q (DESIGN.md
    §5's flat map), and with ``jerk`` its rate is the cable's q̇ = ω_L × q: the law sees no cable
    error."""
    base = circle()
    q = cable_near(base, T0, 0.01)
    u0 = jet(base, T0)[2] - G
    qd_dot0 = -(jet(base, T0)[3] - (u0 @ jet(base, T0)[3]) / (u0 @ u0) * u0) / np.linalg.norm(u0)
    w = np.cross(q, qd_dot0) + [0.0, 0.0, 0.01]  # near the rate the reference wants
    w -= (w @ q) * q
    b = jet(base, T0)
    rj = Rejoin.from_load(base, T0, b[0] + 0.01, b[1], q, w, 1.5, jerk=jerk)
    r = jet(rj, T0)
    u = r[2] - G
    np.testing.assert_allclose(-u / np.linalg.norm(u), q, atol=1e-12)
    assert np.linalg.norm(u) == pytest.approx(np.linalg.norm(b[2] - G))  # the base's tension
    qd_dot = -(r[3] - (u @ r[3]) / (u @ u) * u) / np.linalg.norm(u)  # d/dt of −u/‖u‖
    if jerk:
        np.testing.assert_allclose(qd_dot, np.cross(w, q), atol=1e-12)
    else:
        np.testing.assert_array_equal(r[3], b[3])  # the base's jerk


def test_that_the_bound_table_is_the_blends_own():
    s = np.linspace(0.0, 1.0, 4001)
    W = np.array([[1.0 - sigma_jet(x)[0]] + [-v for v in sigma_jet(x)[1:]] for x in s])
    for i in range(4):
        G_ = [s ** (i - m) / math.factorial(i - m) if m <= i else 0.0 * s for m in range(7)]
        for k in range(7):
            f = sum(math.comb(k, j) * W[:, j] * G_[k - j] for j in range(k + 1))
            assert np.abs(f).max() == pytest.approx(REJOIN_M[i][k], rel=2e-3), (i, k)


@pytest.mark.parametrize("tilt,dv", [(0.005, 0.02), (0.02, 0.06), (0.03, 0.13), (0.15, 0.5)])
def test_a_large_offset_lengthens_the_rejoin_and_bounds_its_snap_crackle_and_excursion(tilt, dv):
    base = circle()
    b = jet(base, T0)
    q = cable_near(base, T0, tilt)
    rj = Rejoin.from_load(base, T0, b[0] + [0.01, 0.0, 0.0], b[1] + [0.0, dv, 0.0], q, (0.0, 0.0, 0.0), 1.5)
    assert 1.5 <= rj.T <= 3.0
    ts = np.linspace(T0, T0 + rj.T, 600)
    d = np.array([jet(rj, t) - jet(base, t) for t in ts])
    offs = [np.linalg.norm(e) for e in rj.e]
    for k, lim in REJOIN_DERIVATIVE_MAX.items():
        peak = np.linalg.norm(d[:, k], axis=1).max()
        assert peak <= rejoin_bound(offs, rj.T, k) * 1.001 and peak <= lim, (k, peak, rj.T)
    if offs[0] + offs[1] * rj.T * REJOIN_M[1][0] <= REJOIN_EXCURSION_MAX:  # possible at all
        assert np.linalg.norm(d[:, 0], axis=1).max() <= REJOIN_EXCURSION_MAX
    u = jet(rj, T0)[2] - G
    got = -u / np.linalg.norm(u)
    want = -(b[2] - G) / np.linalg.norm(b[2] - G)
    ang = lambda x, y: math.acos(min(1.0, float(x @ y)))  # noqa: E731
    assert ang(got, want) <= ang(q, want) + 1e-9 and ang(got, q) <= ang(q, want) + 1e-9  # between the two
    if tilt <= 0.005:
        assert rj.T == 1.5 and ang(got, q) < 1e-9  # small offsets: the cable matched, no longer blend
    if dv >= 0.5:
        assert ang(got, want) < 1e-9  # the velocity offset alone fills the excursion: no cable matched


def test_rejoin_rejects_bad_input():
    base = circle()
    with pytest.raises(ValueError, match="rejoin duration"):
        Rejoin(base, T0, (0, 0, 0), (0, 0, 0), 0.0)
    with pytest.raises(ValueError, match="rejoin v0"):
        Rejoin(base, T0, (0, 0, 0), (0, float("nan"), 0), 1.0)
