"""The pymavlink link against the emulated PX4 and ArduPilot over real UDP sockets (ports
14609-14643, `test_link_support`): connect, refusals with their reasons, OFFBOARD /
GUIDED_NOGPS flights that climb, kill in the air, the 45 Hz latest-wins stream and its
bytes, MAVLink 2 signing, non-finite setpoints. The vehicle's true state is asserted, not
only what the link reports."""

from __future__ import annotations

import logging
import math
import time

import pytest
from pymavlink.dialects.v20 import ardupilotmega as mav2

from companion.link import LinkError
from companion.link.pymavlink_link import PymavlinkLink
from tests.sitl._harness import wait_for
from tests.sitl.test_link_support import Relay, hover_n, link_config, stream, vehicle

pytestmark = [pytest.mark.sitl, pytest.mark.timeout(60)]
KEY = bytes(range(32))


@pytest.fixture
def fly():
    """fly(personality, slot, **vehicle_kw) -> (vehicle, link) started and connected."""
    made = []

    def make(personality, slot, *, link_kw=None, relay=False, **kw):
        v = vehicle(personality, slot, relay=relay, **kw).start()
        r = Relay(slot) if relay else None
        link = PymavlinkLink(link_config(v, slot, **(link_kw or {})))
        made.append((v, link, r))
        return v, link, r

    yield make
    for v, link, r in made:
        link.close()
        if r is not None:
            r.close()
        v.stop()


def test_that_px4_offboard_is_refused_without_a_stream_then_climbs_and_kill_drops_it(fly):
    v, link, _ = fly("px4", 0)
    info = link.connect(5.0)
    assert (info.autopilot, info.sysid, info.compid) == ("px4", 1, 1)
    assert info.firmware == "1.15.0" and info.source_component == 191
    assert info.source_system == 1                      # onboard computer: the vehicle's sysid
    assert link.preflight() == []
    assert link.vehicle_params["COM_OF_LOSS_T"] == 1.0
    s = link.status()
    assert s.link_alive and not s.armed and s.mode == "hold" and s.landed_state == "on_ground"

    with pytest.raises(LinkError, match="submit"):      # local check: nothing was streamed
        link.start_offboard()
    assert not [e for e in v.ap.events if e.kind == "mode_denied"]
    with pytest.raises(LinkError) as e:                 # the vehicle's own refusal
        link.start_offboard(require_stream=False)
    assert e.value.result == "MAV_RESULT_TEMPORARILY_REJECTED"
    assert e.value.statustext == "Switching to Offboard is currently not available"
    assert v.ap.mode_name == "AUTO.LOITER"

    offers, sent = stream(link, 1.3, 0.0)
    link.start_offboard()
    assert v.ap.mode_name == "OFFBOARD" and link.status().mode == "offboard"
    link.arm()
    assert v.ap.armed and link.status().armed
    assert v.altitude == 0.0

    stream(link, 4.0, hover_n(v) * 1.2, until=lambda: v.altitude > 0.6)   # 20 % above hover
    assert v.altitude > 0.6, v.altitude
    assert link.status().altitude_m > 0.4               # telemetry agrees (30 Hz, late)
    stream(link, 0.3, hover_n(v))
    with pytest.raises(LinkError) as e:
        link.disarm()                                   # refused in the air
    assert e.value.result == "MAV_RESULT_TEMPORARILY_REJECTED"
    assert "not landed" in e.value.statustext and v.ap.armed
    alt = v.altitude
    link.kill()
    assert not v.ap.armed and not v.ap.demand.motors_on
    assert wait_for(lambda: v.touchdowns >= 1, 3.0)     # motors off: it fell
    assert v.impact_speed == pytest.approx(math.sqrt(2 * 9.81 * alt), rel=0.2)
    assert wait_for(lambda: not link.status().armed, 1.0)
    st = link.stats()
    assert st.commands >= 5 and st.acks >= st.commands and st.retries == 0
    assert st.heartbeats_sent >= 3 and v.ep.counters.get("rx_heartbeat", 0) >= 3
    assert not [k for k in v.ep.counters if k.startswith(("rx_bad", "rx_wrong"))], v.ep.counters
    assert not [k for k in v.ap.counters if k.startswith("sp_reject")], v.ap.counters


@pytest.mark.parametrize("slot, options", [(1, 0), (2, 4)])
def test_that_ardupilot_without_guid_options_bit3_is_refused_with_the_fix_named(fly, slot, options):
    v, link, _ = fly("ardupilot", slot, params={"GUID_OPTIONS": options})
    info = link.connect(5.0)
    assert info.autopilot == "ardupilot" and info.firmware == "4.5.7"
    problems = link.preflight()
    assert len(problems) == 1, problems
    p = problems[0]
    assert f"GUID_OPTIONS={options}" in p and f"set GUID_OPTIONS = {options | 8}" in p
    assert "climb rate" in p and "reboot" in p
    with pytest.raises(LinkError, match=f"set GUID_OPTIONS = {options | 8}"):
        link.start_offboard()
    assert v.ap.mode_name == "STABILIZE" and not v.ap.armed


def test_that_ardupilot_guided_nogps_with_thrust_as_thrust_climbs_and_lands(fly):
    v, link, _ = fly("ardupilot", 3, params={"GUID_OPTIONS": 8})
    link.connect(5.0)
    assert link.preflight() == []
    link.start_offboard()
    assert v.ap.mode_name == "GUIDED_NOGPS" and link.status().mode == "guided_nogps"
    link.arm()
    assert v.ap.armed
    f = hover_n(v) * 1.2
    stream(link, 4.0, f, until=lambda: v.altitude > 0.6)   # thrust as thrust: above hover climbs
    assert v.altitude > 0.6, v.altitude
    assert v.ap.demand.thrust_norm == pytest.approx(link.cfg.thrust_curve.to_norm(f), abs=1e-6)
    assert link.status().altitude_m > 0.3
    link.set_mode("land")
    assert v.ap.mode_name == "LAND" and link.status().mode == "land"
    assert wait_for(lambda: not v.ap.armed, 15.0)       # ArduPilot disarms when LAND lands
    assert v.altitude == 0.0 and v.touchdowns >= 1 and v.impact_speed < 1.0


def test_that_100_hz_offers_go_out_at_45_hz_latest_wins_and_the_bytes_are_counted(fly):
    v, link, relay = fly("px4", 4, relay=True)
    link.connect(5.0)
    sent_rates: list[float] = []

    def step(i):
        return (0.0, 0.0, i * 1e-3)                      # each offer is tagged by its yaw rate

    n0 = v.ep.counters.get("sp_rx", 0)
    t0 = time.monotonic()
    offers, sent = 0, 0
    results = []
    while time.monotonic() - t0 < 2.0:                  # the control loop at 100 Hz
        target = t0 + offers * 0.01
        time.sleep(max(0.0, target - time.monotonic()))
        r = step(offers)
        ok = link.submit(time.monotonic(), r, 0.0)
        results.append(ok)
        if ok:
            sent_rates.append(r[2])
        offers += 1
    duration = time.monotonic() - t0
    rate_out = link.stats().bytes_per_s_out               # the last 1 s, while streaming
    time.sleep(0.1)
    st = link.stats()
    assert offers == pytest.approx(200, abs=3)
    assert sent == 0 and st.sent == len(sent_rates)
    # the budget is never exceeded; on a loaded machine the paced offers run late, so the rate
    # may fall a little below 45 Hz (the exact figure is in BENCHMARKS.md, not a timed test)
    assert 0.93 * 45.0 * duration <= st.sent <= 45.0 * duration + 1.5, (st.sent, duration)
    assert st.suppressed == offers - st.sent
    assert all(not (a and b) for a, b in zip(results, results[1:]))   # never two steps in a row
    got = [round(yaw, 6) for _, yaw, _ in relay.setpoints]
    assert got == [round(x, 6) for x in sent_rates]      # exactly the sent ones, in order
    assert v.ep.counters["sp_rx"] - n0 == st.sent        # all arrived (loopback)
    assert v.ap.sp_att.rates[2] == pytest.approx(sent_rates[-1], abs=1e-6)   # latest wins
    frames = relay.frames(mav2.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET)
    assert {f[1] for f in frames} == {51} and st.setpoint_frame_bytes == 51
    arrivals = [f[0] for f in frames]
    assert min(b - a for a, b in zip(arrivals, arrivals[1:])) > 0.005   # > half a period
    assert sum(f[1] for f in relay.to_vehicle) == st.bytes_out          # every byte counted
    assert rate_out == pytest.approx(45 * 51 + 21, rel=0.06)   # ~2.3 kB/s
    assert st.over_budget_s == 0.0
    # in-process vehicle: its 1 kHz thread can hold the GIL for up to the 5 ms switch interval
    # when sendto() releases it, so only generous bounds here (figures: vehicle in a process)
    assert st.send_cost_p50_s < 0.001 and st.send_cost_p99_s < 0.012
    print(f"\npymavlink submit cost p50 {st.send_cost_p50_s * 1e6:.0f} us, "
          f"p99 {st.send_cost_p99_s * 1e6:.0f} us; {st.sent / duration:.2f} Hz, "
          f"{rate_out:.0f} B/s out")


def test_that_non_finite_setpoints_raise_and_send_nothing(fly):
    v, link, _ = fly("px4", 5)
    link.connect(5.0)
    with pytest.raises(LinkError, match="not connected"):
        PymavlinkLink(link.cfg).submit(0.0, (0.0, 0.0, 0.0), 1.0)
    n0 = v.ep.counters.get("sp_rx", 0)
    t = time.monotonic()
    for omega, f in (((math.nan, 0.0, 0.0), 1.0), ((0.0, 0.0, 0.0), math.inf),
                     ((0.0, -math.inf, 0.0), 1.0), ((0.0, 0.0, 0.0), math.nan)):
        with pytest.raises(LinkError, match="non-finite"):
            link.submit(t, omega, f)
    assert link.will_send(t)                              # no token was spent
    time.sleep(0.2)
    st = link.stats()
    assert (st.rejected, st.sent) == (4, 0) and v.ep.counters.get("sp_rx", 0) == n0
    assert link.submit(t, (0.0, 0.0, 0.0), 1.0)           # a finite one goes out
    assert wait_for(lambda: v.ep.counters.get("sp_rx", 0) == n0 + 1, 1.0)


def test_that_signed_commands_are_accepted_and_signing_costs_budget(fly, caplog):
    v, link, _ = fly("px4", 6, signing_key=KEY, link_kw={"signing_key": KEY})
    link.connect(5.0)
    caplog.set_level(logging.WARNING, logger="companion.link")
    stream(link, 2.2, 0.0)
    link.start_offboard()
    link.arm()
    assert v.ap.armed and v.ap.mode_name == "OFFBOARD"
    st = link.stats()
    assert st.setpoint_frame_bytes == 64                  # 51 + 13 signature bytes
    assert st.bytes_per_s_out > st.budget_bytes_s         # 45 Hz x 64 B = 2.9 kB/s > 2.5 kB/s
    assert st.over_budget_s > 0.5
    assert any("exceeds the budget" in r.getMessage() for r in caplog.records)
    assert not [k for k in v.ep.counters if k.startswith("rx_bad")], v.ep.counters


@pytest.mark.parametrize("slot, key", [(7, None), (8, bytes(32))])
def test_that_a_signing_vehicle_ignores_an_unsigned_or_wrongly_signed_link(fly, slot, key):
    kw = {"command_timeout_s": 0.3, "command_retries": 1}
    if key is not None:
        kw["signing_key"] = key
    v, link, _ = fly("px4", slot, signing_key=KEY, link_kw=kw)
    if key is not None:                                   # our key rejects its heartbeats
        with pytest.raises(LinkError, match=r"[1-9]\d* bad signatures"):
            link.connect(2.0)
        assert not v.ap.armed
        return
    link.connect(5.0)                                     # its heartbeats are readable
    with pytest.raises(LinkError, match="no COMMAND_ACK") as e:
        link.arm()
    assert e.value.result == ""
    assert not v.ap.armed
    assert v.ep.counters.get("rx_bad_unsigned", 0) >= 2   # both tries dropped by the vehicle
    assert link.stats().retries == 1


def test_that_a_refusal_reason_spread_over_late_statustexts_is_collected_whole(fly):
    """PX4 names each failed check, then "Arming denied: ..."; here the second STATUSTEXT
    reaches the link 30 ms after the first (and the ack): the reason is still the last one."""
    v, link, r = fly("px4", 14, relay=True, battery_soc=0.03)
    link.connect(5.0)
    r.hold[mav2.MAVLINK_MSG_ID_STATUSTEXT] = [1, 0.03]   # pass "Preflight Fail: ...", hold the next
    with pytest.raises(LinkError) as e:
        link.arm()
    assert e.value.statustext == "Arming denied: Resolve system health failures firs"  # 50 chars
    assert "Preflight Fail: low battery | Arming denied" in str(e.value)
    assert r.hold[mav2.MAVLINK_MSG_ID_STATUSTEXT][0] == -1  # the delay did happen
    assert not v.ap.armed


@pytest.mark.parametrize("slot, personality, result, text", [
    (12, "px4", "MAV_RESULT_TEMPORARILY_REJECTED", "Arming denied: Resolve system health failures first"),
    (13, "ardupilot", "MAV_RESULT_FAILED", "PreArm: Battery 1 below minimum arming voltage")])
def test_that_a_refused_arm_raises_with_the_result_and_the_vehicles_reason(fly, slot, personality,
                                                                         result, text):
    v, link, _ = fly(personality, slot, battery_soc=0.03)
    link.connect(5.0)
    with pytest.raises(LinkError) as e:
        link.arm()
    assert e.value.result == result and e.value.statustext == text[:50]   # STATUSTEXT: 50 chars
    assert text[:50] in str(e.value) and (personality != "px4" or "low battery" in str(e.value))
    assert not v.ap.armed and not link.status().armed
    assert link.stats().retries == 0                     # a refusal is an answer: no resend


def test_that_a_lost_command_is_resent_with_the_confirmation_counted(fly):
    v, link, relay = fly("px4", 14, relay=True, link_kw={"command_timeout_s": 0.3})
    link.connect(5.0)
    relay.drop[mav2.MAVLINK_MSG_ID_COMMAND_LONG] = 2    # the first two tries are lost
    t0 = time.monotonic()
    link.set_mode("posctl")
    assert 0.55 < time.monotonic() - t0 < 2.0
    assert v.ap.mode_name == "POSCTL" and relay.dropped == 2
    st = link.stats()
    assert st.retries == 2 and st.acks >= 1
    assert v.ep.counters.get("cmd_176_result_0") == 1    # executed once, acked once


def test_that_connect_times_out_with_the_url_named():
    from companion.link import LinkConfig
    from tests.sitl.test_link_support import LINK_BASE
    link = PymavlinkLink(LinkConfig(url=f"udpin:127.0.0.1:{LINK_BASE + 15}"))
    t0 = time.monotonic()
    with pytest.raises(LinkError, match=f"no autopilot heartbeat on udpin:127.0.0.1:{LINK_BASE + 15}"):
        link.connect(0.5)
    assert 0.45 < time.monotonic() - t0 < 1.5
    link.close()
    with pytest.raises(LinkError, match="closed"):
        link.connect(0.5)
