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

from companion.control.external import (DRAG_EPS, DragModel, ExternalForces, clamp_norm, drag_force,
                                        load_force_across)
from companion.control.types import VehicleModel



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
    """EKF of θ = (c, w) from the load's external force across the cable (module docstring)."""

    def __init__(self, p: DragFitParams = DragFitParams()) -> None:
        self.p = p
        self.theta = np.zeros(4)
        self.P = np.diag([p.c_sigma ** 2, p.wind_sigma ** 2, p.wind_sigma ** 2, p.wind_z_sigma ** 2])
        zd = p.wind_drift * p.wind_z_sigma / p.wind_sigma
        self._Q = np.diag([p.c_drift ** 2, p.wind_drift ** 2, p.wind_drift ** 2, zd ** 2])
        self._R = np.eye(3) * p.force_sigma ** 2
        self.updates = 0
        self.rejected = 0

    @property
    def model(self) -> DragModel:
        """The current fit as the law's drag model (the vehicle's coefficient is the law's own
        adaptive ĉ_Q, companion.control.external: 0 here)."""
        c, wx, wy, wz = self.theta.tolist()
        return DragModel(c, 0.0, (wx, wy, wz))

    def update(self, dt: float, v_L_ned, q, f_load_across_ned) -> None:
        """One measurement, ``dt`` [s] after the last: the load's velocity v [m/s, NED], the unit
        cable direction q and the load's external force across the cable [N, NED]
        (companion.control.external.load_force_across)."""
        th, P = self.theta, self.P
        P += self._Q * dt
        c, w = th[0], th[1:]
        u = np.asarray(v_L_ned, float) - w
        n = math.sqrt(float(u @ u) + DRAG_EPS * DRAG_EPS)
        qv = np.asarray(q, float)
        Pp = np.eye(3) - np.outer(qv, qv)
        J = np.empty((3, 4))
        J[:, 0] = -n * u
        J[:, 1:] = c * (n * np.eye(3) + np.outer(u, u) / n)
        H = Pp @ J
        r = Pp @ (np.asarray(f_load_across_ned, float) + c * n * u)
        S = H @ P @ H.T + self._R
        Si = np.linalg.inv(S)
        if float(r @ Si @ r) > self.p.gate_nis:  # an outlier (a mocap glitch, the ground): dropped, counted
            self.P = P
            self.rejected += 1
            return
        K = P @ H.T @ Si
        th = th + K @ r
        P = (np.eye(4) - K @ H) @ P
        self.P = 0.5 * (P + P.T)
        th[0] = min(max(th[0], 0.0), self.p.c_max)
        wn = float(np.linalg.norm(th[1:]))
        if wn > self.p.wind_max:
            th[1:] *= self.p.wind_max / wn
        self.theta = th
        self.updates += 1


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

    def counters(self) -> dict:
        return {"drag_fit_updates": self.fit.updates, "drag_fit_rejected": self.fit.rejected}
