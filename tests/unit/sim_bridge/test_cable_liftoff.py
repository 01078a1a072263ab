"""Lift-off from the ground (issue #3, Slack/taut): landed start (`Plant.landed_state`, ground
z = 0), thrust ramped above the total weight: the quad takes off when the thrust exceeds its
own weight (the cable is slack), climbs, the cable jerks taut and yanks the load off the
ground, then a PD on the load height hovers it 1 m up.

At the jerk the load is at rest and the quad climbs at v, so v_r = v and the inelastic loss
is ½ μ v² = K_before m_L/m_T (K_before = ½ m_Q v², μ = m_Q m_L/m_T, no offset). Linear
momentum over the step holding the jerk changes by the external impulse only: thrust and
gravity on the quad, and on the load gravity after the jerk (before it the ground carries
its weight): ΔP_z = (m_T g - f) dt - m_L g (t_jerk - t_k).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from sim_bridge.plant import Plant, PlantParams
from sim_bridge.plant.bench import invariants

DT = 1e-3


def _fly(plant: Plant, p: PlantParams, *, ramp_s: float, duration: float, path: str,
         record=None) -> None:
    W = p.m_T * p.g
    lifted = False
    while plant.t < duration - 1e-9:
        lifted = lifted or (plant.cable_taut and not plant.load_on_ground)
        if not lifted:
            f = 1.3 * W * min(1.0, plant.t / ramp_s)
        else:
            s = plant.state(exact_tension=False)
            f = W + p.m_T * (4.0 * (s.p_L_ned[2] + 1.0) + 4.0 * s.v_L_ned[2])
        f = min(max(f, 0.0), p.max_thrust)
        before = plant.state()
        if path == "torque":
            plant.step_torque(DT, f, (0.0, 0.0, 0.0))
        else:                           # level hold: roll/pitch rates against the tilt
            R = before.R_ned_frd
            roll, pitch = math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0])
            plant.step_rates(DT, (-5.0 * roll, -5.0 * pitch, 0.0),
                             p.throttle_for(f / R[2, 2]))
        if record is not None:
            record(before, plant, f)


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_that_the_landed_vehicle_takes_off_lifts_the_load_with_one_jerk_and_hovers(integrator):
    p = PlantParams(ground_z_ned=0.0)
    plant = Plant(p, Plant.landed_state(p, (1.0, -2.0), yaw=0.3), integrator=integrator)
    assert plant.quad_landed and plant.load_on_ground and not plant.cable_taut
    trace = {"zQ": -math.inf, "zL": -math.inf, "dP": None}

    def record(before, plant, f):
        trace["zQ"] = max(trace["zQ"], plant.pose()[0][2])
        trace["zL"] = max(trace["zL"], plant.pose()[2][2])
        if trace["dP"] is None and plant.cable_events:
            t_k, t_j = before.t, plant.cable_events[0].t
            dP = invariants(p, plant.state())["P"] - invariants(p, before)["P"]
            expected = (p.m_T * p.g - f) * DT - p.m_L * p.g * (t_j - t_k)
            trace["dP"] = (dP, expected)

    _fly(plant, p, ramp_s=2.0, duration=6.0, path="torque", record=record)
    ground = [(e.body, e.kind) for e in plant.ground_events]
    assert ground == [("quad", "liftoff"), ("load", "liftoff")]
    t_takeoff = plant.ground_events[0].t        # first step start with f > m_Q g (held input)
    t_star = 2.0 * p.m_Q * p.g / (1.3 * p.m_T * p.g)
    assert t_star < t_takeoff + 1e-9 < t_star + DT
    jerks = plant.cable_events
    assert [e.kind for e in jerks] == ["taut"]
    jerk = jerks[0]
    assert plant.ground_events[1].t == jerk.t                   # yanked off by the jerk
    assert jerk.energy_before - jerk.energy_after == pytest.approx(
        jerk.energy_before * p.m_L / p.m_T, rel=1e-9)
    assert jerk.energy_after < jerk.energy_before
    dP, expected = trace["dP"]
    np.testing.assert_allclose(dP, [0.0, 0.0, expected], rtol=0, atol=1e-13)
    assert trace["zQ"] <= -p.landing_gear_height and trace["zL"] <= 0.0   # no penetration
    s = plant.state()                                            # then hovers
    assert s.p_L_ned[2] == pytest.approx(-1.0, abs=5e-3)
    assert np.abs(s.v_L_ned).max() < 5e-3 and plant.cable_taut
    assert s.tension_n == pytest.approx(p.m_L * p.g, rel=1e-2)
    np.testing.assert_allclose(s.p_L_ned[:2], [1.0, -2.0], atol=1e-12)


@pytest.mark.parametrize("ramp_s", [2.0, 8.0])
def test_that_lift_off_through_the_rate_loop_and_motors_has_few_switches_and_no_energy_gain(
        ramp_s):
    """Rate loop with a level hold, 30 ms motors, 1 cm attachment offset (the jerk kicks
    the attitude); with the slow ramp the jerk comes below the total weight. Either way:
    bounded switches, every event loses energy."""
    p = PlantParams(ground_z_ned=0.0, attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
    plant = Plant(p, Plant.landed_state(p, (0.0, 0.0), yaw=1.0), integrator="rk2")
    _fly(plant, p, ramp_s=ramp_s, duration=ramp_s + 4.0, path="rates")
    assert 1 <= len(plant.cable_events) <= 3
    assert len(plant.ground_events) <= 4
    assert ("load", "liftoff") in [(e.body, e.kind) for e in plant.ground_events]
    for e in plant.cable_events + plant.ground_events:
        assert e.energy_after <= e.energy_before + 1e-15
    s = plant.state()
    assert plant.cable_taut and not plant.load_on_ground and not plant.quad_landed
    assert s.p_L_ned[2] == pytest.approx(-1.0, abs=2e-2)
    assert plant._hy.overflows == 0


def test_that_a_grounded_load_on_a_taut_cable_holds_the_quad_until_thrust_exceeds_the_total():
    """Load on the ground, quad straight above on the taut cable at rest, thrust between the
    quad's and the total weight: the ground carries N = m_T g - f, the cable T = f - m_Q g,
    nothing moves. Above m_T g the load lifts off (no cable switch) and the pair climbs at
    (f - m_T g)/m_T."""
    from sim_bridge.plant.equilibrium import taut_state

    p = PlantParams(ground_z_ned=0.0)
    s0 = taut_state(p, p_L_ned=np.array([0.5, 0.2, 0.0]), q=np.array([0.0, 0.0, 1.0]))
    plant = Plant(p, s0, integrator="rk4")
    assert plant.load_on_ground and plant.cable_taut and not plant.quad_landed
    f = 0.5 * (p.m_Q + p.m_T) * p.g
    for _ in range(2000):
        plant.step_torque(DT, f, (0.0, 0.0, 0.0))
    s = plant.state()
    np.testing.assert_allclose(s.p_Q_ned, s0.p_Q_ned, atol=1e-12)
    np.testing.assert_allclose(s.v_Q_ned, 0.0, atol=1e-12)
    assert s.tension_n == pytest.approx(f - p.m_Q * p.g, rel=1e-12)
    assert not plant.cable_events and not plant.ground_events
    f_up = 1.1 * p.m_T * p.g
    for _ in range(500):
        plant.step_torque(DT, f_up, (0.0, 0.0, 0.0))
    assert [(e.body, e.kind) for e in plant.ground_events] == [("load", "liftoff")]
    assert plant.ground_events[0].t == pytest.approx(2.0, abs=1e-9)
    assert not plant.cable_events
    a = (f_up - p.m_T * p.g) / p.m_T
    assert plant.state().p_L_ned[2] == pytest.approx(-0.5 * a * 0.5**2, rel=1e-9)


def test_that_a_grounded_load_hangs_on_when_the_quad_is_lighter_than_it_pulls():
    """The same taut start with the quad's own weight as thrust: T = 0 exactly (N = m_L g);
    the band keeps it from switching at every step."""
    from sim_bridge.plant.equilibrium import taut_state

    p = replace(PlantParams(), ground_z_ned=0.0)
    s0 = taut_state(p, p_L_ned=np.zeros(3), q=np.array([0.0, 0.0, 1.0]))
    plant = Plant(p, s0, integrator="rk2")
    for _ in range(1000):
        plant.step_torque(DT, p.m_Q * p.g, (0.0, 0.0, 0.0))
    assert len(plant.cable_events) <= 1 and not plant.ground_events
    np.testing.assert_allclose(plant.state().p_Q_ned, s0.p_Q_ned, atol=1e-12)
