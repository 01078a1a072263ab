"""In-process closed loop: plant ⟷ (mocap, estimation) ⟷ controller ⟷ (link) ⟷ autopilot.

One stepped clock at the plant rate (≥ 1 kHz). Per plant step, in order:
  1. mocap capture when due (true state + noise), delivered after its latency (may drop);
  2. delivered frames go through the same estimator the companion uses (paper-lab), or the
     controller reads the plant's true state (theory, ideal);
  3. a control step runs at the control rate, or on each complete mocap frame when
     ``sim.mocap_triggered``; with prediction on, the state is first predicted forward over
     the known latencies with the setpoints already sent (companion.runtime.predictor);
  4. the link sends the latest setpoint at ``link_rate`` (latest wins, never a queue), each
     packet lost or delayed per the profile; the autopilot applies the newest that arrives;
  5. the plant steps with the held setpoint (rates + thrust through the emulated rate loop,
     or thrust + torque for the torque law).
The controller never sees the plant's internals in paper-lab: only stamped, noisy, late mocap.

The flight is all track (no take-off or landing phase): it stops at the first breach of the
exit rules of companion.runtime.exits (`flight_judge`), judged on the plant's truth at each
control step — ground contact of the load or the vehicle, the geofence, ``safety.max_tilt_deg``,
the load-error bound — with ``exit`` ``crashed: ...`` / ``diverged: ...``; else ``completed``.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from slungload_core.config import Config
from companion.estimation.drag import LoadForceFeedforward
from companion.control.types import ControlState
from companion.runtime.controller_setup import (G, drag_fit_on, estimate_control_state, make_controller,
                                                predicted_control_state, slungload_gains, thrust_to_throttle,
                                                vehicle_model)
from companion.estimation.estimator import StateEstimator
from companion.estimation.types import BadSampleError, MocapFrame
from companion.runtime.gcmode import loop_gc
from companion.runtime.exits import LoadErrorWatch, crashed, fence_breach, tilt_deg
from companion.runtime.metrics import compute_metrics, window_start_for
from companion.estimation.observer import ModelObserver, ObserverParams
from companion.trajectory import make_trajectory
from sim_bridge.from_config import plant_params
from sim_bridge.impairments import DelayLine, MocapSampler
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant
from sim_bridge.plant.state import PlantState



@dataclass(frozen=True, slots=True)
class SimResult:
    metrics: dict
    log: dict
    exit: str


def _rot(axis, angle):
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def start_state(cfg: Config, params: PlantParams, p_ref0: np.ndarray, yaw0: float) -> PlantState:
    """Hover at the reference start, or off it (load offset, vehicle tilt, cable angle); the
    cable length and load mass are the plant's (``params``: the truth), not the model's."""
    if cfg.sim.start == "hover":
        return Plant.hover_state(params, p_ref0, yaw=yaw0)
    s = cfg.sim
    off = s.start_load_offset * np.array([2.0, -1.0, 2.0]) / 3.0
    p_L = np.asarray(p_ref0, float) + off
    q = _rot([1.0, 1.0, 0.0], math.radians(s.start_cable_deg)) @ np.array([0.0, 0.0, 1.0])
    p_Q = p_L - params.cable_length * q
    R = _rot([0, 0, 1], yaw0) @ _rot([1.0, -0.5, 0.0], math.radians(s.start_tilt_deg))
    hover = params.m_T * G / 4.0
    return PlantState(
        t=0.0, p_Q_ned=p_Q, v_Q_ned=np.zeros(3), R_ned_frd=R, omega_frd=np.zeros(3), p_L_ned=p_L,
        v_L_ned=np.zeros(3), motor_thrust_n=np.full(4, hover), cable_taut=True, tension_n=params.m_L * G,
    )


def flight_judge(cfg: Config, plant: Plant) -> Callable[[float, PlantState, np.ndarray], str | None]:
    """The exit rules (companion.runtime.exits) on the plant's truth: ``judge(t, ps, p_ref)``
    → ``crashed: ...`` / ``diverged: ...`` or None, called once per control step.

    Ground contact: with a ground plane, any touchdown of either body since the last call (the
    plant's ground events, located inside its step) or a body resting on it; the plane holds
    the load at ``ground_z_ned`` exactly and the vehicle at ``ground_z_ned −
    landing_gear_height``, so a ``z > ground`` test never fires. Without a ground plane, a body
    below where the plane would be. Then the geofence (``safety.fence_*``, both bodies),
    ``safety.max_tilt_deg`` and the load-error bound (`LoadErrorWatch`)."""
    s, w = cfg.safety, cfg.world
    lo, hi, max_tilt = tuple(s.fence_min_ned), tuple(s.fence_max_ned), float(s.max_tilt_deg)
    z_ground = plant.params.ground_z_ned
    z_free = float(w.ground_z_ned)
    gear = float(plant.params.landing_gear_height)
    watch = LoadErrorWatch()
    seen = [0]

    def judge(t: float, ps: PlantState, p_ref: np.ndarray) -> str | None:
        e = float(np.linalg.norm(ps.p_L_ned - p_ref))
        if not math.isfinite(e):
            return watch.update(t, e)
        if z_ground is not None:
            events = plant.ground_events
            for ev in events[seen[0]:]:
                if ev.kind == "touchdown":
                    return crashed(f"{'vehicle' if ev.body == 'quad' else 'load'} touched the ground", ev.t)
            seen[0] = len(events)
            if plant.load_on_ground or plant.quad_landed:
                return crashed(f"{'load' if plant.load_on_ground else 'vehicle'} touched the ground", t)
        elif ps.p_L_ned[2] >= z_free or ps.p_Q_ned[2] >= z_free - gear:
            return crashed(f"{'load' if ps.p_L_ned[2] >= z_free else 'vehicle'} touched the ground "
                           f"(z = {max(ps.p_L_ned[2], ps.p_Q_ned[2] + gear):.2f} m, no ground plane)", t)
        out = fence_breach({"load": ps.p_L_ned, "vehicle": ps.p_Q_ned}, lo, hi)
        if out is not None:
            return crashed(out[0], t)
        tilt = tilt_deg(ps.R_ned_frd)
        if tilt > max_tilt:
            return crashed(f"tilt {tilt:.1f} deg > safety.max_tilt_deg {max_tilt:g} deg", t)
        return watch.update(t, e)

    return judge


def truth_control_state(ps: PlantState) -> ControlState:
    q = ps.q
    return ControlState(ps.t, ps.p_L_ned, ps.v_L_ned, q, np.cross(q, ps.q_dot), ps.R_ned_frd,
                        ps.omega_frd, ps.p_Q_ned, ps.v_Q_ned)


_LOG_VEC = ("p_L", "p_L_ref", "a_L_ref", "p_Q", "q", "q_d", "delta_est_frd", "omega_frd", "omega_cmd_frd",
            "omega_d_frd", "torque_frd")


def run_sim(
    cfg: Config, *, controller: str = "slungload", profile: str = "custom",
    progress: Callable[[float, float], None] | None = None,
) -> SimResult:
    """Fly ``cfg`` in-process; returns DESIGN.md §8 metrics, the log and the exit reason."""
    with loop_gc():
        return _run_sim(cfg, controller=controller, profile=profile, progress=progress)


def _run_sim(cfg: Config, *, controller: str, profile: str, progress) -> SimResult:
    wall0 = time.perf_counter()
    cpu0 = time.process_time()
    tc, sc, imp = cfg.trajectory, cfg.sim, cfg.impairments
    rng = np.random.default_rng(sc.seed)
    traj = make_trajectory(tc.kind, a=tc.a, b=tc.b, radius=tc.radius, omega=tc.omega,
                           altitude=tc.altitude, heading=tc.heading, duration=tc.duration,
                           blend_time=tc.blend_time)
    duration = tc.duration
    params = plant_params(cfg)
    ref0 = traj.sample(0.0)
    plant = Plant(params, start_state(cfg, params, ref0.p_ned_derivs[0], float(ref0.yaw_derivs[0])), integrator=sc.integrator)
    ctrl = make_controller(cfg, controller)
    torque = sc.control_law == "torque"
    throttle = thrust_to_throttle(cfg)
    use_mocap = cfg.estimation.source == "mocap"
    pc = cfg.prediction
    est = None if pc.enabled or not use_mocap else StateEstimator(
        cable_length=cfg.cable.length, vel_filter=cfg.estimation.vel_filter,
        lowpass_cutoff_hz=cfg.estimation.lowpass_cutoff_hz, accel_sigma=cfg.estimation.accel_sigma,
        pos_sigma=max(imp.mocap_pos_noise, 1e-4),
    )
    mocap = MocapSampler(rate=imp.mocap_rate, pos_noise=imp.mocap_pos_noise, att_noise_deg=imp.mocap_att_noise_deg,
                         latency=imp.mocap_latency, jitter=imp.mocap_latency_jitter, drop=imp.mocap_drop,
                         rng=rng) if use_mocap else None
    link = DelayLine(latency=imp.link_latency, jitter=imp.link_latency_jitter, loss=imp.link_loss, rng=rng)
    observer = ModelObserver(ObserverParams(
        m_Q=cfg.vehicle.mass, m_L=cfg.load.mass, cable_length=cfg.cable.length,
        tau_f=cfg.vehicle.motor_time_constant, tau_omega=pc.tau_omega, alpha=pc.alpha, beta=pc.beta, gamma=pc.gamma,
        substep=pc.substep, predict_substep=pc.predict_substep)) if pc.enabled else None

    model = vehicle_model(cfg)
    load_ff = LoadForceFeedforward(model, pc.force_max) if drag_fit_on(cfg, controller) else None
    ext = drag = None
    dt = 1.0 / sc.plant_rate

    def tx_step(k: int) -> int:
        """Plant step of the k-th link transmission (k / link_rate, on the plant's clock)."""
        return math.ceil(k * sc.plant_rate / imp.link_rate - 1e-9)

    def next_tx(t: float) -> float:
        """When the link next transmits (the setpoint computed now goes out then)."""
        if imp.link_rate <= 0:
            return t
        i = int(round(t * sc.plant_rate))
        k = math.ceil(i * imp.link_rate / sc.plant_rate - 1e-9)
        while tx_step(k) < i:
            k += 1
        return tx_step(k) * dt
    n_steps = int(round(duration * sc.plant_rate))
    ctrl_every = max(1, int(round(sc.plant_rate / sc.control_rate)))
    link_every = imp.link_rate > 0
    link_k = 0
    next_tx_i = 0
    dt_ctrl = 1.0 / sc.control_rate
    hover_u = throttle(params.m_T * G)
    applied = (0.0, 0.0, 0.0, hover_u) if not torque else (params.m_T * G, 0.0, 0.0, 0.0)
    applied_seq = -1
    latest = None  # (seq, setpoint, t_created)
    seq = 0
    est_state = None
    new_frame = False
    counters = {"bad_mocap": 0, "frames": 0, "control_steps": 0, "saturated_steps": 0, "floor_steps": 0}
    cols: dict[str, list] = {k: [] for k in _LOG_VEC}
    cols.update(t=[], psi_att=[], thrust_n=[], R_ned_frd=[], saturated=[], delta_true_frd=[])
    exit_reason = "completed"
    judge = flight_judge(cfg, plant)
    delta_true = np.array(imp.disturbance_body, float)
    next_progress = 0.0
    last_stamp = -math.inf
    saturated_steps = 0
    applied_w, applied_u = (applied[1:], applied[0]) if torque else (applied[:3], applied[3])
    for i in range(n_steps):
        t = i * dt
        ps = None
        if mocap is not None:
            if mocap.due(t):
                mocap.capture(t, *plant.pose())
            for smp in (mocap.deliver(t) if mocap.pending(t) else ()):
                try:
                    frame = MocapFrame(smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned)
                    if observer is None:
                        est_state = est.update(frame)
                    elif frame.t_capture <= last_stamp:
                        raise BadSampleError(f"stamp {frame.t_capture:.4f} s not after {last_stamp:.4f} s")
                except BadSampleError:
                    counters["bad_mocap"] += 1
                    continue
                last_stamp = smp.t_capture
                new_frame = True
                counters["frames"] += 1
                if observer is not None:
                    observer.correct(smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned)
        have_state = not use_mocap or est_state is not None or (observer is not None and observer.initialised)
        run_ctrl = new_frame if (use_mocap and sc.mocap_triggered) else (i % ctrl_every == 0)
        if run_ctrl and have_state:
            new_frame = False
            t_ref = t
            if ps is None:
                ps = plant.state(exact_tension=False)
            if observer is not None:
                if not use_mocap:
                    observer.reset(t, ps.p_L_ned, ps.v_L_ned, ps.q, np.cross(ps.q, ps.q_dot), plant.quat_ned_frd,
                                   ps.omega_frd, plant.thrust_applied_n)
                t_cmd = next_tx(t) + imp.link_latency
                t_ref = t_cmd + pc.horizon_extra
                pred = observer.predict(t_ref)
                cs = predicted_control_state(pred)
                if load_ff is not None:
                    ext, drag = load_ff.step(dt_ctrl, pred)
            elif use_mocap:
                cs = estimate_control_state(est_state)
            else:
                cs = truth_control_state(ps)
            ref = traj.sample(t_ref)
            out = ctrl.update(cs, ref, dt_ctrl, ext, drag) if ext is not None else ctrl.update(cs, ref, dt_ctrl)
            counters["control_steps"] += 1
            counters["floor_steps"] += out.force_floor_active
            if torque:
                sp = (out.thrust_n, *out.torque_frd.tolist())
            else:
                w = out.omega_cmd_frd.tolist()
                sp = (w[0], w[1], w[2], throttle(out.thrust_n))
            seq += 1
            latest = (seq, sp)
            if observer is not None:
                observer.command(t_cmd, out.thrust_n, out.omega_cmd_frd.tolist(), out.delta_hat_frd.tolist())
            if not link_every:
                link.send(t, latest)
            # log (truth, at the control step's time)
            refn = traj.sample(t)
            cols["t"].append(t)
            cols["p_L"].append(ps.p_L_ned)
            cols["p_L_ref"].append(refn.p_ned_derivs[0])
            cols["a_L_ref"].append(refn.p_ned_derivs[2])
            cols["p_Q"].append(ps.p_Q_ned)
            cols["q"].append(ps.q)
            cols["q_d"].append(out.q_d)
            cols["delta_est_frd"].append(out.delta_hat_frd)
            cols["delta_true_frd"].append(delta_true)
            cols["omega_frd"].append(ps.omega_frd)
            cols["omega_cmd_frd"].append(out.omega_cmd_frd)
            cols["omega_d_frd"].append(out.omega_d_frd)
            cols["torque_frd"].append(out.torque_frd)
            cols["psi_att"].append(out.psi_att)
            cols["thrust_n"].append(out.thrust_n)
            cols["R_ned_frd"].append(ps.R_ned_frd)
            cols["saturated"].append(bool(plant.saturated))
            verdict = judge(t, ps, refn.p_ned_derivs[0])
            if verdict is not None:
                exit_reason = verdict
                break
            if progress is not None and t >= next_progress:
                progress(t, duration)
                next_progress += 5.0
        if link_every and i >= next_tx_i:
            link_k += 1
            next_tx_i = tx_step(link_k)
            if latest is not None:
                link.send(t, latest)
        if link.pending(t):
            for pkt in link.deliver(t):
                if pkt[0] > applied_seq:
                    applied_seq, applied = pkt[0], pkt[1]
                    applied_w, applied_u = applied[1:] if torque else applied[:3], applied[0 if torque else 3]
        if torque:
            plant.step_torque(dt, applied_u, applied_w)
        else:
            plant.step_rates(dt, applied_w, applied_u)
        if plant.saturated:
            saturated_steps += 1
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    log = {k: np.array(v) for k, v in cols.items()}
    log["window_start"] = window_start_for(tc.kind)
    sim_t = float(log["t"][-1]) if len(log["t"]) else 0.0
    metrics = {
        "trajectory": tc.kind, "controller": controller, "profile": profile, "seed": sc.seed,
        "duration_s": sim_t, "window_start_s": window_start_for(tc.kind),
    }
    metrics.update(compute_metrics(log, window_start_s=window_start_for(tc.kind), cable_length=params.cable_length))  # the true cable: the vehicle's reference
    counters["saturated_steps"] = saturated_steps
    metrics["thrust_saturation_fraction"] = saturated_steps / max(1, i + 1)
    metrics["disturbance_true_n"] = delta_true.tolist()
    metrics["disturbance_est_n"] = ctrl.delta_hat_frd.tolist()
    metrics["exit"] = exit_reason
    metrics["wall_s"] = wall
    metrics["realtime_factor"] = sim_t / wall if wall > 0 else math.inf
    metrics["cpu_s"] = cpu  # process CPU time: the wall time less what other processes took
    metrics["counters"] = {**counters, "mocap_dropped": mocap.dropped if mocap else 0,
                           "link_sent": link.sent, "link_lost": link.lost}
    return SimResult(metrics=metrics, log=log, exit=exit_reason)
