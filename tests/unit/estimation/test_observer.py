"""Model-based observer/predictor against the plant it models (sim_bridge is the truth)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.observer import ModelObserver, ObserverParams
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant

M_Q, M_L, ELL = 0.21, 0.05, 0.5
G = 9.81


def plant(**kw) -> Plant:
    p = PlantParams(m_Q=M_Q, m_L=M_L, cable_length=ELL, motor_time_constant=0.0, **kw)
    return Plant(p, Plant.hover_state(p, np.array([0.0, 0.0, -1.0])), integrator="rk4")


def fly(pl: Plant, obs: ModelObserver, seconds: float, *, thrust_scale=1.0, frame_every=10, rng=None, noise=0.0):
    """Torque-path flight with a swinging excitation; frames every 10 ms; returns the truths."""
    truths = []
    dt = 1e-3
    n = int(round(seconds / dt))
    for i in range(n):
        t = pl.t
        if i % frame_every == 0:
            pq, quat, plo = pl.pose()
            pq, plo = np.array(pq), np.array(plo)
            if rng is not None:
                pq = pq + rng.normal(0, noise, 3)
                plo = plo + rng.normal(0, noise, 3)
            obs.correct(t, pq, quat, plo)
            truths.append((t, pl.state(), obs.predict(t)))
        f = (M_Q + M_L) * G * (1.0 + 0.05 * math.sin(3.0 * t))
        if i % frame_every == 0:
            # the observer is told what is applied; the plant may apply thrust_scale times it
            obs.command(t, f, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        pl.step_torque(dt, thrust_scale * f, (2e-4 * math.sin(2.0 * t), 0.0, 0.0))
    return truths


def test_that_with_noiseless_frames_the_observer_follows_the_plant_to_sub_millimetre():
    pl = plant()
    obs = ModelObserver(ObserverParams(M_Q, M_L, ELL, tau_f=0.0, tau_omega=0.0, substep=0.001))
    truths = fly(pl, obs, 3.0)
    t, s, p = truths[-1]
    assert np.linalg.norm(np.subtract(p.p_L_ned, s.p_L_ned)) < 1e-3
    assert np.linalg.norm(np.subtract(p.v_L_ned, s.v_L_ned)) < 0.02
    assert np.linalg.norm(np.subtract(p.q, s.q)) < 2e-3


def test_that_the_bias_states_remove_a_velocity_bias_from_a_wrong_thrust_model():
    # The plant makes 10 % more thrust than the observer is told: a constant model error.
    errs = {}
    for gamma in (0.0, 0.005):
        pl = plant()
        obs = ModelObserver(ObserverParams(M_Q, M_L, ELL, tau_f=0.0, tau_omega=0.0, gamma=gamma, substep=0.001))
        truths = fly(pl, obs, 6.0, thrust_scale=1.1)
        dv = [np.subtract(p.v_L_ned, s.v_L_ned) for t, s, p in truths[-100:]]
        errs[gamma] = float(np.linalg.norm(np.mean(dv, axis=0)))
    assert errs[0.0] > 0.05  # α–β alone: (model error)·T/β ≈ 0.2 m/s
    assert errs[0.005] < 0.2 * errs[0.0]


def test_that_the_prediction_over_the_latency_matches_the_plant_ahead():
    pl = plant()
    obs = ModelObserver(ObserverParams(M_Q, M_L, ELL, tau_f=0.0, tau_omega=0.0, substep=0.001))
    fly(pl, obs, 2.0)
    t0 = pl.t
    pred = obs.predict(t0 + 0.04)
    f = (M_Q + M_L) * G
    obs.command(t0, f, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
    pred = obs.predict(t0 + 0.04)
    for _ in range(40):
        pl.step_torque(1e-3, f, (0.0, 0.0, 0.0))
    s = pl.state()
    assert pred.t == pytest.approx(t0 + 0.04)
    assert np.linalg.norm(np.subtract(pred.p_L_ned, s.p_L_ned)) < 2e-3


def test_that_noise_is_filtered_below_the_raw_position_noise():
    rng = np.random.default_rng(0)
    pl = plant()
    obs = ModelObserver(ObserverParams(M_Q, M_L, ELL, tau_f=0.0, tau_omega=0.0, substep=0.001))
    truths = fly(pl, obs, 4.0, rng=rng, noise=5e-4)
    e = [np.linalg.norm(np.subtract(p.p_L_ned, s.p_L_ned)) for t, s, p in truths[-200:]]
    assert float(np.sqrt(np.mean(np.square(e)))) < 5e-4 * math.sqrt(3)


def test_that_bad_gains_are_rejected_with_a_clear_error():
    with pytest.raises(ValueError, match="alpha"):
        ObserverParams(M_Q, M_L, ELL, alpha=0.0)
    with pytest.raises(RuntimeError, match="before any frame"):
        ModelObserver(ObserverParams(M_Q, M_L, ELL)).predict(0.0)


@pytest.mark.parametrize("step", [0.01, 0.0037, 0.001])
def test_that_a_command_acts_from_its_own_time_whatever_the_integration_step(step):
    """A thrust step at t = 13 ms, predicted to 60 ms: the modelled thrust is the exact lag
    response f_cmd (1 − e^(−(t − 0.013)/τ_f)) on any grid, since steps split at command times
    and the lag uses its exact discretisation (with 10 ms steps and no split, the command would
    start at 20 ms: 12 % low)."""
    tau = 0.03
    obs = ModelObserver(ObserverParams(M_Q, M_L, ELL, tau_f=tau, tau_omega=0.02, substep=step,
                                       predict_substep=step))
    obs.reset(0.0, (0.0, 0.0, -0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
              (0.0, 0.0, 0.0), 0.0)
    obs.command(0.013, 2.0, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0))
    s = obs._propagate(list(obs._s), 0.060, step)
    assert s[20] == pytest.approx(2.0 * (1.0 - math.exp(-0.047 / tau)), rel=1e-12)
    assert s[19] == pytest.approx(0.5 * (1.0 - math.exp(-0.047 / 0.02)), rel=1e-12)
    # and the vertical velocity (thrust integrated) converges to a 10 µs-step reference at first
    # order in the step (measured 2.65 h m/s² for h = 1, 3.7, 10 ms)
    ref = ModelObserver(ObserverParams(M_Q, M_L, ELL, tau_f=tau, tau_omega=0.02, substep=1e-5))
    ref.reset(0.0, (0.0, 0.0, -0.5), (0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
              (0.0, 0.0, 0.0), 0.0)
    ref.command(0.013, 2.0, (0.0, 0.0, 0.5), (0.0, 0.0, 0.0))
    r = ref._propagate(list(ref._s), 0.060, 1e-5)
    assert abs(s[6] - r[6]) < 3.0 * step


def test_that_the_taut_cable_model_holds_a_hanging_load_at_hover_thrust():
    """Equilibrium of (3), (5): q = e3, ω_L = 0, level, f = m_T g, Δ̄ = 0 → v̇_L = 0, ω̇_L = 0;
    a body-x disturbance tilts the cable (ω̇_L about body y) and accelerates the load along x."""
    from companion.estimation.observer import _taut_cable_rates
    from slungload_core.maths import G as g
    m_T, mql = M_Q + M_L, M_Q * ELL
    rates = _taut_cable_rates((1.0, 0.0, 0.0, 0.0), m_T * g, (0.0, 0.0, 0.0), 0.0, 0.0, 1.0,
                              0.0, 0.0, 0.0, m_T, mql)
    np.testing.assert_allclose(rates, (0.0,) * 6, atol=1e-15)
    a0, _, _, _, e1, _ = _taut_cable_rates((1.0, 0.0, 0.0, 0.0), m_T * g, (0.1, 0.0, 0.0),
                                           0.0, 0.0, 1.0, 0.0, 0.0, 0.0, m_T, mql)
    assert a0 == 0.0                             # Π∥_q of a force ⊥ q: the load feels it later
    assert e1 == pytest.approx(-0.1 / mql)       # ω̇_L = −q × F/(m_Q ℓ), F = (0.1, 0, −m_T g)
