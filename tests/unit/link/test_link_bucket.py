"""TokenBucket: 100 Hz offers become 45 Hz frames on average, never two in consecutive steps,
no catch-up burst after a pause; a strict 1-token bucket would lose the fractions."""

from __future__ import annotations

import random

import pytest

from companion.link.bucket import TokenBucket


def _run(bucket: TokenBucket, times) -> list[float]:
    return [t for t in times if bucket.take(t)]


def _gaps(ts):
    return [b - a for a, b in zip(ts, ts[1:])]


def test_that_100_hz_offers_send_45_per_second_spaced_by_at_least_two_steps():
    sent = _run(TokenBucket(45.0), [i * 0.01 for i in range(1000)])     # 10 s
    assert len(sent) == pytest.approx(450, abs=1)
    gaps = _gaps(sent)
    assert min(gaps) == pytest.approx(0.02) and max(gaps) == pytest.approx(0.03)
    per_second = [sum(1 for t in sent if k <= t < k + 1) for k in range(10)]
    assert all(44 <= n <= 46 for n in per_second), per_second


def test_that_jittered_offers_keep_the_average_and_half_an_interval_between_frames():
    rng = random.Random(3)
    times = sorted(i * 0.01 + rng.uniform(-0.003, 0.003) for i in range(3000))
    sent = _run(TokenBucket(45.0), times)
    assert len(sent) / (times[-1] - times[0]) == pytest.approx(45.0, abs=0.5)
    assert min(_gaps(sent)) > 0.5 / 45.0


def test_that_a_pause_gives_one_frame_and_no_catch_up_burst():
    b = TokenBucket(45.0)
    _run(b, [i * 0.01 for i in range(100)])
    after = _run(b, [5.0 + i * 0.01 for i in range(100)])                # 4 s silence
    assert after[0] == 5.0 and min(_gaps(after)) >= 0.02 - 1e-9
    assert len(after) == pytest.approx(45, abs=1)


def test_that_a_strict_one_token_bucket_would_send_only_33_hz():
    sent = _run(TokenBucket(45.0, capacity=1.0), [i * 0.01 for i in range(1000)])
    assert len(sent) == pytest.approx(334, abs=2)                        # why capacity is 1.5


def test_that_ready_does_not_take_and_a_clock_step_back_adds_nothing():
    b = TokenBucket(45.0)
    assert b.ready(0.0) and b.ready(0.0) and b.take(0.0)
    assert not b.ready(0.01) and not b.take(0.01)
    assert not b.take(-5.0)                              # backwards: no tokens appear
    assert b.ready(0.02) and b.take(0.02)


@pytest.mark.parametrize("kw, name", [({"rate_hz": 0.0}, "rate_hz"), ({"rate_hz": float("nan")}, "rate_hz"),
                                      ({"rate_hz": 45.0, "capacity": 0.5}, "capacity")])
def test_that_bad_parameters_are_named(kw, name):
    with pytest.raises(ValueError, match=f"TokenBucket.{name}"):
        TokenBucket(**kw)
