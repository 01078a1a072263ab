"""LinkConfig validation (errors name the field), URL parsing and MAVSDK URL translation,
mode tables against the emulated autopilots', PARAM_VALUE decoding, byte accounting."""

from __future__ import annotations

import logging
import struct

import pytest

from companion.link import LinkConfig, ThrustCurve, modes, open_link
from companion.link.accounting import Accounting
from companion.link.config import mavsdk_url, parse_url
from companion.link.vehicle_state import param_value


def test_that_the_defaults_are_valid_and_as_documented():
    c = LinkConfig()
    assert (c.backend, c.url, c.source_component, c.rate_hz, c.budget_bytes_s) == \
        ("pymavlink", "udpin:127.0.0.1:14540", 191, 45.0, 2500.0)
    assert isinstance(c.thrust_curve, ThrustCurve)


@pytest.mark.parametrize("kw, field", [
    ({"backend": "grpc"}, "backend"), ({"url": "http://x"}, "url"), ({"url": "udpin:1.2.3"}, "url"),
    ({"baud": 0}, "baud"), ({"baud": 57600.0}, "baud"), ({"source_system": 256}, "source_system"),
    ({"source_component": 0}, "source_component"), ({"target_system": -1}, "target_system"),
    ({"rate_hz": 0.0}, "rate_hz"), ({"rate_hz": float("nan")}, "rate_hz"),
    ({"budget_bytes_s": -1.0}, "budget_bytes_s"), ({"signing_key": b"short"}, "signing_key"),
    ({"signing_key": bytes(32), "backend": "mavsdk"}, "signing_key"),
    ({"thrust_curve": 6.0}, "thrust_curve"), ({"command_timeout_s": 0}, "command_timeout_s"),
    ({"command_retries": -1}, "command_retries"), ({"clock": 3.0}, "clock"),
    ({"url": "udpin:0.0.0.0:14540"}, "url"), ({"url": "udpout:10.0.0.5:14550"}, "url"),
    ({"backend": "mavsdk", "url": "udpin://0.0.0.0:14540"}, "url"),
    ({"backend": "mavsdk", "url": "udpin://127.0.0.1"}, "url"),
])
def test_that_bad_values_are_errors_naming_the_field(kw, field):
    with pytest.raises(ValueError, match=f"LinkConfig.{field}"):
        LinkConfig(**kw)


def test_that_remote_hosts_and_serial_devices_are_accepted_when_allowed():
    assert LinkConfig(url="udpin:0.0.0.0:14540", allow_remote=True).url == "udpin:0.0.0.0:14540"
    assert LinkConfig(url="/dev/ttyUSB0", baud=921600).baud == 921600
    assert LinkConfig(backend="mavsdk", url="udpin://0.0.0.0:14540", allow_remote=True)


def test_that_urls_parse_and_translate_to_mavsdk():
    assert parse_url("udpout:127.0.0.1:14580") == ("udpout", "127.0.0.1", 14580)
    assert parse_url("tcp:localhost:5760") == ("tcp", "localhost", 5760)
    assert parse_url("/dev/serial/by-id/usb-x") == ("serial", "/dev/serial/by-id/usb-x", 0)
    assert mavsdk_url("udpin:127.0.0.1:14540", 57600) == "udpin://127.0.0.1:14540"
    assert mavsdk_url("udpout:127.0.0.1:14580", 57600) == "udpout://127.0.0.1:14580"
    assert mavsdk_url("tcp:127.0.0.1:5760", 57600) == "tcpout://127.0.0.1:5760"
    assert mavsdk_url("/dev/ttyACM0", 921600) == "serial:///dev/ttyACM0:921600"
    assert mavsdk_url("udpin://127.0.0.1:1", 1) == "udpin://127.0.0.1:1"


def test_that_open_link_picks_the_backend():
    assert type(open_link(LinkConfig())).__name__ == "PymavlinkLink"
    assert type(open_link(LinkConfig(backend="mavsdk", url="udpin://127.0.0.1:14540"))).__name__ \
        == "MavsdkLink"


def test_that_mode_commands_match_the_emulated_px4_table():
    from sim_bridge.autopilot.px4 import MODES
    for name, emulated in (("offboard", "OFFBOARD"), ("hold", "AUTO.LOITER"), ("land", "AUTO.LAND"),
                           ("posctl", "POSCTL"), ("altctl", "ALTCTL"), ("takeoff", "AUTO.TAKEOFF"),
                           ("external", "OFFBOARD")):
        params, cm = modes.mode_command("px4", name)
        assert cm == MODES[emulated].custom_mode, name
        assert cm == (int(params[1]) << 16) | (int(params[2]) << 24) and params[0] == 1.0
        assert modes.mode_name("px4", cm) == ("offboard" if name == "external" else name)


def test_that_mode_commands_match_the_emulated_ardupilot_table():
    from sim_bridge.autopilot.ardupilot import MODES
    for spec in MODES.values():
        name = spec.name.lower()
        params, cm = modes.mode_command("ardupilot", name)
        assert cm == spec.custom_mode == int(params[1])
        assert modes.mode_name("ardupilot", cm) == ("hold" if name == "loiter" else name)
    assert modes.mode_command("ardupilot", "external")[1] == 20
    assert modes.mode_command("ardupilot", "hold")[1] == 5


def test_that_unknown_modes_list_the_known_ones():
    with pytest.raises(ValueError, match="not a px4 mode; known: .*offboard"):
        modes.mode_command("px4", "guided_nogps")
    assert modes.mode_name("ardupilot", 99) == "unknown_99"


def test_that_px4_integer_params_are_bytewise_and_ardupilot_ones_cast():
    as_float = struct.unpack("<f", struct.pack("<i", 7))[0]      # PX4's encoding of INT32 7
    assert param_value(as_float, 6, "px4") == 7.0
    assert param_value(1.5, 9, "px4") == 1.5                       # REAL32 as is
    assert param_value(8.0, 6, "ardupilot") == 8.0


def test_that_accounting_windows_one_second_and_reports_time_over_budget(caplog):
    acc = Accounting(1000.0)
    caplog.set_level(logging.WARNING, logger="companion.link")
    for i in range(100):                                  # 50 B every 10 ms = 5 kB/s
        acc.out(i * 0.01, 50)
    s = acc.snapshot(0.99)
    assert s.bytes_out == 5000 and s.bytes_per_s_out == 5000.0
    assert s.over_budget_s == pytest.approx(0.80, abs=0.02)      # over once 1000 B are in
    assert any("exceeds the budget" in r.getMessage() for r in caplog.records)
    assert acc.snapshot(5.0).bytes_per_s_out == 0.0
    for k in range(1, 11):
        acc.setpoint(k, 51, k * 1e-5)
    s = acc.snapshot(11.0)
    assert s.sent == 10 and s.send_cost_p50_s == pytest.approx(5e-5) and s.send_cost_p99_s == 1e-4
