"""What the trajectories look like: cruise formulas, headings, hover, the RefJet contract."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.trajectory import RefJet, Trajectory, make_trajectory

DURATION = 40.0
BLEND = 4.0
CRUISE_TIMES = np.linspace(BLEND, DURATION - BLEND, 37)


def _lissajous_unwarped(a, b, altitude, tau):
    """Eq. (17) and its tau-derivatives 0..6, written independently with phase shifts."""
    k = np.arange(7)[:, None]
    x = a * b**k * np.sin(b * tau + k * np.pi / 2)
    y = a * (2 * b) ** k * np.sin(2 * b * tau + k * np.pi / 2)
    z = a / 4 * b**k * np.cos(b * tau + k * np.pi / 2)
    z[0] -= altitude
    return np.hstack([x, y, z])


def _circle_unwarped(radius, omega, altitude, tau):
    k = np.arange(7)[:, None]
    x = radius * omega**k * np.cos(omega * tau + k * np.pi / 2)
    y = radius * omega**k * np.sin(omega * tau + k * np.pi / 2)
    z = np.zeros((7, 1))
    z[0] = -altitude
    return np.hstack([x, y, z])


@pytest.mark.parametrize("a, b, altitude", [(1.0, 0.5, 1.0), (0.6, -0.9, 1.5)])
def test_that_the_lissajous_equals_eq_17_in_cruise(a, b, altitude):
    traj = make_trajectory("lissajous", a=a, b=b, altitude=altitude,
                           duration=DURATION, blend_time=BLEND)
    for t in CRUISE_TIMES:
        want = _lissajous_unwarped(a, b, altitude, t - BLEND / 2)
        np.testing.assert_allclose(traj.sample(t).p_ned_derivs, want, rtol=0, atol=1e-12)


@pytest.mark.parametrize("radius, omega, altitude", [(0.75, 1.7, 0.8), (1.2, -0.6, 2.0)])
def test_that_the_circle_equals_its_formula_in_cruise(radius, omega, altitude):
    traj = make_trajectory("circle", radius=radius, omega=omega, altitude=altitude,
                           duration=DURATION, blend_time=BLEND)
    for t in CRUISE_TIMES:
        ref = traj.sample(t)
        tau = t - BLEND / 2
        np.testing.assert_allclose(ref.p_ned_derivs, _circle_unwarped(radius, omega, altitude, tau),
                                   rtol=0, atol=1e-12)
        # psi(tau) = omega tau + sign(omega) pi/2, analytic
        assert ref.yaw_derivs[0] == pytest.approx(omega * tau + math.copysign(math.pi / 2, omega),
                                           abs=1e-12)
        np.testing.assert_array_equal(ref.yaw_derivs[1:], [omega, 0, 0, 0, 0, 0])


def test_that_the_defaults_are_the_seed_figure_eight_and_circle():
    liss = make_trajectory("lissajous", duration=DURATION, blend_time=BLEND)
    np.testing.assert_allclose(liss.sample(BLEND).p_ned_derivs,
                               _lissajous_unwarped(1.0, 0.5, 1.0, BLEND / 2), atol=1e-12)
    circle = make_trajectory("circle", duration=DURATION, blend_time=BLEND)
    np.testing.assert_allclose(circle.sample(BLEND).p_ned_derivs,
                               _circle_unwarped(0.75, 1.7, 0.8, BLEND / 2), atol=1e-12)
    assert circle.sample(10.0).p_ned_derivs[0, 2] == -0.8
    hover = make_trajectory("hover", duration=DURATION, blend_time=BLEND)
    np.testing.assert_array_equal(hover.sample(10.0).p_ned_derivs[0], [0.0, 0.0, -1.0])


@pytest.mark.parametrize("kind", ["lissajous", "circle"])
@pytest.mark.parametrize("b_sign", [1.0, -1.0])
def test_that_tangent_heading_is_parallel_to_the_horizontal_velocity(kind, b_sign):
    traj = make_trajectory(kind, b=0.5 * b_sign, omega=1.7 * b_sign,
                           duration=DURATION, blend_time=BLEND)
    times = np.concatenate([np.linspace(0.05, BLEND, 9), CRUISE_TIMES,
                            np.linspace(DURATION - BLEND, DURATION - 0.05, 9)])
    for t in times:
        ref = traj.sample(t)
        v = ref.p_ned_derivs[1, :2]
        r1 = np.array([math.cos(ref.yaw_derivs[0]), math.sin(ref.yaw_derivs[0])])
        speed = np.linalg.norm(v)
        assert speed > 0.0, t
        assert abs(r1[0] * v[1] - r1[1] * v[0]) <= 1e-12 * speed, t  # angle error <= 1e-12
        assert r1 @ v > 0.999999 * speed, t


@pytest.mark.parametrize("kind", ["lissajous", "circle"])
def test_that_tangent_heading_is_defined_at_rest_from_the_path_tangent(kind):
    traj = make_trajectory(kind, duration=DURATION, blend_time=BLEND)
    ref = traj.sample(0.0)
    assert np.abs(ref.p_ned_derivs[1:]).max() == 0.0  # at rest...
    if kind == "circle":
        assert ref.yaw_derivs[0] == pytest.approx(math.pi / 2, abs=1e-15)  # dp/dtau = (0, r w, 0)
    else:
        assert ref.yaw_derivs[0] == pytest.approx(math.atan2(2.0, 1.0), abs=1e-15)  # a b (1, 2)


def test_that_the_lissajous_tangent_heading_angle_formula_holds_in_cruise():
    # psi' = (x' y'' - y' x'') / (x'^2 + y'^2), in cruise where tau' = 1.
    traj = make_trajectory("lissajous", duration=DURATION, blend_time=BLEND)
    for t in CRUISE_TIMES:
        d = _lissajous_unwarped(1.0, 0.5, 1.0, t - BLEND / 2)
        want = (d[1, 0] * d[2, 1] - d[1, 1] * d[2, 0]) / (d[1, 0] ** 2 + d[1, 1] ** 2)
        assert traj.sample(t).yaw_derivs[1] == pytest.approx(want, rel=1e-12, abs=1e-12)


@pytest.mark.parametrize("b", [0.5, -0.5])
def test_that_the_lissajous_heading_never_jumps_by_two_pi(b):
    traj = make_trajectory("lissajous", b=b, duration=60.0, blend_time=BLEND)
    dt = 0.01
    times = np.arange(-0.5, 61.0, dt)
    psi = np.array([traj.sample(t).yaw_derivs[0] for t in times])
    rate = np.array([traj.sample(t).yaw_derivs[1] for t in times])
    # consecutive steps stay within what the analytic rate allows (no 2 pi branch jumps)
    assert (np.abs(np.diff(psi)) <= dt * np.maximum(np.abs(rate[:-1]), np.abs(rate[1:])) * 1.5
            + 1e-9).all()
    assert psi.max() - psi.min() < 2 * math.pi  # figure-eight: heading oscillates, no winding


@pytest.mark.parametrize("kind", ["hover", "lissajous", "circle"])
@pytest.mark.parametrize("heading_deg", [0.0, -45.0, 120.5])
def test_that_a_numeric_heading_is_constant_and_in_degrees(kind, heading_deg):
    traj = make_trajectory(kind, heading=heading_deg, duration=DURATION, blend_time=BLEND)
    for t in (-1.0, 0.0, 1.3, 20.0, 38.0, 50.0):
        yaw = traj.sample(t).yaw_derivs
        assert yaw[0] == math.radians(heading_deg)
        assert not yaw[1:].any()


def test_that_hover_stays_put_with_tangent_heading_north():
    traj = make_trajectory("hover", altitude=1.3, duration=DURATION, blend_time=BLEND)
    for t in (-1.0, 0.0, 2.0, 20.0, 40.0, 41.0):
        ref = traj.sample(t)
        np.testing.assert_array_equal(ref.p_ned_derivs[0], [0.0, 0.0, -1.3])
        assert not ref.p_ned_derivs[1:].any()
        np.testing.assert_array_equal(ref.yaw_derivs, np.zeros(7))


def test_that_samples_obey_the_refjet_contract():
    traj = make_trajectory("lissajous", duration=DURATION, blend_time=BLEND)
    assert isinstance(traj, Trajectory)
    assert traj.duration == DURATION
    for t in (-2.0, 1.0, 20.0, 50.0):
        ref = traj.sample(t)
        assert isinstance(ref, RefJet)
        assert ref.t == t
        assert ref.p_ned_derivs.shape == (7, 3) and ref.p_ned_derivs.dtype == np.float64
        assert ref.yaw_derivs.shape == (7,) and ref.yaw_derivs.dtype == np.float64
        with pytest.raises(ValueError):
            ref.p_ned_derivs[0, 0] = 1.0  # read-only: the held jets are shared between samples
        with pytest.raises(AttributeError):
            ref.t = 0.0  # frozen


@pytest.mark.parametrize("t", [math.nan, math.inf, -math.inf])
def test_that_sampling_a_non_finite_time_raises(t):
    traj = make_trajectory("circle", duration=DURATION, blend_time=BLEND)
    with pytest.raises(ValueError, match="t: expected a finite time"):
        traj.sample(t)


def test_that_refjet_validates_shape_and_finiteness():
    good_p, good_yaw = np.zeros((7, 3)), np.zeros(7)
    RefJet(0.0, good_p, good_yaw)
    with pytest.raises(ValueError, match=r"p_ned_derivs: expected shape \(7, 3\), got \(6, 3\)"):
        RefJet(0.0, np.zeros((6, 3)), good_yaw)
    with pytest.raises(ValueError, match=r"yaw_derivs: expected shape \(7,\), got \(7, 1\)"):
        RefJet(0.0, good_p, np.zeros((7, 1)))
    bad = good_p.copy()
    bad[3, 1] = math.nan
    with pytest.raises(ValueError, match="p_ned_derivs: expected finite"):
        RefJet(0.0, bad, good_yaw)
    with pytest.raises(ValueError, match="t: expected a finite"):
        RefJet(math.nan, good_p, good_yaw)
    coerced = RefJet(1.0, [[0] * 3] * 7, [0] * 7)
    assert coerced.p_ned_derivs.dtype == np.float64 and coerced.yaw_derivs.shape == (7,)


def test_that_the_fast_refjet_constructors_check_what_the_dataclass_checks():
    p = [float(i) for i in range(21)]
    y = [0.5] * 7
    r = RefJet.from_rows(2.0, p, y)
    np.testing.assert_array_equal(r.p_ned_derivs, np.reshape(p, (7, 3)))
    assert r.yaw_derivs.tolist() == y and r.t == 2.0
    with pytest.raises(ValueError):
        r.p_ned_derivs[0, 0] = 1.0  # read-only like every sample
    s = r.retimed(7.0)
    assert s.t == 7.0 and s.p_ned_derivs is r.p_ned_derivs and r.t == 2.0
    bad = list(p)
    bad[10] = math.inf
    with pytest.raises(ValueError, match="p_ned_derivs: expected finite"):
        RefJet.from_rows(0.0, bad, y)
    with pytest.raises(ValueError, match="yaw_derivs: expected finite"):
        RefJet.from_rows(0.0, p, [math.nan] * 7)
    with pytest.raises(ValueError, match=r"p_ned_derivs: expected shape \(7, 3\), got \(6, 3\)"):
        RefJet.from_rows(0.0, p[:18], y)
    for t in (math.nan, math.inf):
        with pytest.raises(ValueError, match="t: expected a finite"):
            RefJet.from_rows(t, p, y)
        with pytest.raises(ValueError, match="t: expected a finite"):
            r.retimed(t)


@settings(max_examples=60, deadline=None)
@given(kind=st.sampled_from(("hover", "lissajous", "circle")),
       t=st.floats(min_value=-10.0, max_value=60.0))
def test_that_every_sample_is_finite_and_held_values_match_the_ends(kind, t):
    traj = make_trajectory(kind, duration=DURATION, blend_time=BLEND)
    ref = traj.sample(t)
    assert np.isfinite(ref.p_ned_derivs).all() and np.isfinite(ref.yaw_derivs).all()
    if t <= 0.0:
        np.testing.assert_array_equal(ref.p_ned_derivs, traj.sample(0.0).p_ned_derivs)
    if t >= DURATION:
        np.testing.assert_array_equal(ref.p_ned_derivs, traj.sample(DURATION).p_ned_derivs)
        assert not ref.p_ned_derivs[1:].any() and not ref.yaw_derivs[1:].any()


def test_that_zero_blend_time_flies_the_unwarped_path_between_held_ends():
    traj = make_trajectory("lissajous", duration=20.0, blend_time=0.0)
    for t in (1e-6, 0.5, 7.3, 19.99):
        np.testing.assert_allclose(traj.sample(t).p_ned_derivs, _lissajous_unwarped(1.0, 0.5, 1.0, t),
                                   rtol=0, atol=1e-12)
    start, end = traj.sample(0.0), traj.sample(20.0)
    np.testing.assert_allclose(start.p_ned_derivs[0], _lissajous_unwarped(1.0, 0.5, 1.0, 0.0)[0])
    np.testing.assert_allclose(end.p_ned_derivs[0], _lissajous_unwarped(1.0, 0.5, 1.0, 20.0)[0],
                               atol=1e-12)
    assert not start.p_ned_derivs[1:].any() and not end.p_ned_derivs[1:].any()  # held, by contract
