"""MAVSDK (pip `mavsdk` >= 4: the native C++ library through ctypes, no separate
mavsdk_server process) against the PX4 personality on `udpin://0.0.0.0:14540 + i`:
connect, arm, offboard with AttitudeRate thrust above hover, the vehicle climbs, stop
(MAVSDK switches to Hold), land, disarmed."""

from __future__ import annotations

import time

import pytest

from tests.sitl._harness import SimVehicle, wait_for

mavsdk = pytest.importorskip("mavsdk")
from mavsdk import ComponentType, Configuration, Mavsdk
from mavsdk.plugins.action import Action
from mavsdk.plugins.offboard.offboard import AttitudeRate, Offboard
from mavsdk.plugins.telemetry import Telemetry
from mavsdk.plugins.telemetry.telemetry import FlightMode

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(90)]
INDEX = 22


@pytest.fixture
def connected():
    v = SimVehicle("px4", index=INDEX).start()
    m = Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION))
    try:
        m.add_any_connection(f"udpin://0.0.0.0:{14540 + INDEX}")
        system = m.first_autopilot(10.0)
        assert system is not None, "MAVSDK found no autopilot"
        yield v, system
    finally:
        m.destroy()
        v.stop()


def test_that_mavsdk_arms_flies_offboard_attitude_rates_lands_and_disarms(connected):
    v, system = connected
    assert system.get_system_id() == INDEX + 1
    tel, action, offboard = Telemetry(system), Action(system), Offboard(system)
    assert wait_for(lambda: tel.position().latitude_deg > 47.0, 3.0)     # fake home
    alt0 = tel.position().relative_altitude_m
    assert abs(alt0) < 0.05

    action.arm()
    assert v.ap.armed
    assert wait_for(tel.armed, 2.0)

    offboard.set_attitude_rate(AttitudeRate(0.0, 0.0, 0.0, v.ap.hover_throttle + 0.04))
    time.sleep(1.3)                                  # MAVSDK streams at 20 Hz; PX4 wants > 1 s
    offboard.start()
    assert v.ap.mode_name == "OFFBOARD"
    assert wait_for(lambda: tel.flight_mode() == FlightMode.OFFBOARD, 2.0)
    assert wait_for(lambda: tel.position().relative_altitude_m > alt0 + 0.5, 6.0)
    assert v.altitude > 0.5                          # the true vehicle, not only telemetry
    assert wait_for(tel.in_air, 2.0)

    offboard.stop()                                  # MAVSDK: back to Hold
    assert v.ap.mode_name == "AUTO.LOITER" and v.ap.failsafe == ""
    alt_hold = v.altitude
    action.land()
    assert v.ap.mode_name == "AUTO.LAND"
    assert wait_for(lambda: not tel.armed(), 20.0)
    assert not v.ap.armed and v.altitude == 0.0 and v.touchdowns >= 1
    assert alt_hold > 0.5
    assert [e.detail for e in v.ap.events if e.kind == "disarm"] == ["Disarmed by landing"]
    assert not [k for k in v.ep.counters if k.startswith(("rx_bad", "rx_wrong"))], v.ep.counters
