"""Ground contact (issue #3 item 4): the landed vehicle on its legs, the load resting and
sliding on the ground, touchdown without bouncing or penetration, takeoff exactly when the
thrust exceeds the weight, and the landed start state. Ground z_ned = 0 unless stated.

Analytic references: a body dropped from rest h above its contact height with no other
force touches down at sqrt(2h/g) with speed sqrt(2gh); the load sliding at v on the ground
under Coulomb friction μ stops after v/(μ g) having slid v²/(2 μ g). Touchdowns are
located at the hysteresis band, 1e-9 m into the ground (h -> h + BAND).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.plant import Plant, PlantParams, PlantState
from sim_bridge.plant.hybrid import BAND

GEAR = 0.05


def _slack_state(p: PlantParams, *, p_Q, p_L, v_Q=(0.0, 0.0, 0.0), v_L=(0.0, 0.0, 0.0),
                 motors=0.0) -> PlantState:
    return PlantState(t=0.0, p_Q_ned=np.array(p_Q, float), v_Q_ned=np.array(v_Q, float),
                      R_ned_frd=np.eye(3), omega_frd=np.zeros(3), p_L_ned=np.array(p_L, float),
                      v_L_ned=np.array(v_L, float), motor_thrust_n=np.full(4, motors),
                      cable_taut=False, tension_n=0.0)


def test_that_the_landed_state_stands_on_the_ground_with_the_load_under_it_and_cable_slack():
    p = PlantParams(ground_z_ned=-0.3, attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
    s = Plant.landed_state(p, (2.0, -1.0), yaw=math.pi / 2)
    assert s.quad_landed and s.load_on_ground and not s.cable_taut and s.tension_n == 0.0
    np.testing.assert_allclose(s.p_Q_ned, [2.0, -1.0, -0.3 - GEAR])
    np.testing.assert_allclose(s.p_L_ned, [2.0, -0.99, -0.3], atol=1e-15)  # under A (yaw 90°)
    np.testing.assert_allclose(s.R_ned_frd @ [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], atol=1e-15)
    plant = Plant(p, s)
    assert plant.quad_landed and plant.load_on_ground and not plant.cable_taut
    snap = plant.state()
    assert snap.quad_landed and snap.load_on_ground


@pytest.mark.parametrize(("kwargs", "xy", "match"), [
    ({}, (0.0, 0.0), "ground_z_ned set"),
    ({"ground_z_ned": 0.0, "landing_gear_height": 0.6}, (0.0, 0.0), "attachment point"),
    ({"ground_z_ned": 0.0}, (0.0,), r"p_Q_ned_xy expected finite shape \(2,\)"),
])
def test_that_landed_state_rejects_what_cannot_stand(kwargs, xy, match):
    with pytest.raises(ValueError, match=match):
        Plant.landed_state(PlantParams(**kwargs), xy)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"cable_restitution": 1.0}, r"cable_restitution: expected a number in \[0, 1\)"),
    ({"cable_restitution": -0.1}, "cable_restitution"),
    ({"ground_z_ned": math.nan}, "ground_z_ned: expected None or a finite number"),
    ({"ground_z_ned": "0"}, "ground_z_ned"),
    ({"landing_gear_height": -0.01}, "landing_gear_height"),
    ({"ground_friction": -1.0}, "ground_friction"),
])
def test_that_bad_contact_params_raise_errors_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlantParams(**kwargs)


def test_that_the_plant_rejects_a_state_below_the_ground():
    p = PlantParams(ground_z_ned=0.0)
    s = Plant.landed_state(p, (0.0, 0.0))
    with pytest.raises(ValueError, match="ground"):
        Plant(p, replace(s, p_L_ned=s.p_L_ned + np.array([0.0, 0.0, 1e-3])))
    with pytest.raises(ValueError, match="ground"):
        Plant(p, replace(s, p_Q_ned=s.p_Q_ned + np.array([0.0, 0.0, 1e-3])))


@pytest.mark.parametrize(("integrator", "throttle_of_weight"), [("rk2", 0.0), ("rk2", 0.9),
                                                                 ("rk4", 0.99)])
def test_that_a_landed_vehicle_below_its_weight_stays_at_rest_for_10_s(integrator,
                                                                      throttle_of_weight):
    """Rate loop and motors running, rates commanded: nothing moves, nothing sinks, the
    rate integrator does not wind up on the ground (held while landed, as PX4)."""
    p = PlantParams(ground_z_ned=0.0, attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
    s0 = Plant.landed_state(p, (1.0, 2.0), yaw=0.4)
    plant = Plant(p, s0, integrator=integrator)
    u = p.throttle_for(throttle_of_weight * p.m_Q * p.g)
    for _ in range(10000):
        plant.step_rates(1e-3, (0.5, -0.3, 0.2), u)
    s = plant.state()
    assert s.t == pytest.approx(10.0)
    for name in ("p_Q_ned", "p_L_ned", "R_ned_frd"):
        np.testing.assert_array_equal(getattr(s, name), getattr(s0, name))
    for name in ("v_Q_ned", "v_L_ned", "omega_frd"):
        np.testing.assert_array_equal(getattr(s, name), 0.0)
    assert s.quad_landed and s.load_on_ground and not s.cable_taut
    assert not plant.cable_events and not plant.ground_events
    assert plant.rate_integrator == (0.0, 0.0, 0.0)
    assert plant.thrust_applied_n < p.m_Q * p.g       # (airmode lifts a zero collective a bit)


def test_that_takeoff_starts_in_the_first_step_with_thrust_above_the_weight():
    """Slack cable: the quad leaves when f > m_Q g, then climbs at (f - m_Q g)/m_Q."""
    p = PlantParams(ground_z_ned=0.0)
    s0 = Plant.landed_state(p, (0.0, 0.0))
    plant = Plant(p, s0, integrator="rk4")
    for _ in range(500):
        plant.step_torque(1e-3, 0.999 * p.m_Q * p.g, (0.0, 0.0, 0.0))
    assert plant.quad_landed and plant.state().p_Q_ned[2] == -GEAR
    f = 1.01 * p.m_Q * p.g
    for _ in range(500):
        plant.step_torque(1e-3, f, (0.0, 0.0, 0.0))
    assert [(e.body, e.kind, e.t) for e in plant.ground_events] == [
        ("quad", "liftoff", pytest.approx(0.5, abs=1e-12))]
    a = (f - p.m_Q * p.g) / p.m_Q
    assert plant.state().p_Q_ned[2] == pytest.approx(-GEAR - 0.5 * a * 0.5**2, rel=1e-9)
    assert plant.load_on_ground and not plant.cable_taut


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_that_a_falling_vehicle_lands_on_its_legs_once_without_bouncing_or_sinking(integrator):
    h = 0.3
    p = PlantParams(ground_z_ned=0.0)
    s0 = _slack_state(p, p_Q=(0.0, 0.0, -GEAR - h), p_L=(0.0, 0.0, 0.0))
    plant = Plant(p, s0, integrator=integrator)
    assert plant.load_on_ground and not plant.quad_landed
    deepest = -math.inf
    for _ in range(1500):
        plant.step_torque(1e-3, 0.0, (0.0, 0.0, 0.0))
        deepest = max(deepest, plant.pose()[0][2])
    [touch] = plant.ground_events
    assert (touch.body, touch.kind) == ("quad", "touchdown")
    assert touch.t == pytest.approx(math.sqrt(2.0 * (h + BAND) / p.g), abs=1e-12)
    assert touch.impulse == pytest.approx(p.m_Q * math.sqrt(2.0 * p.g * h), rel=1e-7)
    assert touch.energy_before == pytest.approx(p.m_Q * p.g * h, rel=1e-7)
    assert touch.energy_after == 0.0
    assert deepest == -GEAR
    s = plant.state()
    assert plant.quad_landed and np.array_equal(s.v_Q_ned, np.zeros(3))
    assert not plant.cable_events                       # 0.3 m + gear < l: stays slack


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_that_a_dropped_load_lands_without_penetration_and_slides_to_rest(integrator):
    """Quad hovering on its own weight well above; the load dropped 2 cm with 0.6 m/s
    sideways: touchdown at sqrt(2h/g), impact friction takes μ v_z of the horizontal speed,
    then the kinetic friction μ N stops it in v/(μ g) after v²/(2 μ g) and it sticks."""
    h, v = 0.02, 0.6
    p = PlantParams(ground_z_ned=0.0)
    s0 = _slack_state(p, p_Q=(0.0, 0.0, -0.45), p_L=(0.0, 0.0, -h), v_L=(v, 0.0, 0.0),
                      motors=p.m_Q * p.g / 4)
    plant = Plant(p, s0, integrator=integrator)
    deepest = -math.inf
    for _ in range(300):
        plant.step_torque(1e-3, p.m_Q * p.g, (0.0, 0.0, 0.0))
        deepest = max(deepest, plant.pose()[2][2])
    touch, stick = plant.ground_events
    t_touch, v_z = math.sqrt(2.0 * (h + BAND) / p.g), math.sqrt(2.0 * p.g * (h + BAND))
    mu = p.ground_friction
    v1 = v - mu * v_z                                        # after the impact
    assert (touch.body, touch.kind) == ("load", "touchdown")
    assert touch.t == pytest.approx(t_touch, abs=1e-9)
    assert touch.impulse == pytest.approx(p.m_L * v_z * math.hypot(1.0, mu), rel=1e-7)
    assert touch.energy_before - touch.energy_after == pytest.approx(
        0.5 * p.m_L * (v_z**2 + v**2 - v1**2), rel=1e-7)
    assert deepest == 0.0                                    # never below the ground
    assert (stick.body, stick.kind) == ("load", "stick")
    assert stick.t == pytest.approx(t_touch + v1 / (mu * p.g), abs=1e-8)
    s = plant.state()
    assert s.p_L_ned[0] == pytest.approx(v * t_touch + v1**2 / (2.0 * mu * p.g), abs=1e-8)
    np.testing.assert_array_equal(s.v_L_ned, 0.0)
    assert s.p_L_ned[2] == 0.0 and plant.load_on_ground and not plant.cable_events


@pytest.mark.parametrize(("wind", "moves"), [(2.0, False), (12.0, True)])
def test_that_a_resting_load_holds_against_drag_below_stiction_and_slides_above(wind, moves):
    """Drag c|w - v|² against μ m_L g = 0.245 N: 0.012 N holds, 0.43 N slides downwind
    (against the speed of the same law integrated finely)."""
    p = PlantParams(ground_z_ned=0.0, wind_ned=np.array([0.0, wind, 0.0]), drag_load=0.003)
    s0 = Plant.landed_state(p, (0.0, 0.0))
    plant = Plant(p, s0, integrator="rk2")
    for _ in range(200):
        plant.step_torque(1e-3, 0.0, (0.0, 0.0, 0.0))
    s = plant.state()
    if not moves:
        np.testing.assert_array_equal(s.p_L_ned, s0.p_L_ned)
        np.testing.assert_array_equal(s.v_L_ned, 0.0)
    else:
        def accel(u):                   # m_L u' = c (w - u)² - μ m_L g, fine RK4 below
            return (p.drag_load * (wind - u) ** 2 - p.ground_friction * p.m_L * p.g) / p.m_L

        u, h = 0.0, 1e-5
        for _ in range(20000):
            k1 = accel(u)
            k2 = accel(u + 0.5 * h * k1)
            k3 = accel(u + 0.5 * h * k2)
            u += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + accel(u + h * k3))
        assert s.v_L_ned[1] == pytest.approx(u, rel=2e-3)
        assert s.v_L_ned[0] == 0.0 and s.v_L_ned[2] == 0.0
    assert plant.quad_landed and plant.load_on_ground
