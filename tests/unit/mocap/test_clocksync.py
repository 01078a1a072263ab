"""companion.mocap.clocksync against synthetic stamps: offset, jitter, drift, clock steps in
both directions, a lone future outlier, gaps, and a property test of the min estimator."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.mocap.clocksync import ClockSync

RATE = 200.0                 # samples/s (two bodies at 100 Hz)


def stream(cs: ClockSync, n: int, *, t0: float, offset, latency, rng, start_k: int = 0):
    """Feed n samples; true local capture time t_k = t0 + k/RATE, mocap stamp t_k - offset(t_k),
    arrival t_k + latency. Returns rows (t, stamp, arrival, admitted, error of to_local(stamp)
    right after the sample)."""
    rows = []
    for k in range(start_k, start_k + n):
        t = t0 + k / RATE
        stamp = t - offset(t)
        arr = t + latency(rng)
        ok = cs.observe(stamp, arr)
        rows.append((t, stamp, arr, ok, cs.to_local(stamp) - t))
    return rows


def test_that_a_constant_offset_is_recovered_to_within_the_jitter_floor(rng):
    cs = ClockSync(window_s=1.0, min_latency_s=0.001)
    rows = stream(cs, 2000, t0=50.0, offset=lambda t: 1234.5, rng=rng,
                  latency=lambda r: 0.001 + r.uniform(0.0, 0.002))
    assert all(r[3] for r in rows)
    err = cs.offset - 1234.5
    # offset = min(d) - min_latency >= true; 200 uniform samples: min excess ~ 10 us
    assert 0.0 <= err < 1e-4, err
    t, stamp, arr, _, _ = rows[-1]
    assert abs(cs.to_local(stamp) - t) < 1e-4
    assert abs(cs.age(stamp, arr) - (arr - t)) < 1e-4


def test_that_the_offset_follows_a_slow_drift_with_a_lag_under_drift_times_window(rng):
    drift = 1e-4                                   # 100 ppm
    cs = ClockSync(window_s=1.0)
    rows = stream(cs, 20 * 200, t0=0.0, offset=lambda t: 3.0 + drift * t, rng=rng,
                  latency=lambda r: r.uniform(0.0, 0.002))
    assert all(r[3] for r in rows)
    worst = max(abs(r[4]) for r in rows if r[0] > 1.0)
    assert worst < drift * 1.0 + 1e-4, worst


def test_that_a_backward_step_recovers_within_the_window(rng):
    cs = ClockSync(window_s=0.5)
    lat = lambda r: r.uniform(0.0, 0.001)              # noqa: E731
    stream(cs, 400, t0=10.0, offset=lambda t: 0.0, rng=rng, latency=lat)
    # mocap clock stepped back by 0.3 s at t = 12 s: d = arrival - stamp rises by 0.3 s
    rows = stream(cs, 400, t0=10.0, offset=lambda t: 0.3, rng=rng, latency=lat, start_k=400)
    t_step = rows[0][0]
    assert all(r[3] for r in rows)                     # admitted (the old min ages out)
    early = [abs(r[4]) for r in rows if r[0] - t_step < 0.45]
    late = [abs(r[4]) for r in rows if r[0] - t_step > 0.5 + 0.01]
    assert min(early) > 0.29                           # old minimum still in the window
    assert max(late) < 1e-3                            # recovered after window_s
    assert cs.steps == 0


def test_that_a_forward_step_is_confirmed_after_confirm_n_samples(rng):
    cs = ClockSync(window_s=1.0, step_tol_s=0.005, confirm_n=3)
    lat = lambda r: r.uniform(0.0, 0.001)              # noqa: E731
    stream(cs, 200, t0=0.0, offset=lambda t: 0.0, rng=rng, latency=lat)
    rows = stream(cs, 50, t0=0.0, offset=lambda t: -0.2, rng=rng, latency=lat, start_k=200)
    assert [r[3] for r in rows[:3]] == [False, False, True]
    assert all(r[3] for r in rows[3:])
    assert cs.held == 2 and cs.steps == 1
    assert max(abs(r[4]) for r in rows[2:]) < 1e-3


def test_that_a_lone_future_stamp_is_held_and_leaves_the_offset_alone(rng):
    cs = ClockSync(window_s=1.0, confirm_n=3)
    stream(cs, 200, t0=0.0, offset=lambda t: 5.0, rng=rng, latency=lambda r: 0.002)
    before = cs.offset
    assert cs.observe(-5.0 + 1.0 + 1.0, 1.0) is False       # stamp 1 s ahead of its arrival
    assert cs.offset == before
    assert cs.observe(1.005 - 5.0, 1.007) is True            # a normal one breaks the run
    assert cs.observe(-5.0 + 2.0 + 1.0, 1.01) is False       # so this starts a new run
    assert cs.held == 2 and cs.steps == 0 and cs.offset == pytest.approx(before)


def test_that_held_samples_that_disagree_do_not_confirm_a_step():
    cs = ClockSync(window_s=10.0, step_tol_s=0.005, confirm_n=2)
    assert cs.observe(0.0, 0.0)
    assert cs.observe(1.0, 0.1) is False          # d = -0.9
    assert cs.observe(2.0, 0.2) is False          # d = -1.8: another value, restarts the run
    assert cs.observe(2.1, 0.3) is True           # d = -1.8 again: confirmed
    assert cs.steps == 1 and cs.offset == pytest.approx(-1.8)


def test_that_a_gap_longer_than_the_window_starts_afresh():
    cs = ClockSync(window_s=0.5, step_tol_s=0.005)
    assert cs.observe(0.0, 1.0)
    assert cs.observe(0.5, 1.5)
    assert cs.observe(10.0, 2.1) is True          # d dropped by 8.9 s, but the window is empty
    assert cs.offset == pytest.approx(-7.9)


def test_that_reset_forgets_and_the_next_sample_defines_the_offset():
    cs = ClockSync()
    cs.observe(100.0, 1.0)
    cs.reset()
    assert cs.offset is None and cs.resets == 1
    with pytest.raises(RuntimeError, match="no sample observed"):
        cs.to_local(0.0)
    cs.observe(3.0, 4.0)
    assert cs.offset == 1.0


def test_that_memory_is_bounded_by_max_samples():
    cs = ClockSync(window_s=1e6, max_samples=16)
    for k in range(1000):                         # increasing d: nothing pops from the back
        cs.observe(0.0, k * 0.001)
    assert len(cs._win) == 16


@pytest.mark.parametrize("kw, match", [
    ({"window_s": 0.0}, "window_s expected a finite number > 0"),
    ({"min_latency_s": -1e-3}, "min_latency_s expected a finite number >= 0"),
    ({"step_tol_s": math.nan}, "step_tol_s"),
    ({"confirm_n": 0}, "confirm_n expected an int >= 1"),
    ({"max_samples": 2.5}, "max_samples"),
])
def test_that_bad_settings_are_refused_with_the_name(kw, match):
    with pytest.raises(ValueError, match=match):
        ClockSync(**kw)


@given(offset=st.floats(-1e6, 1e6), min_lat=st.floats(0.0, 0.01),
       excess=st.lists(st.floats(0.0, 0.05), min_size=1, max_size=60),
       period=st.floats(1e-3, 0.02))
def test_property_offset_is_min_latency_biased_and_ages_never_below_min_latency(
        offset, min_lat, excess, period):
    """With latencies min_lat + excess_k and a window holding every sample, the estimate is
    true offset + min(excess) (never early), and no admitted sample has age < min_lat."""
    cs = ClockSync(window_s=1e3, min_latency_s=min_lat, step_tol_s=1.0)
    for k, e in enumerate(excess):
        t = 1000.0 + k * period
        stamp = t - offset
        arr = t + min_lat + e
        assert cs.observe(stamp, arr)
        assert cs.age(stamp, arr) >= min_lat - 1e-6
        assert cs.offset - offset == pytest.approx(min(excess[:k + 1]), abs=1e-6)
    np.testing.assert_allclose(cs.to_local(1000.0 - offset), 1000.0 + min(excess), atol=1e-6)
