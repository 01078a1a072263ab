"""Motors off (disarmed) against armed idle: a stopped vehicle produces exactly 0 N; armed,
the motors spin at idle (the mixer's floor) and stay there while the throttle is 0."""

from __future__ import annotations

import numpy as np
import pytest

from sim_bridge.plant import Plant, PlantParams
from sim_bridge.plant.rate_loop import XMixer

DT = 1e-3


def _landed(idle: float = 0.05) -> tuple[PlantParams, Plant]:
    p = PlantParams(ground_z_ned=0.0, idle_throttle=idle, attachment_offset_frd=np.array([0.0, 0.0, 0.01]))
    return p, Plant(p, Plant.landed_state(p, (0.0, 0.0)), integrator="rk2")


def test_that_a_landed_vehicle_with_its_motors_off_produces_exactly_zero_thrust():
    _, plant = _landed()
    for _ in range(1000):
        plant.step_motors_off(DT)
        assert plant.thrust_applied_n == 0.0
    st = plant.state()
    assert np.all(st.motor_thrust_n == 0.0) and st.quad_landed and plant.rate_integrator == (0.0, 0.0, 0.0)


def test_that_zero_throttle_through_the_mixer_is_not_motors_off():
    """The old 'disarmed' step (zero rates and throttle through the rate loop and mixer) keeps
    the motors at idle, and with a held rate integrator the airmode collective lifts them
    further: only step_motors_off stops them."""
    p, plant = _landed()
    plant._rate.reset((0.0, 0.0, 0.0), (30.0, 0.0, 0.0))
    for _ in range(300):
        plant.step_rates(DT, (0.0, 0.0, 0.0), 0.0)
    assert plant.thrust_applied_n > 4 * XMixer(p).idle_thrust_n
    for _ in range(1000):
        plant.step_motors_off(DT)
    assert plant.thrust_applied_n == 0.0 and plant.rate_integrator == (0.0, 0.0, 0.0)


def test_that_armed_motors_spin_up_to_idle_and_the_vehicle_stays_on_the_ground():
    p, plant = _landed()
    idle_n = 4 * XMixer(p).idle_thrust_n
    assert idle_n == pytest.approx(p.thrust_from_throttle(0.05))          # 15 mN in all
    for _ in range(100):
        plant.step_motors_off(DT)
    thrust = []
    for _ in range(300):                                    # armed, throttle 0: idle
        plant.step_rates(DT, (0.0, 0.0, 0.0), 0.0)
        thrust.append(plant.thrust_applied_n)
    assert thrust[0] > 0.0 and np.all(np.diff(thrust) >= -1e-15)   # spins up through the lag
    assert thrust[-1] == pytest.approx(idle_n, rel=1e-4)            # 10 motor time constants
    assert plant.quad_landed and idle_n < p.m_Q * p.g


def test_that_motors_stopped_in_the_air_spin_down_through_their_lag_to_exactly_zero():
    p = PlantParams()
    plant = Plant(p, Plant.hover_state(p, np.array([0.0, 0.0, -10.0])), integrator="rk2")
    f0 = plant.thrust_applied_n
    plant.step_motors_off(DT)
    assert 0.9 * f0 < plant.thrust_applied_n < f0                  # not instantaneous (30 ms)
    for _ in range(29):
        plant.step_motors_off(DT)
    assert plant.thrust_applied_n == pytest.approx(f0 * np.exp(-1.0), rel=0.03)
    for _ in range(1000):
        plant.step_motors_off(DT)
    assert plant.thrust_applied_n == 0.0


def test_that_idle_zero_keeps_the_old_mixer_bit_for_bit():
    a, b = XMixer(PlantParams(idle_throttle=0.0)), XMixer(PlantParams())
    assert a.idle_thrust_n == 0.0 and b.idle_thrust_n > 0.0
    assert a.mix(0.0, 0.0, 0.0, 0.0)[:4] == (0.0, 0.0, 0.0, 0.0)
    assert min(b.mix(0.0, 0.0, 0.0, 0.0)[:4]) == b.idle_thrust_n
