"""Arming and disarming of the emulated autopilot: checks, texts and acks like PX4 and
ArduPilot, force disarm in the air (the vehicle falls), auto-disarm after landing and
without takeoff."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.plant import Plant, PlantParams
from sim_bridge.plant.equilibrium import taut_state
from sim_bridge.plant.state import rotation_from_quat
from tests.sitl._harness import SimVehicle

ACC, TMP, FAIL, UNS = (mav.MAV_RESULT_ACCEPTED, mav.MAV_RESULT_TEMPORARILY_REJECTED,
                       mav.MAV_RESULT_FAILED, mav.MAV_RESULT_UNSUPPORTED)
CRIT = mav.MAV_SEVERITY_CRITICAL


def _arm(ap, t, arm=1, p2=0.0):
    return ap.command(t, mav.MAV_CMD_COMPONENT_ARM_DISARM, (arm, p2, 0, 0, 0, 0, 0))


def _tilted(personality: str, deg: float, **kw) -> EmulatedAutopilot:
    """An autopilot whose first tick saw the vehicle tilted by deg about x."""
    p = PlantParams()
    th = math.radians(deg)
    R = rotation_from_quat([math.cos(th / 2), math.sin(th / 2), 0.0, 0.0])
    plant = Plant(p, taut_state(p, p_L_ned=[0.0, 0.0, 0.5], q=[0, 0, 1], R_ned_frd=R))
    ap = EmulatedAutopilot(personality, p, **kw)
    ap.step(0.0, 1e-3, plant)
    return ap


def test_that_px4_refuses_to_arm_when_tilted_beyond_fd_fail_r():
    ap = _tilted("px4", 65.0)
    assert _arm(ap, 0.0) == TMP and not ap.armed
    assert ap.pop_statustexts() == [(CRIT, "Preflight Fail: Attitude failure (roll)"),
                                    (CRIT, "Arming denied: Resolve system health failures first")]
    assert _arm(ap, 0.0, p2=21196) == TMP       # external commands cannot force the checks
    ok = _tilted("px4", 55.0)
    assert _arm(ok, 0.0) == ACC and ok.armed
    assert ok.pop_statustexts() == [(mav.MAV_SEVERITY_INFO, "Armed by external command")]


def test_that_ardupilot_refuses_leaning_beyond_angle_max_unless_forced():
    ap = _tilted("ardupilot", 35.0)
    assert _arm(ap, 0.0) == FAIL and not ap.armed
    assert ap.pop_statustexts() == [(CRIT, "Arm: Leaning")]
    assert _arm(ap, 0.0, p2=2989) == ACC and ap.armed          # force-arm skips it
    ok = _tilted("ardupilot", 25.0)
    assert _arm(ok, 0.0) == ACC


@pytest.mark.parametrize(("personality", "result", "text"), [
    ("px4", TMP, "Preflight Fail: low battery"),
    ("ardupilot", FAIL, "PreArm: Battery 1 below minimum arming voltage")])
def test_that_a_flat_battery_refuses_arming(personality, result, text):
    ap = _tilted(personality, 0.0, battery_soc=0.03)
    assert _arm(ap, 0.0) == result and not ap.armed
    assert (CRIT, text) in ap.pop_statustexts()
    assert _arm(_tilted(personality, 0.0, battery_soc=0.5), 0.0) == ACC


def test_that_modes_that_forbid_arming_refuse_it():
    px4 = _tilted("px4", 0.0)
    px4.command(0.0, 176, (1, 4, 6, 0, 0, 0, 0))               # AUTO.LAND
    assert _arm(px4, 0.0) == TMP
    assert (CRIT, "Preflight Fail: Mode not suitable for arming") in px4.pop_statustexts()
    ap = _tilted("ardupilot", 0.0)
    ap.command(0.0, 176, (1, 9, 0, 0, 0, 0, 0))                # LAND
    assert _arm(ap, 0.0, p2=2989) == FAIL                      # mandatory even when forced
    assert ap.pop_statustexts() == [(CRIT, "Arm: Mode not armable")]


@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_that_arm_twice_and_disarm_twice_are_accepted_and_odd_params_unsupported(personality):
    ap = _tilted(personality, 0.0)
    assert _arm(ap, 0.0) == ACC and _arm(ap, 0.0) == ACC
    assert _arm(ap, 0.0, arm=0) == ACC and _arm(ap, 0.0, arm=0) == ACC
    assert _arm(ap, 0.0, arm=0.5 if personality == "ardupilot" else 3) == UNS
    assert not ap.armed


@pytest.mark.parametrize(("personality", "refused"), [("px4", TMP), ("ardupilot", FAIL)])
def test_that_disarm_in_the_air_needs_force_and_then_the_vehicle_falls(personality, refused):
    v = SimVehicle(personality, network=False, airborne=True, start_alt=3.0)
    ap = v.ap
    v.step_for(0.5)
    assert _arm(ap, v.t, arm=0) == refused and ap.armed
    if personality == "px4":
        assert ap.pop_statustexts() == [(CRIT, "Disarming denied: not landed")]
    assert _arm(ap, v.t, arm=0, p2=21196) == ACC
    assert not ap.armed and not ap.demand.motors_on
    v.step_for(0.5)
    tau = v.pp.motor_time_constant                 # thrust decays with the motor lag
    assert v.plant.state().v_Q_ned[2] == pytest.approx(9.81 * (0.5 - tau), rel=0.01)
    assert v.run_until(lambda s: s.touchdowns == 1, 1.0)
    assert v.impact_speed == pytest.approx(math.sqrt(2 * 9.81 * 3.0), rel=0.05)


def test_that_px4_disarms_2s_after_landing_and_10s_after_arming_without_takeoff():
    v = SimVehicle("px4", network=False)
    ap = v.ap
    v.step_for(0.1)
    assert _arm(ap, v.t) == ACC
    t_arm = v.t
    assert v.run_until(lambda s: not s.ap.armed, 12.0)
    assert ap.events[-1].detail == "Disarmed by auto preflight disarming"
    assert ap.events[-1].t - t_arm == pytest.approx(10.0, abs=0.02)

    v = SimVehicle("px4", network=False, airborne=True, start_alt=1.0)
    ap = v.ap
    assert ap.command(0.0, mav.MAV_CMD_NAV_LAND, (0, 0, 0, math.nan, 0, 0, 0)) == ACC
    assert v.run_until(lambda s: not s.ap.armed, 8.0)
    landed = next(e for e in ap.events if e.kind == "landed")
    disarm = ap.events[-1]
    assert disarm.detail == "Disarmed by landing"
    assert disarm.t - landed.t == pytest.approx(2.0, abs=0.02)
    touchdown_t = 1.0 / 0.7                                    # 1 m at MPC_LAND_SPEED
    assert landed.t == pytest.approx(touchdown_t + 1.5, abs=0.6)  # ground contact + 1 s


def test_that_ardupilot_disarms_on_landing_in_land_and_after_disarm_delay_otherwise():
    v = SimVehicle("ardupilot", network=False, airborne=True, start_alt=1.0)
    ap = v.ap
    assert ap.command(0.0, mav.MAV_CMD_NAV_LAND, (0,) * 7) == ACC and ap.mode_name == "LAND"
    assert v.run_until(lambda s: not s.ap.armed, 8.0)
    landed = next(e for e in ap.events if e.kind == "landed")
    assert ap.events[-1].t == landed.t and ap.events[-1].detail == "Disarming motors"
    v = SimVehicle("ardupilot", network=False)
    v.ap.command(0.0, 176, (1, 4, 0, 0, 0, 0, 0))
    assert _arm(v.ap, 0.0) == ACC
    assert v.run_until(lambda s: not s.ap.armed, 11.0)
    assert v.ap.events[-1].t == pytest.approx(10.0, abs=0.02)   # DISARM_DELAY


def test_that_disarmed_means_motors_off_and_landed():
    p = PlantParams()
    plant = Plant(p, Plant.hover_state(p, np.array([0.0, 0.0, -1.0])))
    ap = EmulatedAutopilot("px4", p)
    d = ap.step(0.0, 1e-3, plant)
    assert not d.motors_on and d.thrust_norm == 0.0 and d.omega_cmd_frd == (0.0, 0.0, 0.0)
    assert ap.landed
