"""The shipped autopilot parameter files (configs/px4-offboard.params,
configs/ardupilot-guided-nogps.parm) and their reader: the files parse, pymavlink's own loader
reads the ArduPilot file to the same values, every parameter the emulation has is in its range,
the ones the companion's safety depends on are there with the values DESIGN.md §6 asks for, and
a malformed file is refused naming the line."""

from __future__ import annotations

import math

import pytest
from pymavlink import mavparm

from sim_bridge.autopilot.core import param_table
from sim_bridge.param_files import ParamFileError, parse_param_text, read_param_file, split_known
from slungload_core.config import CONFIG_DIR

PX4_FILE = CONFIG_DIR / "px4-offboard.params"
ARDUPILOT_FILE = CONFIG_DIR / "ardupilot-guided-nogps.parm"


def test_the_px4_file_sets_the_offboard_loss_failsafe_within_the_emulated_ranges():
    params = read_param_file(PX4_FILE)
    assert params["COM_OF_LOSS_T"] == 0.5 and params["COM_OBL_RC_ACT"] == 4   # 0.5 s -> Land
    assert 0 < params["COM_FAIL_ACT_T"] <= 1.0
    table = param_table("px4")
    known, other = split_known(params, table)
    assert {"COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_FAIL_ACT_T"} <= set(known)
    assert all(table[k].accepts(v) for k, v in known.items()), known
    assert set(other) == {"MAV_1_CONFIG", "MAV_1_MODE", "SER_TEL2_BAUD"}         # serial set-up only


def test_the_ardupilot_file_makes_thrust_thrust_and_reads_the_same_in_pymavlink():
    params = read_param_file(ARDUPILOT_FILE)
    assert int(params["GUID_OPTIONS"]) & 8 and 0 < params["GUID_TIMEOUT"] <= 1.0
    theirs = mavparm.MAVParmDict()
    assert theirs.load(str(ARDUPILOT_FILE), use_excludes=False)
    assert {k: float(v) for k, v in theirs.items()} == params
    table = param_table("ardupilot")
    known, other = split_known(params, table)
    assert {"GUID_OPTIONS", "GUID_TIMEOUT", "ANGLE_MAX"} <= set(known)
    assert all(table[k].accepts(v) for k, v in known.items()), known
    assert set(other) == {"SERIAL2_PROTOCOL", "SERIAL2_BAUD"}
    assert params["ANGLE_MAX"] / 100.0 > 45.0        # above the companion's safety.max_tilt_deg


def test_both_formats_comments_and_hex_values():
    text = "# head\n1\t1\tCOM_OF_LOSS_T\t0.25\t9  # trailing\n\nGUID_OPTIONS,0x8\nANGLE_MAX 3000\n"
    assert parse_param_text(text) == {"COM_OF_LOSS_T": 0.25, "GUID_OPTIONS": 8.0, "ANGLE_MAX": 3000.0}


@pytest.mark.parametrize("text, where", [
    ("GUID_OPTIONS,8\nGUID_TIMEOUT\n", ":2: expected 'NAME,VALUE'"),
    ("GUID_TIMEOUT,nan\n", ":1: GUID_TIMEOUT: expected a finite number"),
    ("GUID_TIMEOUT,0.5x\n", ":1: GUID_TIMEOUT: expected a finite number"),
    ("1 1 9BAD 1 9\n", ":1: expected a parameter name"),
    ("GUID_OPTIONS,8\nGUID_OPTIONS,0\n", ":2: GUID_OPTIONS set twice"),
])
def test_a_malformed_file_is_refused_naming_the_line(text, where):
    with pytest.raises(ParamFileError, match="f.parm" + where.replace("(", r"\(")):
        parse_param_text(text, "f.parm")


def test_an_unreadable_file_is_a_param_file_error(tmp_path):
    (tmp_path / "bad.parm").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(ParamFileError, match="cannot read"):
        read_param_file(tmp_path / "bad.parm")
    with pytest.raises(ParamFileError, match="cannot read"):
        read_param_file(tmp_path / "missing.parm")
    assert math.isfinite(parse_param_text("A,1e3")["A"])
