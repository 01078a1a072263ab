"""Drag of the load identified in flight: the coefficient and the wind (pure: no clocks).

Why: a load force that follows the load's velocity (air drag, wind) changes along the path;
its *value* alone (the observer's bias, companion.control.external) arrives late and noisy,
and the slung-load law multiplies it by m_T/m_L in q^d (five times for the default masses)
and needs its derivatives too. A drag model has both: F_L(v) = −c ‖v − w‖ (v − w), with
∂F_L/∂v known in closed form, so the jets carry its derivatives along the predicted motion.

Measurement. Across the cable the load's external force is observable from the load's
motion alone (companion.control.external): y = m_L Π⊥_q b_L, with b_L the observer's load
acceleration bias, whatever the tension. Along q it is not (the vehicle's forces add there),
so only Π⊥ enters the fit.

Estimator: an extended Kalman filter over θ = (c, w_x, w_y, w_z) with a random-walk model
(the wind drifts, c is a property of the load), measurement h(θ) = Π⊥ F(v; θ) at the load's
velocity v (with ‖u‖ smoothed by ε as in the law's jets), Jacobian
  ∂F/∂c = −‖u‖ u,   ∂F/∂w = c (‖u‖ I + u uᵀ/‖u‖),   u = v − w,
and the constraints c ∈ [0, c_max], ‖w‖ ≤ w_max applied after each update (a projection).
The velocity the fit uses is the observer's own, so the regression compares a force and a
velocity of the same filter; the bias lags the force by ~0.1 s at 1.7 rad/s (its α–β–γ
poles), a phase error the fit absorbs as a slightly biased wind. With c = 0 the wind is
unobservable (∂F/∂w = 0) and stays at its prior until the load meets some air. The vertical
wind has a tight prior (wind_z_sigma): with the cable near vertical, Π⊥ hides w_z but for
its part in ‖u‖, and a free w_z traded against c (measured: w_z 1.4 m/s instead of 0 on the
circle, 5.1 cm instead of 3.4 cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from companion.control.external import DRAG_EPS, DragModel, ExternalForces, clamp_norm, drag_force, load_force_across
from companion.control.types import VehicleModel
from companion.estimation import drag_kernel
from slungload_core import jit


@dataclass(frozen=True, slots=True)
class DragFitParams:
    """Priors and noise of the fit: c_sigma [N/(m/s)²], wind_sigma [m/s] (horizontal) and
    wind_z_sigma [m/s] about zero; force_sigma [N] of one measurement; c_drift [N/(m/s)²/√s]
    and wind_drift [m/s/√s] random walks; c_max, wind_max the projection's bounds; gate_nis
    the innovation gate (normalised innovation squared, 3 degrees of freedom: 16 ≈ 99.9 %)."""

    c_sigma: float = 0.02
    wind_sigma: float = 2.0
    wind_z_sigma: float = 1e-3
    force_sigma: float = 0.01
    c_drift: float = 1e-4
    wind_drift: float = 0.02
    c_max: float = 0.2
    wind_max: float = 10.0
    gate_nis: float = 16.0


class DragIdentifier:
    """EKF of θ = (c, w) from the load's external force across the cable (module docstring).

    Pure Python floats (this runs at every control step, where numpy's per-call overhead on
    4 × 4 matrices outweighs the arithmetic): the measurement is expressed in two unit vectors b1, b2 ⊥ q,
    where it lives (its part along q carries no information), and processed one component at
    a time — exact for the linearised update, the two components' noises being independent."""

    def __init__(self, p: DragFitParams = DragFitParams()) -> None:
        self.p = p
        self._th = [0.0, 0.0, 0.0, 0.0]
        P = [0.0] * 16
        for i, v in enumerate((p.c_sigma ** 2, p.wind_sigma ** 2, p.wind_sigma ** 2, p.wind_z_sigma ** 2)):
            P[5 * i] = v
        self._P = P
        zd = p.wind_drift * p.wind_z_sigma / p.wind_sigma
        self._Q = (p.c_drift ** 2, p.wind_drift ** 2, p.wind_drift ** 2, zd ** 2)
        self._r = p.force_sigma ** 2
        self.updates = 0
        self.rejected = 0
        self._Q_arr = np.array(self._Q)
        if jit.ENABLED:  # load (or compile) the kernel now, not in the control loop
            drag_kernel.warm()

    @property
    def theta(self) -> np.ndarray:
        """(c [N/(m/s)²], w_x, w_y, w_z [m/s, NED])."""
        return np.array(self._th)

    @property
    def P(self) -> np.ndarray:
        """The 4 × 4 covariance of θ."""
        return np.array(self._P).reshape(4, 4)

    @property
    def model(self) -> DragModel:
        """The current fit as the law's drag model (the vehicle's coefficient is the law's own
        adaptive ĉ_Q, companion.control.external: 0 here)."""
        c, wx, wy, wz = self._th
        return DragModel(c, 0.0, (wx, wy, wz))

    def update(self, dt: float, v_L_ned, q, f_load_across_ned) -> None:
        """One measurement, ``dt`` [s] after the last: the load's velocity v [m/s, NED], the unit
        cable direction q and the load's external force across the cable [N, NED]
        (companion.control.external.load_force_across). With ``jit.ENABLED`` the compiled
        `drag_kernel.update` runs instead (the same operations, bit-identical)."""
        if jit.ENABLED:
            P_a, th_a = np.array(self._P), np.array(self._th)
            p, f = self.p, f_load_across_ned
            ok = drag_kernel.update(P_a, self._Q_arr, th_a, dt, v_L_ned[0], v_L_ned[1], v_L_ned[2], np.array(_across(q)),
                                    f[0], f[1], f[2], self._r, DRAG_EPS, p.gate_nis, p.c_max, p.wind_max)
            self._P, self._th = P_a.tolist(), th_a.tolist()
            if ok:
                self.updates += 1
            else:
                self.rejected += 1
            return
        P, Q, th = self._P, self._Q, self._th
        for i in range(4):
            P[5 * i] += Q[i] * dt
        c = th[0]
        u0, u1, u2 = v_L_ned[0] - th[1], v_L_ned[1] - th[2], v_L_ned[2] - th[3]
        n = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2 + DRAG_EPS * DRAG_EPS)
        f = f_load_across_ned
        rows = []
        nis = 0.0
        for b in _across(q):
            bu = b[0] * u0 + b[1] * u1 + b[2] * u2
            k = c * bu / n
            H = (-n * bu, c * n * b[0] + k * u0, c * n * b[1] + k * u1, c * n * b[2] + k * u2)
            r = b[0] * f[0] + b[1] * f[1] + b[2] * f[2] + c * n * bu  # y − h(θ), h = b·F(v; θ)
            PH = [P[4 * i] * H[0] + P[4 * i + 1] * H[1] + P[4 * i + 2] * H[2] + P[4 * i + 3] * H[3]
                  for i in range(4)]
            s = H[0] * PH[0] + H[1] * PH[1] + H[2] * PH[2] + H[3] * PH[3] + self._r
            nis += r * r / s
            rows.append((H, r))
        if nis > self.p.gate_nis:  # an outlier (a mocap glitch, the ground): dropped, counted
            self.rejected += 1
            return
        th0 = list(th)
        for H, r in rows:  # sequential scalar updates about the same linearisation
            r -= sum(H[j] * (th[j] - th0[j]) for j in range(4))
            PH = [P[4 * i] * H[0] + P[4 * i + 1] * H[1] + P[4 * i + 2] * H[2] + P[4 * i + 3] * H[3]
                  for i in range(4)]
            s = H[0] * PH[0] + H[1] * PH[1] + H[2] * PH[2] + H[3] * PH[3] + self._r
            K = [v / s for v in PH]
            for i in range(4):
                th[i] += K[i] * r
                Ki = K[i]
                for j in range(4):
                    P[4 * i + j] -= Ki * PH[j]
        th[0] = min(max(th[0], 0.0), self.p.c_max)
        wn = math.sqrt(th[1] * th[1] + th[2] * th[2] + th[3] * th[3])
        if wn > self.p.wind_max:
            sc = self.p.wind_max / wn
            th[1], th[2], th[3] = th[1] * sc, th[2] * sc, th[3] * sc
        self.updates += 1


def _across(q):
    """Two unit vectors spanning the plane ⊥ q (q a unit vector)."""
    a = (1.0, 0.0, 0.0) if abs(q[0]) < 0.9 else (0.0, 1.0, 0.0)
    d = a[0] * q[0] + a[1] * q[1] + a[2] * q[2]
    b1 = (a[0] - d * q[0], a[1] - d * q[1], a[2] - d * q[2])
    nb = math.sqrt(b1[0] ** 2 + b1[1] ** 2 + b1[2] ** 2)
    b1 = (b1[0] / nb, b1[1] / nb, b1[2] / nb)
    b2 = (q[1] * b1[2] - q[2] * b1[1], q[2] * b1[0] - q[0] * b1[2], q[0] * b1[1] - q[1] * b1[0])
    return b1, b2


class LoadForceFeedforward:
    """The load's external force for the slung-load law from the observer's prediction: one
    fit step per control step, the fitted drag's value at the predicted velocity (bounded by
    ``force_max`` [N]) and the model whose derivatives the jets carry."""

    def __init__(self, model: VehicleModel, force_max: float, p: DragFitParams = DragFitParams(),
                 settle_s: float = 1.0) -> None:
        self.model = model
        self.force_max = force_max
        self.fit = DragIdentifier(p)
        self.settle_s = settle_s
        self._age = settle_s  # an observer that starts on its first frame has nothing to settle

    def restart(self) -> None:
        """The observer was reset (a hand-over): its biases re-converge for ``settle_s`` [s],
        during which the fit keeps what it had (measured: a fit fed from the reset on saw
        0.04 N of a force that was not there)."""
        self._age = 0.0

    def step(self, dt: float, pred) -> tuple[ExternalForces, DragModel]:
        """``pred``: a companion.estimation.observer.PredictedState; ``dt`` [s] since the last."""
        q, v = pred.q, pred.v_L_ned
        self._age += dt
        if self._age >= self.settle_s:
            self.fit.update(dt, v, q, load_force_across(self.model, q, pred.accel_bias_ned))
        dm = self.fit.model
        f_L = clamp_norm(drag_force(dm.c_load, v, dm.wind_ned), self.force_max)
        return ExternalForces(f_L, (0.0, 0.0, 0.0)), dm
