"""Emulated autopilot of the SITL bridge: PX4 and ArduPilot Copter behaviour (modes, arming
checks, failsafes, parameters, setpoint hold, internal hold/land/takeoff controllers on the
plant's true state). The MAVLink side is `sim_bridge.mavlink_endpoint.VehicleEndpoint`.

API (what the bridge loop uses; SI units, NED / FRD, quaternions (w, x, y, z)): the loop
calls `EmulatedAutopilot.step` every 1 kHz plant step for the `ActuatorDemand` to drive the
plant with; the plant's state is read only at the control tick, every TICK_S = 10 ms. The
endpoint (MAVLink side) hands it commands, SET_MODE, setpoints (held or rejected, counted in
``counters`` by reason) and parameters, all with the loop time t [s], and sends what
`pop_statustexts` returns. Arming state, mode, failsafe, ``events`` (`AutopilotEvent`: arm,
disarm, mode, failsafe, landed, takeoff, home, *_denied), the last plant ``snapshot`` and the
battery are plain attributes. `param_table(personality)` gives the parameter definitions
(names, types, ranges) for config checks.

`params` overrides parameter defaults by name (unknown names / bad values: ValueError).
`airborne=True` starts armed in the hold mode (AUTO.LOITER / LOITER), for a plant started
hovering (the `paper-lab` start); otherwise the vehicle starts disarmed and landed
(PX4 reports landed whenever disarmed).

Personality rules and texts: `px4.py`, `ardupilot.py`; state machine: `core.py`; setpoint
validation: `setpoints.py`; internal controllers: `control.py`; parameters: `params.py`,
`paramproto.py` (PARAM_* messages); telemetry streams: `telemetry.py`; battery: `battery.py`.
Everything runs on the loop's thread; other threads may read attributes (tests do).

Timing: between control ticks step() only returns the held demand; the tick (plant.state(),
land detector, failsafes, hold controller) runs every 10 ms. A PX4 body-rate setpoint reaches
the demand when it arrives.
"""

from sim_bridge.autopilot.core import TICK_S, EmulatedAutopilot, param_table
from sim_bridge.autopilot.types import MOTORS_OFF, ActuatorDemand, AutopilotEvent, ModeSpec

__all__ = ["TICK_S", "ActuatorDemand", "AutopilotEvent", "EmulatedAutopilot", "MOTORS_OFF", "ModeSpec",
           "param_table"]
