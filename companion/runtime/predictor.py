"""Latency compensation: predict the state to when the next setpoint takes effect.

Why (DESIGN.md §5, issue #2): mocap age (~5 ms), the 45 Hz link hold (0–22 ms), link latency
(~10 ms) and the rate loop / motor lag add up to tens of milliseconds; gains that are stable
without them are not with them. So the control step runs on the state *predicted* to
``t_eff = t_tx + link_latency + horizon_extra`` (t_tx the next link slot) instead of the
measured state at the capture stamp, and on the reference at ``t_eff``.

Model (taut cable, attachment at the CoM; DESIGN.md §4 eqs (2)–(6)), integrated from the
capture stamp with the setpoints *already sent*, each taking effect when it reaches the
vehicle:
  F = −f R e3 + R Δ̄,  v̇_L = g e3 + (q·F − m_Qℓ‖ω_L‖²) q / m_T,  ω̇_L = −q × F / (m_Qℓ),
  q̇ = ω_L × q,  Ṙ = R[ω]^,  ḟ = (f_cmd − f)/τ_m,  ω̇ = (ω_cmd − ω)/τ_ω.
f and ω are the predictor's own model states (the modelled actuator response to what was
sent), advanced across steps; Δ̄ is the controller's current disturbance estimate.
Semi-implicit Euler at ``substep`` [s]; pure Python floats (hot path).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np

from companion.control.types import ControlState

G = 9.81


class Predictor:
    def __init__(self, cfg, *, substep: float = 0.002, tau_omega: float = 0.03) -> None:
        imp = cfg.impairments
        self.m_Q, self.m_L, self.ell = cfg.vehicle.mass, cfg.load.mass, cfg.cable.length
        self.link_rate = imp.link_rate
        self.link_latency = imp.link_latency
        self.mocap_latency = imp.mocap_latency
        self.extra = cfg.prediction.horizon_extra
        self.tau_m = max(cfg.vehicle.motor_time_constant, 1e-3)
        self.tau_w = tau_omega
        self.h = substep
        m_T = self.m_Q + self.m_L
        self._f = m_T * G  # modelled thrust [N] at the last prediction's capture time
        self._w = (0.0, 0.0, 0.0)
        self._t_model = None
        self._cmds: deque = deque(maxlen=64)  # (t_effective, f_cmd, (wx, wy, wz))
        self._delta = (0.0, 0.0, 0.0)

    def next_tx(self, t: float) -> float:
        if self.link_rate <= 0:
            return t
        k = math.ceil(t * self.link_rate - 1e-9)
        return k / self.link_rate

    def record_command(self, t: float, out, sp) -> None:
        """A setpoint computed at ``t``: it takes effect at the next link slot + latency."""
        t_eff = self.next_tx(t) + self.link_latency
        self._cmds.append((t_eff, float(out.thrust_n), tuple(out.omega_cmd_frd.tolist())))
        self._delta = tuple(out.delta_hat_frd.tolist())

    def _cmd_at(self, t: float):
        f, w = None, None
        for te, fc, wc in self._cmds:
            if te <= t + 1e-12:
                f, w = fc, wc
            else:
                break
        return f, w

    def predict(self, cs: ControlState, t_now: float) -> tuple[ControlState, float]:
        """State predicted from ``cs`` (at its capture stamp) to the effective time."""
        t_eff = self.next_tx(t_now) + self.link_latency + self.extra
        t0 = cs.t
        m_Q, m_T, ell = self.m_Q, self.m_Q + self.m_L, self.ell
        mql = m_Q * ell
        x = cs.p_L_ned.tolist()
        v = cs.v_L_ned.tolist()
        q = cs.q.tolist()
        wL = cs.omega_L_ned.tolist()
        R = [r[:] for r in cs.R_ned_frd.tolist()]
        f, w = self._f, list(self._w)
        if self._t_model is not None and self._t_model < t0:
            # advance actuator model from the last capture time to this one
            f, w = self._advance_actuators(self._t_model, t0, f, w)
        self._f, self._w, self._t_model = f, tuple(w), t0
        dx, dy, dz = self._delta
        n = max(1, int(math.ceil((t_eff - t0) / self.h - 1e-9)))
        h = (t_eff - t0) / n
        t = t0
        for _ in range(n):
            fc, wc = self._cmd_at(t)
            if fc is not None:
                a = h / self.tau_m
                f += (fc - f) * (a if a < 1 else 1.0)
                b = h / self.tau_w
                b = b if b < 1 else 1.0
                w[0] += (wc[0] - w[0]) * b
                w[1] += (wc[1] - w[1]) * b
                w[2] += (wc[2] - w[2]) * b
            # F = -f R e3 + R Δ̄  (NED)
            Fx = -f * R[0][2] + R[0][0] * dx + R[0][1] * dy + R[0][2] * dz
            Fy = -f * R[1][2] + R[1][0] * dx + R[1][1] * dy + R[1][2] * dz
            Fz = -f * R[2][2] + R[2][0] * dx + R[2][1] * dy + R[2][2] * dz
            qF = q[0] * Fx + q[1] * Fy + q[2] * Fz
            w2 = wL[0] ** 2 + wL[1] ** 2 + wL[2] ** 2
            s = (qF - mql * w2) / m_T
            ax, ay, az = s * q[0], s * q[1], G + s * q[2]
            # ω̇_L = −q × F/(m_Q ℓ)
            ux = -(q[1] * Fz - q[2] * Fy) / mql
            uy = -(q[2] * Fx - q[0] * Fz) / mql
            uz = -(q[0] * Fy - q[1] * Fx) / mql
            v = [v[0] + h * ax, v[1] + h * ay, v[2] + h * az]
            x = [x[0] + h * v[0], x[1] + h * v[1], x[2] + h * v[2]]
            wL = [wL[0] + h * ux, wL[1] + h * uy, wL[2] + h * uz]
            qd = (wL[1] * q[2] - wL[2] * q[1], wL[2] * q[0] - wL[0] * q[2], wL[0] * q[1] - wL[1] * q[0])
            q = [q[0] + h * qd[0], q[1] + h * qd[1], q[2] + h * qd[2]]
            nq = math.sqrt(q[0] ** 2 + q[1] ** 2 + q[2] ** 2)
            q = [q[0] / nq, q[1] / nq, q[2] / nq]
            c = wL[0] * q[0] + wL[1] * q[1] + wL[2] * q[2]
            wL = [wL[0] - c * q[0], wL[1] - c * q[1], wL[2] - c * q[2]]
            R = _rot_step(R, w, h)
            t += h
        qdot = (wL[1] * q[2] - wL[2] * q[1], wL[2] * q[0] - wL[0] * q[2], wL[0] * q[1] - wL[1] * q[0])
        p_Q = [x[i] - ell * q[i] for i in range(3)]
        v_Q = [v[i] - ell * qdot[i] for i in range(3)]
        out = ControlState(t_eff, np.array(x), np.array(v), np.array(q), np.array(wL), np.array(R),
                           np.array(w), np.array(p_Q), np.array(v_Q))
        return out, t_eff

    def _advance_actuators(self, ta: float, tb: float, f: float, w: list) -> tuple[float, list]:
        n = max(1, int(math.ceil((tb - ta) / self.h)))
        h = (tb - ta) / n
        t = ta
        for _ in range(n):
            fc, wc = self._cmd_at(t)
            if fc is not None:
                f += (fc - f) * min(1.0, h / self.tau_m)
                b = min(1.0, h / self.tau_w)
                w = [w[i] + (wc[i] - w[i]) * b for i in range(3)]
            t += h
        return f, w


def _rot_step(R: list, w: list, h: float) -> list:
    """R ← R exp(h [w]^) (Rodrigues), rows of R_ned_frd."""
    ax, ay, az = w[0] * h, w[1] * h, w[2] * h
    th = math.sqrt(ax * ax + ay * ay + az * az)
    if th < 1e-12:
        return R
    s, c1 = math.sin(th) / th, (1.0 - math.cos(th)) / (th * th)
    K = ((0.0, -az, ay), (az, 0.0, -ax), (-ay, ax, 0.0))
    E = [[(1.0 if i == j else 0.0) + s * K[i][j] + c1 * sum(K[i][k] * K[k][j] for k in range(3))
          for j in range(3)] for i in range(3)]
    return [[sum(R[i][k] * E[k][j] for k in range(3)) for j in range(3)] for i in range(3)]
