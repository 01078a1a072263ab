"""The shipped parameter files against the emulated autopilots: `sim-bridge run --params-file`
applies the emulated parameters (the vehicle reports them over MAVLink) and lists the others;
the companion's link preflight accepts ArduPilot with the shipped .parm (and refuses it
without: GUID_OPTIONS), reads PX4's offboard-loss failsafe from the shipped .params, and a
PX4 vehicle with it leaves OFFBOARD for LAND when the setpoints stop.
Ports: MAVLink 14765 / 14793 (bridge process), link slots 11 and 15 (test_link_support)."""

from __future__ import annotations

import time

import pytest

from companion.link.pymavlink_link import PymavlinkLink
from sim_bridge.autopilot.core import param_table
from sim_bridge.param_files import read_param_file, split_known
from slungload_core.config import CONFIG_DIR
from tests.sitl._harness import wait_for
from tests.sitl.test_bridge_faults import Client, finish, start_bridge
from tests.sitl.test_link_support import hover_n, link_config, stream, vehicle

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]
PX4_FILE = CONFIG_DIR / "px4-offboard.params"
ARDUPILOT_FILE = CONFIG_DIR / "ardupilot-guided-nogps.parm"


def emulated(path, personality):
    return split_known(read_param_file(path), param_table(personality))[0]


def test_that_the_bridge_applies_a_params_file_and_lists_what_it_does_not_emulate(tmp_path):
    p = start_bridge(tmp_path, "--profile", "ideal", "--autopilot", "ardupilot", "--start", "landed",
                     "--params-file", str(ARDUPILOT_FILE), "--duration", "20", remote=14765, zenoh=7494)
    c = None
    try:
        c = Client(14765)
        assert (c.param("GUID_OPTIONS"), c.param("GUID_TIMEOUT"), c.param("ANGLE_MAX")) == \
            (8, pytest.approx(0.5), 5000)
    finally:
        if c is not None:
            c.close()
        err = finish(p, 30, interrupt=True)
    assert "ardupilot-guided-nogps.parm: 4 parameters applied (GUID_OPTIONS, GUID_TIMEOUT, DISARM_DELAY, " \
           "ANGLE_MAX); 2 not emulated by the ardupilot personality, ignored: SERIAL2_BAUD, SERIAL2_PROTOCOL" in err


def test_that_a_bad_params_file_is_refused_before_the_bridge_starts(tmp_path):
    bad = tmp_path / "bad.parm"
    bad.write_text("GUID_OPTIONS,8\nGUID_TIMEOUT,soon\n")
    p = start_bridge(tmp_path, "--profile", "ideal", "--params-file", str(bad), remote=14765, zenoh=7494)
    _, err = p.communicate(timeout=30)
    assert p.returncode == 2 and "bad.parm:2: GUID_TIMEOUT: expected a finite number" in err


@pytest.fixture
def link_to():
    made = []

    def make(personality, slot, params):
        v = vehicle(personality, slot, params=params).start()
        link = PymavlinkLink(link_config(v, slot))
        made.append((v, link))
        link.connect(5.0)
        return v, link

    yield make
    for v, link in made:
        link.close()
        v.stop()


def test_that_the_companion_preflight_accepts_ardupilot_with_the_shipped_parm(link_to):
    v, link = link_to("ardupilot", 11, emulated(ARDUPILOT_FILE, "ardupilot"))
    assert link.preflight() == []
    link.start_offboard()
    assert v.ap.mode_name == "GUIDED_NOGPS"


def test_that_px4_with_the_shipped_params_lands_half_a_second_after_the_setpoints_stop(link_to):
    v, link = link_to("px4", 15, emulated(PX4_FILE, "px4"))
    assert link.preflight() == []
    assert (link.vehicle_params["COM_OF_LOSS_T"], link.vehicle_params["COM_OBL_RC_ACT"]) == (0.5, 4)
    stream(link, 1.3, 0.0)                                 # the pre-switch stream PX4 wants
    link.start_offboard()
    link.arm()
    stream(link, 4.0, hover_n(v) * 1.2, until=lambda: v.altitude > 0.5)
    assert v.ap.mode_name == "OFFBOARD" and v.ap.armed and v.altitude > 0.5
    t0 = time.monotonic()                                  # the stream stops: the companion is gone
    assert wait_for(lambda: v.ap.mode_name == "AUTO.LAND", 5.0), v.ap.mode_name
    # COM_OBL_RC_ACT 4: Land right after COM_OF_LOSS_T = 0.5 s (the default 1.0 s, then Hold)
    assert 0.4 < time.monotonic() - t0 < 1.2
    assert any("offboard loss: Land" in e.detail for e in v.ap.events if e.kind == "failsafe")
