"""The real-time loop: one control step per complete mocap frame, setpoints out on the link.

Per complete frame (`MocapInput.wait_frame`, newest wins, older ones are counted as
superseded), on the main thread:

  1. the frame goes through the estimator (velocities, body rate, cable, taut check) and, in
     slung-load phases, corrects the model-based observer (companion.estimation.observer);
  2. the flight director (companion.runtime.mission) says what flies and which action to start;
  3. the controller(s) compute thrust and body rates; in slung-load phases on the state
     *predicted* to when the setpoint takes effect (now, or the next link slot, plus the link
     latency and ``prediction.horizon_extra``), as the in-process paper-lab sim does;
  4. limits (thrust, body-rate norm) and the link: `Link.submit` sends at once when the rate
     budget has a token (≤ ``link.rate_hz`` on average, latest wins, never a queue);
  5. the flight log gets state, reference, control, setpoint, timing and vehicle records.

A capture without the load (an occluded marker: `companion.mocap.input.MocapInput` hands it
over as a `VehiclePose`, one capture late) corrects the observer with the vehicle's pose alone
and steps too. Without either for two control periods the loop steps at the control rate on
its own timer, so the director's failsafes run and setpoints keep streaming. In a short outage
(the director's ``coast`` / ``coast_load`` / ``reacquire``, companion.runtime.mission_outage) the
slung-load law keeps flying on the observer's prediction, which coasts on the model with the
setpoints sent (`ModelObserver.advance`); the drag fit and the law's Δ̄ are held; when frames
return a copy of the observer re-acquires them while the law still flies the coasted one, and
at the director's re-join (from the copy's load state) the copy takes over. Link actions (arm,
offboard, disarm, autoland) block for acks, so they run on a worker thread (`_Actions`) and
report back; the loop never waits on the radio. A loop held up itself (its process stopped or
starved of CPU: no step for more than twice ``safety.mocap_timeout_s``) is reported to the director
(`FlightDirector.loop_stall`): the vehicle held the last setpoint meanwhile, so the interval is
recorded as an outage (left out of the figures, with the 2 s after it), the reference re-joins
from the load's state and Δ̄ and the drag fit are held as after a coast, and one longer than
``safety.blackout_coast_s`` takes the failsafe; on return the observer re-acquires the frames
(their gap is longer than its ``reacquire_after_s``) and the slung-load law flies on, its rate
feedforward gated by the attitude error (companion.control.slungload, ``FF_GATE_PSI``). Ctrl-C (`request_land`) lands; the loop ends
when the director exits, or with `VehicleLost` when neither link nor mocap has been heard of
for ``safety.vehicle_lost_s`` while the loop was listening (counted from its start and from the
end of a loop stall: a held-up loop heard nothing because it read nothing).
"""

from __future__ import annotations

import copy
import logging
import math
import sys
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from companion.control.quad_only import QuadOnlyController
from companion.control.slungload import SlungLoadController
from companion.control.types import ControlState
from companion.estimation.attitude_predictor import AttitudePredictor
from companion.estimation.drag import LoadForceFeedforward
from companion.estimation.estimator import StateEstimator
from companion.estimation.observer import ModelObserver, ObserverParams
from companion.estimation.types import BadSampleError, EstimatedState
from companion.mocap.assembler import VehiclePose
from companion.runtime.controller_setup import (
    drag_fit_on,
    estimate_control_state,
    predicted_control_state,
    slungload_gains,
    vehicle_model,
)
from companion.runtime.gcmode import loop_gc
from companion.runtime.mission import OUTAGE_PHASES, FlightDirector, MissionConfig, SafetyConfig, VehicleView
from companion.runtime.mission_types import Action
from companion.runtime.recorder import FlightRecorder
from companion.runtime.timing import TimingStats
from slungload_core.config import Config
from slungload_core.geometry.so3 import R_to_quat
from slungload_core.maths import G, quat_to_R

log = logging.getLogger("companion.flight")
SWITCH_INTERVAL_S = 0.0005
# a loop with no step for longer than STALL_FACTOR × safety.mocap_timeout_s (0.2 s) is a loop stall
# (module docstring). Measured (paper-lab in-process, the setpoint held mid-circle): held 0.15 s the
# law flies on by itself, 0.2 s it ran away before its feedforward gate; shorter hiccups are common
# at 3x in a loaded CI (a 0.12 s one in a flight of the suite) and are flown through as before
STALL_FACTOR = 2.0


class VehicleLost(RuntimeError):
    """Neither the link nor the mocap has been heard of for too long."""


@dataclass(slots=True)
class FlightResult:
    exit: str
    track_t0: float | None
    track_t1: float | None
    counters: dict
    timing: dict
    events: list = field(default_factory=list)
    delta_hat_frd: list = field(default_factory=list)
    t_end: float = 0.0  # [s] companion clock when the loop ended
    outages: list = field(default_factory=list)  # [[start, end], ...] [s] companion clock (FlightDirector.outages)


class _Actions:
    """Runs one blocking link action at a time on a worker thread; results are polled."""

    def __init__(self, link) -> None:
        self.link = link
        self._thread: threading.Thread | None = None
        self._result: tuple[Action, bool, str] | None = None
        self._lock = threading.Lock()

    def start(self, name: Action) -> None:
        if self._thread is not None and self._thread.is_alive():
            raise RuntimeError(f"action {str(name)!r} requested while another runs")
        self._thread = threading.Thread(target=self._run, args=(name,), name=f"link-{name}", daemon=True)
        self._thread.start()

    def _run(self, name: Action) -> None:
        try:
            if name == "offboard":
                self.link.start_offboard()
            elif name == "arm":
                self.link.arm()
            elif name == "disarm":
                self.link.disarm()
            elif name == "autoland":
                self.link.set_mode("land")
            else:
                raise ValueError(f"unknown action {str(name)!r}")
            res = (name, True, "")
        except Exception as exc:  # noqa: BLE001 - reported to the director, which decides
            res = (name, False, str(exc))
        with self._lock:
            self._result = res

    def poll(self) -> tuple[Action, bool, str] | None:
        with self._lock:
            r, self._result = self._result, None
        return r


def _finite(*vals: float) -> bool:
    return all(math.isfinite(v) for v in vals)


class Flight:
    """One mission (see module docstring). ``link``: a companion.link Link (connected);
    ``mocap``: a companion.mocap.input.MocapInput; ``flightlog``: a FlightLog or None;
    ``clock``: the companion clock (companion.runtime.clock.ScaledClock)."""

    def __init__(self, cfg: Config, trajectory, *, link, mocap, clock, flightlog=None,
                 mission: MissionConfig = MissionConfig(), safety: SafetyConfig = SafetyConfig(),
                 link_latency_s: float = 0.010, progress=None, abort=None) -> None:
        self.cfg, self.link, self.mocap, self.clock, self.flog = cfg, link, mocap, clock, flightlog
        self.safety = safety
        self.model = vehicle_model(cfg)
        gains = slungload_gains(cfg)
        self.slung = SlungLoadController(self.model, gains, law="rate", drag_model=drag_fit_on(cfg))
        # the load's drag and the wind, fitted in flight from the observer (companion.estimation.drag)
        self.load_ff = LoadForceFeedforward(self.model, cfg.prediction.force_max) if drag_fit_on(cfg) else None
        qo = cfg.quad_only
        self.vctrl = QuadOnlyController(self.model, gains, k_x=qo.k_x, k_v=qo.k_v, k_R=qo.k_R, k_omega_b=qo.k_omega_b,
                                        k_i=qo.k_i, i_max=qo.i_max, law="rate")
        self.vctrl.ref_is_vehicle = True
        self.director = FlightDirector(self.model, trajectory, mission, safety)
        self.director.ground_z_ned = cfg.world.ground_z_ned
        self.director.landing_gear_m = cfg.world.landing_gear_height
        est_c = cfg.estimation
        self.estimator = StateEstimator(cable_length=cfg.cable.length, vel_filter=est_c.vel_filter,
                                        lowpass_cutoff_hz=est_c.lowpass_cutoff_hz, accel_sigma=est_c.accel_sigma,
                                        pos_sigma=max(cfg.impairments.mocap_pos_noise, 5e-4))
        pc = cfg.prediction
        self.observer = ModelObserver(ObserverParams(
            m_Q=cfg.vehicle.mass, m_L=cfg.load.mass, cable_length=cfg.cable.length,
            tau_f=cfg.vehicle.motor_time_constant, tau_omega=pc.tau_omega, alpha=pc.alpha, beta=pc.beta,
            gamma=pc.gamma, substep=pc.substep, predict_substep=pc.predict_substep,
            reacquire_after_s=safety.mocap_timeout_s))
        self.mocap_max_age = cfg.mocap.max_age  # [s] a frame captured earlier than now − this is never taken
        self.observer_on = False
        self._shadow: ModelObserver | None = None  # re-acquiring after a coast (see _on_frame)
        self.horizon_extra = pc.horizon_extra if pc.enabled else 0.0
        self.predict = pc.enabled
        # the vehicle-only law's attitude over the same horizon (companion.estimation.attitude_predictor)
        self.att_pred = AttitudePredictor(pc.tau_omega, pc.predict_substep) if pc.enabled else None
        self.link_latency = link_latency_s
        self.dt_ctrl = 1.0 / cfg.sim.control_rate
        self.actions = _Actions(link)
        self.timing = TimingStats()
        self.counters = {"frames": 0, "bad_frames": 0, "steps": 0, "timer_steps": 0, "sent": 0, "not_sent": 0,
                         "clamped_thrust": 0, "clamped_rate": 0, "non_finite_cmd": 0}
        self.est: EstimatedState | None = None
        self._last_frame_t: float | None = None
        self._last_pose_t: float | None = None  # [s] capture time of the newest vehicle pose (any frame)
        self._t_step: float | None = None  # [s] the previous control step
        self._stall_grace_until = -math.inf  # [s] no vehicle-lost verdict before (the loop start, a stall)
        self.rejoin_s = mission.rejoin_s
        self._adapt_hold_until = -math.inf  # [s] until then the law's Δ̄ (14) is held (an outage)
        self._last_thrust = self.model.m_T * G
        self._stop_requests = 0
        self._stop_lock = threading.Lock()
        self._pending_stop: str | None = None
        self._progress = progress
        self._abort = abort
        from companion.link.thrust import ThrustCurve

        self.rec = FlightRecorder(flightlog, ThrustCurve.from_config(cfg),
                                  frame_bytes=64 if cfg.link.signing_key_file else 51)
        self._last_phase = ""

    # ---- control from other threads (signal handlers) -----------------------------------------
    def request_land(self, reason: str = "interrupted") -> None:
        with self._stop_lock:
            self._pending_stop = reason

    # ---- the loop ---------------------------------------------------------------------------
    def run(self) -> FlightResult:
        """Fly until the director exits. The GIL switch interval drops from 5 ms to
        ``SWITCH_INTERVAL_S`` meanwhile: the loop shares the interpreter with the zenoh callback,
        the MAVLink receiver and the log writer threads, and with the default a frame that arrives
        while one of them runs may wait up to 5 ms for the loop to get the GIL back."""
        old = sys.getswitchinterval()
        sys.setswitchinterval(SWITCH_INTERVAL_S)
        try:
            with loop_gc():
                return self._run()
        finally:
            sys.setswitchinterval(old)

    def _run(self) -> FlightResult:
        d = self.director
        clock = self.clock
        late = 2.0 * self.dt_ctrl  # no pose for this long: step on the timer, each control period
        # vehicle lost counts the silence from the loop's start: what arrived before it (during
        # loop_gc's collection: 60-120 ms wall in a long-lived process, 1 s simulated at 10x) was
        # not read yet, and a first step judged on those ages read "vehicle lost" on the ground
        self._stall_grace_until = clock() + self.safety.vehicle_lost_s
        while d.exit is None:
            wait = self.dt_ctrl if self._pose_age(clock()) > late else late
            got = self.mocap.wait_frame(clock.wall(wait), vehicle_only=True)
            t = clock()
            if got is not None:
                frame, t_arrival = got
                if isinstance(frame, VehiclePose):
                    self._on_pose(frame)
                else:
                    self._on_frame(frame)
                self._step(t, t_arrival)
            else:
                self.counters["timer_steps"] += 1
                self._step(t, None)
            self._check_vehicle_lost(t)
            if self._abort is not None and self.counters["steps"] % 10 == 0:
                why = self._abort()
                if why:
                    d.finish(t, why)
        self.flush_log()
        self.counters["observer_vehicle_frames"] = self.observer.vehicle_frames
        self.counters["observer_reacquired"] = self.observer.reacquired
        return FlightResult(d.exit, d.track_t0, d.track_t1, dict(self.counters), self.timing.summary(), list(d.events),
                            self.slung.delta_hat_frd.tolist(), clock(), [list(o) for o in d.outages])

    def _mocap_age(self, t: float) -> float:
        return math.inf if self._last_frame_t is None else t - self._last_frame_t

    def _pose_age(self, t: float) -> float:
        """[s] since the newest vehicle pose (a complete frame or a vehicle-only one)."""
        return math.inf if self._last_pose_t is None else t - self._last_pose_t

    def _on_frame(self, frame) -> None:
        try:
            self.est = self.estimator.update(frame)
        except BadSampleError as exc:
            self.counters["bad_frames"] += 1
            log.debug("frame rejected by the estimator: %s", exc)
            return
        self.counters["frames"] += 1
        self._last_frame_t = frame.t_capture
        self._last_pose_t = max(frame.t_capture, self._last_pose_t or -math.inf)
        if self.observer_on:
            obs = self.observer
            if self._last_phase in OUTAGE_PHASES:
                # frames back after a coast: a copy of the coasting observer re-acquires them
                # (ModelObserver's growing-memory start) while the law keeps flying the coasted
                # model; the director re-joins from the copy's state, which then takes over
                if self._shadow is None:
                    self._shadow = copy.deepcopy(self.observer)
                obs = self._shadow
            n = obs.reacquired
            obs.correct(frame.t_capture, frame.p_quad_ned, frame.quat_ned_frd, frame.p_load_ned)
            if obs.reacquired != n:
                self._reacquire_event(obs)

    def _reacquire_event(self, obs: ModelObserver) -> None:
        if obs.last_reacquire is None:  # set whenever `reacquired` counts one
            return
        t, e_L, e_q, e_R = obs.last_reacquire
        parts = [f"{name} {fmt(v)}" for name, v, fmt in (
            ("load", e_L, lambda v: f"{v * 100:.1f} cm"), ("cable", e_q, lambda v: f"{math.degrees(v):.1f} deg"),
            ("attitude", e_R, lambda v: f"{math.degrees(v):.1f} deg")) if v is not None]
        self.director.event(t, "reacquire", "the model was off by " + ", ".join(parts))

    def _on_pose(self, pose: VehiclePose) -> None:
        """A vehicle pose without the load: the observer's vehicle-only correction."""
        self.counters["vehicle_poses"] = self.counters.get("vehicle_poses", 0) + 1
        if self._last_pose_t is not None and pose.t_capture <= self._last_pose_t:
            return
        self._last_pose_t = pose.t_capture
        if self.observer_on:
            n = self.observer.reacquired
            self.observer.correct_vehicle(pose.t_capture, pose.p_quad_ned, pose.quat_ned_frd)
            if self.observer.reacquired != n:
                self._reacquire_event(self.observer)

    def _observers(self):
        """The observer and, while one re-acquires after a coast, its copy (both get the setpoints)."""
        return (self.observer,) if self._shadow is None else (self.observer, self._shadow)

    def _load_now(self, t: float):
        """(p_L_ned, v_L_ned, q, omega_L_ned) of the load at ``t`` from the observer (the
        director's re-join), or None with the observer off."""
        if not self.observer_on:
            return None
        pred = (self._shadow or self.observer).predict(t)
        return pred.p_L_ned, pred.v_L_ned, pred.q, pred.omega_L_ned

    def _vehicle_view(self) -> VehicleView:
        st = self._st = self.link.status()  # one snapshot per step (also for the checks below)
        return VehicleView(link_alive=st.link_alive, armed=st.armed, offboard=st.mode in ("offboard", "guided_nogps"),
                           mode=st.mode)

    def _step(self, t: float, t_arrival: float | None) -> None:
        t_start = time.perf_counter()
        d = self.director
        with self._stop_lock:
            stop, self._pending_stop = self._pending_stop, None
        if stop is not None:
            d.request_land(t, stop)
        res = self.actions.poll()
        if res is not None:
            d.action_result(t, *res)
        if self._t_step is not None and t - self._t_step > STALL_FACTOR * self.safety.mocap_timeout_s:
            d.loop_stall(self._t_step, t)  # this loop was held up (stopped, starved): module docstring
            self._stall_grace_until = t + self.safety.vehicle_lost_s  # silence counts from when it listens again
            if self.observer_on:  # as after a coast: the drag fit restarts, Δ̄ (14) held over the re-join
                if self.load_ff is not None:
                    self.load_ff.restart()
                self._adapt_hold_until = t + self.rejoin_s
        self._t_step = t
        view = self._vehicle_view()
        age = self._mocap_age(t)
        est = self.est  # the director judges freshness from the age
        dem = d.step(t, est, view, age, pose_age_s=self._pose_age(t), load_now=lambda: self._load_now(t))
        if self._shadow is not None and dem.phase not in ("reacquire",):
            if dem.phase not in OUTAGE_PHASES:  # re-joined: the re-acquired observer takes over
                self.observer = self._shadow
            self._shadow = None  # (or lost again before the re-join: a fresh copy next time)
        if dem.phase in OUTAGE_PHASES and self.observer_on:
            # coast: the filter's own state forward on the model (a frame captured before
            # t − max_age is never taken), the drag fit held until the biases re-converge, and
            # the law's disturbance estimate (14) held through the coast and the re-join
            self.observer.advance(t - self.mocap_max_age)
            if self.load_ff is not None:
                self.load_ff.restart()
            self._adapt_hold_until = t + self.rejoin_s
        if dem.action is not None:
            self.actions.start(dem.action)
        if dem.phase != self._last_phase:
            self._last_phase = dem.phase
            if self._progress is not None:
                self._progress(t, dem.phase)
        self.counters["steps"] += 1
        if dem.mode == "none":
            self._log_events()
            return
        if dem.seed == "slungload":
            self._seed_slung(t)
        elif dem.seed == "vehicle":
            self._seed_vehicle()
        if dem.mode == "level":
            self._level(t, dem)
            return
        sends = self.link.will_send(t)
        t_eff = (t if sends else t + 1.0 / max(self.link_rate(), 1e-6)) + self.link_latency
        cmd = self._command(t, t_eff, dem, est)
        if cmd is None:
            return
        w, thrust_n, out = cmd
        thrust_n, w = self._limit(thrust_n, w)
        t_ready = time.perf_counter()
        sent = self.link.submit(t, w, thrust_n)
        t_sent = time.perf_counter()
        self.counters["sent" if sent else "not_sent"] += 1
        if sent and self.observer_on:
            for obs in self._observers():
                obs.command(t_eff, thrust_n, list(w), self.slung.delta_hat_frd.tolist())
        if sent and self.att_pred is not None:
            self.att_pred.command(t_eff, w)
        self._last_thrust = thrust_n
        compute = t_sent - t_start
        a2s = None if t_arrival is None else (self.clock() - t_arrival) / self.clock.scale  # wall s
        self.timing.add(t, compute, a2s if sent else None, sent, age_s=(t_sent - t_ready) if sent else None)
        self._log(t, dem, est, out, w, thrust_n, sent, compute, a2s)

    def link_rate(self) -> float:
        return getattr(self.link, "rate_hz", 45.0)

    def _seed_slung(self, t: float) -> None:
        """Hand-over: observer from the estimate, Δ̄ from the vehicle controller's integral."""
        e = self.est
        if e is None:
            raise ValueError("hand-over to the slung-load law: expected a state estimate, got none yet")
        R = e.R_ned_frd
        I = np.array(self.vctrl.integral_ned)
        delta_ned = self.model.m_T * self.cfg.quad_only.k_i * I
        self.slung.reset(R.T @ delta_ned)
        quat = R_to_quat(R)
        self.observer.reset(e.t, e.p_L_ned, e.v_L_ned, e.q_ned, e.omega_L_ned, quat, e.omega_frd, self._last_thrust)
        self.observer_on = True
        if self.load_ff is not None:
            self.load_ff.restart()

    def _seed_vehicle(self) -> None:
        """Release: the vehicle controller's integral from Δ̄ (the reverse of `_seed_slung`)."""
        e = self.est
        k_i = self.cfg.quad_only.k_i
        if e is not None and k_i > 0:
            d_ned = e.R_ned_frd @ self.slung.delta_hat_frd
            self.vctrl.set_integral(d_ned / (self.model.m_T * k_i))

    def _command(self, t, t_eff, dem, est):
        if dem.mode == "idle":
            return (0.0, 0.0, 0.0), 0.0, None
        out_v = out_s = None
        if dem.mode in ("vehicle", "blend"):
            self.vctrl.mass_ff = dem.mass_ff
            if self.att_pred is not None:
                t_v = t_eff + self.horizon_extra
                out_v = self.vctrl.update(self._vehicle_prediction(est, t_v), dem.ref_vehicle.sample(t_v), self.dt_ctrl)
            else:
                out_v = self.vctrl.update(estimate_control_state(est), dem.ref_vehicle.sample(t), self.dt_ctrl)
        if dem.mode in ("slungload", "blend"):
            t_ref = t_eff + self.horizon_extra
            ext = drag = None
            if self.predict:
                pred = self.observer.predict(t_ref)
                cs = predicted_control_state(pred)
                if self.load_ff is not None:
                    ext, drag = self.load_ff.step(self.dt_ctrl, pred)
            else:
                cs = estimate_control_state(est)
            # dt = 0 holds the law's adaptation (Δ̄ of (14), ĉ_Q: the only uses of dt in it)
            # through a coast and its re-join: coasting, the law's errors are the model's own
            # prediction against the reference (nothing about the disturbance), and the first
            # second back carries the re-acquisition's transient (measured with a position-only
            # re-join, SITL circle, 0.5 s blackout: Δ̄_x moved 0.07 N in 0.5 s)
            dt_adapt = 0.0 if t < self._adapt_hold_until else self.dt_ctrl
            out_s = self.slung.update(cs, dem.ref_load.sample(t_ref if self.predict else t), dt_adapt, ext, drag)
        if out_v is not None and out_s is not None:
            b = dem.blend
            w = tuple((1 - b) * a + b * c
                      for a, c in zip(out_v.omega_cmd_frd.tolist(), out_s.omega_cmd_frd.tolist(), strict=True))
            return w, (1 - b) * out_v.thrust_n + b * out_s.thrust_n, out_s
        out = out_v if out_v is not None else out_s
        return tuple(out.omega_cmd_frd.tolist()), out.thrust_n, out

    def _vehicle_prediction(self, est: EstimatedState, t_ref: float) -> ControlState:
        """The estimate carried from its capture stamp to ``t_ref`` [s] for the vehicle-only law:
        the attitude and body rate by the rate commands sent (`AttitudePredictor`), the positions
        by their velocities (companion.estimation.attitude_predictor, module docstring)."""
        assert self.att_pred is not None
        dt = max(0.0, t_ref - float(est.t))
        quat, omega = self.att_pred.predict(float(est.t), R_to_quat(est.R_ned_frd), est.omega_frd.tolist(), t_ref)
        R = quat_to_R(quat)
        pL, vL, pQ, vQ = (a.tolist() for a in (est.p_L_ned, est.v_L_ned, est.p_Q_ned, est.v_Q_ned))
        return ControlState.from_floats(t_ref, [pL[i] + vL[i] * dt for i in range(3)], vL, est.q_ned.tolist(),
                                        est.omega_L_ned.tolist(), [list(r) for r in R], list(omega),
                                        [pQ[i] + vQ[i] * dt for i in range(3)], vQ)

    def _level(self, t: float, dem) -> None:
        """Mocap lost: level attitude at the last heading, hover thrust for the carried mass
        plus the vertical part of the learned disturbance (an attitude setpoint: without mocap
        the companion cannot close the attitude loop; the autopilot's own estimator can)."""
        e = self.est
        if dem.ref_load is not None:
            yaw = float(dem.ref_load.sample(t).yaw_derivs[0])
        else:
            yaw = 0.0 if e is None else math.atan2(float(e.R_ned_frd[1, 0]), float(e.R_ned_frd[0, 0]))
        q = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        thrust = dem.mass_ff * G + float(self.slung.delta_hat_frd[2] if self.observer_on else 0.0)
        thrust = min(self.safety.thrust_max_n, max(self.safety.thrust_min_n, thrust))
        sent = self.link.submit_attitude(t, q, thrust)
        if sent and self.att_pred is not None:  # rates it does not know: the held ω, not a stale command
            self.att_pred.clear()
        if sent and self.observer_on:  # the autopilot levels with rates we do not know: model 0
            for obs in self._observers():
                obs.command(t + self.link_latency, thrust, [0.0, 0.0, 0.0], self.slung.delta_hat_frd.tolist())
        self.counters["sent" if sent else "not_sent"] += 1
        self.counters["level_steps"] = self.counters.get("level_steps", 0) + 1
        self._log_events()

    def _limit(self, thrust_n: float, w):
        s = self.safety
        if not _finite(thrust_n, *w):
            self.counters["non_finite_cmd"] += 1
            return self.model.m_T * G, (0.0, 0.0, 0.0)
        if thrust_n > s.thrust_max_n or thrust_n < s.thrust_min_n:
            self.counters["clamped_thrust"] += 1
            thrust_n = min(s.thrust_max_n, max(s.thrust_min_n, thrust_n))
        n = math.sqrt(w[0] ** 2 + w[1] ** 2 + w[2] ** 2)
        if n > s.max_rate_rad_s:
            self.counters["clamped_rate"] += 1
            w = tuple(v * s.max_rate_rad_s / n for v in w)
        return thrust_n, w

    def _check_vehicle_lost(self, t: float) -> None:
        st = self._st
        lost = self.safety.vehicle_lost_s
        if t < self._stall_grace_until:  # this loop, not the vehicle, was gone: its ages are stale
            return
        if self._pose_age(t) > lost and st.heartbeat_age_s > lost:
            self.director.event(t, "vehicle_lost", "no heartbeat and no mocap")
            raise VehicleLost(f"vehicle lost: no heartbeat for {st.heartbeat_age_s:.1f} s and no mocap for "
                              f"{min(self._mocap_age(t), 1e3):.1f} s (autopilot or sim-bridge gone?)")
        # geofence, tilt, ground contact, load error: the director's exit rules (runtime.exits)

    # ---- logging ----------------------------------------------------------------------------
    def _log_events(self) -> None:
        self.rec.events(self.director.events)

    def _log(self, t, dem, est, out, w, thrust_n, sent, compute, a2s) -> None:
        self._log_events()
        self.rec.step(t, dem, est, out, w, thrust_n, sent, seq=self.counters["steps"], compute_s=compute, a2s=a2s,
                      period_s=self.timing.last_period, overrun=compute > self.dt_ctrl,
                      frame_age_s=self._mocap_age(t) if self._last_frame_t is not None else None)
        if self.counters["steps"] % 10 == 0:
            self.rec.vehicle(t, self._st)

    def flush_log(self) -> None:
        """Write what the log still lacks (events, the last vehicle record)."""
        self.rec.vehicle(self.clock(), self.link.status())
        self._log_events()
