"""Internal controllers of the emulated autopilot on the real plant: hold from a disturbed
start with the load swinging, land at the land speed, takeoff to MIS_TAKEOFF_ALT, attitude
setpoint tracking; and the float quaternion helpers (property tests)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.autopilot.control import FlightController, body_z, quat_from_b3_yaw, yaw_of
from sim_bridge.autopilot.telemetry import euler_of
from sim_bridge.plant import Plant, PlantParams
from sim_bridge.plant.equilibrium import taut_state
from sim_bridge.plant.state import quat_from_rotation, rotation_from_quat
from tests.sitl._harness import SimVehicle


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_that_hold_recovers_a_tilted_moving_start_with_a_swinging_load(personality):
    p = PlantParams()
    th = math.radians(20.0)
    R = rotation_from_quat([math.cos(th / 2), math.sin(th / 2), 0.0, 0.0])
    q = np.array([0.3, 0.0, 1.0]) / np.linalg.norm([0.3, 0.0, 1.0])
    plant = Plant(p, taut_state(p, p_L_ned=[0.5, 0.0, -1.0], q=q, R_ned_frd=R,
                                v_L_ned=[0.5, 0.0, 0.0]), integrator="rk2")
    ap = EmulatedAutopilot(personality, p, airborne=True)
    t = 0.0
    for _ in range(15000):
        d = ap.step(t, 1e-3, plant)
        plant.step_rates(1e-3, d.omega_cmd_frd, d.thrust_norm)
        t += 1e-3
    s = plant.state()
    assert np.linalg.norm(s.p_Q_ned - np.array(ap.hold_p)) < 0.03
    assert np.linalg.norm(s.v_Q_ned) < 0.05
    assert math.degrees(math.acos(s.R_ned_frd[2, 2])) < 1.0
    assert abs(ap.demand.thrust_norm - ap.hover_throttle) < 0.01


def test_that_land_descends_at_mpc_land_speed_and_lands():
    v = SimVehicle("px4", network=False, airborne=True, start_alt=3.0)
    ap = v.ap
    ap.command(0.0, mav.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, 0, 0, 0))
    v.step_for(2.0)
    assert ap.landed_state == mav.MAV_LANDED_STATE_LANDING
    assert ap.v[2] == pytest.approx(0.7, abs=0.03)
    assert v.run_until(lambda s: s.ap.landed, 6.0) and v.altitude == 0.0
    assert v.touchdowns == 1 and v.impact_speed == pytest.approx(0.7, abs=0.05)


def test_that_takeoff_climbs_to_mis_takeoff_alt_and_holds():
    v = SimVehicle("px4", network=False, params={"MIS_TAKEOFF_ALT": 1.5})
    ap = v.ap
    v.step_for(0.1)
    assert ap.command(v.t, mav.MAV_CMD_NAV_TAKEOFF, (0, 0, 0, math.nan, math.nan, math.nan,
                                                     math.nan)) == mav.MAV_RESULT_ACCEPTED
    assert ap.command(v.t, 400, (1, 0, 0, 0, 0, 0, 0)) == mav.MAV_RESULT_ACCEPTED
    assert v.run_until(lambda s: s.ap.mode_name == "AUTO.LOITER", 5.0)
    v.step_for(3.0)
    assert v.altitude == pytest.approx(1.5, abs=0.05) and not ap.landed


def test_that_an_attitude_setpoint_is_tracked_in_offboard():
    v = SimVehicle("px4", network=False, airborne=True, start_alt=3.0)
    ap = v.ap
    yaw, pitch = math.radians(30.0), math.radians(-10.0)
    q_sp = (math.cos(yaw / 2) * math.cos(pitch / 2), -math.sin(yaw / 2) * math.sin(pitch / 2),
            math.cos(yaw / 2) * math.sin(pitch / 2), math.sin(yaw / 2) * math.cos(pitch / 2))
    for _ in range(25):
        ap.attitude_target(v.t, 7, (1.0, 0.0, 0.0, 0.0), (0, 0, 0), ap.hover_throttle)
        v.step_for(0.05)
    assert ap.command(v.t, 176, (1, 6, 0, 0, 0, 0, 0)) == mav.MAV_RESULT_ACCEPTED
    for _ in range(40):                             # 2 s: yaw converges at MC_YAW_P 2.8/s
        ap.attitude_target(v.t, 7, q_sp, (0, 0, 0), ap.hover_throttle)
        v.step_for(0.05)
    r, p, y = euler_of(v.plant.pose()[1])
    assert (math.degrees(p), math.degrees(y)) == pytest.approx((-10.0, 30.0), abs=0.5)
    assert abs(math.degrees(r)) < 0.5


unit = st.floats(-1.0, 1.0)


@settings(max_examples=200, deadline=None)
@given(b=st.tuples(unit, unit, st.floats(0.1, 1.0)), yaw=st.floats(-math.pi, math.pi))
def test_that_the_desired_attitude_has_body_z_b3_and_the_heading(b, yaw):
    n = math.sqrt(sum(x * x for x in b))
    b3 = tuple(x / n for x in b)
    q = quat_from_b3_yaw(*b3, yaw)
    assert sum(x * x for x in q) == pytest.approx(1.0, abs=1e-12)
    np.testing.assert_allclose(body_z(q), b3, atol=1e-9)
    R = rotation_from_quat(q)
    np.testing.assert_allclose(R[:, 2], b3, atol=1e-9)
    c = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    assert R[:, 1] @ c == pytest.approx(0.0, abs=1e-9)            # b1 in the (b3, c) plane
    assert R[:, 0] @ c > 0.0                                      # and pointing the heading


@settings(max_examples=200, deadline=None)
@given(q=st.tuples(unit, unit, unit, unit).filter(lambda q: sum(x * x for x in q) > 1e-2))
def test_that_euler_and_yaw_agree_with_the_rotation_matrix(q):
    n = math.sqrt(sum(x * x for x in q))
    q = tuple(x / n for x in q)
    w, x, y, z = q
    assume(abs(2.0 * (w * y - z * x)) < 0.9998)                   # away from gimbal lock
    R = rotation_from_quat(q)
    roll, pitch, yaw = euler_of(q)
    assert yaw_of(q) == pytest.approx(yaw, abs=1e-12)
    cr, sr, cp, sp, cy, sy = (math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch),
                              math.cos(yaw), math.sin(yaw))
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    np.testing.assert_allclose(Rz @ Ry @ Rx, R, atol=1e-7)
    back = quat_from_rotation(R)
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-9


@pytest.mark.parametrize("curve", ["quadratic", "linear"])
def test_that_the_force_to_throttle_map_inverts_the_vehicle_curve_at_the_hover_throttle(curve):
    p = PlantParams(thrust_curve=curve)
    ap = EmulatedAutopilot("px4", p)
    fc = ap.fc
    assert ap.hover_throttle == pytest.approx(p.throttle_for(p.m_T * p.g), abs=1e-12)
    assert ap.params.get("MPC_THR_HOVER") == pytest.approx(ap.hover_throttle, abs=1e-4)
    for f in (0.5, 1.0, 2.55, 4.0, 5.9):
        assert p.thrust_from_throttle(fc.throttle_for(f)) == pytest.approx(f, rel=1e-3)
        assert fc.thrust_for(fc.throttle_for(f)) == pytest.approx(f, rel=1e-12)
    assert FlightController(0.26, 0.6, True).throttle_for(-1.0) == 0.0
