"""Quad-only baseline: geometric position control of the *vehicle*, the load a disturbance.

What users compare against: the vehicle tracks x_Q^d = x_L^d − ℓ e3 (where the vehicle would
be if the load hung still at its reference) with
  F = m_T(−k_x e_x − k_v e_v + ẍ_Q^d − g e3),  e_x = x_Q − x_Q^d, e_v = v_Q − v_Q^d,
using the total mass so hover thrust is right, plus an integral −k_i ∫e_x (bounded by i_max,
like the velocity integrator of PX4's position controller) so a thrust mismatch does not leave
a steady offset, but no cable model and no disturbance estimate: the swing of the load is
rejected only by feedback. Attitude: the same desired attitude (15)
and finite-time laws as the slung-load controller, so the comparison isolates the outer loop.
Feedforward: jets of the closed-loop model ẍ_Q = ẍ_Q^d − k_x e_x − k_v e_v − k_i ∫e_x give Ḟ, F̈.
The force is written F = m (a − g e3) with the carried mass m a scalar leaf, so one generated
function (companion.control.jetcode, ``compiled=True``) serves every mass the flight sequence
ramps through; the interpreted graph is the same expression with numbers at the leaves.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from typing import Any, cast

import numpy as np

from companion.control import attitude, jet
from companion.control.attitude import Mat
from companion.control.desired import DesiredAttitude, attitude_jets, desired_attitude
from companion.control.jet import Names, Vec
from companion.control.types import ControlOutput, ControlState, ReferenceJet, SlungLoadGains, VehicleModel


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
        k_omega_b: float, k_i: float = 0.0, i_max: float = 0.0, law: str = "rate", compiled: bool = True,
    ) -> None:
        """``compiled``: evaluate the jets through generated straight-line code (the same
        arithmetic; companion.control.jetcode) instead of the node graph."""
        if law not in ("rate", "torque"):
            raise ValueError(f"law must be 'rate' or 'torque', got {law!r}")
        self.model, self.gains, self.law = model, gains, law
        self.k_x, self.k_v, self.k_R, self.k_omega_b = k_x, k_v, k_R, k_omega_b
        self.k_i, self.i_max = k_i, i_max
        self._int: Vec = (0.0, 0.0, 0.0)
        self.ref_is_vehicle = False
        self.mass_ff: float | None = None
        self._fn = compile_vehicle_law(model.g, k_x, k_v, k_i, gains.force_floor,
                                       with_rate_derivative=law == "torque") if compiled else None

    @property
    def integral_ned(self) -> tuple[float, float, float]:
        """∫e_x [m s], NED (its force is −m k_i ∫e_x)."""
        return self._int

    def set_integral(self, integral_ned: Iterable[float]) -> None:
        x, y, z = (float(v) for v in integral_ned)
        self._int = (x, y, z)

    @property
    def delta_hat_frd(self) -> np.ndarray:
        return np.zeros(3)

    def reset(self, delta_hat_frd: Iterable[float] = (0.0, 0.0, 0.0)) -> None:
        self._int = (0.0, 0.0, 0.0)

    def update(self, s: ControlState, ref: ReferenceJet, dt: float) -> ControlOutput:
        m, k = self.model, self.gains
        m_T = m.m_T if self.mass_ff is None else self.mass_ff
        g, ell = m.g, (0.0 if self.ref_is_vehicle else m.cable_length)
        R = cast(Mat, tuple(tuple(r) for r in s.R_ned_frd.tolist()))  # shape (3, 3): checked by ControlState
        om = tuple(s.omega_frd.tolist())
        derivs = ref.p_ned_derivs.tolist()
        derivs[0] = [derivs[0][0], derivs[0][1], derivs[0][2] - ell]
        x0, v0 = tuple(s.p_Q_ned.tolist()), tuple(s.v_Q_ned.tolist())
        torque = self.law == "torque"
        if self._fn is not None:
            F0, eQ, b1, b2, r3, wd, wdd, flags = self._fn(derivs, ref.yaw_derivs.tolist(), x0, v0, self._int, m_T)
            R_d = ((b1[0], b2[0], r3[0]), (b1[1], b2[1], r3[1]), (b1[2], b2[2], r3[2]))
            des = DesiredAttitude(R_d, wd, wdd, flags[0] or flags[1])
        else:
            G = vehicle_graph(jet.vconst_from_derivatives(derivs), x0, v0, self._int, jet.SConst([m_T]),
                              g, self.k_x, self.k_v, self.k_i)
            des = desired_attitude(G.F, jet.sconst_from_derivatives(ref.yaw_derivs.tolist()), k.force_floor,
                                   with_rate_derivative=torque)
            F0, eQ = G.F.get(0), G.e_x.get(0)
            G.release()
        Re, e_R, psi_att = attitude.attitude_error(R, des.R_d, k.lam)
        w_cmd = attitude.rate_law(Re, e_R, des.omega_d, self.k_R, k.p)
        if torque:
            M = attitude.torque_law(
                Re, e_R, om, des.omega_d, des.omegadot_d, m.inertia_diag, k.lam, self.k_R, k.p, self.k_omega_b
            )
        else:
            M = (0.0, 0.0, 0.0)
        ki = self.k_i
        thrust = -(F0[0] * R[0][2] + F0[1] * R[1][2] + F0[2] * R[2][2])
        if ki > 0.0:
            acc = [self._int[i] + dt * eQ[i] for i in range(3)]
            n = math.sqrt(acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2])
            if self.i_max > 0.0 and n > self.i_max:
                acc = [v * self.i_max / n for v in acc]
            self._int = (acc[0], acc[1], acc[2])
        P0, P1 = ref.p_ned_derivs[0].tolist(), ref.p_ned_derivs[1].tolist()
        pL, vL, q = s.p_L_ned.tolist(), s.v_L_ned.tolist(), s.q.tolist()
        e_x = np.array([pL[0] - P0[0], pL[1] - P0[1], pL[2] - P0[2]])
        e_v = np.array([vL[0] - P1[0], vL[1] - P1[1], vL[2] - P1[2]])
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
            e_q=np.array([-q[1], q[0], 0.0]),  # e3 × q
            e_omega=np.array(s.omega_L_ned),
            delta_hat_frd=np.zeros(3),
            force_floor_active=des.floor_active,
        )


class _VehicleJets:
    """Named jets of one vehicle-only evaluation."""

    __slots__ = ("x", "v", "I", "e_x", "F")
    x: jet.Integral
    v: jet.Integral
    I: jet.Integral  # ∫e_x
    e_x: jet.Node
    F: jet.Node

    def release(self) -> None:
        """Break the state ↔ derivative cycles (freed by refcount, not the cyclic GC)."""
        self.x.d = self.v.d = self.I.d = None


def vehicle_graph(Xd: jet.Node, x0: Vec | Names, v0: Vec | Names, I0: Vec | Names, mass: jet.Node, g: float,
                  k_x: float, k_v: float, k_i: float) -> _VehicleJets:
    """The closed-loop jets of the vehicle-only law (module docstring) from its leaves: the
    reference jet ``Xd`` of x_Q^d, the state values x_Q, v_Q, ∫e_x and the scalar jet of the
    carried mass. Leaves may hold numbers (evaluate) or names (jetcode)."""
    Vd = jet.Deriv(Xd, 1)
    Ad = jet.Deriv(Xd, 2)
    x = jet.Integral(x0)
    v = jet.Integral(v0)
    I = jet.Integral(I0)  # ∫e_x, with d/dt = e_x
    e_x = jet.VSum([(1.0, x), (-1.0, Xd)])
    I.d = e_x
    a = jet.VSum([(1.0, Ad), (-k_x, x), (k_x, Xd), (-k_v, v), (k_v, Vd), (-k_i, I)])
    x.d, v.d = v, a
    G = _VehicleJets()
    G.x, G.v, G.I, G.e_x = x, v, I, e_x
    G.F = jet.Scale(mass, jet.VSum([(1.0, a)], const=(0.0, 0.0, -g)))  # F = m (a − g e3)
    return G


def compile_vehicle_law(g: float, k_x: float, k_v: float, k_i: float, force_floor: float, *,
                        with_rate_derivative: bool) -> Callable[..., Any]:
    """Generate the straight-line function of one vehicle-only evaluation (jetcode).

    ``fn(P, Y, x0, v0, i0, m) -> (F0, e_x0, b1, b2, r3, wd, wd_dot, flags)`` with P the raw
    derivatives of x_Q^d (rows 0..6, NED), Y those of the heading, the state tuples, ∫e_x and the
    carried mass m [kg]; flags = (force floor, heading fallback). Same arithmetic as the
    interpreted graph (tests compare them).
    """
    from companion.control import jetcode

    X, psi, prologue = jetcode.reference_leaves()
    names = jetcode.vec_names
    G = vehicle_graph(X, names("x"), names("v"), names("i"), jet.SConst(["m"]), g, k_x, k_v, k_i)
    A = attitude_jets(G.F, psi, force_floor)
    em = jetcode.Emitter()
    out = [em.coef(G.F, 0), em.coef(G.e_x, 0), em.coef(A.b1, 0), em.coef(A.b2, 0), em.coef(A.r3, 0),
           tuple(em.coef(w, 0) for w in A.w)]
    out.append(tuple(em.coef(w, 1) for w in A.w) if with_rate_derivative else ("0.0", "0.0", "0.0"))
    flags = "(" + ", ".join(em.flag(n) for n in (A.force_guard, A.heading_guard)) + ")"
    prologue += [jetcode.unpack(p, a) for p, a in (("x", "x0"), ("v", "v0"), ("i", "i0"))]
    ret = jetcode.tuple_expr(out, flags)
    G.release()
    return jetcode.compile_function("vehicle_law", ["P", "Y", "x0", "v0", "i0", "m"], prologue, em, ret)
