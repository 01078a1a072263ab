"""The in-flight drag fit (companion.estimation.drag) on synthetic circle flights."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.control.external import drag_force
from companion.estimation.drag import DragIdentifier


def _fly(c, wind, *, seconds=30.0, noise=0.005, seed=0):
    """A load on a 0.75 m / 1.7 rad/s circle with its cable 5° off vertical (trailing), the
    force across the cable measured with ``noise`` [N] per axis."""
    rng = np.random.default_rng(seed)
    fit = DragIdentifier()
    dt = 0.01
    for k in range(int(seconds / dt)):
        a = 1.7 * k * dt
        v = 0.75 * 1.7 * np.array([-math.sin(a), math.cos(a), 0.0])
        q = np.array([0.09 * math.cos(a), 0.09 * math.sin(a), 1.0])
        q /= np.linalg.norm(q)
        f = np.array(drag_force(c, v, wind)) + rng.normal(size=3) * noise
        fit.update(dt, v, q, f - (q @ f) * q)
    return fit


@pytest.mark.parametrize("c,wind", [(0.01, (1.5, -0.8, 0.0)), (0.03, (0.0, 1.0, 0.0)), (0.01, (0.0, 0.0, 0.0))])
def test_that_the_fit_finds_the_coefficient_and_the_wind(c, wind):
    fit = _fly(c, wind)
    m = fit.model
    assert m.c_load == pytest.approx(c, rel=0.1)
    np.testing.assert_allclose(m.wind_ned[:2], wind[:2], atol=0.15)
    assert abs(m.wind_ned[2]) < 0.05  # the tight vertical prior holds
    assert m.c_vehicle == 0.0


def test_that_still_air_fits_no_drag():
    fit = _fly(0.0, (0.0, 0.0, 0.0))
    m = fit.model
    v = (1.3, 0.0, 0.0)
    assert np.linalg.norm(drag_force(m.c_load, v, m.wind_ned)) < 0.005  # [N], the noise level
    assert fit.updates == 3000


def test_that_the_fit_stays_within_its_bounds_under_a_wild_measurement():
    fit = DragIdentifier()
    for _ in range(50):
        fit.update(0.01, (1.0, 0.0, 0.0), (0.0, 0.0, 1.0), (1e3, -1e3, 0.0))
    assert 0.0 <= fit.model.c_load <= fit.p.c_max
    assert np.linalg.norm(fit.model.wind_ned) <= fit.p.wind_max + 1e-9


def test_that_the_feedforward_fits_from_the_first_frame_and_pauses_after_an_observer_reset():
    from types import SimpleNamespace

    from companion.control.types import VehicleModel
    from companion.estimation.drag import LoadForceFeedforward

    ff = LoadForceFeedforward(VehicleModel(0.21, 0.05, 0.5, (3e-4, 3e-4, 5.5e-4)), 0.25, settle_s=0.5)
    pred = SimpleNamespace(q=(0.0, 0.0, 1.0), v_L_ned=(1.0, 0.0, 0.0), accel_bias_ned=(-0.4, 0.0, 0.0))
    ff.step(0.01, pred)
    assert ff.fit.updates == 1
    ff.restart()
    for _ in range(45):
        ff.step(0.01, pred)
    assert ff.fit.updates == 1  # 0.45 s of settling: the reset observer's biases are not fitted
    for _ in range(10):
        ff.step(0.01, pred)
    assert 5 <= ff.fit.updates <= 8  # fitting again from 0.5 s on
    ext, model = ff.step(0.01, pred)
    assert ext.f_load_ned[0] < 0.0 and math.hypot(*ext.f_load_ned) <= 0.25  # m_L b_L = -0.02 N north, bounded
