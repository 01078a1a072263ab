"""Quad-only baseline: geometric position control of the *vehicle*, the load a disturbance.

What users compare against: the vehicle tracks x_Q^d = x_L^d − ℓ e3 (where the vehicle would
be if the load hung still at its reference) with
  F = m_T(−k_x e_x − k_v e_v + ẍ_Q^d − g e3),  e_x = x_Q − x_Q^d, e_v = v_Q − v_Q^d,
using the total mass so hover thrust is right, plus an integral −k_i ∫e_x (bounded by i_max,
like the velocity integrator of PX4's position controller) so a thrust mismatch does not leave
a steady offset, but no cable model and no disturbance estimate: the swing of the load is
rejected only by feedback. Attitude: the same desired attitude (15)
and finite-time laws as the slung-load controller, so the comparison isolates the outer loop.
Feedforward: jets of the closed-loop model ẍ_Q = ẍ_Q^d − k_x e_x − k_v e_v give Ḟ, F̈.
"""

from __future__ import annotations

import numpy as np

from companion.control import attitude, jet
from companion.control.desired import desired_attitude
from companion.control.types import ControlOutput, ControlState, SlungLoadGains, VehicleModel


class QuadOnlyController:
    """Pure: no I/O, no clock.

    Also the flight sequence's *vehicle-only* controller (take-off, landing, slack-cable hold):
    with ``ref_is_vehicle=True`` the reference jet is the vehicle's own position (no −ℓ e3), and
    ``mass_ff`` [kg] (None = m_T) is the mass the feedforward carries — m_Q while the load rests
    on the ground, ramped to m_T as the cable takes the load. The integral ``integral_ned`` [m s]
    is exposed so the hand-over can seed the slung-load estimator with the thrust deficit it
    learned (see companion.runtime.mission).
    """

    def __init__(
        self, model: VehicleModel, gains: SlungLoadGains, *, k_x: float, k_v: float, k_R: float,
        k_omega_b: float, k_i: float = 0.0, i_max: float = 0.0, law: str = "rate",
    ) -> None:
        if law not in ("rate", "torque"):
            raise ValueError(f"law must be 'rate' or 'torque', got {law!r}")
        self.model, self.gains, self.law = model, gains, law
        self.k_x, self.k_v, self.k_R, self.k_omega_b = k_x, k_v, k_R, k_omega_b
        self.k_i, self.i_max = k_i, i_max
        self._int = (0.0, 0.0, 0.0)
        self.ref_is_vehicle = False
        self.mass_ff: float | None = None

    @property
    def integral_ned(self) -> tuple[float, float, float]:
        """∫e_x [m s], NED (its force is −m k_i ∫e_x)."""
        return self._int

    def set_integral(self, integral_ned) -> None:
        self._int = tuple(float(v) for v in integral_ned)

    @property
    def delta_hat_frd(self) -> np.ndarray:
        return np.zeros(3)

    def reset(self, delta_hat_frd=(0.0, 0.0, 0.0)) -> None:
        self._int = (0.0, 0.0, 0.0)

    def update(self, s: ControlState, ref, dt: float) -> ControlOutput:
        m, k = self.model, self.gains
        m_T = m.m_T if self.mass_ff is None else self.mass_ff
        g, ell = m.g, (0.0 if self.ref_is_vehicle else m.cable_length)
        R = tuple(tuple(r) for r in s.R_ned_frd.tolist())
        om = tuple(s.omega_frd.tolist())
        derivs = ref.p_ned.tolist()
        derivs[0] = [derivs[0][0], derivs[0][1], derivs[0][2] - ell]
        Xd = jet.vconst_from_derivatives(derivs)
        Vd = jet.Deriv(Xd, 1)
        Ad = jet.Deriv(Xd, 2)
        x = jet.Integral(tuple(s.p_Q_ned.tolist()))
        v = jet.Integral(tuple(s.v_Q_ned.tolist()))
        ki = self.k_i
        I = jet.Integral(self._int)  # ∫e_x, with d/dt = e_x
        I.d = jet.VSum([(1.0, x), (-1.0, Xd)])
        a = jet.VSum([(1.0, Ad), (-self.k_x, x), (self.k_x, Xd), (-self.k_v, v), (self.k_v, Vd), (-ki, I)])
        x.d, v.d = v, a
        F = jet.VSum([(m_T, a)], const=(0.0, 0.0, -m_T * g))
        psi = jet.sconst_from_derivatives(ref.yaw.tolist())
        torque = self.law == "torque"
        des = desired_attitude(F, psi, k.force_floor, with_rate_derivative=torque)
        Re, e_R, psi_att = attitude.attitude_error(R, des.R_d, k.lam)
        w_cmd = attitude.rate_law(Re, e_R, des.omega_d, self.k_R, k.p)
        if torque:
            M = attitude.torque_law(
                Re, e_R, om, des.omega_d, des.omegadot_d, m.inertia_diag, k.lam, self.k_R, k.p, self.k_omega_b
            )
        else:
            M = (0.0, 0.0, 0.0)
        F0 = F.get(0)
        eQ = I.d.get(0)  # vehicle position error e_x
        x.d = v.d = I.d = None  # break reference cycles: freed by refcount, not the cyclic GC
        thrust = -(F0[0] * R[0][2] + F0[1] * R[1][2] + F0[2] * R[2][2])
        if ki > 0.0:
            acc = [self._int[i] + dt * eQ[i] for i in range(3)]
            n = float(np.sqrt(sum(v * v for v in acc)))
            if self.i_max > 0.0 and n > self.i_max:
                acc = [v * self.i_max / n for v in acc]
            self._int = tuple(acc)
        e_x = np.array(s.p_L_ned) - np.array(ref.p_ned[0])
        e_v = np.array(s.v_L_ned) - np.array(ref.p_ned[1])
        return ControlOutput(
            thrust_n=thrust,
            omega_cmd_frd=np.array(w_cmd),
            torque_frd=np.array(M),
            F_ned=np.array(F0),
            q_d=np.array([0.0, 0.0, 1.0]),
            R_d_ned_frd=np.array(des.R_d),
            omega_d_frd=np.array(des.omega_d),
            psi_att=psi_att,
            e_x=e_x,
            e_v=e_v,
            e_q=np.cross([0.0, 0.0, 1.0], s.q),
            e_omega=np.array(s.omega_L_ned),
            delta_hat_frd=np.zeros(3),
            force_floor_active=des.floor_active,
        )
