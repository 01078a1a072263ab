"""`EmulatedAutopilot`: the state machine shared by the PX4 and ArduPilot personalities.

It owns arming state, the flight mode (with the user's intended mode, as PX4 separates
them during a failsafe), the latest valid setpoint, the land detector, the battery, and
the internal controllers (`control.py`) that fly the hold / land / takeoff modes on the
plant's true state. What differs between the autopilots (mode numbers and rules, arming
checks, texts, ack codes, failsafes, thrust semantics) is in `px4.py` / `ardupilot.py`.

`step()` at 1 kHz returns the cached `ActuatorDemand`; every `TICK_S` (10 ms) it runs the
control tick (one `plant.state()`, land detector, failsafes, controller).
Setpoints that map straight onto the rate loop (PX4 body rates + thrust) take effect at
once, not at the next tick.
"""

from __future__ import annotations

import logging
import math
from collections import deque

from pymavlink.dialects.v20 import common as mav

from sim_bridge.autopilot import control
from sim_bridge.autopilot.battery import Battery
from sim_bridge.autopilot.control import FlightController
from sim_bridge.autopilot.params import ParamStore
from sim_bridge.autopilot.setpoints import SetpointInput
from sim_bridge.autopilot.types import (
    ALT_HOLD,
    EXTERNAL,
    HOLD,
    LAND,
    MANUAL_ZERO,
    MOTORS_OFF,
    TAKEOFF,
    ZERO_RATES,
    ActuatorDemand,
    AutopilotEvent,
    ModeSpec,
)
from sim_bridge.plant.params import PlantParams

TICK_S = 0.01                 # [s] control tick (100 Hz): plant.state() is read at this rate
_BRAKE_ACCEL = 2.0            # [m/s^2] stopping-distance estimate when a hold mode engages
_MAX_EVENTS = 10_000
log = logging.getLogger("sim_bridge.autopilot")


def make_personality(name: str):
    """The personality object for "px4" or "ardupilot" (ValueError otherwise)."""
    from sim_bridge.autopilot.ardupilot import ArduPilotCopter
    from sim_bridge.autopilot.px4 import PX4
    table = {"px4": PX4, "ardupilot": ArduPilotCopter}
    if name not in table:
        raise ValueError(f"EmulatedAutopilot: personality expected one of {sorted(table)}, "
                         f"got {name!r}")
    return table[name]()


def param_table(name: str) -> dict:
    """{parameter name: ParamDef} of personality "px4" or "ardupilot" (names, types,
    ranges; the defaults that depend on the vehicle are those of sysid 1 / hover 0.5)."""
    return {d.name: d for d in make_personality(name).param_defs(1, 0.5)}


class EmulatedAutopilot(SetpointInput):
    """Emulated PX4 / ArduPilot Copter (see `sim_bridge.autopilot` for the API)."""

    def __init__(self, personality: str, plant_params: PlantParams, *, params: dict | None = None,
                 sysid: int = 1, airborne: bool = False, battery_soc: float = 1.0,
                 home_lat_deg: float = 47.397742, home_lon_deg: float = 8.545594,
                 home_alt_m: float = 0.0) -> None:
        if not isinstance(plant_params, PlantParams):
            raise TypeError(f"EmulatedAutopilot: plant_params expected PlantParams, got "
                            f"{type(plant_params).__name__}")
        if not (isinstance(sysid, int) and 1 <= sysid <= 250):
            raise ValueError(f"EmulatedAutopilot: sysid expected an int in [1, 250], got {sysid!r}")
        self.pers = make_personality(personality)
        self.personality = personality
        self.sysid = sysid
        self.plant_params = plant_params
        self.hover_throttle = plant_params.throttle_for(plant_params.m_T * plant_params.g)
        self.params = ParamStore(self.pers.param_defs(sysid, self.hover_throttle), params)
        self.fc = FlightController(plant_params.m_T, self.hover_throttle,
                                   plant_params.thrust_curve == "quadratic")
        self._params_version = -1
        self.origin_lla = (float(home_lat_deg), float(home_lon_deg), float(home_alt_m))
        self.battery = Battery(int(self.params.get(self.pers.p_cells)),
                               float(self.params.get(self.pers.p_capacity)), battery_soc)
        self.counters: dict[str, int] = {}
        self.events: list[AutopilotEvent] = []
        self._texts: deque[tuple[int, str]] = deque(maxlen=64)
        self.armed = False
        self.mode: ModeSpec = self.pers.modes[self.pers.boot_mode]
        self.user_mode: ModeSpec = self.mode          # PX4's user intention
        self.failsafe = ""                            # active failsafe ("" = none)
        self.failsafe_t0 = 0.0
        self.terminated = False
        self.landed = True
        self.maybe_landed = True
        self.taken_off = False
        self.armed_t = 0.0
        self.landed_since = 0.0
        self._cand_since: float | None = None
        self.ground_contact = False                   # descending commanded, not moving
        self._gc_since: float | None = None
        self._gc_u = 0.0
        self._land_z = 0.0
        self.home: tuple[float, float, float] | None = None
        self.home_version = 0
        self.snapshot = None                          # last PlantState read (TICK_S old at most)
        self.snapshot_t = -1.0
        self.p = self.v = self.w = (0.0, 0.0, 0.0)
        self.q = (1.0, 0.0, 0.0, 0.0)
        self.t = 0.0
        self._demand = MOTORS_OFF
        self._next_tick = -math.inf
        self._last_tick: float | None = None
        self._entry_pending = True
        self.hold_p = (0.0, 0.0, 0.0)
        self.hold_yaw = 0.0
        self.takeoff_z = 0.0
        self.takeoff_request_z: float | None = None  # [m, NED] from a takeoff command
        self.hold_z_next: float | None = None        # [m, NED] hold height for the next mode
        self._init_setpoints()
        if airborne:
            self.armed = True
            self.landed = self.maybe_landed = False
            self.taken_off = True
            self.mode = self.user_mode = self.pers.modes[self.pers.airborne_mode]

    # ------------------------------------------------------------------ public state

    @property
    def mode_name(self) -> str:
        return self.mode.name

    @property
    def custom_mode(self) -> int:
        return self.mode.custom_mode

    @property
    def base_mode(self) -> int:
        armed = mav.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
        return mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | self.mode.base_flags | armed

    @property
    def system_status(self) -> int:
        if not self.armed:
            return mav.MAV_STATE_STANDBY
        return mav.MAV_STATE_CRITICAL if self.failsafe else mav.MAV_STATE_ACTIVE

    @property
    def landed_state(self) -> int:
        if self.landed:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if self.mode.behaviour == LAND:
            return mav.MAV_LANDED_STATE_LANDING
        if self.mode.behaviour == TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        return mav.MAV_LANDED_STATE_IN_AIR

    @property
    def demand(self) -> ActuatorDemand:
        return self._demand

    def set_demand(self, demand: ActuatorDemand) -> None:
        """Replace the demand now (a setpoint that maps straight onto the rate loop)."""
        self._demand = demand

    @property
    def pending_texts(self) -> bool:
        """True if STATUSTEXTs are queued."""
        return bool(self._texts)

    def pop_statustexts(self) -> list[tuple[int, str]]:
        """(MAV_SEVERITY, text) queued since the last call (the endpoint sends them)."""
        out = list(self._texts)
        self._texts.clear()
        return out

    # ------------------------------------------------------------------ bookkeeping

    def count(self, key: str) -> None:
        self.counters[key] = self.counters.get(key, 0) + 1

    def event(self, t: float, kind: str, detail: str) -> None:
        if len(self.events) < _MAX_EVENTS:
            self.events.append(AutopilotEvent(t, kind, detail))
        log.info("vehicle %d t=%.3f %s: %s", self.sysid, t, kind, detail)

    def text(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT (what the autopilot would print)."""
        self._texts.append((severity, text))

    # ------------------------------------------------------------------ 1 kHz

    def step(self, t: float, dt: float, plant) -> ActuatorDemand:
        """The demand for the plant step [t, t + dt]; runs the control tick every TICK_S."""
        if t >= self._next_tick:
            self._tick(t, plant)
            nt = self._next_tick + TICK_S
            self._next_tick = nt if nt > t else t + TICK_S
        return self._demand

    def _tick(self, t: float, plant) -> None:
        st = plant.state(exact_tension=False)
        self.snapshot = st
        self.snapshot_t = t
        self.p = tuple(st.p_Q_ned.tolist())
        self.v = tuple(st.v_Q_ned.tolist())
        self.w = tuple(st.omega_frd.tolist())
        self.q = plant.pose()[1]
        dt = TICK_S if self._last_tick is None else min(0.05, max(1e-4, t - self._last_tick))
        self._last_tick = t
        self.t = t
        if self.home is None:
            self.set_home(t, self.p)
        if self._params_version != self.params.version:
            self._params_version = self.params.version
            self.pers.apply_params(self)
        self.battery.update(dt, sum(st.motor_thrust_n.tolist()), self._demand.motors_on)
        if self._entry_pending:
            self._init_mode_targets()
        self._detect_land(t)
        self.pers.supervise(self, t)
        if self._entry_pending:                    # supervise() may have switched mode
            self._init_mode_targets()
        self._demand = self._control(t, dt)

    # ------------------------------------------------------------------ land detector

    def _detect_land(self, t: float) -> None:
        """PX4-like land detector: low thrust, still vertically/horizontally/rotationally for
        the trigger time -> landed; climbing or leaving the landed height -> flying."""
        if not self.armed:
            if not self.landed:
                self.landed_since = t
            self.landed = self.maybe_landed = True
            self._cand_since = self._gc_since = None
            self.ground_contact = False
            return
        vx, vy, vz = self.v
        if self.landed:
            if vz < -0.3 or self.p[2] < self._land_z - 0.3 or math.hypot(vx, vy) > 1.0:
                self.landed = self.maybe_landed = False
                self.taken_off = True
                self._cand_since = self._gc_since = None
                self.ground_contact = False
                self.event(t, "takeoff", f"airborne at z={self.p[2]:.2f} m")
            return
        u = self._demand.thrust_norm if self._demand.motors_on else 0.0
        if abs(vz) < 0.2 and self.fc.vz_cmd > 0.3:       # PX4 "ground contact"
            if self._gc_since is None:
                self._gc_since = t
            self.ground_contact = t - self._gc_since >= 0.2
        else:
            self._gc_since = None
            self.ground_contact = False
        zv, xyv, rot = self.pers.land_thresholds(self)
        wx, wy, wz = self.w
        candidate = (self.fc.thrust_for(u) < 0.3 * self.fc.weight and abs(vz) < zv
                     and math.hypot(vx, vy) < xyv and math.sqrt(wx * wx + wy * wy + wz * wz) < rot)
        if not candidate:
            self._cand_since = None
            self.maybe_landed = False
            return
        if self._cand_since is None:
            self._cand_since = t
        held = t - self._cand_since
        self.maybe_landed = held >= 0.25
        if held >= 1.0:
            self.landed = True
            self.landed_since = t
            self._land_z = self.p[2]
            self.fc.reset(vertical=True)
            self.event(t, "landed", f"landed at z={self.p[2]:.2f} m")

    # ------------------------------------------------------------------ state changes

    def set_home(self, t: float, p: tuple) -> None:
        self.home = (float(p[0]), float(p[1]), float(p[2]))
        self.home_version += 1
        self.event(t, "home", f"home at {self.home[0]:.2f}, {self.home[1]:.2f}, {self.home[2]:.2f}")

    def do_arm(self, t: float, text: str) -> None:
        self.armed = True
        self.terminated = False
        self.armed_t = t
        self.taken_off = not self.landed
        if self.landed:
            self.landed_since = t
            self._land_z = self.p[2]
            self.set_home(t, self.p)
        self.failsafe = ""
        self._entry_pending = True
        self.text(mav.MAV_SEVERITY_INFO, text)
        self.event(t, "arm", text)

    def do_disarm(self, t: float, text: str, *, severity: int = mav.MAV_SEVERITY_INFO) -> None:
        self.armed = False
        self.failsafe = ""
        self._demand = MOTORS_OFF
        self.text(severity, text)
        self.event(t, "disarm", text)

    def enter_mode(self, t: float, spec: ModeSpec, reason: str, *, user: bool = True) -> None:
        """Switch to `spec` (user=True: also the user's intended mode; clears a failsafe)."""
        if user:
            self.user_mode = spec
            self.failsafe = ""
        if spec is not self.mode:
            self.event(t, "mode", f"{self.mode.name} -> {spec.name} ({reason})")
        self.mode = spec
        self._entry_pending = True

    def _init_mode_targets(self) -> None:
        """Targets of the mode just entered, from the current state (bumpless)."""
        self._entry_pending = False
        p, v = self.p, self.v
        s = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
        k = min(s / (2.0 * _BRAKE_ACCEL), 1.0 / s) if s > 1e-6 else 0.0
        self.hold_p = (p[0] + k * v[0], p[1] + k * v[1],
                       p[2] + k * v[2] if self.hold_z_next is None else self.hold_z_next)
        self.hold_z_next = None
        self.hold_yaw = control.yaw_of(self.q)
        self.takeoff_z = self.pers.takeoff_target_z(self)
        self.fc.reset(vertical=self.landed)

    # ------------------------------------------------------------------ control

    def limit_on_ground(self, u: float, dt: float) -> float:
        """Ramp the throttle of an internal loop to 0 in 0.5 s while in ground contact (PX4
        lowers the thrust once the descent is blocked), else pass it through."""
        if self.ground_contact:
            self._gc_u = max(0.0, min(self._gc_u, u) - dt * self.hover_throttle / 0.5)
            return self._gc_u
        self._gc_u = u
        return u

    def _control(self, t: float, dt: float) -> ActuatorDemand:
        self.fc.vz_cmd = 0.0
        if not self.armed or self.terminated:
            return MOTORS_OFF
        b = self.mode.behaviour
        if b == EXTERNAL:
            return self.pers.external_demand(self, t, dt)
        if self.landed and b != TAKEOFF:
            return ActuatorDemand(True, ZERO_RATES, 0.0)        # armed on the ground: idle
        fc, p, v, q = self.fc, self.p, self.v, self.q
        if b == HOLD:
            rates, u = fc.position(dt, p, v, q, self.hold_yaw, p_sp=self.hold_p)
        elif b == LAND:
            rates, u = fc.position(dt, p, v, q, self.hold_yaw,
                                   p_sp=(self.hold_p[0], self.hold_p[1], p[2]),
                                   vz_sp=self.pers.land_speed(self))
        elif b == TAKEOFF:
            z_sp = self.takeoff_z
            vz = min(self.pers.takeoff_speed(self), max(-self.pers.takeoff_speed(self),
                                                        fc.kp_z * (z_sp - p[2])))
            rates, u = fc.position(dt, p, v, q, self.hold_yaw,
                                   p_sp=(self.hold_p[0], self.hold_p[1], z_sp), vz_sp=vz)
            if abs(p[2] - z_sp) < 0.1 and abs(v[2]) < 0.3:
                self.hold_z_next = z_sp                      # hold at the takeoff altitude
                self.pers.takeoff_done(self, t)
        elif b == ALT_HOLD:
            level = control.quat_from_b3_yaw(0.0, 0.0, 1.0, self.hold_yaw)
            rates, u = fc.climb(dt, v, q, level, fc.kp_z * (self.hold_p[2] - p[2]))
        elif b == MANUAL_ZERO:
            level = control.quat_from_b3_yaw(0.0, 0.0, 1.0, self.hold_yaw)
            rates, u = fc.attitude(q, level), 0.0
        else:                                            # not emulated: cannot be entered
            rates, u = ZERO_RATES, 0.0
        return ActuatorDemand(True, rates, self.limit_on_ground(u, dt))

    # ------------------------------------------------------------------ commands

    def command(self, t: float, command: int, p: tuple) -> int:
        """Handle a vehicle command (COMMAND_LONG / COMMAND_INT with x, y as degrees);
        returns the MAV_RESULT the autopilot acks with."""
        handler = self.pers.commands.get(command)
        if handler is None:
            return mav.MAV_RESULT_UNSUPPORTED
        return handler(self, t, p)

    def set_mode_message(self, t: float, base_mode: int, custom_mode: int) -> tuple[int, int]:
        """The SET_MODE message; returns (command id to ack with, MAV_RESULT)."""
        return self.pers.set_mode_message(self, t, base_mode, custom_mode)
