"""Simulated plant: quadrotor + inextensible cable + point load, with an emulated autopilot
inner loop (rate PID, X-quad mixer, first-order motors). DESIGN.md §4 (eqs 1-7), §7.

Public API (all SI; NED world, FRD body, Hamilton (w, x, y, z)):

    PlantParams(m_Q, m_L, J, arm_length, max_thrust, thrust_curve, motor_time_constant,
                yaw_moment_coeff, cable_length, attachment_offset_frd, disturbance_frd,
                thrust_gain, battery_sag, wind_ned, drag_quad, drag_load,
                rate_kp, rate_ki, rate_kd, rate_i_limit, g=9.81)        # frozen; params.py
        .m_T;  .thrust_factor(t);  .thrust_from_throttle(u) -> N;  .throttle_for(N) -> u
    PlantState(t, p_Q_ned, v_Q_ned, R_ned_frd, omega_frd, p_L_ned, v_L_ned,
               motor_thrust_n (4,), cable_taut, tension_n)              # frozen; state.py
        .q (3,) unit quad->load;  .q_dot;  .omega_L = q × q̇;  .quat_wxyz (4,)
    Plant(params, state, *, integrator="rk4" | "rk2")                   # plant.py
        .step_torque(dt, thrust_n, torque_frd) -> None     # ideal actuators, 1 kHz
        .step_rates(dt, omega_cmd_frd, thrust_norm) -> None  # rate loop + mixer + motors
        .state() -> PlantState                            # ~11 us, builds numpy arrays
        Plant.hover_state(params, p_L_ned, yaw=0.0) -> PlantState   # exact equilibrium
        .t, .cable_taut, .thrust_applied_n, .saturated, .rate_integrator, .params, .integrator
    hover_state(params, p_L_ned, yaw=0.0) -> PlantState   # with Δ, wind drag, offset; equilibrium.py
    taut_state(params, *, p_L_ned, q, R_ned_frd=None, omega_frd=None, v_L_ned=None,
               omega_L=None, motor_thrust_n=None, t=0.0) -> PlantState   # any taut start
    rotation_from_quat(q) -> (3, 3);  quat_from_rotation(R) -> (4,)
    bench.run_all() -> dict   # speed / accuracy / conservation numbers for `companion bench`

Hot-path inputs (``torque_frd``, ``omega_cmd_frd``) are any 3-sequence of numbers; pass
tuples of floats for speed. Non-finite inputs or dt outside (0, 0.05] s raise ValueError.

Measured on the dev container (2-core Intel Xeon VM, Python 3.11.7, shared with other jobs),
median us per call at 1 kHz, default vehicle hovering with the load (`bench.step_timing`;
paper-lab adds the 1 cm offset, Δ, drag on both bodies, thrust gain 0.9, battery sag):

    integrator   step_rates ideal / paper-lab   step_torque ideal / paper-lab   (2 runs)
    rk4          16-17 / 27-29                  13-14 / 23-24
    rk2           9-10 / 15-16                   7   / 12-13
    state()      10.6 (includes one derivative evaluation for the tension)
A 60 s flight at 1 kHz with rk2 and state() at 100 Hz: ~1.0-1.1 s of plant time.

Accuracy, swinging load (`bench.swing`, 2 s, 30° swing at 1.5 m/s, quad spinning, 1 cm
offset), final load position against rk4 at dt = 0.1 ms:
    rk4: 9.3e-10 m at dt = 1 ms, 5.8e-11 m at 0.5 ms (order 4); attitude 7e-10 rad
    rk2: 1.9e-4 m at dt = 1 ms, 4.8e-5 m at 0.5 ms (order 2); attitude 9e-5 rad
Conservation, g = 0, free tumble at ~8 rad/s with the load whirling, 5 s at 1 ms
(`bench.conservation_drift`, E0 = 0.47 J, |H0| = 0.045 kg m²/s):
    rk4: |ΔP| 5e-15 kg m/s, |ΔH| 7e-14 kg m²/s, |ΔE| 1.8e-13 J
    rk2: |ΔP| 2e-15 kg m/s, |ΔH| 3.7e-8 kg m²/s, |ΔE| 7.1e-8 J
Use rk4 for the torque-level `theory` profile and rk2 for the rate-loop profiles.
"""

from sim_bridge.plant.equilibrium import hover_state, taut_state
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant
from sim_bridge.plant.state import PlantState, quat_from_rotation, rotation_from_quat

__all__ = ["Plant", "PlantParams", "PlantState", "hover_state", "quat_from_rotation",
           "rotation_from_quat", "taut_state"]
