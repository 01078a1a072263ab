"""Emulated rate loop (`sim_bridge.plant.rate_loop`): step response, X mixer and saturation,
motor lag, thrust curve, thrust gain and battery sag."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from sim_bridge.plant import Plant, PlantParams
from sim_bridge.plant.rate_loop import XMixer

P_HOVER = np.array([0.0, 0.0, -1.0])


def _step_response(params: PlantParams, axis: int, amp: float = 1.0, duration: float = 0.5):
    plant = Plant(params, Plant.hover_state(params, P_HOVER), integrator="rk2")
    cmd = [0.0, 0.0, 0.0]
    cmd[axis] = amp
    u = params.throttle_for(params.m_T * params.g)
    t, w = [], []
    for _ in range(int(round(duration / 1e-3))):
        plant.step_rates(1e-3, cmd, u)
        s = plant.state()
        t.append(s.t)
        w.append(s.omega_frd.copy())
    return np.array(t), np.array(w)


def _rise_time(t: np.ndarray, y: np.ndarray) -> float:
    """10-90 % rise time [s] of a unit step, linear interpolation between samples."""
    def cross(level: float) -> float:
        i = int(np.argmax(y >= level))
        return float(t[i - 1] + (level - y[i - 1]) * (t[i] - t[i - 1]) / (y[i] - y[i - 1]))
    return cross(0.9) - cross(0.1)


@pytest.mark.parametrize(("axis", "rise_lo", "rise_hi"), [(0, 0.065, 0.085), (1, 0.065, 0.085),
                                                          (2, 0.090, 0.110)])
def test_that_the_rate_loop_tracks_a_step_without_oscillation(axis, rise_lo, rise_hi):
    """Default gains, 30 ms motors, 1 kHz, hovering with the load. Measured: rise 75 ms
    (roll, pitch), 99 ms (yaw); overshoot 3.4 % / 1.8 %; model ω_n 30.6 / 25.8 rad/s."""
    t, w = _step_response(PlantParams(), axis)
    y = w[:, axis]
    rise = _rise_time(t, y)
    assert rise_lo < rise < rise_hi
    assert y.max() < 1.05                                  # overshoot < 5 %
    settled = y[t >= 0.25]
    assert np.abs(settled - 1.0).max() < 0.03              # within 3 % after 250 ms
    assert np.all(np.diff(settled) < 2e-3)                 # no ringing: monotone-ish tail
    others = np.delete(w, axis, axis=1)
    assert np.abs(others).max() < 0.02                     # little cross-coupling


def test_that_the_rate_loop_without_motor_lag_is_first_order():
    """τ_m = 0: ω/ω_cmd = kp/((1 + kd)s + kp), time constant (1 + kd)/kp, 10-90 % rise
    ln(9)(1 + kd)/kp (the integrator adds a slow zero; 1 kHz adds ~1 step)."""
    p = PlantParams(motor_time_constant=0.0)
    t, w = _step_response(p, 0, duration=0.3)
    kp, kd = p.rate_kp[0], p.rate_kd[0]
    assert _rise_time(t, w[:, 0]) == pytest.approx(math.log(9.0) * (1 + kd) / kp, rel=0.04)


def test_that_per_motor_saturation_is_respected_and_flagged():
    p = PlantParams()
    fmax = p.max_thrust / 4.0
    for u, cmd in ((1.0, (30.0, 0.0, 0.0)), (0.0, (0.0, -30.0, 0.0)), (0.5, (20.0, 20.0, 30.0))):
        plant = Plant(p, Plant.hover_state(p, P_HOVER), integrator="rk2")
        flagged = False
        for _ in range(100):
            plant.step_rates(1e-3, cmd, u)
            m = plant.state().motor_thrust_n
            assert m.min() >= 0.0 and m.max() <= fmax * (1.0 + 1e-12)
            assert plant.thrust_applied_n <= p.max_thrust * (1.0 + 1e-12)
            flagged |= plant.saturated
        assert flagged
        main_axis = int(np.argmax(np.abs(cmd)))
        assert np.sign(plant.state().omega_frd[main_axis]) == np.sign(cmd[main_axis])


motor = st.floats(0.0, 1.5)


@settings(max_examples=100, deadline=None)
@given(m=st.tuples(motor, motor, motor, motor))
def test_that_allocate_and_unmix_are_inverse(m):
    mixer = XMixer(PlantParams())
    assert np.allclose(mixer.unmix(*mixer.allocate(*m)), m, rtol=0, atol=1e-14)


def test_that_the_mixer_signs_follow_the_px4_quad_x_layout():
    mixer = XMixer(PlantParams())
    base = np.array(mixer.unmix(2.0, 0.0, 0.0, 0.0))
    roll = np.array(mixer.unmix(2.0, 0.01, 0.0, 0.0)) - base    # roll right: left motors 2, 3 up
    pitch = np.array(mixer.unmix(2.0, 0.0, 0.01, 0.0)) - base   # nose up: front motors 1, 3 up
    yaw = np.array(mixer.unmix(2.0, 0.0, 0.0, 0.01)) - base     # yaw right: CCW motors 1, 2 up
    assert np.array_equal(np.sign(roll), [-1, 1, 1, -1])
    assert np.array_equal(np.sign(pitch), [1, -1, 1, -1])
    assert np.array_equal(np.sign(yaw), [1, 1, -1, -1])


@settings(max_examples=200, deadline=None)
@given(f=st.floats(-2.0, 10.0), tx=st.floats(-0.5, 0.5), ty=st.floats(-0.5, 0.5),
       tz=st.floats(-0.1, 0.1), idle=st.sampled_from([0.0, 0.05, 0.3]))
@example(f=6.0, tx=0.0, ty=0.0, tz=4.4e-118, idle=0.0)   # full collective, a sub-ulp yaw demand
@example(f=2.0, tx=0.125, ty=0.0625, tz=-0.015625, idle=0.0)   # the yaw brings the motors inside
def test_that_mixing_stays_in_range_and_keeps_roll_pitch_first(f, tx, ty, tz, idle):
    """Outputs in [f_idle, f_max]; a command that fits (its exact inverse is inside the range
    on every motor) is passed through unchanged and not flagged, one that does not is
    flagged; the roll/pitch torque is delivered exactly whenever it fits in the motor range
    on its own (|τ_x| + |τ_y| <= (f_max - f_idle) 2a), only its magnitude otherwise."""
    p = PlantParams(idle_throttle=idle)
    mixer = XMixer(p)
    fmax = p.max_thrust / 4.0
    fmin = p.thrust_from_throttle(idle) / 4.0
    assert mixer.idle_thrust_n == fmin
    *m, sat = mixer.mix(f, tx, ty, tz)
    assert min(m) >= fmin - 1e-15 and max(m) <= fmax + 1e-15
    _, gx, gy, gz = mixer.allocate(*m)
    a = p.arm_length / math.sqrt(2.0)
    if abs(tx) + abs(ty) <= (fmax - fmin) * 2.0 * a:
        assert gx == pytest.approx(tx, abs=1e-12) and gy == pytest.approx(ty, abs=1e-12)
    else:
        assert sat and gx * ty == pytest.approx(gy * tx, abs=1e-12)    # direction kept
    assert abs(gz) <= abs(tz) + 1e-15 and gz * tz >= -1e-15      # yaw only reduced
    unclipped = mixer.unmix(f, tx, ty, tz)
    fits = min(unclipped) >= fmin and max(unclipped) <= fmax
    assert sat is not fits
    if fits:
        assert tuple(m) == unclipped


def test_that_motors_follow_the_exact_first_order_response():
    """Collective step from hover (u_h) to u_1 with τ_m = 30 ms: each motor after n steps is
    c + (m0 - c) e^(-n dt/τ_m), and the thrust applied over step k is the exact mean."""
    p = PlantParams()
    s0 = Plant.hover_state(p, P_HOVER)
    plant = Plant(p, s0, integrator="rk2")
    m0 = s0.motor_thrust_n[0]
    c = 0.25 * p.thrust_from_throttle(0.6)
    tau, dt = p.motor_time_constant, 1e-3
    for n in range(1, 61):
        plant.step_rates(dt, (0.0, 0.0, 0.0), 0.6)
        mean = c + (m0 - c) * tau / dt * (math.exp(-(n - 1) * dt / tau) - math.exp(-n * dt / tau))
        assert plant.thrust_applied_n == pytest.approx(4.0 * mean, rel=1e-12)
    np.testing.assert_allclose(plant.state().motor_thrust_n,
                               c + (m0 - c) * math.exp(-60 * dt / tau), rtol=1e-12)


@pytest.mark.parametrize(("curve", "u", "expected"),
                         [("linear", 0.5, 3.0), ("quadratic", 0.5, 1.5)])
def test_that_the_thrust_curve_maps_throttle_to_newtons(curve, u, expected):
    p = PlantParams(thrust_curve=curve, motor_time_constant=0.0)
    plant = Plant(p, Plant.hover_state(p, P_HOVER), integrator="rk2")
    plant.step_rates(1e-3, (0.0, 0.0, 0.0), u)
    assert plant.thrust_applied_n == pytest.approx(expected, rel=1e-12)


def test_that_thrust_gain_and_battery_sag_scale_the_thrust_on_both_paths():
    """thrust_gain 0.9, battery_sag 0.05: factor 0.9 (1 - 0.05 t/120) at the step midpoint."""
    p = PlantParams(thrust_gain=0.9, battery_sag=0.05, motor_time_constant=0.0)
    s_h = Plant.hover_state(p, P_HOVER)
    for t0 in (0.0, 60.0, 120.0):
        s0 = replace(s_h, t=t0)
        expect = 0.9 * (1.0 - 0.05 * (t0 + 0.5e-3) / 120.0)
        torque = Plant(p, s0)
        torque.step_torque(1e-3, 2.0, (0.0, 0.0, 0.0))
        assert torque.thrust_applied_n == pytest.approx(expect * 2.0, rel=1e-12)
        rates = Plant(p, s0, integrator="rk2")
        rates.step_rates(1e-3, (0.0, 0.0, 0.0), 0.5)
        assert rates.thrust_applied_n == pytest.approx(expect * p.thrust_from_throttle(0.5),
                                                       rel=1e-9)
    # and the physics sees it: the commanded hover thrust now accelerates the system down
    plant = Plant(p, s_h)
    for _ in range(100):
        plant.step_torque(1e-3, p.m_T * p.g, (0.0, 0.0, 0.0))
    s = plant.state()
    v_cm = (p.m_Q * s.v_Q_ned + p.m_L * s.v_L_ned) / p.m_T
    assert v_cm[2] == pytest.approx(0.1 * p.g * 0.1, rel=2e-3)     # ≈ (1 - 0.9) g t


def _sine_gain(params: PlantParams, axis: int, w_rad_s: float, amp: float = 0.5) -> float:
    """|ω/ω_cmd| at w_rad_s from a least-squares sine fit over the last 2 of 6 periods."""
    plant = Plant(params, Plant.hover_state(params, P_HOVER), integrator="rk2")
    u = params.throttle_for(params.m_T * params.g)
    period = 2.0 * math.pi / w_rad_s
    t, y = [], []
    for i in range(int(6 * period / 1e-3)):
        cmd = [0.0, 0.0, 0.0]
        cmd[axis] = amp * math.sin(w_rad_s * (i + 0.5) * 1e-3)
        plant.step_rates(1e-3, cmd, u)
        t.append(plant.t)
        y.append(plant.state().omega_frd[axis])
    t, y = np.array(t), np.array(y)
    m = t > t[-1] - 2.0 * period
    A = np.column_stack([np.sin(w_rad_s * t[m]), np.cos(w_rad_s * t[m]), np.ones(m.sum())])
    c = np.linalg.lstsq(A, y[m], rcond=None)[0]
    return math.hypot(c[0], c[1]) / amp


@pytest.mark.parametrize(("axis", "w_in", "w_out"), [(0, 25.0, 32.0), (2, 18.0, 24.0)])
def test_that_the_rate_loop_bandwidth_is_20_to_30_rad_s(axis, w_in, w_out):
    """Measured -3 dB: 28.5 rad/s roll/pitch, 21 rad/s yaw (default gains, 30 ms motors)."""
    p = PlantParams()
    assert _sine_gain(p, axis, w_in) > 1.0 / math.sqrt(2.0)
    assert _sine_gain(p, axis, w_out) < 1.0 / math.sqrt(2.0)


@settings(max_examples=100, deadline=None)
@given(u=st.floats(0.0, 1.0), curve=st.sampled_from(["linear", "quadratic"]))
def test_that_throttle_for_inverts_the_thrust_curve(u, curve):
    p = PlantParams(thrust_curve=curve)
    assert p.throttle_for(p.thrust_from_throttle(u)) == pytest.approx(u, abs=1e-12)
    assert p.thrust_from_throttle(1.5) == p.max_thrust and p.thrust_from_throttle(-1.0) == 0.0
