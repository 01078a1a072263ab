"""Emulated autopilot of the SITL bridge: PX4 and ArduPilot Copter behaviour (modes, arming
checks, failsafes, parameters, setpoint hold, internal hold/land/takeoff controllers on the
plant's true state). The MAVLink side is `sim_bridge.mavlink_endpoint.VehicleEndpoint`.

API (what the bridge loop uses; SI units, NED / FRD, quaternions (w, x, y, z)):

    ActuatorDemand(motors_on: bool, omega_cmd_frd: (3 floats) [rad/s], thrust_norm: float [0, 1])
        # frozen; motors_on False = disarmed/terminated: the bridge stops the motors
        # (Plant.step_motors_off: 0 N); True with thrust 0 = armed idle (motors spin)
    param_table(personality) -> {name: ParamDef}   # names, types, ranges (config checks)
    EmulatedAutopilot(personality: "px4" | "ardupilot", plant_params: PlantParams, *,
                      params: dict | None = None, sysid: int = 1, airborne: bool = False,
                      battery_soc: float = 1.0, home_lat_deg=47.397742,
                      home_lon_deg=8.545594, home_alt_m=0.0)
        .step(t, dt, plant) -> ActuatorDemand  # 1 kHz; plant.state() only every TICK_S = 10 ms
        .armed: bool; .mode_name: str; .custom_mode: int; .landed: bool
        .base_mode, .system_status, .landed_state (MAVLink enums); .failsafe: str ("" none)
        .counters: dict[str, int]          # setpoints ok / rejected by reason, failsafes
        .events: list[AutopilotEvent]      # (t, kind, detail): arm, disarm, mode, failsafe,
                                           # landed, takeoff, home, *_denied
        .params: ParamStore                # .get(name), .set(name, value) -> bool
        .snapshot: PlantState | None       # last state read by the control tick
        .battery: Battery                  # voltage_v, current_a, soc, consumed_mah
        # used by the endpoint (MAVLink side), all take the loop time t [s]:
        .command(t, command_id, (p1..p7)) -> MAV_RESULT
        .set_mode_message(t, base_mode, custom_mode) -> (acked command id, MAV_RESULT)
        .attitude_target(t, type_mask, q_wxyz, body_rates_frd, thrust) -> bool (held)
        .position_target_local(t, frame, type_mask, p_ned, v_ned, yaw) -> bool (held)
        .pop_statustexts() -> [(MAV_SEVERITY, text)]

`params` overrides parameter defaults by name (unknown names / bad values: ValueError).
`airborne=True` starts armed in the hold mode (AUTO.LOITER / LOITER), for a plant started
hovering (the `paper-lab` start); otherwise the vehicle starts disarmed and landed
(PX4 reports landed whenever disarmed).

Personality rules and texts: `px4.py`, `ardupilot.py`; state machine: `core.py`; setpoint
validation: `setpoints.py`; internal controllers: `control.py`; parameters: `params.py`,
`paramproto.py` (PARAM_* messages); telemetry streams: `telemetry.py`; battery: `battery.py`.
Everything runs on the loop's thread; other threads may read attributes (tests do).

Timing (dev container: 2-core Xeon VM shared with other jobs, Python 3.11; medians):
step() between control ticks 0.08 us (PX4) / 0.15 us (ArduPilot); a step with a control
tick (plant.state(), land detector, failsafes, hold controller) ~31 us, every 10 ms: ~3 us
per 1 kHz step on average. A PX4 body-rate setpoint reaches the demand when it arrives.
"""

from sim_bridge.autopilot.core import TICK_S, EmulatedAutopilot, param_table
from sim_bridge.autopilot.types import MOTORS_OFF, ActuatorDemand, AutopilotEvent, ModeSpec

__all__ = ["TICK_S", "ActuatorDemand", "AutopilotEvent", "EmulatedAutopilot", "MOTORS_OFF", "ModeSpec",
           "param_table"]
