"""The external force on the quad's CoM (the gust fault): one force, read by every mode's
dynamics. Impulse bookkeeping: over an interval with constant thrust, zero torque and no
attachment offset (so the attitude stays put), the total linear momentum of quad + load
changes by exactly (gravity + thrust + F_e) Δt, whatever the cable does in between (the
tension is internal, the jerks conserve momentum), in the taut branch (`dynamics`) and on
the ground (`contact`: load held by the ground, quad flying or landed).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim_bridge.plant import Plant, PlantParams, taut_state
from sim_bridge.plant.dynamics import make_derivative

DT = 1e-3
G = 9.81


def _momentum(plant: Plant, params: PlantParams) -> np.ndarray:
    s = plant.state()
    return params.m_Q * s.v_Q_ned + params.m_L * s.v_L_ned


def _tilted(deg: float) -> np.ndarray:
    a = math.radians(deg)                                 # roll right by `deg`
    return np.array([[1.0, 0.0, 0.0], [0.0, math.cos(a), -math.sin(a)],
                     [0.0, math.sin(a), math.cos(a)]])


def test_that_the_force_is_one_shared_input_of_the_derivative():
    p = PlantParams()
    ext = [0.0, 0.0, 0.0]
    d = make_derivative(p, ext)
    s = Plant(p, Plant.hover_state(p, np.array([0.0, 0.0, -1.0])))._s
    a0 = d(s, p.m_T * p.g, 0.0, 0.0, 0.0, True)
    ext[:] = [0.26, -0.13, 0.52]                          # changed in place, read per call
    a1 = d(s, p.m_T * p.g, 0.0, 0.0, 0.0, True)
    # taut: the force accelerates the pair along the cable, the quad alone across it
    dP = p.m_Q * (np.array(a1[3:6]) - a0[3:6]) + p.m_L * (np.array(a1[16:19]) - a0[16:19])
    np.testing.assert_allclose(dP, ext, atol=1e-14)
    # a push down on the quad (toward the hanging load) slackens the cable: ΔT = -(m_L/m_T) F_z
    assert a1[19] - a0[19] == pytest.approx(-p.m_L / p.m_T * 0.52, abs=1e-14)
    with pytest.raises(ValueError, match="external expected a list of 3"):
        make_derivative(p, (0.0, 0.0, 0.0))


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_that_momentum_changes_by_the_impulse_of_the_force_with_the_cable_taut(integrator):
    p = PlantParams()
    R = _tilted(8.0)
    q = np.array([0.0, 0.15, 1.0]) / math.hypot(0.15, 1.0)
    plant = Plant(p, taut_state(p, p_L_ned=[0.0, 0.0, -2.0], q=q, R_ned_frd=R),
                  integrator=integrator)
    F = np.array([0.35, -0.2, -0.15])
    f = 1.05 * p.m_T * G
    plant.set_external_force(tuple(F))
    assert plant.external_force_ned == tuple(F)
    P0 = _momentum(plant, p)
    n = 1500
    for _ in range(n):
        plant.step_torque(DT, f, (0.0, 0.0, 0.0))
    st = plant.state()
    assert st.cable_taut and plant.cable_events == []       # the taut branch throughout
    np.testing.assert_allclose(st.R_ned_frd, R, atol=1e-12)  # no torque: attitude held
    expected = n * DT * (p.m_T * G * np.array([0.0, 0.0, 1.0]) - f * R[:, 2] + F)
    np.testing.assert_allclose(_momentum(plant, p) - P0, expected, rtol=0, atol=1e-12)
    # and the force did something: without it the momentum differs by exactly F n dt
    ref = Plant(p, taut_state(p, p_L_ned=[0.0, 0.0, -2.0], q=q, R_ned_frd=R), integrator=integrator)
    for _ in range(n):
        ref.step_torque(DT, f, (0.0, 0.0, 0.0))
    np.testing.assert_allclose(_momentum(plant, p) - _momentum(ref, p), F * n * DT, atol=1e-12)


@pytest.mark.parametrize("integrator", ["rk4", "rk2"])
def test_that_momentum_changes_by_the_impulse_with_the_load_on_the_ground_and_the_cable_slack(
        integrator):
    p = PlantParams(ground_z_ned=0.0)
    plant = Plant(p, Plant.landed_state(p, (0.0, 0.0)), integrator=integrator)
    assert plant.quad_landed and plant.load_on_ground and not plant.cable_taut
    F = np.array([0.3, -0.2, 0.1])
    f = 1.5 * p.m_Q * G
    plant.set_external_force(F)
    P0 = _momentum(plant, p)
    n = 300
    for _ in range(n):
        plant.step_torque(DT, f, (0.0, 0.0, 0.0))
        assert plant.load_on_ground and not plant.cable_taut   # contact derivative throughout
    assert not plant.quad_landed
    # load held by the ground (at rest), quad flying: only the quad's forces count
    expected = n * DT * (np.array([0.0, 0.0, p.m_Q * G - f]) + F)
    np.testing.assert_allclose(_momentum(plant, p) - P0, expected, rtol=0, atol=1e-12)
    assert np.linalg.norm(plant.state().v_L_ned) == 0.0


def test_that_an_upward_gust_lifts_a_landed_quad_that_its_thrust_alone_cannot():
    p = PlantParams(ground_z_ned=0.0)
    f = 0.9 * p.m_Q * G
    still = Plant(p, Plant.landed_state(p, (0.0, 0.0)))
    lifted = Plant(p, Plant.landed_state(p, (0.0, 0.0)))
    lifted.set_external_force((0.4, 0.0, -0.2 * p.m_Q * G))   # up and north
    for plant in (still, lifted):
        for _ in range(200):
            plant.step_torque(DT, f, (0.0, 0.0, 0.0))
    assert still.quad_landed and np.all(still.state().v_Q_ned == 0.0)
    assert not lifted.quad_landed
    ev = [e for e in lifted.ground_events if e.body == "quad"]
    assert [e.kind for e in ev] == ["liftoff"] and ev[0].t == pytest.approx(0.0, abs=DT)
    t_air = lifted.t - ev[0].t
    v = lifted.state().v_Q_ned
    # free quad (load still on the ground, cable slack): a = (f up + F_e)/m_Q + g
    np.testing.assert_allclose(v, t_air * np.array([0.4 / p.m_Q, 0.0, -0.1 * G]), atol=1e-9)


def test_that_a_bad_force_is_refused_naming_the_call():
    plant = Plant(PlantParams(), Plant.hover_state(PlantParams(), np.array([0.0, 0.0, -1.0])))
    for bad in ((1.0, 2.0), (1.0, math.nan, 0.0), "abc"):
        with pytest.raises(ValueError, match="set_external_force"):
            plant.set_external_force(bad)
    assert plant.external_force_ned == (0.0, 0.0, 0.0)
