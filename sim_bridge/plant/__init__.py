"""Simulated plant: quadrotor + inextensible cable + point load, with an emulated autopilot
inner loop (rate PID, X-quad mixer, first-order motors). DESIGN.md §4 (eqs 1-7), §7. The
cable is a unilateral constraint (slack / taut with a momentum exchange), the quad and the
load have ground contact, switches are located inside the step (`hybrid.py`, issue #3).

Conventions: SI units; NED world, FRD body; attitude ``R_ned_frd`` (``v_ned = R_ned_frd @
v_frd``) or the Hamilton quaternion (w, x, y, z) of it (`slungload_core.maths`); gravity
``PlantParams.g`` [m/s²], default `slungload_core.maths.G`, along +z NED.

What a user needs:
  * `PlantParams` (params.py): the vehicle, load, cable, autopilot rate loop and ground, each
    field with its unit and frame; frozen, validated.
  * `PlantState` (state.py): a frozen snapshot: quad and load position / velocity (NED),
    attitude and body rate (FRD), motor thrusts [N] in PX4 quad-X order, cable taut / tension
    [N], contact flags; derived cable direction ``q``, ``q_dot``, ``omega_L`` (DESIGN §4).
  * `Plant` (plant.py): the integrator (``"rk4"`` or ``"rk2"``) stepping either ideal
    actuators (total thrust [N] along -z FRD and torque [N m] FRD) or the emulated autopilot
    (body-rate command [rad/s] FRD and normalised thrust in [0, 1]; armed motors hold at
    least ``idle_throttle``; disarmed, they spin down to 0 N), 1 kHz in the sims; an
    external force [N, NED] on the quad CoM; the recorded cable and ground events
    (`events.py`: time, kind, kinetic energy before / after [J], impulse [N s]).
  * Initial states (equilibrium.py): an exact hover equilibrium with the load hanging (with
    Δ, wind drag and the attachment offset), landed on the ground, or any taut state.
  * `rotation_from_quat` / `quat_from_rotation`: numpy wrappers of `slungload_core.maths`.
  * `bench`: the speed, accuracy and conservation figures for `companion bench`.

External force (issue #3's gust fault): one 3-list owned by the Plant and read by every
derivative it builds (`dynamics.make_derivative(params, external)`; the contact modes of
`contact.py` start from that derivative), so one copy of the equations sees it in every
mode: taut, slack, either body on the ground (tests/unit/sim_bridge/
test_plant_external_force.py: momentum changes by ∫F dt to 1e-12 kg m/s).

Hot-path inputs (``torque_frd``, ``omega_cmd_frd``) are any 3-sequence of numbers; pass
tuples of floats for speed. Non-finite inputs or dt outside (0, 0.05] s raise ValueError.

Accuracy, swinging load (`bench.swing`, 2 s, 30° swing at 1.5 m/s, quad spinning, 1 cm
offset), final load position against rk4 at dt = 0.1 ms:
    rk4: 9.3e-10 m at dt = 1 ms, 5.8e-11 m at 0.5 ms (order 4); attitude 7e-10 rad
    rk2: 1.9e-4 m at dt = 1 ms, 4.8e-5 m at 0.5 ms (order 2); attitude 9e-5 rad
Conservation, g = 0, free tumble at ~8 rad/s with the load whirling, 5 s at 1 ms
(`bench.conservation_drift`, E0 = 0.47 J, |H0| = 0.045 kg m²/s):
    rk4: |ΔP| 5e-15 kg m/s, |ΔH| 7e-14 kg m²/s, |ΔE| 1.8e-13 J
    rk2: |ΔP| 2e-15 kg m/s, |ΔH| 3.7e-8 kg m²/s, |ΔE| 7.1e-8 J
Use rk4 for the torque-level `theory` profile and rk2 for the rate-loop profiles.

Slack/taut (issue #3; tests/unit/sim_bridge/test_cable_*.py, test_ground_*.py):
    drop 0.2 m (`bench.cable_drop`), rk4 and rk2 alike: 1 switch in 2 s; jerk time and
    loss ½ μ v_r² = 0.0792346 J (μ = m_Q m_L/m_T) within 3e-17 s and 8e-15 relative of
    the closed form; with the 1 cm offset's lever 0.0781822 J (1.3 % less, also 8e-15);
    restitution 0.5: 7 bounces then taut, first loss ½ (1 - e²) μ v_r² to 8e-15.
    Event location: the swinging drop converges at order 4.0 (rk4) / 2.0 (rk2) as dt
    halves, independent of where step boundaries fall (without location: O(dt)).
    Lift-off (`bench.liftoff`, landed, thrust ramp to 1.3 m_T g in 2 s): quad takeoff,
    one jerk that lifts the load, loss = K m_L/m_T to 5e-16, 1 cable + 2 ground events.
    Random violent flights with ground (8 x 60 runs of 6 s, random thrust/rates/torques,
    offsets, restitution, friction, gear): no penetration, no energy gain at any of the
    events, at most 125 events in a run (crashes included), no step over MAX_EVENTS.
"""

from sim_bridge.plant.equilibrium import hover_state, landed_state, taut_state
from sim_bridge.plant.events import CableEvent, GroundEvent
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant
from sim_bridge.plant.state import PlantState, quat_from_rotation, rotation_from_quat

__all__ = ["CableEvent", "GroundEvent", "Plant", "PlantParams", "PlantState", "hover_state",
           "landed_state", "quat_from_rotation", "rotation_from_quat", "taut_state"]
