"""Setpoint input of the emulated autopilot: validation (each rejection counted by reason,
none held or keeping the stream alive), latest-wins hold, PX4 body rates straight to the
rate loop, ArduPilot thrust semantics by GUID_OPTIONS, position targets."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.autopilot.ardupilot import _climb_rate
from sim_bridge.plant import PlantParams
from tests.sitl._harness import SimVehicle

NAN, INF = math.nan, math.inf
Q1 = (1.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize(("type_mask", "q", "rates", "thrust", "reason"), [
    (128 | 64, Q1, (0, 0, 0), 0.5, "thrust_ignored"),
    (128, Q1, (0, 0, 0), NAN, "nan"),
    (128, Q1, (0, 0, 0), INF, "nan"),
    (128, Q1, (0, 0, 0), 1.5, "thrust_range"),
    (128, Q1, (0, 0, 0), -0.01, "thrust_range"),
    (128, Q1, (0.0, NAN, 0.0), 0.5, "nan"),
    (128, Q1, (0.0, 0.0, 20.5), 0.5, "rate_range"),
    (7, (0.9, 0.1, 0.0, 0.0), (0, 0, 0), 0.5, "bad_quat"),
    (7, (NAN, 0.0, 0.0, 0.0), (0, 0, 0), 0.5, "nan"),
])
@pytest.mark.parametrize("personality", ["px4", "ardupilot"])
def test_that_bad_attitude_targets_are_rejected_counted_and_not_held(personality, type_mask, q,
                                                                     rates, thrust, reason):
    ap = EmulatedAutopilot(personality, PlantParams())
    if personality == "ardupilot":
        ap.command(0.0, 176, (1, 20, 0, 0, 0, 0, 0))
    assert ap.attitude_target(0.0, 128, Q1, (0.1, 0.0, 0.0), 0.4)   # a good one first
    assert not ap.attitude_target(0.5, type_mask, q, rates, thrust)
    assert ap.counters["sp_reject_" + reason] == 1
    assert ap.sp_last_t == 0.0                                        # no keep-alive
    if personality == "px4":
        assert ap.sp_att.rates == (0.1, 0.0, 0.0) and ap.sp_att.thrust == 0.4  # still held
    else:
        assert ap.sp_kind == ""                      # ArduPilot re-inits guided: level, hold


def test_that_ignored_fields_are_not_checked_and_ignored_rates_are_zero():
    ap = EmulatedAutopilot("px4", PlantParams())
    assert ap.attitude_target(0.0, 128 | 4, (NAN, NAN, NAN, NAN), (0.2, -0.3, NAN), 0.6)
    assert ap.sp_att.q is None and ap.sp_att.rates == (0.2, -0.3, 0.0)
    assert ap.attitude_target(0.1, 7, (0.0, 1.0, 0.0, 0.0), (NAN, NAN, NAN), 0.6)
    assert ap.sp_att.q == (0.0, 1.0, 0.0, 0.0) and ap.sp_att.rates == (0.0, 0.0, 0.0)


rate = st.floats(-20.0, 20.0)


@settings(max_examples=60, deadline=None)
@given(seq=st.lists(st.tuples(rate, rate, rate, st.floats(0.0, 1.0)), min_size=1, max_size=8))
def test_that_the_latest_valid_setpoint_wins_and_goes_straight_to_the_rate_loop(seq):
    v = SimVehicle("px4", network=False, airborne=True)
    ap = v.ap
    for _ in range(3):
        ap.attitude_target(v.t, 128, Q1, (0, 0, 0), ap.hover_throttle)
        v.step_for(0.5)
    assert ap.command(v.t, 176, (1, 6, 0, 0, 0, 0, 0)) == mav.MAV_RESULT_ACCEPTED
    for r, p, y, u in seq:
        assert ap.attitude_target(v.t, 128, Q1, (r, p, y), u)
        assert ap.demand.omega_cmd_frd == (r, p, y) and ap.demand.thrust_norm == u
    v.step()                                               # and the tick keeps it
    assert ap.demand.omega_cmd_frd == seq[-1][:3] and ap.demand.thrust_norm == seq[-1][3]


def test_that_ardupilot_ignores_setpoints_outside_guided_modes():
    ap = EmulatedAutopilot("ardupilot", PlantParams())
    assert not ap.attitude_target(0.0, 128, Q1, (0, 0, 0), 0.5)
    assert ap.counters == {"sp_att_ok": 1, "sp_ignored_mode": 1} and ap.sp_kind == ""


@pytest.mark.parametrize(("thrust", "climb"), [(0.5, 0.0), (1.0, 2.5), (0.75, 1.25),
                                               (0.0, -1.5), (0.25, -0.75)])
def test_that_ardupilot_maps_thrust_to_climb_rate_with_wpnav_speeds(thrust, climb):
    ap = EmulatedAutopilot("ardupilot", PlantParams())
    assert _climb_rate(ap, thrust) == pytest.approx(climb)


@pytest.mark.parametrize(("options", "u_expected"), [(8, 0.5), (0, None)])
def test_that_guid_options_bit_3_makes_thrust_thrust(options, u_expected):
    v = SimVehicle("ardupilot", network=False, airborne=True, params={"GUID_OPTIONS": options})
    ap = v.ap
    ap.command(0.0, 176, (1, 20, 0, 0, 0, 0, 0))
    for _ in range(10 if u_expected is not None else 40):
        ap.attitude_target(v.t, 128, Q1, (0, 0, 0), 0.5)
        v.step_for(0.05)
    if u_expected is not None:                             # thrust: 0.5 < hover, sinks
        sink = 9.81 * (1.0 - (0.5 / ap.hover_throttle) ** 2)          # [m/s^2]
        assert ap.demand.thrust_norm == u_expected
        assert v.plant.state().v_Q_ned[2] == pytest.approx(sink * (0.5 - 0.03), rel=0.1)
    else:                                                  # climb rate 0: hover throttle
        assert ap.demand.thrust_norm == pytest.approx(ap.hover_throttle, abs=0.005)
        assert abs(ap.v[2]) < 0.02 and abs(v.altitude - 1.5) < 0.02


def test_that_position_targets_are_validated_and_flown_in_offboard():
    v = SimVehicle("px4", network=False, airborne=True)
    ap = v.ap
    assert not ap.position_target_local(v.t, 8, 0b110111111000, (0, 0, 0), (0, 0, 0), 0.0)
    assert not ap.position_target_local(v.t, 1, 0b110111111011, (0, 0, 0), (0, 0, 0), 0.0)
    assert not ap.position_target_local(v.t, 1, 0b110111000111, (0, 0, 0), (30, 0, 0), 0.0)
    assert [ap.counters[f"sp_reject_{r}"] for r in ("bad_frame", "bad_mask", "pos_range")] == [1] * 3
    target = (1.0, -0.5, -2.0)
    for _ in range(30):
        assert ap.position_target_local(v.t, 1, 0b110111111000, target, (0, 0, 0), NAN)
        v.step_for(0.05)
    assert ap.command(v.t, 176, (1, 6, 0, 0, 0, 0, 0)) == mav.MAV_RESULT_ACCEPTED
    for _ in range(160):
        ap.position_target_local(v.t, 1, 0b110111111000, target, (0, 0, 0), NAN)
        v.step_for(0.05)
    p = v.plant.pose()[0]
    assert math.dist(p, target) < 0.05
