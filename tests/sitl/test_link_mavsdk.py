"""The MAVSDK link against the emulated PX4 over real UDP (a counting relay in between):
refusals, OFFBOARD with AttitudeRate (deg/s) thrust above hover climbs, the 45 Hz stream and
MAVSDK's own resends against the byte model, hold, kill in the air; ArduPilot is refused
with the pymavlink backend named."""

from __future__ import annotations

import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

pytest.importorskip("mavsdk")

from companion.link import LinkError
from companion.link.mavsdk_link import MavsdkLink
from tests.sitl._harness import wait_for
from tests.sitl.test_link_support import Relay, hover_n, link_config, stream, vehicle

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]
SP = mav2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET


@pytest.fixture
def px4():
    v = vehicle("px4", 9, relay=True).start()
    relay = Relay(9)
    link = MavsdkLink(link_config(v, 9, backend="mavsdk"))
    yield v, link, relay
    link.close()
    relay.close()
    v.stop()


def test_that_mavsdk_flies_px4_offboard_at_45_hz_and_kill_drops_it(px4):
    v, link, relay = px4
    info = link.connect(5.0)
    assert (info.autopilot, info.sysid, info.firmware) == ("px4", 1, "1.15.0")
    assert link.preflight() == []
    assert link.status().mode == "hold" and not link.status().armed

    with pytest.raises(LinkError, match="submit"):
        link.start_offboard()
    stream(link, 0.3, 0.0)                               # too short for PX4
    with pytest.raises(LinkError) as e:
        link.start_offboard(require_stream=False)
    assert e.value.result == "COMMAND_DENIED"
    assert e.value.statustext == "Switching to Offboard is currently not available"
    assert v.ap.mode_name == "AUTO.LOITER"

    stream(link, 1.2, 0.0)
    link.arm()
    assert v.ap.armed and link.status().armed
    link.start_offboard()
    assert v.ap.mode_name == "OFFBOARD" and link.status().mode == "offboard"

    # 2 s of 100 Hz offers, thrust 20 % above hover, a yaw rate of 0.1 rad/s (= 5.73 deg/s)
    f = hover_n(v) * 1.2
    s0, n0, k0 = link.stats(), v.ep.counters.get("sp_rx", 0), len(relay.to_vehicle)
    t0 = time.monotonic()
    offers, _ = stream(link, 2.0, f, rates=(0.0, 0.0, 0.1))
    dt = time.monotonic() - t0
    s1 = link.stats()
    sent = s1.sent - s0.sent
    assert offers == pytest.approx(200, abs=3)
    assert sent / dt == pytest.approx(45.0, abs=1.0)
    assert v.ep.counters["sp_rx"] - n0 == pytest.approx(sent, abs=2)   # no 50 ms gaps: no resends
    assert v.ap.sp_att.rates == pytest.approx((0.0, 0.0, 0.1), abs=1e-6)  # deg/s converted back
    assert v.ap.sp_att.thrust == pytest.approx(link.cfg.thrust_curve.to_norm(f), abs=1e-6)
    assert v.altitude > 0.3
    frames = relay.to_vehicle[k0:]
    real = sum(n for _, n, _ in frames)
    model = s1.bytes_out - s0.bytes_out
    assert {n for _, n, m in frames if m == SP} == {51}
    assert model == pytest.approx(real, rel=0.15), (model, real)
    assert s1.estimated_bytes and s1.send_cost_p50_s < 0.001 and s1.send_cost_p99_s < 0.012
    print(f"\nmavsdk submit cost p50 {s1.send_cost_p50_s * 1e6:.0f} us, p99 "
          f"{s1.send_cost_p99_s * 1e6:.0f} us; {sent / dt:.2f} Hz; bytes to vehicle "
          f"{real / dt:.0f} B/s measured, {model / dt:.0f} B/s modelled")

    stream(link, 3.0, f, until=lambda: v.altitude > 0.6)
    assert v.altitude > 0.6
    assert wait_for(lambda: (link.status().altitude_m or 0.0) > 0.4, 1.0)

    n1 = v.ep.counters["sp_rx"]
    time.sleep(0.5)                                      # no submits: MAVSDK resends at 20 Hz
    assert v.ep.counters["sp_rx"] - n1 == pytest.approx(10, abs=2)
    assert link.stats().bytes_out - s1.bytes_out >= 9 * 51

    link.set_mode("hold")
    assert v.ap.mode_name == "AUTO.LOITER" and v.ap.armed
    alt = v.altitude
    link.kill()
    assert not v.ap.armed and not link.status().armed
    assert wait_for(lambda: v.touchdowns >= 1, 3.0)
    assert v.impact_speed == pytest.approx(math.sqrt(2 * 9.81 * alt), rel=0.25)
    assert not [k for k in v.ep.counters if k.startswith(("rx_bad", "rx_wrong"))], v.ep.counters
    assert not [k for k in v.ap.counters if k.startswith("sp_reject")], v.ap.counters


def test_that_mavsdk_refuses_ardupilot_and_names_the_pymavlink_backend():
    v = vehicle("ardupilot", 10, params={"GUID_OPTIONS": 8}).start()
    link = MavsdkLink(link_config(v, 10, backend="mavsdk"))
    try:
        info = link.connect(5.0)
        assert info.autopilot == "ardupilot"
        problems = link.preflight()
        assert len(problems) == 1 and "pymavlink" in problems[0], problems
        with pytest.raises(LinkError, match='link.backend = "pymavlink"'):
            link.start_offboard()
        with pytest.raises(LinkError, match='link.backend = "pymavlink"'):
            link.set_mode("land")
        assert v.ap.mode_name == "STABILIZE"
        with pytest.raises(LinkError, match="non-finite"):
            link.submit(time.monotonic(), (0.0, math.nan, 0.0), 1.0)
        assert link.stats().rejected == 1 and link.stats().sent == 0
    finally:
        link.close()
        v.stop()


def test_that_a_hung_companion_does_not_hide_behind_mavsdks_resends(px4):
    """MAVSDK repeats the last setpoint on its own; if submit() stops (a hung loop) the link's
    watchdog stops that stream so the vehicle leaves OFFBOARD, as PX4's offboard loss would."""
    v, link, relay = px4
    link.connect(5.0)
    stream(link, 1.3, 0.0)
    link.arm()
    link.start_offboard()
    stream(link, 1.0, hover_n(v) * 1.15)
    assert v.ap.mode_name == "OFFBOARD"
    t0 = time.monotonic()
    assert wait_for(lambda: v.ap.mode_name != "OFFBOARD", 3.0), v.ap.mode_name
    waited = time.monotonic() - t0
    assert link.watchdog_trips == 1
    assert 0.7 < waited < 1.6, waited  # the 0.8 s watchdog, not PX4's own loss timer
    assert v.ap.armed  # hold, not a disarm
    link.kill()
