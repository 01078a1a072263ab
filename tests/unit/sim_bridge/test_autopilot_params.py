"""Parameters of the emulated autopilot: the required names exist with the autopilots'
defaults, overrides are validated naming the key, PARAM_VALUE integer encodings (PX4
bytewise, ArduPilot C cast) round-trip, and changed gains reach the controllers."""

from __future__ import annotations

import math
import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from sim_bridge.autopilot import EmulatedAutopilot
from sim_bridge.autopilot.params import INT32, REAL32, ParamDef, ParamStore, decode_wire, encode_wire
from sim_bridge.plant import PlantParams


@pytest.mark.parametrize(("personality", "defaults"), [
    ("px4", {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 0, "MAV_SYS_ID": 3, "COM_DISARM_LAND": 2.0,
             "MPC_LAND_SPEED": 0.7, "FD_FAIL_R": 60}),
    ("ardupilot", {"GUID_OPTIONS": 0, "GUID_TIMEOUT": 3.0, "SYSID_THISMAV": 3, "LAND_SPEED": 50,
                   "DISARM_DELAY": 10, "ANGLE_MAX": 3000})])
def test_that_the_required_parameters_exist_with_the_autopilot_defaults(personality, defaults):
    ap = EmulatedAutopilot(personality, PlantParams(), sysid=3)
    for name, value in defaults.items():
        assert ap.params.get(name) == value and type(ap.params.get(name)) is type(value)
    names = ap.params.names()
    assert len(names) == len(set(names)) and all(len(n) <= 16 for n in names)


def test_that_overrides_are_validated_with_errors_naming_the_key():
    with pytest.raises(ValueError, match="unknown parameter 'COM_OF_LOSS'"):
        EmulatedAutopilot("px4", PlantParams(), params={"COM_OF_LOSS": 2.0})
    with pytest.raises(ValueError, match=r"COM_OBL_RC_ACT expected a finite number in \[0, 7\]"):
        EmulatedAutopilot("px4", PlantParams(), params={"COM_OBL_RC_ACT": 9})
    with pytest.raises(ValueError, match="GUID_TIMEOUT"):
        EmulatedAutopilot("ardupilot", PlantParams(), params={"GUID_TIMEOUT": math.nan})
    with pytest.raises(ValueError, match="personality expected one of"):
        EmulatedAutopilot("inav", PlantParams())
    with pytest.raises(ValueError, match="sysid expected an int in"):
        EmulatedAutopilot("px4", PlantParams(), sysid=0)


def test_that_set_refuses_bad_values_and_keeps_the_old_one():
    s = ParamStore([ParamDef("A", INT32, 1, 0, 7, ""), ParamDef("B", REAL32, 0.5, 0.0, 1.0, "")])
    assert not s.set("A", 2.5) and not s.set("A", 8) and not s.set("B", math.inf)
    assert s.get("A") == 1 and s.get("B") == 0.5 and s.version == 0
    assert s.set("A", 7.0) and s.get("A") == 7 and isinstance(s.get("A"), int)
    assert s.version == 1 and s.index_of("B") == 1 and s.index_of("C") == -1


@given(st.integers(-2 ** 22, 2 ** 30))      # not the signalling-NaN bit patterns (params.py)
def test_that_px4_bytewise_int32_round_trips_through_the_float_field(n):
    wire = encode_wire(n, INT32, bytewise=True)
    assert struct.pack("<f", wire) == struct.pack("<i", n)
    assert decode_wire(wire, INT32, bytewise=True) == n


@given(st.integers(-2 ** 24, 2 ** 24))
def test_that_ardupilot_c_cast_ints_are_plain_floats(n):
    assert encode_wire(n, INT32, bytewise=False) == float(n)
    assert decode_wire(float(n), INT32, bytewise=False) == n
    assert encode_wire(0.25, REAL32, bytewise=True) == 0.25


def test_that_changed_gains_reach_the_internal_controller_at_the_next_tick():
    from tests.sitl._harness import SimVehicle
    v = SimVehicle("px4", network=False, airborne=True)
    v.step_for(0.02)
    assert v.ap.fc.att_p == (6.5, 6.5, 2.8)
    assert v.ap.params.set("MC_ROLL_P", 4.0) and v.ap.params.set("MPC_TILTMAX_AIR", 30.0)
    v.step_for(0.02)
    assert v.ap.fc.att_p[0] == 4.0 and v.ap.fc.tilt_max == pytest.approx(math.radians(30.0))
