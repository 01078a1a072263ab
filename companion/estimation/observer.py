"""Model-based observer and latency predictor for the slung-load vehicle (pure: no clocks).

Why: the control step must act on the state at the time its setpoint takes effect, not at
the mocap capture stamp. Mocap age (~5 ms), the 45 Hz link hold (0–22 ms) and the link
latency (~10 ms) add up to tens of milliseconds, and gains that are stable without them are
not with them (DESIGN.md §5). The same model that predicts also filters: velocities come from
the dynamics driven by the setpoints already sent, corrected by mocap positions, instead of
from differentiating noisy positions alone (which the feedforward jets amplify).

Model (taut cable, attachment at the CoM; DESIGN.md §4 eqs (2)–(6)):
  F = −f R e3 + R Δ̄,  v̇_L = g e3 + (q·F − m_Qℓ‖ω_L‖²) q / m_T,  ω̇_L = −q × F / (m_Qℓ),
  q̇ = ω_L × q,  Ṙ = R[ω]^,  ḟ = (f_cmd − f)/τ_f,  ω̇ = (ω_cmd − ω)/τ_ω,
with the commands (f_cmd, ω_cmd) each taking effect when it reaches the vehicle, Δ̄ the
controller's disturbance estimate, and τ_f, τ_ω first-order stand-ins for the motors and the
autopilot's rate loop (`ModelObserver._propagate`: the step grid, the input model, the taut-cable
model and the integration scheme, each with its derivation). Semi-implicit Euler at ``substep``
[s] between frames and at ``predict_substep`` over the prediction horizon, pure Python floats. Measured (paper-lab,
in-process, two seeds): the prediction at 10 ms steps flies as well as at 5 ms (circle
0.52–0.55 cm, Lissajous 0.42–0.43 cm) for half the cost, while 10 ms steps *between frames*
(the filter's own model) cost 0.2 cm on the circle.

Correction at each mocap frame (a fixed-gain α–β filter on the model's prediction): with the
innovation of the load position e = x_L,meas − x_L and of the cable direction
d = q_meas − q (tangent), the attitude r = log(Rᵀ R_meas), and T the time since the last frame:
  x_L += α e,  v_L += (β/T) e,  q ← normalize(q + α d),  ω_L += (β/T) q × d,
  R ← R exp(α r),  ω += (β/T) r,
and model-error biases (α–β–γ): an acceleration bias b_L of the load and an angular-acceleration
bias b_ω of the cable, added to v̇_L and ω̇_L in the model, with b_L += (γ/T²) e and
b_ω += (γ/T²) q × d. Without them a model error (a thrust 10 % weaker than believed, an
unconverged Δ̄) leaves a steady velocity bias of (model error)·T/β in the estimate.

Outages (issue #9 item 4; the flight director decides how long they may last):
  * no frame at all (a mocap blackout): the model coasts on the setpoints already sent, the
    biases included; `advance` moves the filter's own state forward with ``substep`` so that
    `predict` stays a short propagation (up to ``t − mocap.max_age``: a frame captured after
    that can still arrive and must not be older than the state).
  * the load marker alone missing (`correct_vehicle`): the vehicle's pose still corrects the
    attitude as above, and its position the whole system — with e_Q = x_Q,meas − (x_L − ℓ q),
    x_L += α e_Q, v_L += (β/T) e_Q, b_L += (γ/T²) e_Q, cable q, ω_L and b_ω left to the model:
    one position cannot tell a load displacement from a cable swing, and the model's swing
    (driven by the measured attitude and the setpoints) is the better guess for a few seconds.
    Without the b_L term a model error that changes meanwhile leaves the velocity biased by
    (error)·T/β, and the law flies that bias: measured (SITL circle, 2 s occlusion, 3 flights
    each) the load drifted to 3.0, 3.6 and 12.3 cm off its reference with it held, 2.0–2.5 cm
    with it adapting.
  * re-acquisition: a measurement more than ``reacquire_after_s`` after the last one of the
    same kind (any pose for the attitude — and, without the load, the whole-system shift —, a
    complete frame for the load and cable) restarts that part of the filter as a growing-memory
    α–β filter: α = 1, β = 0 on the first (after a coast the model may be centimetres off, and
    seven frames of α = 0.3 would show the controller a state sliding across them), then
    α_k = 2(2k − 1)/(k(k + 1)), β_k = 6/(k(k + 1)) on the k-th (a least-squares fit of the
    position and velocity offsets to the k measurements since the gap, the model carrying the
    known motion) until they reach the fixed α, β (k ≈ 11 for 0.3, 0.05); the biases hold
    meanwhile, and T in the gains is the time since that kind of measurement (the gap on the
    first), so a gap does not become a velocity kick. With 0.5 mm mocap noise at 100 Hz the
    load's velocity is within ~1 cm/s after eight frames; the fixed gains' own transient (poles
    0.84 per frame) takes ~13 frames to 10 %.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from companion.estimation import observer_kernel
from slungload_core import jit
from slungload_core.maths import (
    G,
    quat_angle,
    quat_conj,
    quat_exp,
    quat_log,
    quat_mul,
    quat_to_R,
    quat_to_R9,
    quat_unit,
)


@dataclass(frozen=True, slots=True)
class ObserverParams:
    """m_Q, m_L [kg], cable_length [m]; tau_f, tau_omega [s] actuator stand-ins; alpha, beta
    beta, gamma the correction gains (0 < alpha ≤ 1, 0 ≤ beta, gamma < 1); substep [s] of the
    model integration between frames, predict_substep [s] over the prediction horizon."""

    m_Q: float
    m_L: float
    cable_length: float
    tau_f: float = 0.03
    tau_omega: float = 0.03
    alpha: float = 0.3
    beta: float = 0.05
    gamma: float = 0.005
    substep: float = 0.002
    predict_substep: float = 0.002
    reacquire_after_s: float = math.inf  # [s] a gap longer than this → α = 1 on the next measurement

    def __post_init__(self) -> None:
        if not (0.0 < self.alpha <= 1.0 and 0.0 <= self.beta < 1.0):
            raise ValueError(f"observer gains need 0 < alpha <= 1, 0 <= beta < 1, got {self.alpha}, {self.beta}")
        for name in ("m_Q", "m_L", "cable_length", "substep", "predict_substep", "reacquire_after_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ObserverParams.{name} must be > 0, got {getattr(self, name)}")


@dataclass(frozen=True, slots=True)
class PredictedState:
    """Observer state at t [s]: load x_L, v_L, cable q, ω_L (NED), attitude quaternion
    (w, x, y, z) NED←FRD, modelled body rate ω [rad/s, FRD], vehicle position / velocity, and
    the model-error biases b_L, b_ω (companion.control.external turns them into forces)."""

    t: float
    p_L_ned: tuple
    v_L_ned: tuple
    q: tuple
    omega_L_ned: tuple
    quat_ned_frd: tuple
    omega_frd: tuple
    p_Q_ned: tuple
    v_Q_ned: tuple
    accel_bias_ned: tuple = (0.0, 0.0, 0.0)  # b_L [m/s², NED]: the load acceleration the model misses
    cable_bias_ned: tuple = (0.0, 0.0, 0.0)  # b_ω [rad/s², NED]: the cable angular acceleration it misses

    def R_rows(self) -> tuple:
        """R_ned_frd as three row tuples of floats."""
        return quat_to_R(self.quat_ned_frd)


class ModelObserver:
    """See the module docstring. Feed ``command`` with every setpoint when it is created
    (with the time it takes effect at the vehicle), ``correct`` with every mocap frame
    (``correct_vehicle`` with a vehicle pose whose load marker was missing), and call
    ``predict(t)`` for the state at the time the next setpoint takes effect. Counters:
    ``frames``, ``vehicle_frames``, ``reacquired`` (measurements that took α = 1);
    ``last_reacquire``: (t, load position [m], cable direction [rad], attitude [rad]) how far
    the model was off at the last re-acquisition (None for a part not re-acquired)."""

    def __init__(self, p: ObserverParams) -> None:
        self.p = p
        self._cmds: deque = deque(maxlen=128)  # (t_effective, f_cmd, wx, wy, wz), increasing t
        self._s: list | None = None  # [t, x(3), v(3), q(3), wL(3), quat(4), w(3), f, bL(3), bw(3)]
        self._delta = (0.0, 0.0, 0.0)
        self._t_corr = self._t_load = -math.inf  # [s] last correction by any pose / with the load
        self._k_load = self._k_pose = 0  # measurements since a re-acquisition (0: none running)
        self.frames = self.vehicle_frames = self.reacquired = 0
        self.last_reacquire: tuple | None = None
        if jit.ENABLED:  # load (or compile) the kernel now, not in the control loop
            observer_kernel.warm()

    @property
    def initialised(self) -> bool:
        return self._s is not None

    def command(self, t_effective: float, thrust_n: float, omega_cmd_frd, delta_hat_frd) -> None:
        """A setpoint that reaches the vehicle at ``t_effective`` [s]."""
        w = omega_cmd_frd
        c = self._cmds
        while c and c[-1][0] >= t_effective:  # a later-computed setpoint supersedes queued ones
            c.pop()
        c.append((t_effective, float(thrust_n), float(w[0]), float(w[1]), float(w[2])))
        self._delta = (float(delta_hat_frd[0]), float(delta_hat_frd[1]), float(delta_hat_frd[2]))

    def reset(self, t: float, p_L_ned, v_L_ned, q, omega_L_ned, quat_ned_frd, omega_frd, thrust_n: float) -> None:
        """Set the state directly (first frame, or the plant's truth in a truth-fed sim)."""
        self._s = [float(t), *map(float, p_L_ned), *map(float, v_L_ned), *map(float, q),
                   *map(float, omega_L_ned), *map(float, quat_ned_frd), *map(float, omega_frd), float(thrust_n),
                   0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        self._t_corr = self._t_load = float(t)
        self._k_load = self._k_pose = 0

    @property
    def t_state(self) -> float:
        """[s] the time the filter's own state is at (last correction or `advance`)."""
        return -math.inf if self._s is None else self._s[0]

    def advance(self, t: float) -> None:
        """Coast: propagate the filter state to ``t`` [s] on the model and the commands, no
        correction (module docstring, outages); no-op before the first frame or if ``t`` is not
        later than the state."""
        if self._s is not None and t > self._s[0]:
            self._s = self._propagate(self._s, t, self.p.substep)

    def correct(self, t_capture: float, p_quad_ned, quat_ned_frd, p_load_ned) -> None:
        """Propagate to ``t_capture`` and blend in one mocap frame (module docstring)."""
        self.frames += 1
        pl = [float(v) for v in p_load_ned]
        pq = [float(v) for v in p_quad_ned]
        qm = [pl[i] - pq[i] for i in range(3)]
        n = math.sqrt(qm[0] ** 2 + qm[1] ** 2 + qm[2] ** 2)
        qm = [v / n for v in qm]
        qw = [float(v) for v in quat_ned_frd]
        s = self._s
        if s is None or t_capture <= s[0]:
            if s is None:
                m_T = self.p.m_Q + self.p.m_L
                self.reset(t_capture, pl, (0.0, 0.0, 0.0), qm, (0.0, 0.0, 0.0), qw, (0.0, 0.0, 0.0), m_T * G)
            return
        T = t_capture - self._t_load  # the load's terms: since the last frame with the load
        T_att = t_capture - self._t_corr
        s = self._propagate(s, t_capture, self.p.substep)
        self._k_load = self._count(self._k_load, T)
        self._k_pose = self._count(self._k_pose, T_att)
        if self._k_load == 1 or self._k_pose == 1:
            self.reacquired += 1
            self.last_reacquire = (t_capture, math.dist(pl, s[1:4]) if self._k_load == 1 else None,
                                   math.acos(max(-1.0, min(1.0, sum(qm[i] * s[7 + i] for i in range(3)))))
                                   if self._k_load == 1 else None,
                                   quat_angle(s[13:17], qw) if self._k_pose == 1 else None)
        a, b, bias = self._gains(self._k_load)
        if a == self.p.alpha:
            self._k_load = 0
        kb = b / T
        kg = self.p.gamma / (T * T) if bias else 0.0
        for i in range(3):
            e = pl[i] - s[1 + i]
            s[1 + i] += a * e
            s[4 + i] += kb * e
            s[21 + i] += kg * e
        q = s[7:10]
        d = [qm[i] - q[i] for i in range(3)]
        c = d[0] * q[0] + d[1] * q[1] + d[2] * q[2]
        d = [d[i] - c * q[i] for i in range(3)]
        qn = [q[i] + a * d[i] for i in range(3)]
        nn = math.sqrt(qn[0] ** 2 + qn[1] ** 2 + qn[2] ** 2)
        s[7:10] = [v / nn for v in qn]
        qd = (q[1] * d[2] - q[2] * d[1], q[2] * d[0] - q[0] * d[2], q[0] * d[1] - q[1] * d[0])
        for i in range(3):
            s[10 + i] += kb * qd[i]
            s[24 + i] += kg * qd[i]
        q = s[7:10]
        c = s[10] * q[0] + s[11] * q[1] + s[12] * q[2]
        s[10] -= c * q[0]
        s[11] -= c * q[1]
        s[12] -= c * q[2]
        self._correct_attitude(s, qw, T_att)
        self._s = s
        self._t_corr = self._t_load = t_capture

    def correct_vehicle(self, t_capture: float, p_quad_ned, quat_ned_frd) -> None:
        """Propagate to ``t_capture`` and blend in a vehicle pose without the load (the load
        marker occluded): attitude as in `correct`, the vehicle position shifts the whole
        system (module docstring, outages). Ignored before the first complete frame."""
        s = self._s
        if s is None or t_capture <= s[0]:
            return
        self.vehicle_frames += 1
        T = t_capture - self._t_corr
        s = self._propagate(s, t_capture, self.p.substep)
        qw = [float(v) for v in quat_ned_frd]
        self._k_pose = self._count(self._k_pose, T)
        if self._k_pose == 1:
            self.reacquired += 1
            self.last_reacquire = (t_capture, None, None, quat_angle(s[13:17], qw))
        a, b, bias = self._gains(self._k_pose)
        kb = b / T
        kg = self.p.gamma / (T * T) if bias else 0.0
        ell = self.p.cable_length
        for i in range(3):
            e = float(p_quad_ned[i]) - (s[1 + i] - ell * s[7 + i])
            s[1 + i] += a * e
            s[4 + i] += kb * e
            s[21 + i] += kg * e
        self._correct_attitude(s, qw, T)
        self._s = s
        self._t_corr = t_capture

    def _count(self, k: int, gap: float) -> int:
        """Measurements since the last re-acquisition: 1 after a gap > ``reacquire_after_s``, then
        counting up while `_gains` is still on its schedule (0 once back on the fixed gains)."""
        if gap > self.p.reacquire_after_s:
            return 1
        return k + 1 if k > 0 else 0

    def _gains(self, k: int) -> tuple[float, float, bool]:
        """(α, β, biases adapt) for the k-th measurement of a re-acquisition (module docstring):
        α = 1, β = 0 on the first, then the growing-memory α–β gains α_k = 2(2k − 1)/(k(k + 1)),
        β_k = 6/(k(k + 1)) (a least-squares fit of position and velocity to the k measurements
        since the gap) until they fall to the fixed α, β; the biases hold meanwhile (the
        innovations then are the coast's drift, not a model error). k = 0: the fixed gains."""
        a, b = self.p.alpha, self.p.beta
        if k <= 0:
            return a, b, True
        if k == 1:
            return 1.0, 0.0, False
        ak, bk = 2.0 * (2 * k - 1) / (k * (k + 1)), 6.0 / (k * (k + 1))
        if ak <= a and bk <= b:
            return a, b, True
        return max(ak, a), max(bk, b), False

    def _correct_attitude(self, s: list, qw: list, T: float) -> None:
        """r = log(quat⁻¹ ⊗ quat_meas) (small), R ← R exp(α r), ω += (β/T) r, with the gains of
        the pose's re-acquisition schedule (`_gains`)."""
        a, kb, _ = self._gains(self._k_pose)
        if a == self.p.alpha:
            self._k_pose = 0
        kb /= T
        quat = s[13:17]
        r = quat_log(quat_mul(quat_conj(quat), qw))  # FRD, either sign of qw
        s[13:17] = quat_unit(quat_mul(quat, quat_exp(a * r[0], a * r[1], a * r[2])))
        for i in range(3):
            s[17 + i] += kb * r[i]

    def predict(self, t: float) -> PredictedState:
        """The observer state propagated to ``t`` with the commands known so far."""
        if self._s is None:
            raise RuntimeError("ModelObserver.predict before any frame or reset")
        s = self._propagate(self._s, t, self.p.predict_substep) if t > self._s[0] else self._s
        ell = self.p.cable_length
        x, v, q, wL = s[1:4], s[4:7], s[7:10], s[10:13]
        qdot = (wL[1] * q[2] - wL[2] * q[1], wL[2] * q[0] - wL[0] * q[2], wL[0] * q[1] - wL[1] * q[0])
        return PredictedState(
            t=t, p_L_ned=tuple(x), v_L_ned=tuple(v), q=tuple(q), omega_L_ned=tuple(wL),
            quat_ned_frd=tuple(s[13:17]), omega_frd=tuple(s[17:20]),
            p_Q_ned=(x[0] - ell * q[0], x[1] - ell * q[1], x[2] - ell * q[2]),
            v_Q_ned=(v[0] - ell * qdot[0], v[1] - ell * qdot[1], v[2] - ell * qdot[2]),
            accel_bias_ned=tuple(s[21:24]), cable_bias_ned=tuple(s[24:27]),
        )

    def _propagate(self, s: list, t_end: float, substep: float) -> list:
        """The model integrated from the state ``s`` (at ``s[0]``) to ``t_end`` [s], with the
        commands queued so far: on the steps of `_steps`, each one the input model (`_lag_gain`:
        thrust and body rate approach the command in force), the taut-cable model
        (`_taut_cable_rates`), then semi-implicit Euler — the velocities first, the positions
        with the new velocities — with the cable re-projected onto S² (q unit, ω_L ⊥ q) and the
        attitude stepped on SO(3) by the first-order quaternion update, renormalised.

        Semi-implicit (symplectic) Euler keeps the pendulum's energy bounded where explicit
        Euler would pump it at these steps (ω h up to ~0.05 per step for the cable modes).
        With ``jit.ENABLED`` the compiled `observer_kernel.propagate` runs instead (the same
        operations, bit-identical)."""
        p = self.p
        m_T, mql = p.m_Q + p.m_L, p.m_Q * p.cable_length
        if jit.ENABLED:
            return self._propagate_compiled(s, t_end, substep, m_T, mql)
        tau_f, tau_w = p.tau_f, p.tau_omega
        delta = self._delta
        x0, x1, x2, v0, v1, v2, q0, q1, q2, l0, l1, l2 = s[1:13]
        quat: Sequence[float] = s[13:17]  # (w, x, y, z), a tuple once stepped
        w0, w1, w2, f = s[17:21]
        b0, b1, b2, c0, c1, c2 = s[21:27]
        lag_h = -1.0
        af = aw = 1.0
        for h, cur in _steps(s[0], t_end, substep, self._cmds):
            if h != lag_h:
                lag_h = h
                af, aw = _lag_gain(h, tau_f), _lag_gain(h, tau_w)
            if cur is not None:
                f += (cur[1] - f) * af
                w0 += (cur[2] - w0) * aw
                w1 += (cur[3] - w1) * aw
                w2 += (cur[4] - w2) * aw
            a0, a1, a2, e0, e1, e2 = _taut_cable_rates(quat, f, delta, q0, q1, q2, l0, l1, l2, m_T, mql)
            v0 += h * (a0 + b0)
            v1 += h * (a1 + b1)
            v2 += h * (a2 + b2)
            x0 += h * v0
            x1 += h * v1
            x2 += h * v2
            l0 += h * (c0 + e0)
            l1 += h * (c1 + e1)
            l2 += h * (c2 + e2)
            # q̇ = ω_L × q, then back onto S²: q unit, ω_L ⊥ q
            q0, q1, q2 = q0 + h * (l1 * q2 - l2 * q1), q1 + h * (l2 * q0 - l0 * q2), q2 + h * (l0 * q1 - l1 * q0)
            nq = 1.0 / math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
            q0 *= nq
            q1 *= nq
            q2 *= nq
            c = l0 * q0 + l1 * q1 + l2 * q2
            l0 -= c * q0
            l1 -= c * q1
            l2 -= c * q2
            # Ṙ = R [ω]^  (6): q ← q ⊗ (1, ½ h ω), renormalised (first order in h ω, on SO(3))
            qw, qx, qy, qz = quat_mul(quat, (1.0, 0.5 * h * w0, 0.5 * h * w1, 0.5 * h * w2))
            nn = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
            quat = (qw * nn, qx * nn, qy * nn, qz * nn)
        return [t_end, x0, x1, x2, v0, v1, v2, q0, q1, q2, l0, l1, l2, *quat, w0, w1, w2, f,
                b0, b1, b2, c0, c1, c2]


    def _propagate_compiled(self, s: list, t_end: float, substep: float, m_T: float, mql: float) -> list:
        """`_propagate` by `observer_kernel.propagate`, given the commands from the one in
        force at s[0] on (those `_steps` reads)."""
        c = self._cmds
        i = len(c)
        t_in = s[0] + 1e-12
        while i > 0 and c[i - 1][0] > t_in:
            i -= 1
        rows = [c[j] for j in range(max(0, i - 1), len(c))]
        x = np.array(s)
        d = self._delta
        p = self.p
        observer_kernel.propagate(x, t_end, substep, np.array(rows) if rows else np.empty((0, 5)), m_T, mql,
                                  p.tau_f, p.tau_omega, d[0], d[1], d[2], G)
        return x.tolist()


def _steps(t: float, t_end: float, substep: float, cmds) -> list:
    """The integration steps from ``t`` to ``t_end`` [s] as ``(h, command)`` pairs.

    The span is cut into n = ⌈(t_end − t)/substep⌉ equal steps, and a step that a command
    switch falls inside is split there, so each command acts from its own time, not from the
    next step boundary; ``command`` is the one in force over the step (the last of ``cmds``,
    (t_effective, f_cmd, ω_cmd) in increasing t, effective by its start; None before the
    first)."""
    t0 = t
    n = max(1, int(math.ceil((t_end - t) / substep - 1e-9)))
    h0 = (t_end - t) / n
    ci, nc, cur = 0, len(cmds), None
    while ci < nc and cmds[ci][0] <= t + 1e-12:
        cur = cmds[ci]
        ci += 1
    out = []
    k = 0
    while k < n:
        t_next = t_end if k == n - 1 else t0 + (k + 1) * h0
        if ci < nc and cmds[ci][0] < t_next - 1e-9:  # a command switches inside this step
            t_next = cmds[ci][0]
        else:
            k += 1
        out.append((t_next - t, cur))
        t = t_next
        while ci < nc and cmds[ci][0] <= t + 1e-12:
            cur = cmds[ci]
            ci += 1
    return out


def _lag_gain(h: float, tau: float) -> float:
    """Input model: the first-order lag u̇ = (u_cmd − u)/τ with the command held over a step
    h [s] is exactly u ← u + (u_cmd − u)(1 − e^(−h/τ)); this returns 1 − e^(−h/τ) (1 for
    τ = 0, no lag). Exact, so the response does not depend on where the steps fall."""
    return 1.0 - math.exp(-h / tau) if tau > 0 else 1.0


def _taut_cable_rates(quat, f: float, delta, q0: float, q1: float, q2: float,
                      l0: float, l1: float, l2: float, m_T: float, mql: float) -> tuple:
    """(v̇_L − b_L, ω̇_L − b_ω) [m/s², rad/s², NED] of the taut-cable model (DESIGN.md §4).

    Force on the vehicle, thrust along −body z plus the disturbance estimate in the body
    frame: F = −f R e3 + R Δ̄ = R (Δ̄ − f e3)  (1). With the cable taut the load moves on the
    sphere x_L = x_Q + ℓ q; (3) and (5) with Π∥_q F = q (q·F) and q × Π⊥_q F = q × F give
      v̇_L = g e3 + ((q·F) − m_Q ℓ ‖ω_L‖²) q / m_T,    ω̇_L = −q × F / (m_Q ℓ)
    (the centripetal term is the tension the swing adds along the cable).

    Deviation from the plant: no slack phase. The observer keeps the cable taut whatever the
    tension (q·F − m_Qℓ‖ω_L‖² ≥ 0 for a hanging load); in a slack phase the model is wrong and
    the mocap corrections carry the estimate. Attachment at the CoM, no drag."""
    r00, r01, r02, r10, r11, r12, r20, r21, r22 = quat_to_R9(quat)
    dx, dy, dz = delta
    Fx = -f * r02 + r00 * dx + r01 * dy + r02 * dz
    Fy = -f * r12 + r10 * dx + r11 * dy + r12 * dz
    Fz = -f * r22 + r20 * dx + r21 * dy + r22 * dz
    sc = ((q0 * Fx + q1 * Fy + q2 * Fz) - mql * (l0 * l0 + l1 * l1 + l2 * l2)) / m_T
    return (sc * q0, sc * q1, G + sc * q2,
            -(q1 * Fz - q2 * Fy) / mql, -(q2 * Fx - q0 * Fz) / mql, -(q0 * Fy - q1 * Fx) / mql)

