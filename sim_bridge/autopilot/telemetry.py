"""Telemetry streams of the emulated autopilot: which MAVLink messages it sends, at what
rates, and their contents from the plant's true state (an ideal EKF).

Default rates [Hz] (override by name in `VehicleEndpoint(rates=...)`, 0 disables; change at
run time with MAV_CMD_SET_MESSAGE_INTERVAL, and, ArduPilot only, REQUEST_DATA_STREAM):

    HEARTBEAT 1, ATTITUDE 50, ATTITUDE_QUATERNION 50, LOCAL_POSITION_NED 30,
    GLOBAL_POSITION_INT 10, SYS_STATUS 2, BATTERY_STATUS 2, EXTENDED_SYS_STATE 2,
    HOME_POSITION 0.5 (and on every home change)

Contents: position and attitude from `plant.pose()` at send time, velocities and body
rates from the autopilot's last control-tick snapshot (<= 10 ms old); global position is
the local NED position placed on a flat earth at the EKF origin (`origin_lla` of the
autopilot: lat/lon [deg], AMSL [m]), so MAVSDK's telemetry.position works; relative_alt is
above home. time_boot_ms is the loop time t. High-rate messages reuse one message object
each (fields updated, no per-message allocation).
"""

from __future__ import annotations

import math

R_EARTH = 6378137.0               # [m] WGS-84 equatorial radius (flat-earth projection)
DEFAULT_RATES = {"HEARTBEAT": 1.0, "ATTITUDE": 50.0, "ATTITUDE_QUATERNION": 50.0,
                 "LOCAL_POSITION_NED": 30.0, "GLOBAL_POSITION_INT": 10.0, "SYS_STATUS": 2.0,
                 "BATTERY_STATUS": 2.0, "EXTENDED_SYS_STATE": 2.0, "HOME_POSITION": 0.5}
MAX_STREAM_HZ = 250.0  # [Hz] per stream, as ArduPilot caps a requested interval at its loop rate (400
#                        Hz on Copter) and PX4 at its link's budget: SET_MESSAGE_INTERVAL of 1 ms for
#                        each of the 9 streams was 9,000 datagrams/s of telemetry (issue #13)
# ArduPilot REQUEST_DATA_STREAM groups (MAV_DATA_STREAM) -> our streams
DATA_STREAM_GROUPS = {2: ("SYS_STATUS", "EXTENDED_SYS_STATE"),
                      6: ("GLOBAL_POSITION_INT", "LOCAL_POSITION_NED"),
                      10: ("ATTITUDE",), 12: ("BATTERY_STATUS",)}


def euler_of(q: tuple) -> tuple[float, float, float]:
    """(roll, pitch, yaw) [rad], ZYX, of a (w, x, y, z) quaternion NED<-FRD."""
    w, x, y, z = q
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    s = 2.0 * (w * y - z * x)
    pitch = math.asin(1.0 if s > 1.0 else (-1.0 if s < -1.0 else s))
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


class Telemetry:
    """Stream scheduler and message builders for one vehicle (see module docstring)."""

    def __init__(self, dialect, autopilot, rates: dict | None) -> None:
        rates = dict(DEFAULT_RATES, **(rates or {}))
        unknown = set(rates) - set(DEFAULT_RATES)
        if unknown:
            raise ValueError(f"VehicleEndpoint.rates: unknown streams {sorted(unknown)} "
                             f"(known: {sorted(DEFAULT_RATES)})")
        for name, hz in rates.items():
            if not (isinstance(hz, (int, float)) and math.isfinite(hz) and 0.0 <= hz <= MAX_STREAM_HZ):
                raise ValueError(f"VehicleEndpoint.rates[{name!r}]: expected a rate in [0, {MAX_STREAM_HZ:g}] Hz, "
                                 f"got {hz!r}")
        self.d = dialect
        self.ap = autopilot
        self.default_hz = dict(rates)
        self.ids = {name: getattr(dialect, "MAVLINK_MSG_ID_" + name) for name in rates}
        self.names = {i: n for n, i in self.ids.items()}
        self.builders = {n: getattr(self, "_" + n.lower()) for n in rates}
        self.interval = {n: (1.0 / hz if hz > 0.0 else 0.0) for n, hz in rates.items()}
        self.next_due = {n: 0.0 for n in rates}
        self.next_any = 0.0
        d = dialect
        self._att = d.MAVLink_attitude_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._attq = d.MAVLink_attitude_quaternion_message(0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0,
                                                           [0.0, 0.0, 0.0, 0.0])
        self._lpos = d.MAVLink_local_position_ned_message(0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
        self._gpos = d.MAVLink_global_position_int_message(0, 0, 0, 0, 0, 0, 0, 0, 0)
        self._hb = d.MAVLink_heartbeat_message(d.MAV_TYPE_QUADROTOR, autopilot.pers.mav_autopilot,
                                               0, 0, 0, 3)

    # ------------------------------------------------------------------ scheduling

    def due(self, t: float, plant, send) -> None:
        """Send every stream that is due at t (send(msg) puts it on the wire)."""
        nxt = math.inf
        for name, due in self.next_due.items():
            iv = self.interval[name]
            if iv <= 0.0:
                continue
            if t >= due:
                msg = self.builders[name](t, plant)
                if msg is not None:
                    send(msg)
                due = due + iv if due + iv > t else t + iv
                self.next_due[name] = due
            if due < nxt:
                nxt = due
        self.next_any = nxt

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: > 0 interval [us], 0 default rate, -1 off."""
        name = self.names.get(msg_id)
        if name is None or not math.isfinite(interval_us):
            return False
        if interval_us == 0.0:
            hz = self.default_hz[name]
            self.interval[name] = 1.0 / hz if hz > 0.0 else 0.0
        elif interval_us < 0.0:
            self.interval[name] = 0.0
        else:
            self.interval[name] = max(interval_us * 1e-6, 1.0 / MAX_STREAM_HZ)
        self.next_due[name] = 0.0
        self.next_any = 0.0
        return True

    def set_group_rate(self, stream_id: int, hz: float) -> bool:
        """ArduPilot REQUEST_DATA_STREAM: rate [Hz] for a MAV_DATA_STREAM group (0 = all)."""
        groups = list(DATA_STREAM_GROUPS.values()) if stream_id == 0 else \
            [DATA_STREAM_GROUPS.get(stream_id, ())]
        names = [n for g in groups for n in g]
        for n in names:
            self.interval[n] = 1.0 / hz if hz > 0.0 else 0.0
            self.next_due[n] = 0.0
        self.next_any = 0.0
        return bool(names)

    def build(self, msg_id: int, t: float, plant):
        """One message by id (MAV_CMD_REQUEST_MESSAGE), or None if not supported."""
        name = self.names.get(msg_id)
        if name is not None:
            return self.builders[name](t, plant)
        if msg_id == self.d.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self.autopilot_version()
        return None

    # ------------------------------------------------------------------ builders

    def _heartbeat(self, t: float, plant):
        ap, hb = self.ap, self._hb
        hb.base_mode = ap.base_mode
        hb.custom_mode = ap.custom_mode
        hb.system_status = ap.system_status
        return hb

    def _attitude(self, t: float, plant):
        if self.ap.snapshot is None:
            return None
        m = self._att
        m.time_boot_ms = int(t * 1000.0) & 0xFFFFFFFF
        m.roll, m.pitch, m.yaw = euler_of(plant.pose()[1])
        m.rollspeed, m.pitchspeed, m.yawspeed = self.ap.w
        return m

    def _attitude_quaternion(self, t: float, plant):
        if self.ap.snapshot is None:
            return None
        m = self._attq
        m.time_boot_ms = int(t * 1000.0) & 0xFFFFFFFF
        m.q1, m.q2, m.q3, m.q4 = plant.pose()[1]
        m.rollspeed, m.pitchspeed, m.yawspeed = self.ap.w
        return m

    def _local_position_ned(self, t: float, plant):
        if self.ap.snapshot is None:
            return None
        m = self._lpos
        m.time_boot_ms = int(t * 1000.0) & 0xFFFFFFFF
        m.x, m.y, m.z = plant.pose()[0]
        m.vx, m.vy, m.vz = self.ap.v
        return m

    def lla_of(self, p: tuple) -> tuple[int, int, int]:
        """(lat degE7, lon degE7, alt AMSL mm) of a local NED point (flat earth)."""
        lat0, lon0, alt0 = self.ap.origin_lla
        lat = lat0 + math.degrees(p[0] / R_EARTH)
        lon = lon0 + math.degrees(p[1] / (R_EARTH * math.cos(math.radians(lat0))))
        return int(round(lat * 1e7)), int(round(lon * 1e7)), int(round((alt0 - p[2]) * 1000.0))

    def _global_position_int(self, t: float, plant):
        ap = self.ap
        if ap.snapshot is None or ap.home is None:
            return None
        m = self._gpos
        p = plant.pose()[0]
        m.time_boot_ms = int(t * 1000.0) & 0xFFFFFFFF
        m.lat, m.lon, m.alt = self.lla_of(p)
        m.relative_alt = int(round((ap.home[2] - p[2]) * 1000.0))
        vx, vy, vz = ap.v
        m.vx, m.vy, m.vz = (max(-32767, min(32767, int(round(c * 100.0)))) for c in (vx, vy, vz))
        m.hdg = int(round(math.degrees(euler_of(ap.q)[2]) * 100.0)) % 36000
        return m

    def _sys_status(self, t: float, plant):
        d, b = self.d, self.ap.battery
        sensors = (d.MAV_SYS_STATUS_SENSOR_3D_GYRO | d.MAV_SYS_STATUS_SENSOR_3D_ACCEL
                   | d.MAV_SYS_STATUS_SENSOR_VISION_POSITION | d.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
                   | d.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | d.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
                   | d.MAV_SYS_STATUS_SENSOR_BATTERY)
        return d.MAVLink_sys_status_message(
            sensors, sensors, sensors, 150, min(65535, int(b.voltage_v * 1000.0)),
            min(32767, int(b.current_a * 100.0)), b.remaining_pct, 0, 0, 0, 0, 0, 0, 0, 0, 0)

    def _charge_state(self) -> int:
        d, soc = self.d, self.ap.battery.soc
        if soc > 0.15:
            return d.MAV_BATTERY_CHARGE_STATE_OK
        if soc > 0.07:
            return d.MAV_BATTERY_CHARGE_STATE_LOW
        return d.MAV_BATTERY_CHARGE_STATE_CRITICAL if soc > 0.05 else \
            d.MAV_BATTERY_CHARGE_STATE_EMERGENCY

    def _battery_status(self, t: float, plant):
        d, b = self.d, self.ap.battery
        cell_mv = min(65534, int(b.voltage_v / b.n_cells * 1000.0))
        cells = [cell_mv] * min(b.n_cells, 10) + [65535] * (10 - min(b.n_cells, 10))
        return d.MAVLink_battery_status_message(
            0, d.MAV_BATTERY_FUNCTION_ALL, d.MAV_BATTERY_TYPE_LIPO, 32767, cells,
            min(32767, int(b.current_a * 100.0)), int(b.consumed_mah), -1, b.remaining_pct,
            0, self._charge_state(), [0, 0, 0, 0], 0, 0)

    def _extended_sys_state(self, t: float, plant):
        return self.d.MAVLink_extended_sys_state_message(0, self.ap.landed_state)

    def _home_position(self, t: float, plant):
        home = self.ap.home
        if home is None:
            return None
        lat, lon, alt = self.lla_of(home)
        return self.d.MAVLink_home_position_message(lat, lon, alt, home[0], home[1], home[2],
                                                    [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                                    int(t * 1e6))

    def autopilot_version(self):
        ap, d = self.ap, self.d
        custom = list(b"5eb0d1c2")          # 8 bytes: a git-hash-like build id
        return d.MAVLink_autopilot_version_message(
            ap.pers.capabilities, ap.pers.flight_sw_version, 0, 0, 0, custom, [0] * 8,
            [0] * 8, 0, 0, 0x5E1F000000000000 | ap.sysid, [0] * 18)
