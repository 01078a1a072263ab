"""Mocap and link impairment models: rates, latency, jitter, drops, noise (seeded)."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.impairments import DelayLine, MocapSampler


def test_that_a_delay_line_delivers_after_latency_within_jitter_and_loses_the_configured_fraction():
    line = DelayLine(latency=0.010, jitter=0.003, loss=0.05, rng=np.random.default_rng(1))
    sent_at = {}
    got = {}
    for i in range(20000):
        t = i * 1e-3
        line.send(t, i)
        sent_at[i] = t
        for p in line.deliver(t):
            got[p] = t
    lat = np.array([got[k] - sent_at[k] for k in got])
    assert line.sent == 20000
    assert line.lost / line.sent == pytest.approx(0.05, abs=0.006)
    assert len(got) == line.sent - line.lost - len(line._heap)
    assert lat.min() >= 0.007 - 1e-9 and lat.max() <= 0.0131 + 1e-9
    assert np.mean(lat) == pytest.approx(0.0105, abs=0.0006)  # +0.5 ms: delivered on the 1 ms grid


def test_that_mocap_frames_come_at_the_rate_with_capture_stamps_and_noise():
    rng = np.random.default_rng(2)
    m = MocapSampler(rate=100.0, pos_noise=5e-4, att_noise_deg=0.2, latency=0.005, jitter=0.001, drop=0.01, rng=rng)
    frames = []
    for i in range(10000):
        t = i * 1e-3
        if m.due(t):
            m.capture(t, (0.0, 0.0, -1.5), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -1.0))
        frames += m.deliver(t)
    assert m.captured == 1000
    assert len(frames) + m.dropped + len(m._line._heap) == 1000
    stamps = np.array([f.t_capture for f in frames])
    assert np.all(np.diff(stamps) > 0) and np.allclose(stamps * 100, np.round(stamps * 100))
    p = np.array([f.p_load_ned for f in frames])
    assert np.std(p[:, 0]) == pytest.approx(5e-4, rel=0.1)
    q = np.array([f.quat_ned_frd for f in frames])
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0)
    ang = 2 * np.degrees(np.arccos(np.clip(q[:, 0], -1, 1)))
    assert np.sqrt(np.mean(ang**2)) == pytest.approx(0.2 * np.sqrt(3), rel=0.1)
