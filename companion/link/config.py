"""`LinkConfig`: how the companion reaches its autopilot (validated; errors name the field).

URLs. pymavlink backend: ``udpin:HOST:PORT`` (listen: PX4 SITL / a GCS-style endpoint that
sends to us), ``udpout:HOST:PORT`` (we talk first), ``tcp:HOST:PORT``, or a serial device
path (``/dev/ttyUSB0``, ``/dev/serial/by-id/...``, ``COM3``) at `baud`. MAVSDK backend: its
own forms (``udpin://0.0.0.0:14540``, ``udpout://``, ``tcpout://``, ``serial:///dev/x:57600``);
the pymavlink forms above are translated (`mavsdk_url`). Hosts other than loopback need
``allow_remote=True`` (an arena companion talking to a radio bridge on the LAN).

Ids. `source_system` 0 (default) sends as the vehicle's own sysid once it is known, the
MAVLink convention for an onboard computer; before that (discovery over ``udpout``/``tcp``,
where the vehicle learns our address only when we talk) heartbeats go out as 255.
`source_component` 191 is MAV_COMP_ID_ONBOARD_COMPUTER. `target_system` 0 takes whichever
autopilot heartbeats first.

Budget. `rate_hz` is the average setpoint rate (the paper's radio: 45 Hz). One
SET_ATTITUDE_TARGET is 51 bytes in MAVLink 2 (64 signed), so 45 Hz is 2.3 kB/s (2.9 kB/s
signed) plus 21 B/s of heartbeat; `budget_bytes_s` is what the radio may carry. Exceeding it
is reported (`LinkStats.over_budget_s`, a warning at most every 5 s), never hidden.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable

from companion.link.thrust import ThrustCurve
from slungload_core.endpoints import is_loopback_host, mavlink_url_host, parse_mavlink_url

BACKENDS = ("pymavlink", "mavsdk")


def _num(name: str, x, lo: float, hi: float, *, integer: bool = False, lo_open: bool = False):
    ok_type = isinstance(x, int) if integer else isinstance(x, (int, float))
    if isinstance(x, bool) or not ok_type or not math.isfinite(x) or x > hi or x < lo \
            or (lo_open and x == lo):
        kind = "an int" if integer else "a number"
        lb = "(" if lo_open else "["
        raise ValueError(f"LinkConfig.{name}: expected {kind} in {lb}{lo}, {hi}], got {x!r}")


def _host_ok(host: str, allow_remote: bool) -> bool:
    return allow_remote or is_loopback_host(host)


def parse_url(url: str) -> tuple[str, str, int]:
    """(kind, host_or_device, port) of a pymavlink-style URL; kind is "udpin", "udpout",
    "tcp" or "serial" (port 0). ValueError names `url`. The parser is the config loader's
    (slungload_core.endpoints.parse_mavlink_url), so a loaded config's URL always parses."""
    try:
        kind, host, port, mavsdk_form = parse_mavlink_url(url)
    except ValueError as exc:
        raise ValueError(f"LinkConfig.url: {exc}") from None
    if mavsdk_form:
        raise ValueError(f"LinkConfig.url: expected udpin:HOST:PORT, udpout:HOST:PORT, "
                         f"tcp:HOST:PORT or a serial device path (a MAVSDK URL needs the mavsdk "
                         f"backend), got {url!r}")
    return kind, host, port


def _url_host(url: str) -> str | None:
    """Host of a pymavlink- or MAVSDK-style URL (None for serial)."""
    try:
        return mavlink_url_host(url)
    except ValueError as exc:
        raise ValueError(f"LinkConfig.url: {exc}") from None


def mavsdk_url(url: str, baud: int) -> str:
    """The MAVSDK connection URL for `url` (MAVSDK forms pass through)."""
    if "://" in url:
        return url
    kind, host, port = parse_url(url)
    if kind == "serial":
        return f"serial://{host}:{baud}"
    scheme = {"udpin": "udpin", "udpout": "udpout", "tcp": "tcpout"}[kind]
    return f"{scheme}://{host or '0.0.0.0'}:{port}"


@dataclass(frozen=True, slots=True)
class LinkConfig:
    """Link settings (module docstring). Times [s]: stamps, the bucket, the byte window and
    heartbeat_timeout_s are on `clock`; the waits (command_timeout_s, mode_timeout_s, the
    connect timeout) are wall-clock.

    backend: "pymavlink" or "mavsdk"; url, baud: transport; source_system (0 = vehicle's),
    source_component, target_system (0 = first autopilot): MAVLink ids; rate_hz: average
    setpoint rate [Hz] (0, 500]; budget_bytes_s: link budget [B/s] > 0; signing_key: 32-byte
    MAVLink 2 signing key (pymavlink only) or None; thrust_curve: newtons -> normalized;
    command_timeout_s: wait for one COMMAND_ACK; command_retries: resends after a timeout;
    heartbeat_timeout_s: link_alive threshold; mode_timeout_s: wait for the heartbeat to
    show a new mode; allow_remote: permit non-loopback hosts; clock: companion clock.
    """

    backend: str = "pymavlink"
    url: str = "udpin:127.0.0.1:14540"
    baud: int = 57600
    source_system: int = 0
    source_component: int = 191
    target_system: int = 0
    rate_hz: float = 45.0
    budget_bytes_s: float = 2500.0
    signing_key: bytes | None = None
    thrust_curve: ThrustCurve = field(default_factory=ThrustCurve)
    command_timeout_s: float = 1.0
    command_retries: int = 3
    heartbeat_timeout_s: float = 1.5
    mode_timeout_s: float = 2.5
    allow_remote: bool = False
    clock: Callable[[], float] = time.monotonic

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise ValueError(f"LinkConfig.backend: expected one of {BACKENDS}, "
                             f"got {self.backend!r}")
        if not isinstance(self.allow_remote, bool):
            raise ValueError(f"LinkConfig.allow_remote: expected a bool, got {self.allow_remote!r}")
        host = _url_host(self.url)
        if host is not None and not _host_ok(host, self.allow_remote):
            raise ValueError(f"LinkConfig.url: host {host!r} is not loopback (set "
                             f"allow_remote=True for a remote vehicle or to listen on all "
                             f"interfaces), got {self.url!r}")
        _num("baud", self.baud, 1, 10_000_000, integer=True)
        _num("source_system", self.source_system, 0, 255, integer=True)
        _num("source_component", self.source_component, 1, 255, integer=True)
        _num("target_system", self.target_system, 0, 255, integer=True)
        _num("rate_hz", self.rate_hz, 0.0, 500.0, lo_open=True)
        _num("budget_bytes_s", self.budget_bytes_s, 0.0, 1e9, lo_open=True)
        _num("command_timeout_s", self.command_timeout_s, 0.0, 60.0, lo_open=True)
        _num("command_retries", self.command_retries, 0, 20, integer=True)
        _num("heartbeat_timeout_s", self.heartbeat_timeout_s, 0.0, 60.0, lo_open=True)
        _num("mode_timeout_s", self.mode_timeout_s, 0.0, 60.0, lo_open=True)
        k = self.signing_key
        if k is not None and not (isinstance(k, (bytes, bytearray)) and len(k) == 32):
            got = f"{type(k).__name__} of length {len(k)}" if hasattr(k, "__len__") else repr(k)
            raise ValueError(f"LinkConfig.signing_key: expected 32 bytes or None, got {got}")
        if k is not None and self.backend == "mavsdk":
            raise ValueError("LinkConfig.signing_key: MAVLink 2 signing is supported by the "
                             "pymavlink backend only (set backend='pymavlink' or drop the key)")
        if not isinstance(self.thrust_curve, ThrustCurve):
            raise ValueError(f"LinkConfig.thrust_curve: expected a ThrustCurve, got "
                             f"{type(self.thrust_curve).__name__}")
        if not callable(self.clock):
            raise ValueError(f"LinkConfig.clock: expected a callable returning seconds, got "
                             f"{self.clock!r}")
