"""Plant API: input validation, parameter/state validation, rotation helpers, state
properties, general equilibrium, path switching."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from sim_bridge.plant import Plant, PlantParams, quat_from_rotation, rotation_from_quat
from sim_bridge.plant.equilibrium import taut_state

NAN, INF = float("nan"), float("inf")
P_HOVER = np.array([0.0, 0.0, -1.0])


@pytest.fixture
def plant() -> Plant:
    p = PlantParams()
    return Plant(p, Plant.hover_state(p, P_HOVER))


@pytest.mark.parametrize(("thrust", "torque", "match"), [
    (NAN, (0.0, 0.0, 0.0), "thrust_n expected finite"),
    (INF, (0.0, 0.0, 0.0), "thrust_n expected finite"),
    (2.0, (0.0, NAN, 0.0), "torque_frd expected finite"),
    (2.0, (0.0, 0.0), "torque_frd 3 numbers"),
    ("2", None, "torque_frd 3 numbers"),
])
def test_that_step_torque_rejects_bad_inputs(plant, thrust, torque, match):
    before = plant.state()
    with pytest.raises(ValueError, match=match):
        plant.step_torque(1e-3, thrust, torque)
    after = plant.state()
    assert after.t == before.t and np.array_equal(after.p_L_ned, before.p_L_ned)


@pytest.mark.parametrize(("cmd", "u", "match"), [
    ((NAN, 0.0, 0.0), 0.4, "omega_cmd_frd expected finite"),
    ((0.0, 0.0, -INF), 0.4, "omega_cmd_frd expected finite"),
    ((0.0, 0.0, 0.0), NAN, "thrust_norm expected finite"),
    ((0.0, 0.0, 0.0, 0.0), 0.4, "omega_cmd_frd 3 numbers"),
])
def test_that_step_rates_rejects_bad_inputs(plant, cmd, u, match):
    with pytest.raises(ValueError, match=match):
        plant.step_rates(1e-3, cmd, u)


@pytest.mark.parametrize("dt", [0.0, -1e-3, NAN, INF, 0.5])
def test_that_a_bad_dt_is_rejected(plant, dt):
    with pytest.raises(ValueError, match=r"dt expected in \(0, 0.05\] s"):
        plant.step_torque(dt, 2.0, (0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=r"dt expected in \(0, 0.05\] s"):
        plant.step_rates(dt, (0.0, 0.0, 0.0), 0.4)


def test_that_numpy_inputs_are_accepted_and_give_float_state(plant):
    plant.step_rates(np.float64(1e-3), np.zeros(3), np.float64(0.65))
    plant.step_torque(1e-3, np.float64(2.5), np.array([0.0, 0.0, 0.0]))
    assert plant.state().t == pytest.approx(2e-3)


@pytest.mark.parametrize(("kwargs", "match"), [
    ({"J": np.ones(2)}, r"PlantParams.J: expected shape \(3,\) or \(3, 3\), got \(2,\)"),
    ({"J": np.array([[1e-4, 0, 0], [0, 1e-4, 0], [0, 0, -1e-4]])}, "J: expected positive"),
    ({"m_Q": -0.2}, "PlantParams.m_Q: expected a finite number in"),
    ({"m_L": NAN}, "PlantParams.m_L"),
    ({"thrust_curve": "cubic"}, "PlantParams.thrust_curve: expected one of"),
    ({"wind_ned": [0.0, NAN, 0.0]}, "PlantParams.wind_ned: expected finite"),
    ({"disturbance_frd": [0.0, 0.0]}, r"disturbance_frd: expected shape \(3,\), got \(2,\)"),
    ({"rate_kp": [-1.0, 1.0, 1.0]}, "rate_kp: expected non-negative"),
    ({"motor_time_constant": -0.01}, "motor_time_constant"),
    ({"attachment_offset_frd": [0.0, 0.0, 0.6]}, "attachment_offset_frd: expected |offset|"),
])
def test_that_bad_params_raise_errors_naming_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        PlantParams(**kwargs)


def test_that_params_are_frozen_and_arrays_read_only():
    p = PlantParams(J=np.array([3e-4, 3e-4, 5e-4]))
    assert p.J.shape == (3, 3) and p.J[2, 2] == 5e-4
    with pytest.raises(AttributeError):
        p.m_Q = 1.0
    with pytest.raises(ValueError):
        p.wind_ned[0] = 1.0


def test_that_a_state_with_a_non_rotation_raises():
    s = Plant.hover_state(PlantParams(), P_HOVER)
    with pytest.raises(ValueError, match="R_ned_frd: expected a rotation"):
        replace(s, R_ned_frd=np.diag([1.0, 1.0, -1.0]))
    with pytest.raises(ValueError, match=r"motor_thrust_n: expected shape \(4,\), got \(3,\)"):
        replace(s, motor_thrust_n=np.ones(3))
    with pytest.raises(ValueError, match="tension_n"):
        replace(s, tension_n=-1.0)


def test_that_the_plant_rejects_an_unknown_integrator_and_an_off_constraint_state():
    p = PlantParams()
    s = Plant.hover_state(p, P_HOVER)
    with pytest.raises(ValueError, match="integrator expected one of"):
        Plant(p, s, integrator="euler")
    with pytest.raises(ValueError, match="taut state expected"):
        Plant(p, replace(s, p_L_ned=s.p_L_ned + np.array([0.0, 0.0, 1e-3])))
    with pytest.raises(ValueError, match="slack state expected"):
        Plant(p, replace(s, p_L_ned=s.p_L_ned + np.array([0.0, 0.0, 1e-3]), cable_taut=False))


quat_st = st.tuples(*[st.floats(-1.0, 1.0)] * 4).filter(lambda q: sum(x * x for x in q) > 1e-2)


@settings(max_examples=100, deadline=None)
@given(q=quat_st)
def test_that_quaternion_and_rotation_round_trip_for_both_signs(q):
    q = np.array(q) / np.linalg.norm(q)
    R = rotation_from_quat(q)
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(rotation_from_quat(-q), R, atol=1e-15)
    back = quat_from_rotation(R)
    assert back[0] >= 0.0
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-13    # q and -q: same R
    if abs(q[0]) > 1e-9:
        np.testing.assert_allclose(back, q if q[0] > 0 else -q, atol=1e-13)


def test_that_a_rotation_of_90_deg_about_z_maps_frd_x_to_ned_y():
    R = rotation_from_quat((math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)))
    np.testing.assert_allclose(R @ np.array([1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], atol=1e-15)


def test_that_state_properties_return_the_cable_variables():
    p = PlantParams()
    q = np.array([0.3, -0.2, 0.9])
    q /= np.linalg.norm(q)
    w_L = np.cross(q, np.array([1.0, 2.0, -0.5]))
    s = taut_state(p, p_L_ned=np.array([1.0, 2.0, -1.0]), q=q, omega_L=w_L,
                   v_L_ned=np.array([0.4, 0.0, 0.1]))
    np.testing.assert_allclose(s.q, q, atol=1e-15)
    np.testing.assert_allclose(s.omega_L, w_L, atol=1e-14)
    np.testing.assert_allclose(s.q_dot, np.cross(w_L, q), atol=1e-14)        # (4)
    np.testing.assert_allclose(s.quat_wxyz, [1.0, 0.0, 0.0, 0.0])
    assert s.p_L_ned.flags.writeable is False


def test_that_the_general_hover_equilibrium_holds_with_disturbance_wind_and_offset():
    """hover_state solves for tilt, thrust and counter-torque with Δ, wind drag and r != 0."""
    p = PlantParams(disturbance_frd=np.array([0.02, -0.015, 0.01]),
                    attachment_offset_frd=np.array([0.01, 0.0, 0.0]),
                    wind_ned=np.array([2.0, -1.0, 0.0]), drag_quad=0.01, drag_load=0.003)
    s0 = Plant.hover_state(p, P_HOVER, yaw=0.4)
    assert np.degrees(np.arccos(s0.R_ned_frd[2, 2])) > 0.3          # it does tilt
    assert s0.q[0] > 0.0 and s0.q[1] < 0.0                          # load blown downwind
    plant = Plant(p, s0, integrator="rk4")
    _, mx, my, mz = plant._mixer.allocate(*s0.motor_thrust_n.tolist())
    for _ in range(1000):
        plant.step_torque(1e-3, float(s0.motor_thrust_n.sum()), (mx, my, mz))
    s = plant.state()
    assert np.abs(s.p_Q_ned - s0.p_Q_ned).max() < 1e-9
    assert np.abs(s.p_L_ned - s0.p_L_ned).max() < 1e-9
    assert np.abs(s.omega_frd).max() < 1e-9
    assert s.tension_n == pytest.approx(s0.tension_n, rel=1e-9)


def test_that_switching_from_the_torque_path_to_the_rate_path_is_bumpless():
    p = PlantParams(attachment_offset_frd=np.array([0.0, 0.01, 0.0]))
    s0 = Plant.hover_state(p, P_HOVER)
    plant = Plant(p, s0, integrator="rk2")
    _, mx, my, mz = plant._mixer.allocate(*s0.motor_thrust_n.tolist())
    for _ in range(100):
        plant.step_torque(1e-3, p.m_T * p.g, (mx, my, mz))
    for _ in range(500):
        plant.step_rates(1e-3, (0.0, 0.0, 0.0), p.throttle_for(p.m_T * p.g))
    s = plant.state()
    assert np.abs(s.p_Q_ned - s0.p_Q_ned).max() < 1e-9
    np.testing.assert_allclose(s.motor_thrust_n, s0.motor_thrust_n, rtol=1e-9)


def test_that_the_attitude_stays_orthonormal_through_a_long_tumble():
    p = PlantParams(g=0.0)
    s0 = replace(Plant.hover_state(PlantParams(), P_HOVER), omega_frd=np.array([9.0, -7.0, 11.0]))
    plant = Plant(p, s0, integrator="rk2")
    for _ in range(3000):
        plant.step_torque(1e-3, 0.0, (0.0, 0.0, 0.0))
    R = plant.state().R_ned_frd
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-14


def test_that_state_snapshots_pass_full_validation_and_are_read_only():
    p = PlantParams(attachment_offset_frd=np.array([0.01, 0.0, 0.0]))
    plant = Plant(p, Plant.hover_state(p, P_HOVER), integrator="rk2")
    for _ in range(200):
        plant.step_rates(1e-3, (2.0, -1.0, 0.5), 0.5)
    s = plant.state()
    again = replace(s)                                  # re-runs __post_init__ validation
    assert np.array_equal(again.R_ned_frd, s.R_ned_frd) and again.tension_n == s.tension_n
    with pytest.raises(ValueError):
        s.omega_frd[0] = 0.0


def test_that_a_diverged_state_is_reported_not_returned(plant):
    plant._s[3] = NAN
    with pytest.raises(FloatingPointError, match="non-finite state"):
        plant.state()
