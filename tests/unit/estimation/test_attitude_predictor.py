"""The vehicle-only law's attitude prediction (companion.estimation.attitude_predictor): the rate
loop's first-order lag and the attitude integrated on SO(3), against the closed form and against
the observer's own attitude model (the slung-load law's prediction) on the same commands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.attitude_predictor import AttitudePredictor
from companion.estimation.observer import ModelObserver, ObserverParams
from slungload_core.maths import quat_angle

TAU = 0.035


def _angle_about_x(q) -> float:
    w, x, _, _ = q
    return 2.0 * math.atan2(x, w)


def test_a_rate_step_turns_the_vehicle_by_the_lagged_rate_in_closed_form():
    """From rest, ω_cmd = c about body x from t = 0: ω(t) = c (1 − e^(−t/τ)),
    θ(t) = c (t − τ (1 − e^(−t/τ)))."""
    p = AttitudePredictor(TAU, substep=0.0005)  # h
    c = 2.0
    p.command(0.0, (c, 0.0, 0.0))
    for t in (0.01, 0.035, 0.06, 0.1):
        q, w = p.predict(0.0, (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), t)
        assert w[0] == pytest.approx(c * (1.0 - math.exp(-t / TAU)), rel=1e-12)
        assert w[1] == w[2] == 0.0
        # the rate is stepped before the attitude (semi-implicit, as the observer): θ is ahead by
        # ~h ω(t)/2, first order in the substep h
        assert _angle_about_x(q) == pytest.approx(c * (t - TAU * (1.0 - math.exp(-t / TAU))), abs=0.0005 * c)


def test_commands_act_from_when_they_reach_the_vehicle_and_a_later_one_supersedes():
    p = AttitudePredictor(0.0, substep=0.001)  # no lag: the rate is the command in force
    p.command(0.02, (1.0, 0.0, 0.0))
    p.command(0.05, (3.0, 0.0, 0.0))
    p.command(0.04, (-1.0, 0.0, 0.0))  # computed later, effective earlier: drops the 0.05 one
    q, w = p.predict(0.0, (1.0, 0.0, 0.0, 0.0), (0.5, 0.0, 0.0), 0.06)
    # 0.5 rad/s until 0.02, 1 until 0.04, -1 until 0.06
    assert w == (-1.0, 0.0, 0.0)
    assert _angle_about_x(q) == pytest.approx(0.5 * 0.02 + 1.0 * 0.02 - 1.0 * 0.02, abs=1e-9)


def test_no_horizon_is_no_change_and_bad_parameters_are_refused():
    p = AttitudePredictor(TAU, substep=0.01)
    q0 = (math.cos(0.2), 0.0, math.sin(0.2), 0.0)
    assert p.predict(1.0, q0, (0.1, 0.2, 0.3), 1.0) == (q0, (0.1, 0.2, 0.3))
    with pytest.raises(ValueError, match="tau_omega"):
        AttitudePredictor(math.nan, 0.01)
    with pytest.raises(ValueError, match="substep"):
        AttitudePredictor(TAU, 0.0)


def test_the_attitude_is_the_observers_on_the_same_commands():
    """The observer carries the same input model and attitude step (with the cable besides):
    over a 60 ms horizon of 45 Hz commands both give the same attitude and body rate."""
    rng = np.random.default_rng(3)
    obs = ModelObserver(ObserverParams(m_Q=0.21, m_L=0.05, cable_length=0.5, tau_omega=TAU, predict_substep=0.002))
    pred = AttitudePredictor(TAU, substep=0.002)
    quat0 = tuple(np.array([0.98, 0.1, -0.12, 0.1]) / np.linalg.norm([0.98, 0.1, -0.12, 0.1]))
    w0 = (0.3, -0.4, 0.1)
    obs.reset(0.0, (0.0, 0.0, -1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), quat0, w0, 2.5)
    for k in range(4):
        w = tuple(rng.uniform(-2.0, 2.0, 3))
        t_eff = 0.003 + k / 45.0
        obs.command(t_eff, 2.5, w, (0.0, 0.0, 0.0))
        pred.command(t_eff, w)
    t1 = 0.06
    o = obs.predict(t1)
    q, w = pred.predict(0.0, quat0, w0, t1)
    assert np.allclose(w, o.omega_frd, atol=1e-12)
    assert quat_angle(q, o.quat_ned_frd) < 1e-9
    assert quat_angle(q, quat0) > 0.02  # it did turn
