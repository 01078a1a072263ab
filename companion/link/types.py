"""What the link returns: `VehicleInfo`, `VehicleStatus`, `LinkStats`, `LinkError`, and the
`Link` protocol both backends (pymavlink, MAVSDK) implement.

Frames and units: times [s] on the companion clock (`LinkConfig.clock`), altitudes [m]
above home (up positive), positions NED [m] as the autopilot estimates them, battery [V] and
remaining fraction [0, 1].
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol


class LinkError(RuntimeError):
    """A link operation failed. `result` is the MAV_RESULT / backend result name if the
    vehicle answered ("" otherwise), `statustext` the vehicle's latest STATUSTEXT since the
    request ("" if none)."""

    def __init__(self, message: str, *, result: str = "", statustext: str = "") -> None:
        super().__init__(message)
        self.result = result
        self.statustext = statustext


@dataclass(frozen=True, slots=True)
class VehicleInfo:
    """The autopilot found by `connect`.

    autopilot: "px4" or "ardupilot"; sysid, compid: its MAVLink ids; firmware: "1.15.0" style
    version if AUTOPILOT_VERSION arrived, else None; mav_type: MAV_TYPE of its heartbeat;
    source_system, source_component: the ids this link sends as.
    """

    autopilot: str
    sysid: int
    compid: int
    firmware: str | None
    mav_type: int
    source_system: int
    source_component: int


@dataclass(frozen=True, slots=True)
class StatusText:
    """One STATUSTEXT: t [s, companion clock] of arrival, MAV_SEVERITY, text."""

    t: float
    severity: int
    text: str


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """Latest telemetry (a snapshot; fields are None until the message arrived).

    armed; mode: normalized name ("offboard", "hold", "land", "guided_nogps", "stabilize",
    "posctl", ... see `companion.link.modes`), custom_mode / base_mode: raw heartbeat fields;
    landed_state: "on_ground", "in_air", "takeoff", "landing" or "undefined";
    battery_v [V], battery_remaining [0, 1]; heartbeat_age_s [s] since the last vehicle
    heartbeat (inf before the first); link_alive: heartbeat_age_s <= the configured timeout;
    failsafe: True if the heartbeat's system_status is CRITICAL or EMERGENCY (PX4 reports its
    failsafes so; ArduPilot too for most), None before the first heartbeat;
    altitude_m: above home [m], up positive; p_ned [m]: local position estimate;
    statustexts: the last STATUSTEXTs, oldest first.
    """

    armed: bool
    mode: str
    custom_mode: int
    base_mode: int
    landed_state: str
    battery_v: float | None
    battery_remaining: float | None
    heartbeat_age_s: float
    link_alive: bool
    failsafe: bool | None
    altitude_m: float | None
    p_ned: tuple[float, float, float] | None
    statustexts: tuple[StatusText, ...]


@dataclass(frozen=True, slots=True)
class LinkStats:
    """Counters of one link since `connect` (see `companion.link.accounting`).

    sent: setpoints sent; suppressed: submits that found no token (nothing sent, nothing
    kept); rejected: submits refused for non-finite input; bytes_out / bytes_in: all frames
    [B]; bytes_per_s_out: outgoing bytes in the last 1 s [B/s]; budget_bytes_s: the configured
    budget; over_budget_s: time [s] during which the 1 s window exceeded the budget;
    heartbeats_sent / heartbeats_received; commands, acks, retries; last_send_t: t of the
    last setpoint sent (None before); setpoint_frame_bytes: size of the last setpoint frame;
    send_cost_p50_s / send_cost_p99_s: time spent inside submit() when it sent [s] (over the
    last 4096 sends; None before the first); estimated_bytes: True if byte counts are a model
    (MAVSDK sends on its own) rather than counted on the wire; rx_dropped: messages of the
    vehicle's system dropped as unusable (non-finite, out of range, ...: by reason in
    `VehicleState.dropped`); peers_refused: udpin datagrams from strangers beyond the peer
    bound (nothing is sent to them) (both 0 where not observable: MAVSDK).
    """

    sent: int
    suppressed: int
    rejected: int
    bytes_out: int
    bytes_in: int
    bytes_per_s_out: float
    budget_bytes_s: float
    over_budget_s: float
    heartbeats_sent: int
    heartbeats_received: int
    commands: int
    acks: int
    retries: int
    last_send_t: float | None
    setpoint_frame_bytes: int
    send_cost_p50_s: float | None
    send_cost_p99_s: float | None
    estimated_bytes: bool
    rx_dropped: int = 0
    peers_refused: int = 0


class Link(Protocol):
    """The companion's MAVLink link (both backends; `companion.link.open_link`)."""

    def connect(self, timeout_s: float) -> VehicleInfo: ...
    def status(self) -> VehicleStatus: ...
    def preflight(self) -> list[str]: ...
    def arm(self) -> None: ...
    def disarm(self) -> None: ...
    def kill(self) -> None: ...
    def start_offboard(self, *, require_stream: bool = True) -> None: ...
    def set_mode(self, name: str) -> None: ...
    def submit(self, t: float, omega_frd: tuple[float, float, float], thrust_n: float) -> bool: ...
    def will_send(self, t: float) -> bool: ...
    def thrust_norm(self, thrust_n: float) -> float: ...
    def stats(self) -> LinkStats: ...
    def close(self) -> None: ...
