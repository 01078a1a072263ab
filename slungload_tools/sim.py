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
Between two such events (a capture, a delivery, a control step, a link slot) with numba
(`slungload_core.jit.ENABLED`) the plant runs the quiet steps with the held setpoint in one
compiled call (`Plant.step_rates_n`); the same steps, bit-identical results. Likewise the
Lissajous reference (slungload_tools.traj_kernel) and, where numba's cache holds it, the
generated control law (slungload_tools.law_jit, ``SLUNGLOAD_JIT_LAW``).
The controller never sees the plant's internals in paper-lab: only stamped, noisy, late mocap.
The parts: `MocapPath` (1, 2), `ControlStep` (3), `LinkScheduler` (4, `Setpoint`s), `Recorder`
(the log's columns, truth at each control step); `_run_sim` steps them on the plant's clock.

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
from typing import Any

import numpy as np

from companion.control.external import DragModel, ExternalForces
from companion.control.types import ControlState
from companion.estimation import drag_kernel, observer_kernel
from companion.estimation.drag import LoadForceFeedforward
from companion.estimation.estimator import StateEstimator
from companion.estimation.observer import ModelObserver, ObserverParams
from companion.estimation.types import QUAT_NORM_TOL, BadSampleError, EstimatedState, MocapFrame
from companion.runtime import plan
from companion.runtime.controller_setup import (
    G,
    drag_fit_on,
    estimate_control_state,
    make_controller,
    predicted_control_state,
    thrust_to_throttle,
    vehicle_model,
)
from companion.runtime.exits import LoadErrorWatch, crashed, fence_breach, tilt_deg
from companion.runtime.gcmode import loop_gc
from companion.runtime.metrics import compute_metrics, window_start_for
from companion.runtime.trajectory_config import trajectory_from_config
from sim_bridge.from_config import plant_params
from sim_bridge.impairments import DelayLine, MocapSample, MocapSampler
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.plant import Plant
from sim_bridge.plant.state import PlantState
from slungload_core import jit
from slungload_core.config import Config
from slungload_tools import law_jit, traj_kernel
from slungload_tools.traj_kernel import compiled_trajectory

if jit.ENABLED:  # numba's start-up and the kernels' cache loads: once per process, at import, not in a flight
    observer_kernel.warm()
    drag_kernel.warm()
    traj_kernel.warm()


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
        bodies: dict[str, Any] = {"load": ps.p_L_ned, "vehicle": ps.p_Q_ned}  # arrays, shape (3,)
        out = fence_breach(bodies, lo, hi)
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


@dataclass(frozen=True, slots=True)
class Setpoint:
    """One setpoint as the link carries it.

    Attributes:
        seq: send order (1, 2, ...); the autopilot applies a newer one only.
        w: body-rate command ``omega_cmd_frd`` [rad/s] (rate law) or torque ``torque_frd``
            [N m] (torque law), FRD, 3 floats.
        u: throttle [0, 1] through the vehicle's thrust curve (rate law) or thrust [N] (torque
            law).
    """

    seq: int
    w: tuple[float, float, float]
    u: float


class LinkScheduler:
    """The link's clock: the latest setpoint goes out at ``link_rate`` (latest wins, never a
    queue; ``link_rate`` <= 0: each as it is computed), each packet lost or delayed by the
    ``DelayLine``; the autopilot holds the newest that has arrived."""

    def __init__(self, link: DelayLine, *, plant_rate: float, link_rate: float, hold: Setpoint) -> None:
        self.link = link
        self._plant_rate, self._link_rate = plant_rate, link_rate
        self._dt = 1.0 / plant_rate
        self._k = 0
        self._next_i = 0
        self._latest: Setpoint | None = None
        self.applied = hold

    def _tx_step(self, k: int) -> int:
        """Plant step of the k-th transmission (k / link_rate, on the plant's clock)."""
        return math.ceil(k * self._plant_rate / self._link_rate - 1e-9)

    def next_tx(self, t: float) -> float:
        """When the link next transmits [s] (a setpoint computed at t goes out then)."""
        if self._link_rate <= 0:
            return t
        i = int(round(t * self._plant_rate))
        k = math.ceil(i * self._link_rate / self._plant_rate - 1e-9)
        while self._tx_step(k) < i:
            k += 1
        return self._tx_step(k) * self._dt

    def submit(self, t: float, sp: Setpoint) -> None:
        """A new setpoint at t [s]: sent now without a link rate, else at the next slot."""
        self._latest = sp
        if self._link_rate <= 0:
            self.link.send(t, sp)

    def idle(self, i: int, t: float) -> bool:
        """True if `step` (i, t) would neither transmit nor deliver (returns ``applied``)."""
        return not (self._link_rate > 0 and i >= self._next_i) and not self.link.pending(t)

    def step(self, i: int, t: float) -> Setpoint:
        """Plant step i at t [s]: transmit if a slot is due, deliver what arrives; the setpoint
        the autopilot holds."""
        if self._link_rate > 0 and i >= self._next_i:
            self._k += 1
            self._next_i = self._tx_step(self._k)
            if self._latest is not None:
                self.link.send(t, self._latest)
        if self.link.pending(t):
            for sp in self.link.deliver(t):
                if sp.seq > self.applied.seq:
                    self.applied = sp
        return self.applied


def _frame_ok(smp: MocapSample) -> bool:
    """True only if ``MocapFrame`` accepts the sample (a float stamp, the shapes, every value
    finite, a unit quaternion within ``QUAT_NORM_TOL``, computed as it does); False also where
    it might (an overflowing sum): the caller then builds the frame, which decides. The observer
    takes the sample's arrays directly, so the frame's copies are not needed."""
    t, pq, qq, pl = smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned
    if type(t) is not float or pq.shape != (3,) or qq.shape != (4,) or pl.shape != (3,) or pq.dtype.kind != "f" \
            or qq.dtype.kind != "f" or pl.dtype.kind != "f":
        return False
    a, b = pq.tolist(), pl.tolist()
    w, x, y, z = qq.tolist()
    if not math.isfinite(t + a[0] + a[1] + a[2] + b[0] + b[1] + b[2] + w + x + y + z):
        return False
    return abs(math.sqrt(w * w + x * x + y * y + z * z) - 1.0) <= QUAT_NORM_TOL


class MocapPath:
    """Mocap capture when due (true pose + noise), delivered after its latency (may drop),
    into the estimator (``StateEstimator``) or, with prediction on, the ``ModelObserver``'s
    correction; out-of-order or bad frames are counted and skipped."""

    def __init__(self, cfg: Config, rng: np.random.Generator, observer) -> None:
        imp, c = cfg.impairments, cfg.estimation
        self.observer = observer
        self.est: StateEstimator | None = None if observer is not None else StateEstimator(
            cable_length=cfg.cable.length, vel_filter=c.vel_filter, lowpass_cutoff_hz=c.lowpass_cutoff_hz,
            accel_sigma=c.accel_sigma, pos_sigma=max(imp.mocap_pos_noise, 1e-4),
        )
        self.sampler = MocapSampler(rate=imp.mocap_rate, pos_noise=imp.mocap_pos_noise,
                                    att_noise_deg=imp.mocap_att_noise_deg, latency=imp.mocap_latency,
                                    jitter=imp.mocap_latency_jitter, drop=imp.mocap_drop, rng=rng)
        self.est_state: EstimatedState | None = None
        self.new_frame = False
        self.frames = 0
        self.bad = 0
        self._last_stamp = -math.inf

    @property
    def have_state(self) -> bool:
        return self.est_state is not None or (self.observer is not None and self.observer.initialised)

    def idle(self, t: float) -> bool:
        """True if `step` at t [s] would do nothing (no capture due, no frame delivered)."""
        return not (self.sampler.due(t) or self.sampler.pending(t))

    def step(self, t: float, plant: Plant) -> None:
        """Capture at t [s] if due; take in every frame delivered by t."""
        mocap, observer = self.sampler, self.observer
        if mocap.due(t):
            mocap.capture(t, *plant.pose())
        for smp in (mocap.deliver(t) if mocap.pending(t) else ()):
            try:
                if observer is None and self.est is not None:  # (one of the two is set)
                    frame = MocapFrame(smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned)
                    self.est_state = self.est.update(frame)
                else:
                    if not _frame_ok(smp):  # the frame's checks, for their errors
                        MocapFrame(smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned)
                    if smp.t_capture <= self._last_stamp:
                        raise BadSampleError(f"stamp {smp.t_capture:.4f} s not after {self._last_stamp:.4f} s")
            except BadSampleError:
                self.bad += 1
                continue
            self._last_stamp = smp.t_capture
            self.new_frame = True
            self.frames += 1
            if observer is not None:
                observer.correct(smp.t_capture, smp.p_quad_ned, smp.quat_ned_frd, smp.p_load_ned)


class ControlStep:
    """One control step: the state the controller sees (the observer's prediction to when
    the setpoint takes effect, the estimate, or the plant's truth), the reference, the law,
    and the setpoint for the link (the commands also go to the observer)."""

    def __init__(self, cfg: Config, controller: str, traj, mocap: MocapPath | None, observer,
                 link: LinkScheduler) -> None:
        self.ctrl = make_controller(cfg, controller)
        self.law_jit = law_jit.compile_law(self.ctrl)  # the generated law compiled where cached (law_jit)
        self.traj, self.mocap, self.observer, self.link = traj, mocap, observer, link
        self.torque = cfg.sim.control_law == "torque"
        self.throttle = thrust_to_throttle(cfg)
        self.dt = 1.0 / cfg.sim.control_rate
        self.link_latency = cfg.impairments.link_latency
        self.horizon_extra = cfg.prediction.horizon_extra
        self.load_ff = (LoadForceFeedforward(vehicle_model(cfg), cfg.prediction.force_max)
                        if drag_fit_on(cfg, controller) else None)
        self._ext: ExternalForces | None = None
        self._drag: DragModel | None = None
        self.seq = 0
        self.steps = 0
        self.floor_steps = 0

    def __call__(self, t: float, ps: PlantState, plant: Plant):
        """The controller's output at t [s] (the plant's truth ``ps``); submits its setpoint."""
        observer, dt = self.observer, self.dt
        t_ref = t
        if observer is not None:
            if self.mocap is None:
                observer.reset(t, ps.p_L_ned, ps.v_L_ned, ps.q, np.cross(ps.q, ps.q_dot), plant.quat_ned_frd,
                               ps.omega_frd, plant.thrust_applied_n)
            t_cmd = self.link.next_tx(t) + self.link_latency
            t_ref = t_cmd + self.horizon_extra
            pred = observer.predict(t_ref)
            cs = predicted_control_state(pred)
            if self.load_ff is not None:
                self._ext, self._drag = self.load_ff.step(dt, pred)
        elif self.mocap is not None:
            cs = estimate_control_state(self.mocap.est_state)
        else:
            cs = truth_control_state(ps)
        ref = self.traj.sample(t_ref)
        ext = self._ext
        out = self.ctrl.update(cs, ref, dt, ext, self._drag) if ext is not None else self.ctrl.update(cs, ref, dt)
        self.steps += 1
        self.floor_steps += out.force_floor_active
        self.seq += 1
        if self.torque:
            w, u = out.torque_frd.tolist(), out.thrust_n
        else:
            w, u = out.omega_cmd_frd.tolist(), self.throttle(out.thrust_n)
        self.link.submit(t, Setpoint(self.seq, (w[0], w[1], w[2]), u))
        if observer is not None:
            observer.command(t_cmd, out.thrust_n, out.omega_cmd_frd.tolist(), out.delta_hat_frd.tolist())
        return out


_LOG_VEC = ("p_L", "p_L_ref", "a_L_ref", "p_Q", "q", "q_d", "delta_est_frd", "omega_frd", "omega_cmd_frd",
            "omega_d_frd", "torque_frd")


class Recorder:
    """The flight log: one row per control step, the plant's truth beside the controller's
    output and the reference at that time (arrays by column, ``log()``)."""

    def __init__(self, delta_true_frd: np.ndarray) -> None:
        self.cols: dict[str, list] = {k: [] for k in _LOG_VEC}
        self.cols.update(t=[], psi_att=[], thrust_n=[], R_ned_frd=[], saturated=[], delta_true_frd=[])
        self._delta_true = delta_true_frd

    def record(self, t: float, ps: PlantState, ref, out, saturated: bool) -> None:
        c = self.cols
        c["t"].append(t)
        c["p_L"].append(ps.p_L_ned)
        c["p_L_ref"].append(ref.p_ned_derivs[0])
        c["a_L_ref"].append(ref.p_ned_derivs[2])
        c["p_Q"].append(ps.p_Q_ned)
        c["q"].append(ps.q)
        c["q_d"].append(out.q_d)
        c["delta_est_frd"].append(out.delta_hat_frd)
        c["delta_true_frd"].append(self._delta_true)
        c["omega_frd"].append(ps.omega_frd)
        c["omega_cmd_frd"].append(out.omega_cmd_frd)
        c["omega_d_frd"].append(out.omega_d_frd)
        c["torque_frd"].append(out.torque_frd)
        c["psi_att"].append(out.psi_att)
        c["thrust_n"].append(out.thrust_n)
        c["R_ned_frd"].append(ps.R_ned_frd)
        c["saturated"].append(bool(saturated))

    def log(self, window_start_s: float) -> dict:
        log: dict[str, Any] = {k: np.array(v) for k, v in self.cols.items()}
        log["window_start"] = window_start_s
        return log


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
    tc, sc, imp, pc = cfg.trajectory, cfg.sim, cfg.impairments, cfg.prediction
    rng = np.random.default_rng(sc.seed)
    traj = compiled_trajectory(trajectory_from_config(cfg))  # every kind; the Lissajous sampled compiled (bit-identical)
    _, refused = plan.preflight(cfg, traj)  # geofence, thrust, tilt along the whole plan
    if refused is not None:
        return SimResult(metrics=plan.refused_metrics(cfg, controller=controller, profile=profile, reason=refused),
                         log={}, exit=refused)
    params = plant_params(cfg)
    ref0 = traj.sample(0.0)
    plant = Plant(params, start_state(cfg, params, ref0.p_ned_derivs[0], float(ref0.yaw_derivs[0])),
                  integrator=sc.integrator)
    torque = sc.control_law == "torque"
    observer = ModelObserver(ObserverParams(
        m_Q=cfg.vehicle.mass, m_L=cfg.load.mass, cable_length=cfg.cable.length,
        tau_f=cfg.vehicle.motor_time_constant, tau_omega=pc.tau_omega, alpha=pc.alpha, beta=pc.beta, gamma=pc.gamma,
        substep=pc.substep, predict_substep=pc.predict_substep)) if pc.enabled else None
    mocap = MocapPath(cfg, rng, observer) if cfg.estimation.source == "mocap" else None
    hold = (Setpoint(-1, (0.0, 0.0, 0.0), params.m_T * G) if torque
            else Setpoint(-1, (0.0, 0.0, 0.0), thrust_to_throttle(cfg)(params.m_T * G)))
    link = LinkScheduler(DelayLine(latency=imp.link_latency, jitter=imp.link_latency_jitter, loss=imp.link_loss,
                                   rng=rng), plant_rate=sc.plant_rate, link_rate=imp.link_rate, hold=hold)
    control = ControlStep(cfg, controller, traj, mocap, observer, link)
    delta_true = np.array(imp.disturbance_body, float)
    rec = Recorder(delta_true)
    judge = flight_judge(cfg, plant)
    step = plant.step_torque if torque else None
    dt = 1.0 / sc.plant_rate
    n_steps = int(round(tc.duration * sc.plant_rate))
    ctrl_every = max(1, int(round(sc.plant_rate / sc.control_rate)))
    triggered = mocap is not None and sc.mocap_triggered
    exit_reason = "completed"
    next_progress = 0.0
    saturated_steps = 0
    batch = jit.ENABLED and step is None  # quiet steps in one compiled plant call (Plant.step_rates_n)
    i = -1
    while i + 1 < n_steps:
        i += 1
        t = i * dt
        if mocap is not None:
            mocap.step(t, plant)
        run_ctrl = mocap.new_frame if triggered and mocap is not None else (i % ctrl_every == 0)
        if run_ctrl and (mocap is None or mocap.have_state):
            if mocap is not None:
                mocap.new_frame = False
            ps = plant.state(exact_tension=False)
            out = control(t, ps, plant)
            refn = traj.sample(t)
            rec.record(t, ps, refn, out, plant.saturated)
            verdict = judge(t, ps, refn.p_ned_derivs[0])
            if verdict is not None:
                exit_reason = verdict
                break
            if progress is not None and t >= next_progress:
                progress(t, tc.duration)
                next_progress += 5.0
        sp = link.step(i, t)
        if batch:  # this step and the next ones on which nothing but the plant would run
            j = i + 1
            while (j < n_steps and link.idle(j, j * dt)
                   and not (mocap.new_frame if triggered and mocap is not None else j % ctrl_every == 0)
                   and (mocap is None or mocap.idle(j * dt))):
                j += 1
            saturated_steps += plant.step_rates_n(dt, j - i, sp.w, sp.u)
            i = j - 1
            continue
        if step is not None:
            step(dt, sp.u, sp.w)
        else:
            plant.step_rates(dt, sp.w, sp.u)
        if plant.saturated:
            saturated_steps += 1
    wall = time.perf_counter() - wall0
    cpu = time.process_time() - cpu0
    log = rec.log(window_start_for(tc.kind))
    sim_t = float(log["t"][-1]) if len(log["t"]) else 0.0
    metrics = {
        "trajectory": tc.kind, "controller": controller, "profile": profile, "seed": sc.seed,
        "duration_s": sim_t, "window_start_s": window_start_for(tc.kind),
    }
    metrics.update(compute_metrics(log, window_start_s=window_start_for(tc.kind), cable_length=params.cable_length))  # the true cable: the vehicle's reference
    metrics["thrust_saturation_fraction"] = saturated_steps / max(1, i + 1)
    metrics["disturbance_true_n"] = delta_true.tolist()
    metrics["disturbance_est_n"] = control.ctrl.delta_hat_frd.tolist()
    metrics["exit"] = exit_reason
    metrics["wall_s"] = wall
    metrics["realtime_factor"] = sim_t / wall if wall > 0 else math.inf
    metrics["cpu_s"] = cpu  # process CPU time: the wall time less what other processes took
    metrics["counters"] = {
        "bad_mocap": mocap.bad if mocap else 0, "frames": mocap.frames if mocap else 0,
        "control_steps": control.steps, "saturated_steps": saturated_steps, "floor_steps": control.floor_steps,
        "mocap_dropped": mocap.sampler.dropped if mocap else 0, "link_sent": link.link.sent,
        "link_lost": link.link.lost,
    }
    return SimResult(metrics=metrics, log=log, exit=exit_reason)
