"""Slung-load controller of the seed paper (§4, eqs (9)–(16)), with the printed typos corrected.

Symbol map (paper → code): x_L → x, v_L → v, q → q, ω_L → wL, F_c → Fc, q^d → qd,
ω_L^d → wLd, e_x, e_v, e_q, e_ω → e_x, e_v, e_q, e_w, Δ̄ → delta_hat (FRD), R → R_ned_frd,
m_Q ℓ → mql. World NED (gravity +g e3), body FRD, SI.

Model (DESIGN.md §4): m_T(v̇_L − g e3) = −m_Qℓ‖ω_L‖² q + Π∥(F + RΔ)  (3),
ω̇_L = −(1/(m_Qℓ)) q × Π⊥(F + RΔ)  (5).

(9)  F_c = m_T(−k_x e_x − k_v e_v + v̇_L^d − g e3),  q^d = −F_c/‖F_c‖.
(10) Deviation (the printed (10) has a stray 1/m_T and is dimensionally inconsistent):
     Π∥(F) = m_Qℓ‖ω_L‖² q + Π∥(F_c − RΔ̄). Substituting into (3):
     m_T(v̇_L − g e3) = Π∥(F_c) + Π∥(R(Δ − Δ̄)), so with q = q^d and Δ̄ = Δ the load obeys
     ë_x = −k_x e_x − k_v e_v: the load along q is a double integrator driven by F_c.
(12) Deviation (the printed (12) puts RΔ̄ inside m_Qℓ(·)): Π⊥(F) = m_Qℓ(F_pd + F_ff) − Π⊥(RΔ̄),
     F_pd = −k_q q × e_q − k_ω q × e_ω,  F_ff = q × (−(q·ω_L^d) q̇ − q × (q × ω̇_L^d)).
     Deviation (sign of the first F_ff term; the seed prints +(q·ω_L^d)q̇). Derivation: with
     e_q = q^d × q and e_ω = ω_L + q̂²ω_L^d = ω_L − Π⊥ω_L^d, Ψ_q = 1 − q·q^d has
     Ψ̇_q = e_q·e_ω, and the tangential part of ė_ω is
         Π⊥ė_ω = ω̇_L + (q·ω_L^d) q̇ − Π⊥ω̇_L^d.
     Substituting (12) into (5): ω̇_L = −q × (F_pd + F_ff) − (1/(m_Qℓ)) q × R(Δ − Δ̄) and
     −q × F_pd = −k_q e_q − k_ω e_ω (e_q, e_ω ⊥ q), −q × F_ff = −(q·ω_L^d) q̇ + Π⊥ω̇_L^d,
     so Π⊥ė_ω = −k_q e_q − k_ω e_ω exactly. The printed sign leaves 2(q·ω_L^d)q̇, which is of
     second order in the error (q·ω_L^d → 0 as q → q^d), which is why it still converges.
     Write u := −k_q e_q − k_ω e_ω − (q·ω_L^d) q̇ + Π⊥ω̇_L^d; then F_pd + F_ff = q × u and the
     closed-loop cable acceleration is ω̇_L = u (u ⊥ q), with no disturbance error.
(13) F = Π∥F + Π⊥F = m_Qℓ(‖ω_L‖² q + q × u) + q(q·F_c) − RΔ̄.
(14) Δ̄̇ = g_I Rᵀ(Π∥_q(k_xI e_x + e_v) + q × (k_qI e_q + e_ω)), Euler-integrated with the
     step's dt, norm-clamped to delta_max (anti-windup).
     Deviation (anti-windup in transients): the Π∥ part of (14) adapts only while
     ‖e_x‖ < delta_gate_x or ‖e_v‖ < delta_gate_v, the cable part only while
     ‖e_q‖ < delta_gate_q or ‖e_ω‖ < delta_gate_omega (a zero position/direction gate disables
     the gate). A fast transient (a start 0.2 m and 15° off) then does not adapt, while a
     steady offset of any size (e_v, e_ω → 0) still does. A gate holds for at most
     delta_gate_hold_s of adaptation time (dt summed while it is closed; 0 = no limit), then
     (14) adapts until the gate opens by itself: an error that outlasts a transient is a model
     error. Why: on a moving reference the error a stale Δ̄ causes need not settle (e_v ≠ 0),
     and a closed gate then kept the stale Δ̄ (measured, in-process paper-lab circle: a 0.12 N
     gust on the vehicle for 1.8 s left Δ̄ at the gust's value for 8 s after it, the load 25–48
     cm off for those 8 s; with a 0.5 s hold, 9 cm and then 4 cm in those 8 s). Unscaled, such a
     start winds Δ̄ up to ten times the true Δ, and every newton of ‖Δ̄ − Δ‖ is a model error in
     the feedforward jets below (which take the disturbance error as zero).
(15), (16): desired attitude (companion.control.desired), thrust f = −F · R e3.
Addition (saturated PD, beyond the seed): (9) with σ(e_x), σ(e_v) for e_x, e_v, where σ
keeps the vertical part and maps the horizontal part e_h to e_h/√(1 + ‖e_h‖²/s²) (s =
gains.e_x_max [m], e_v_max [m/s]; 0 = the seed's linear PD). Why: the horizontal part of
F_c − m_T(v̇^d − g e3) is then bounded by m_T(k_x e_x_max + k_v e_v_max), so a large error (a
re-join after an outage, a jump of the reference) tilts q^d by a bounded angle and asks the
cable loop — and through it the attitude loop — for no more than they can follow; for the
errors of a tracking flight σ(e) = e to 1e-4. Vertical errors stay linear: they are flown by
thrust, not tilt, and a saturated vertical PD cannot hold a thrust deficit larger than
m_T k_x e_x_max while (14) is gated (measured: a 20 % heavier vehicle put the load on the
ground in 2 s). Stability: along q = q^d the load obeys ë = −k_x σ_x(e) − k_v σ_v(ė) (the
parallel channel (10)); σ is the gradient of P(e) = s²(√(1 + ‖e_h‖²/s²) − 1) + ½ e_z²,
radially unbounded, so V = k_x P(e) + ½‖ė‖² has V̇ = −k_v ė·σ_v(ė) ≤ 0, zero only at ė = 0,
where ë = 0 forces σ_x(e) = 0, e = 0: globally asymptotically stable by LaSalle (the seed's
local exponential rates are unchanged, σ'(0) = I).
Addition (beyond the seed): world-frame forces on the load and the vehicle (drag, wind) enter
F_c, v̇_L and F as constant terms and, with a drag model, as drag nodes in the jets; the
derivation, the estimate and the stability argument are in companion.control.external.
Deviation (anti-windup bound): Δ̄ is projected onto a cylinder, ‖Δ̄_xy‖ ≤ delta_max and
|Δ̄_z| ≤ delta_max_z, instead of a ball: a mass or thrust error lies along the thrust axis and
exceeds a side force's bound (a 20 % heavier vehicle needs 0.8 N).
Addition (rate feedforward gated by the attitude error, issue #13): ω_b^d and ω̇_b^d are the
rates of R_d along the closed-loop model, which has the force F applied, i.e. R = R_d. With an
attitude error the thrust acts along R e3, not F, the cable does not follow u, and R_d does not
turn at ω_b^d; fed forward in full, that rate (its k_ω² e_ω part, several rad/s for a cable
0.5 rad/s off) pushes R away from R_d and Ψ grows. So for Ψ > FF_GATE_PSI both are scaled by
FF_GATE_PSI/Ψ (the feedback φ(e_R) then dominates until the attitude is back); below it (a
tracking flight: Ψ < 0.01) the law is unchanged. Measured (paper-lab, in-process, the setpoint
held 0.3 s mid-track as a stopped companion leaves it): circle at 6 hold times 6/6 crashed
(tilt 45°, fence) without the gate, 6/6 completed with it (load RMSE 5.5–7.6 cm vs 4.96 cm
undisturbed), Lissajous 5/6 crashed → 6/6 completed (5.1–5.4 cm vs 4.95 cm); holds of 0.2–0.5 s
all completed; a gate at 0.01 still crashed 2/6, 0.03–0.05 completed with larger transients.

Feedforward derivatives: the state is propagated as jets through the closed-loop model
v̇_L = g e3 + q(q·F_c)/m_T (from (3)+(10)), q̇ = ω_L × q (4), ω̇_L = u (from (5)+(12)),
with Δ̄ = Δ; each derivative of F_c, q^d, ω_L^d, F, R_d, ω_b^d then follows order by order
(companion.control.jet). ω_b in Ṙ = R[ω_b]^ is the measured rate, held constant.
The rate law needs F to order 1 (x_L^d to order 5); the torque law F to order 2 (order 6).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from typing import Any, cast

import numpy as np

from companion.control import attitude, jet
from companion.control.attitude import Mat
from companion.control.desired import DesiredAttitude, desired_attitude, guarded
from companion.control.external import NO_DRAG, DragModel, ExternalForces, drag_force, external_terms, law_terms
from companion.control.jet import Names, Vec
from companion.control.types import ControlOutput, ControlState, ReferenceJet, SlungLoadGains, VehicleModel

_ZERO3 = np.zeros(3)
_ZERO3T = (0.0, 0.0, 0.0)
FF_GATE_PSI = 0.02  # [-] Ψ above which the rate feedforward ω_b^d, ω̇_b^d is scaled by FF_GATE_PSI/Ψ (module docstring)


class SlungLoadController:
    """The seed's slung-load controller. Pure: no I/O, no clock (dt is passed in)."""

    def __init__(
        self, model: VehicleModel, gains: SlungLoadGains, *, law: str = "rate", compiled: bool = True,
        drag_model: bool = False,
    ) -> None:
        """``compiled``: evaluate the jets through generated straight-line code (the same
        arithmetic, faster; companion.control.jetcode) instead of the node graph.
        ``drag_model``: the jets carry the derivatives of a drag model (``update``'s ``drag``)."""
        if law not in ("rate", "torque"):
            raise ValueError(f"law must be 'rate' or 'torque', got {law!r}")
        self.model = model
        self.gains = gains
        self.law = law
        self._delta_hat: Vec = (0.0, 0.0, 0.0)
        self._gate_held = [0.0, 0.0]  # [s] adaptation time each gate of (14) has been closed
        self._c_Q = 0.0
        self.drag_model = drag_model
        self._fn = compile_law(model, gains, with_rate_derivative=law == "torque",
                               drag_model=drag_model) if compiled else None

    @property
    def delta_hat_frd(self) -> np.ndarray:
        return np.array(self._delta_hat)

    @property
    def law_source(self) -> str | None:
        """The generated law's Python source (``compile_law``), None for the node graph."""
        return None if self._fn is None else cast(str, getattr(self._fn, "source", None))

    @property
    def law_fn(self) -> Callable[..., Any] | None:
        """The function `update` evaluates the law with (``compile_law``'s), None for the graph."""
        return self._fn

    def use_law(self, fn: Callable[..., Any]) -> None:
        """Evaluate the law with ``fn``: the same function as ``law_fn`` compiled elsewhere (same
        signature, same results; slungload_tools.law_jit). This module does no compiling."""
        if self._fn is None:
            raise ValueError("use_law: this controller evaluates the node graph (compiled=False)")
        self._fn = fn

    def reset(self, delta_hat_frd: Iterable[float] = (0.0, 0.0, 0.0)) -> None:
        x, y, z = (float(v) for v in delta_hat_frd)
        self._delta_hat = (x, y, z)
        self._gate_held = [0.0, 0.0]

    def update(self, s: ControlState, ref: ReferenceJet, dt: float, ext: ExternalForces | None = None,
               drag: DragModel | None = None) -> ControlOutput:
        """One control step: state ``s``, reference jet ``ref`` (RefJet), step ``dt`` [s], the
        estimated external forces ``ext`` on the load and the vehicle (None: zero, the seed's
        law) and, for a controller built with ``drag_model``, the drag model whose derivatives
        the jets carry (None: no drag); see companion.control.external."""
        m, k = self.model, self.gains
        R = cast(Mat, tuple(tuple(r) for r in s.R_ned_frd.tolist()))  # shape (3, 3): checked by ControlState
        om = tuple(s.omega_frd.tolist())
        x0 = tuple(s.p_L_ned.tolist())
        v0 = tuple(s.v_L_ned.tolist())
        q0 = tuple(s.q.tolist())
        wL0 = tuple(s.omega_L_ned.tolist())
        if self.drag_model:
            drag = drag or NO_DRAG
            ell = m.cable_length
            qdot = attitude.cross(wL0, q0)
            vQ0 = tuple(v0[i] - ell * qdot[i] for i in range(3))
            w = drag.wind_ned
            phi_Q = drag_force(1.0, vQ0, w)  # ∂F_Q/∂c_Q, the regressor of ĉ_Q
            fl = ext.f_load_ned if ext is not None else _ZERO3T
            fq = ext.f_vehicle_ned if ext is not None else _ZERO3T
            # residuals F̂ − F(v) (external_terms): the load's fitted drag comes off its value; the
            # vehicle's adapted drag is its own value, ĉ_Q φ_Q, so its residual is just fq
            c_L = drag.c_load
            dl = drag_force(c_L, v0, w)
            cQ = self._c_Q
            terms: tuple[Vec, Vec, Vec] | tuple[Vec, Vec, Vec, float, float, Vec] = law_terms(m, _sub(fl, dl), fq) + (-drag.c_load, -cQ, (-w[0], -w[1], -w[2]))
        elif drag is not None:
            raise ValueError("a drag model needs a controller built with drag_model=True")
        else:
            terms = external_terms(m, ext)
        dh = self._delta_hat

        P = ref.p_ned_derivs.tolist()
        torque_law = self.law == "torque"
        if self._fn is not None:
            F0, qd0, eq0, ew0, b1, b2, r3, wd, wdd, flags = self._fn(
                P, ref.yaw_derivs.tolist(), x0, v0, q0, wL0, attitude.mat_vec(R, dh), attitude.mat_vec(R, om), *terms)
            R_d = ((b1[0], b2[0], r3[0]), (b1[1], b2[1], r3[1]), (b1[2], b2[2], r3[2]))
            des = DesiredAttitude(R_d, wd, wdd, flags[1] or flags[2])
            floor_c = flags[0]
        else:
            G = closed_loop_jets(m, k, x0, v0, q0, wL0, R, om, dh, P, terms[:3], terms[3:] or None)
            des = desired_attitude(G.F, jet.sconst_from_derivatives(ref.yaw_derivs.tolist()), k.force_floor,
                                   with_rate_derivative=torque_law)
            F0, qd0, eq0, ew0 = G.F.get(0), G.qd.get(0), G.e_q.get(0), G.e_w.get(0)
            floor_c = G.floor_c.engaged
            G.release()
        Re, e_R, psi_att = attitude.attitude_error(R, des.R_d, k.lam)
        if psi_att > FF_GATE_PSI:  # the rate feedforward gated by the attitude error (module docstring)
            g, w1, w2 = FF_GATE_PSI / psi_att, des.omega_d, des.omegadot_d
            des = DesiredAttitude(des.R_d, (g * w1[0], g * w1[1], g * w1[2]), (g * w2[0], g * w2[1], g * w2[2]),
                                  des.floor_active)
        if torque_law:
            M = attitude.torque_law(
                Re, e_R, om, des.omega_d, des.omegadot_d, m.inertia_diag, k.lam, k.k_R, k.p, k.k_omega_b
            )
            w_cmd = attitude.rate_law(Re, e_R, des.omega_d, k.k_R, k.p)
        else:
            M = (0.0, 0.0, 0.0)
            w_cmd = attitude.rate_law(Re, e_R, des.omega_d, k.k_R, k.p)
        thrust = -(F0[0] * R[0][2] + F0[1] * R[1][2] + F0[2] * R[2][2])  # (16)

        # (14) disturbance estimator, after using the previous Δ̄ in this step's force.
        ex0 = _sub(x0, P[0])
        ev0 = _sub(v0, P[1])
        w_par = _gate(ex0, k.delta_gate_x, ev0, k.delta_gate_v)
        w_perp = _gate(eq0, k.delta_gate_q, ew0, k.delta_gate_omega)
        if k.delta_gate_hold_s > 0.0:  # a gate holds (14) for at most delta_gate_hold_s (module docstring)
            held = self._gate_held
            held[0] = held[0] + dt if w_par == 0.0 else 0.0
            held[1] = held[1] + dt if w_perp == 0.0 else 0.0
            if held[0] > k.delta_gate_hold_s:
                w_par = 1.0
            if held[1] > k.delta_gate_hold_s:
                w_perp = 1.0
        a_par = tuple(w_par * (k.k_xI * ex0[i] + ev0[i]) for i in range(3))
        qa = q0[0] * a_par[0] + q0[1] * a_par[1] + q0[2] * a_par[2]
        b = attitude.cross(q0, tuple(w_perp * (k.k_qI * eq0[i] + ew0[i]) for i in range(3)))
        inner = tuple(qa * q0[i] + b[i] for i in range(3))
        rate = attitude.mat_t_vec(R, inner)
        step = dt * k.g_I
        new = _project_delta((dh[0] + step * rate[0], dh[1] + step * rate[1], dh[2] + step * rate[2]),
                             k.delta_max, k.delta_max_z)
        self._delta_hat = new
        if self.drag_model and k.g_c > 0.0:  # ĉ_Q: (14) with the regressor φ_Q for Rᵀ (module docstring)
            c = self._c_Q + dt * k.g_c * (phi_Q[0] * inner[0] + phi_Q[1] * inner[1] + phi_Q[2] * inner[2])
            self._c_Q = min(max(c, 0.0), k.c_max)

        return ControlOutput(
            thrust_n=thrust,
            omega_cmd_frd=np.array(w_cmd),
            torque_frd=np.array(M),
            F_ned=np.array(F0),
            q_d=np.array(qd0),
            R_d_ned_frd=np.array(des.R_d),
            omega_d_frd=np.array(des.omega_d),
            psi_att=psi_att,
            e_x=np.array(ex0),
            e_v=np.array(ev0),
            e_q=np.array(eq0),
            e_omega=np.array(ew0),
            delta_hat_frd=np.array(new),
            force_floor_active=floor_c or des.floor_active,
            extra={} if not self.drag_model else {
                "f_load_ned": fl, "f_vehicle_ned": tuple(fq[i] + cQ * phi_Q[i] for i in range(3)),
                "c_load": c_L, "c_vehicle": cQ, "wind_ned": w},
        )



class _Jets:
    """Named jets of one controller evaluation (for the controller and the derivative tests)."""

    __slots__ = ("Xd", "Vd", "x", "v", "q", "wL", "Fc", "qd", "e_q", "wLd", "e_w", "u", "F", "floor_c")
    Xd: jet.Node
    Vd: jet.Node
    x: jet.Integral
    v: jet.Integral
    q: jet.Integral
    wL: jet.Integral
    Fc: jet.Node
    qd: jet.Node
    e_q: jet.Node
    wLd: jet.Node
    e_w: jet.Node
    u: jet.Node
    F: jet.Node
    floor_c: jet.Guard

    def release(self) -> None:
        """Break the state ↔ derivative reference cycles so the graph is freed at once
        (by reference counting, without waking the cyclic garbage collector)."""
        for n in (self.x, self.v, self.q, self.wL):
            n.d = None


def closed_loop_jets(m: VehicleModel, k: SlungLoadGains, x0: Vec, v0: Vec, q0: Vec, wL0: Vec, R: Mat, om: Vec,
                     dh: Vec, p_ref_derivs: Sequence[Sequence[float]], ext_terms: tuple[Vec, Vec, Vec] | None = None,
                     drag_leaves: tuple[float, float, Vec] | None = None) -> _Jets:
    """Build the jets of the closed-loop model about the current state (module docstring).

    Inputs are plain tuples: load position/velocity, cable q and ω_L (NED), R_ned_frd rows, ω_b
    (FRD), Δ̄ (FRD), and the reference derivatives x_L^d, ẋ_L^d, … (rows, NED); ``ext_terms``
    as ``external_terms`` returns them (None: no external forces), ``drag_leaves`` as
    ``DragModel.leaves`` (None: no drag model in the jets).
    """
    Xd = jet.vconst_from_derivatives(p_ref_derivs)
    RD = jet.Rotating(attitude.mat_vec(R, dh), attitude.mat_vec(R, om))
    return closed_loop_graph(m, k, Xd, x0, v0, q0, wL0, RD, ext_terms, drag_leaves)


def closed_loop_graph(m: VehicleModel, k: SlungLoadGains, Xd: jet.Node, x0: Vec | Names, v0: Vec | Names,
                      q0: Vec | Names, wL0: Vec | Names, RD: jet.Node,
                      ext: tuple[Vec | Names, Vec | Names, Vec | Names] | None = None,
                      drag: tuple[float | str, float | str, Vec | Names] | None = None) -> _Jets:
    """The graph of ``closed_loop_jets`` from its leaves: the reference jet ``Xd``, the state's
    values (order 0 of the Integral nodes), the jet ``RD`` of R Δ̄ (NED) and ``ext`` = (c_Fc,
    c_v, c_F), the constant (world-frame) terms of F_c, v̇_L and F that the external-force
    estimates add (``external_terms``; None: no external forces, the seed's law), and ``drag``
    = (−ĉ_L, −ĉ_Q, −ŵ), the drag model whose *derivatives* the jets carry (its order 0 is in
    ``ext``; companion.control.external). Leaves may hold numbers (evaluate) or names
    (companion.control.jetcode generates code from the graph)."""
    m_T, g = m.m_T, m.g
    mql = m.m_Q * m.cable_length
    c_Fc, c_v, c_F = ext if ext is not None else ((0.0, 0.0, -m_T * g), (0.0, 0.0, g), _ZERO3T)
    Vd = jet.Deriv(Xd, 1)
    Ad = jet.Deriv(Xd, 2)
    x = jet.Integral(x0)
    v = jet.Integral(v0)
    q = jet.Integral(q0)
    wL = jet.Integral(wL0)
    fc_terms = [(-m_T * k.k_x, _saturated(x, Xd, k.e_x_max)), (-m_T * k.k_v, _saturated(v, Vd, k.e_v_max)),
                (m_T, Ad)]
    v_terms: list[tuple[float, jet.Node]] = []
    F_terms: list[tuple[float, jet.Node]] = []
    if drag is not None:  # F_L(v_L), F_Q(v_Q) with v_Q = v_L − ℓ q̇ (companion.control.external)
        nc_L, nc_Q, n_w = drag
        F_L = jet.drag(jet.VSum([(1.0, v)], const=n_w), jet.SConst([nc_L]))
        F_Q = jet.drag(jet.VSum([(1.0, v), (-m.cable_length, jet.Deriv(q))], const=n_w), jet.SConst([nc_Q]))
        fc_terms.append((-m_T / m.m_L, F_L))
        v_terms.append((1.0 / m.m_L, F_L))
        F_terms += [(m.m_Q / m.m_L, F_L), (-1.0, F_Q)]
    Fc = jet.VSum(  # (9); with external forces F_c* = F_c − (m_T/m_L) F̂_L
        fc_terms,
        const=c_Fc,  # −m_T g e3 [− (m_T/m_L) F̂_L]
    )
    qFc = jet.Dot(q, Fc)
    x.d = v
    v.d = jet.VSum([(1.0, jet.Scale(qFc, q, 1.0 / m_T)), *v_terms], const=c_v)  # (3)+(10) [+ F̂_L/m_L]
    Fc_g = guarded(Fc, k.force_floor, (0.0, 0.0, -1.0))
    qd = jet.normalize(Fc_g, -1.0)  # q^d = −F_c/‖F_c‖
    e_q = jet.Cross(qd, q)
    wLd = jet.Cross(qd, jet.Deriv(qd))  # ω_L^d = q^d × q̇^d
    e_w = jet.VSum([(1.0, wL), (1.0, jet.Cross(q, jet.Cross(q, wLd)))])
    u = jet.VSum(  # closed-loop ω̇_L, see (12) above
        [
            (-k.k_q, e_q),
            (-k.k_omega, e_w),
            (-1.0, jet.Scale(jet.Dot(q, wLd), jet.Deriv(q))),
            (-1.0, jet.Cross(q, jet.Cross(q, jet.Deriv(wLd)))),
        ]
    )
    wL.d = u  # (5)+(12)
    q.d = jet.Cross(wL, q)  # (4)
    F = jet.VSum(  # (13)
        [
            (mql, jet.Scale(jet.Dot(wL, wL), q)),
            (mql, jet.Cross(q, u)),
            (1.0, jet.Scale(qFc, q)),
            (-1.0, RD),
            *F_terms,
        ],
        const=c_F,  # −F̂_Q + (m_Q/m_L) F̂_L with external forces
    )
    G = _Jets()
    G.Xd, G.Vd, G.x, G.v, G.q, G.wL, G.Fc, G.qd = Xd, Vd, x, v, q, wL, Fc, qd
    G.e_q, G.wLd, G.e_w, G.u, G.F, G.floor_c = e_q, wLd, e_w, u, F, Fc_g
    return G


def _saturated(a: jet.Node, b: jet.Node, s_max: float) -> jet.Node:
    """Jet of σ(e) for e = a − b (NED): the vertical part e_z as it is, the horizontal part
    e_h through e_h / √(1 + ‖e_h‖²/s²): e itself for small errors (σ(e) = e (1 − ‖e_h‖²/(2s²)
    + …); at 1 cm with s = 0.5 m a relative 2e-4), at most s across for large ones (module
    docstring, "saturated PD"). s_max = 0: e, the seed's linear PD."""
    e = jet.VSum([(1.0, a), (-1.0, b)])
    if s_max <= 0.0:
        return e
    e3 = jet.VConst([(0.0, 0.0, 1.0)])
    e_z = jet.Scale(jet.Dot(e, e3), e3)
    e_h = jet.VSum([(1.0, e), (-1.0, e_z)])
    return jet.VSum([(1.0, e_z), (s_max, jet.Scale(jet.Power(jet.SShift(jet.Dot(e_h, e_h), s_max * s_max), -0.5), e_h))])


def _project_delta(d: Vec, r: float, z_max: float | None) -> Vec:
    """Δ̄ onto its bound (14): the ball ‖Δ̄‖ ≤ r (z_max None, the seed's), else the cylinder
    ‖(Δ̄_x, Δ̄_y)‖ ≤ r, |Δ̄_z| ≤ z_max. Both are Euclidean projections onto a convex set, which
    holding the true Δ never increase ‖Δ̄ − Δ‖ (the anti-windup keeps (14)'s argument)."""
    if z_max is None:
        n = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        if n > r > 0.0:
            return (d[0] * r / n, d[1] * r / n, d[2] * r / n)
        return (0.0, 0.0, 0.0) if r == 0.0 else d
    h = math.sqrt(d[0] ** 2 + d[1] ** 2)
    s = r / h if h > r else 1.0
    return (d[0] * s, d[1] * s, min(max(d[2], -z_max), z_max))


def _gate(e: Vec, gate_e: float, de: Vec, gate_de: float) -> float:
    """1 (adapt) while ‖e‖ < gate_e or ‖de‖ < gate_de, else 0; gate_e = 0 disables the gate."""
    if gate_e <= 0.0:
        return 1.0
    if e[0] * e[0] + e[1] * e[1] + e[2] * e[2] < gate_e * gate_e:
        return 1.0
    return 1.0 if de[0] * de[0] + de[1] * de[1] + de[2] * de[2] < gate_de * gate_de else 0.0


def _sub(a: Sequence[float], b: Sequence[float]) -> Vec:
    return (a[0] - b[0], a[1] - b[1], a[2] - b[2])


def compile_law(m: VehicleModel, k: SlungLoadGains, *, with_rate_derivative: bool,
                drag_model: bool = False) -> Callable[..., Any]:
    """Generate the straight-line function of one controller evaluation (jetcode).

    ``fn(P, Y, x0, v0, q0, wL0, u0, w, c_Fc, c_v, c_F) -> (F0, qd0, e_q0, e_w0, b1, b2, r3, wd,
    wd_dot, flags)`` with P the reference derivatives (rows 0..6, NED), Y the heading
    derivatives, the state tuples, u0 = R Δ̄ and w = R ω_b (NED), the constant terms of
    ``external_terms``; each returned vector a 3-tuple; flags =
    (F_c floor, F floor, heading fallback). Same arithmetic as the interpreted jets.
    """
    from companion.control import jetcode
    from companion.control.desired import attitude_jets

    X, psi, prologue = jetcode.reference_leaves()
    names = jetcode.vec_names
    RD = jet.Rotating(names("u"), names("w"))
    G = closed_loop_graph(m, k, X, names("x"), names("v"), names("q"), names("l"), RD,
                          (names("cf"), names("cv"), names("cw")),
                          ("dL", "dQ", names("dw")) if drag_model else None)
    A = attitude_jets(G.F, psi, k.force_floor)
    em = jetcode.Emitter()
    out = [em.coef(G.F, 0), em.coef(G.qd, 0), em.coef(G.e_q, 0), em.coef(G.e_w, 0),
           em.coef(A.b1, 0), em.coef(A.b2, 0), em.coef(A.r3, 0), tuple(em.coef(w, 0) for w in A.w)]
    out.append(tuple(em.coef(w, 1) for w in A.w) if with_rate_derivative else ("0.0", "0.0", "0.0"))
    flags = "(" + ", ".join(em.flag(n) for n in (G.floor_c, A.force_guard, A.heading_guard)) + ")"
    prologue += [jetcode.unpack(p, a) for p, a in (("x", "x0"), ("v", "v0"), ("q", "q0"), ("l", "wL0"),
                                                  ("u", "u0"), ("w", "w"), ("cf", "c_Fc"), ("cv", "c_v"),
                                                  ("cw", "c_F"))]
    args = ["P", "Y", "x0", "v0", "q0", "wL0", "u0", "w", "c_Fc", "c_v", "c_F"]
    if drag_model:
        prologue.append(jetcode.unpack("dw", "n_w"))
        args += ["dL", "dQ", "n_w"]
    ret = jetcode.tuple_expr(out, flags)
    G.release()
    return jetcode.compile_function("slungload_law", args,
                                    prologue, em, ret)
