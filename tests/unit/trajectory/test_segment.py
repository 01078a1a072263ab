"""Rest-to-rest segments and shifted references (companion.trajectory.segment)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.trajectory import make_trajectory
from companion.trajectory.segment import Shifted, make_segment, segment_duration

coord = st.floats(-3, 3, allow_nan=False)


@settings(max_examples=40, deadline=None)
@given(st.tuples(coord, coord, coord), st.tuples(coord, coord, coord), st.floats(0.3, 10))
def test_segment_rests_at_both_ends_and_peaks_at_twice_the_mean_speed(p0, p1, T):
    s = make_segment(p0, p1, T, 0.4)
    a, b = s.sample(0.0), s.sample(T)
    np.testing.assert_allclose(a.p_ned_derivs[0], p0, atol=1e-12)
    np.testing.assert_allclose(b.p_ned_derivs[0], p1, atol=1e-9)
    assert np.abs(a.p_ned_derivs[1:]).max() == 0.0 and np.abs(b.p_ned_derivs[1:]).max() < 1e-9
    mid = s.sample(T / 2)
    d = np.subtract(p1, p0)
    np.testing.assert_allclose(mid.p_ned_derivs[1], 2 * d / T, atol=1e-9)
    assert mid.yaw_derivs[0] == 0.4 and not mid.yaw_derivs[1:].any()


def test_segment_derivatives_match_finite_differences():
    s = make_segment((0, 0, 0), (1.0, -0.5, -0.7), 3.0, 0.0)
    h = 1e-5
    for t in (0.3, 1.1, 1.5, 2.6):
        for k in range(4):
            fd = (s.sample(t + h).p_ned_derivs[k] - s.sample(t - h).p_ned_derivs[k]) / (2 * h)
            np.testing.assert_allclose(fd, s.sample(t).p_ned_derivs[k + 1], rtol=1e-5, atol=1e-4 * 10**k)


def test_segment_rejects_bad_input():
    with pytest.raises(ValueError, match="duration"):
        make_segment((0, 0, 0), (1, 0, 0), 0.0, 0.0)
    with pytest.raises(ValueError, match="finite 3-vectors"):
        make_segment((0, 0, float("nan")), (1, 0, 0), 1.0, 0.0)
    assert segment_duration((0, 0, 0), (0, 0, 0.01), 0.25) == 0.5
    assert segment_duration((0, 0, 0), (3, 4, 0), 0.5) == pytest.approx(10.0)


def test_shifted_starts_the_trajectory_at_t0():
    traj = make_trajectory("circle", duration=20.0, blend_time=2.0)
    sh = Shifted(traj, 100.0)
    for t in (99.0, 100.0, 107.3, 125.0):
        r = sh.sample(t)
        assert r.t == t
        np.testing.assert_array_equal(r.p_ned_derivs, traj.sample(t - 100.0).p_ned_derivs)
    assert sh.end_time() == 120.0


def test_brake_starts_at_the_motion_and_stops_half_way():
    from companion.trajectory.segment import Brake

    b = Brake((1.0, 2.0, -1.0), (1.2, -0.4, 0.1), 0.5, 1.7, 2.0)
    r0, r1 = b.sample(0.0), b.sample(2.0)
    np.testing.assert_allclose(r0.p_ned_derivs[0], (1.0, 2.0, -1.0))
    np.testing.assert_allclose(r0.p_ned_derivs[1], (1.2, -0.4, 0.1))
    assert np.abs(r0.p_ned_derivs[2:]).max() == 0.0 and r0.yaw_derivs[1] == 1.7
    np.testing.assert_allclose(r1.p_ned_derivs[0], np.add((1.0, 2.0, -1.0), np.multiply((1.2, -0.4, 0.1), 1.0)), atol=1e-12)
    assert np.abs(r1.p_ned_derivs[1:]).max() < 1e-12
    h = 1e-5
    for t in (0.2, 0.9, 1.7):
        for k in range(4):
            fd = (b.sample(t + h).p_ned_derivs[k] - b.sample(t - h).p_ned_derivs[k]) / (2 * h)
            np.testing.assert_allclose(fd, b.sample(t).p_ned_derivs[k + 1], rtol=1e-5, atol=1e-4 * 10**k)
