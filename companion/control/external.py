"""External forces on the load and the vehicle: the model, the law's terms, and their estimate.

Why: the seed's Δ (14) is a force constant in the *body* frame on the vehicle. Air drag on
the load, wind and a vehicle heavier than its model are not: they are forces in the world
frame, and one on the load acts on the cable differently from one on the vehicle. Unmatched,
drag of 0.01 N/(m/s)² with a 1.5 m/s wind puts the load on the ground.

Model (DESIGN.md §4 with a world-frame force F_L on the load and F_Q on the vehicle). Load
m_L a_L = m_L g e3 − T q + F_L, vehicle m_Q a_Q = m_Q g e3 + F + RΔ + F_Q + T q, and
x_Q = x_L − ℓ q. Their sum, m_T a_L − m_Qℓ q̈ = m_T g e3 + F + RΔ + F_Q + F_L, taken along q
(q·q̈ = −‖ω_L‖²) and across it (q × a_L = q × (g e3 + F_L/m_L) from the load alone), gives
  m_T(v̇_L − g e3) = (q·(F + RΔ + F_Q + F_L) − m_Qℓ‖ω_L‖²) q + (m_T/m_L) Π⊥F_L,      (3')
  ω̇_L = −(1/(m_Qℓ)) q × (F + RΔ + F_Q − (m_Q/m_L) F_L).                             (5')
With F_L = F_Q = 0 these are the seed's (3) and (5). Across the cable a load force pushes
the load directly (Π⊥F_L/m_L) and swings the cable as −(m_Q/m_L) F_L on the vehicle would.

Law. With estimates F̂_L, F̂_Q, replace F_c in q^d and in the parallel part by
  F_c* = F_c − (m_T/m_L) F̂_L,   q^d = −F_c*/‖F_c*‖,
and (13) by
  F = m_Qℓ(‖ω_L‖² q + q × u) + q(q·F_c*) − RΔ̄ − F̂_Q + (m_Q/m_L) F̂_L.
Check by substitution into (3'), (5') with exact estimates (F̂ = F, Δ̄ = Δ): across q,
ω̇_L = −q × (q × u) = u (u ⊥ q), the cable loop of the seed unchanged; along q,
q·(F + RΔ + F_Q + F_L) − m_Qℓ‖ω_L‖² = q·F_c* + (m_Q/m_L + 1) q·F_L = q·F_c, so
  v̇_L = g e3 + q(q·F_c*)/m_T + F_L/m_L,
which at q = q^d (q(q·F_c*) = F_c*) is g e3 + F_c/m_T: the load obeys ë_x = −k_x e_x − k_v e_v
as in the seed. The jets (companion.control.slungload) propagate this v̇_L and the constant
terms; F̂ is held constant over the jet horizon (a drag varying along the path enters the
feedforward as a bounded residual, not as a model error of the loop's structure).

Estimate of the load's force. The model observer (companion.estimation.observer) learns an
acceleration bias b_L of the load: what its model (the seed's (3) with RΔ̄) misses. Comparing
that model with (3'), with X := R(Δ − Δ̄) + F_Q (and any thrust error) on the vehicle,
  b_L = (q·(X + F_L)/m_T) q + Π⊥F_L/m_L,
so across the cable the load's force is observable from the load's motion alone, whatever
the tension: Π⊥F_L = m_L Π⊥b_L (``load_force_across``). companion.estimation.drag fits a drag
model F_L(v) = −c ‖v − w‖ (v − w) to it, and the law uses that model: its value at the
current velocity, and its derivatives along the predicted motion in the jets.
Not used, measured: the observer's cable bias b_ω also holds X − (m_Q/m_L)F_L across q
(b_ω = −(1/(m_Qℓ)) q × (X − (m_Q/m_L)F_L)), but there it competes with the thrust vector's
direction: 1° of attitude error is 0.04 N across the cable, the size of the forces sought. Fed
forward it cost 1 cm on the nominal circle (0.55 → 1.6 cm); so the vehicle's forces keep the
tracking-error laws instead: the seed's Δ̄ (14), and a drag coefficient ĉ_Q of the vehicle
(below).

Vehicle drag, adapted like (14). With the wind ŵ of the load's fit the vehicle's drag is
linear in its coefficient, F_Q = c_Q φ_Q, φ_Q = −‖v_Q − ŵ‖ (v_Q − ŵ), and it enters (3'), (5')
exactly where RΔ does. The seed's Lyapunov argument for (14) — V with the term
(1/(2 g_I))‖Δ̃‖², whose derivative cancels the cross terms (RΔ̃)·s with
s = Π∥(k_xI e_x + e_v) + q × (k_qI e_q + e_ω) — carries over term by term with RΔ̃ replaced by
c̃_Q φ_Q and (1/(2 g_c)) c̃_Q²: ĉ̇_Q = g_c φ_Q·s, projected onto [0, c_max] (a projection onto
a convex set holding the true value never increases |c̃_Q|).

Stability (why feeding the load's estimate back is safe). The observer's bias is driven by
mocap innovations and the *known* commands only, so its error does not depend on how the
controller uses it (the disturbance-observer / certainty-equivalence structure): the fit's
error decays at its own rate, and the tracking loop, exponentially stable with the seed's
gains, is input-to-state stable with respect to that error; the cascade is stable. The
force is norm-bounded by ``prediction.force_max`` (a bounded input, and a cap on what a bad
fit can do).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from companion.control.types import VehicleModel

Vec = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class ExternalForces:
    """Estimated external forces [N, NED]: ``f_load_ned`` on the load (F̂_L, across the cable)
    and ``f_vehicle_ned`` on the vehicle (F̂_Q, with everything along the cable)."""

    f_load_ned: Vec
    f_vehicle_ned: Vec

    def __post_init__(self) -> None:
        for name in ("f_load_ned", "f_vehicle_ned"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(x) for x in v):
                raise ValueError(f"ExternalForces.{name} must be 3 finite numbers, got {v}")


@dataclass(frozen=True, slots=True)
class DragModel:
    """Quadratic air drag F = −c ‖v − w‖ (v − w) [N] of the load (``c_load``) and the vehicle
    (``c_vehicle``) [N/(m/s)²] in a wind ``wind_ned`` [m/s]. The law takes the forces' *values*
    from ExternalForces and only their time derivatives from this model (module docstring)."""

    c_load: float
    c_vehicle: float
    wind_ned: Vec

    def __post_init__(self) -> None:
        vals = (self.c_load, self.c_vehicle, *self.wind_ned)
        if len(self.wind_ned) != 3 or not all(math.isfinite(x) for x in vals):
            raise ValueError(f"DragModel needs finite coefficients and a 3-vector wind, got {self}")

    def leaves(self) -> tuple[float, float, Vec]:
        """(−c_load, −c_vehicle, −wind): the drag leaves of the jet graph."""
        w = self.wind_ned
        return -self.c_load, -self.c_vehicle, (-w[0], -w[1], -w[2])


NO_DRAG = DragModel(0.0, 0.0, (0.0, 0.0, 0.0))
DRAG_EPS = 1e-3  # [m/s] smoothing of ‖u‖ in the drag model (companion.control.jet.drag)


def drag_force(c: float, v: Sequence[float], wind: Sequence[float]) -> Vec:
    """−c √(‖v − w‖² + ε²) (v − w) [N]: the value the jets' drag node starts from."""
    u = (v[0] - wind[0], v[1] - wind[1], v[2] - wind[2])
    n = math.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2] + DRAG_EPS * DRAG_EPS)
    return (-c * n * u[0], -c * n * u[1], -c * n * u[2])


def external_terms(m: VehicleModel, ext: ExternalForces | None, drag: DragModel | None = None,
                   v_L: Sequence[float] | None = None, v_Q: Sequence[float] | None = None) -> tuple[Vec, Vec, Vec]:
    """The law's constant terms (c_Fc, c_v, c_F) [N, m/s², N; NED] (module docstring):
    c_Fc = −m_T g e3 − (m_T/m_L) F̂_L (the constant of F_c*), c_v = g e3 + F̂_L/m_L (of v̇_L),
    c_F = −F̂_Q + (m_Q/m_L) F̂_L (of F). ``None`` gives the seed's law (zero forces).
    With a ``drag`` model in the jets (its nodes add F_L(v_L), F_Q(v_Q) to the same places),
    the constants hold the residuals F̂ − F(v) at the current velocities ``v_L``, ``v_Q``
    [m/s, NED], so that the law's forces at order 0 are exactly ``ext``."""
    fl = ext.f_load_ned if ext is not None else (0.0, 0.0, 0.0)
    fq = ext.f_vehicle_ned if ext is not None else (0.0, 0.0, 0.0)
    if drag is not None:
        if v_L is None or v_Q is None:
            raise ValueError(f"external_terms: a drag model needs the velocities v_L and v_Q, got {v_L}, {v_Q}")
        dl, dq = drag_force(drag.c_load, v_L, drag.wind_ned), drag_force(drag.c_vehicle, v_Q, drag.wind_ned)
        fl = (fl[0] - dl[0], fl[1] - dl[1], fl[2] - dl[2])
        fq = (fq[0] - dq[0], fq[1] - dq[1], fq[2] - dq[2])
    return law_terms(m, fl, fq)


def law_terms(m: VehicleModel, fl: Vec, fq: Vec) -> tuple[Vec, Vec, Vec]:
    """``external_terms`` from the constant forces themselves [N, NED]: ``fl`` on the load,
    ``fq`` on the vehicle (with a drag model in the jets: the residuals F̂ − F(v))."""
    m_T, g = m.m_T, m.g
    a, b, c = m_T / m.m_L, 1.0 / m.m_L, m.m_Q / m.m_L
    return ((-a * fl[0], -a * fl[1], -m_T * g - a * fl[2]),
            (b * fl[0], b * fl[1], g + b * fl[2]),
            (c * fl[0] - fq[0], c * fl[1] - fq[1], c * fl[2] - fq[2]))


def load_force_across(m: VehicleModel, q: Vec, b_L_ned: Vec) -> Vec:
    """F̂_L across the cable, m_L Π⊥_q b_L [N, NED], from the observer's load-acceleration bias
    b_L [m/s², NED] (module docstring); ``q`` the unit cable direction."""
    qb = q[0] * b_L_ned[0] + q[1] * b_L_ned[1] + q[2] * b_L_ned[2]
    m_L = m.m_L
    return (m_L * (b_L_ned[0] - qb * q[0]), m_L * (b_L_ned[1] - qb * q[1]), m_L * (b_L_ned[2] - qb * q[2]))


def clamp_norm(v: Sequence[float], limit: float) -> Vec:
    """``v`` scaled down to norm ``limit`` if longer (a bound on what an estimate can do)."""
    n = math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
    if n > limit:
        s = limit / n if n > 0 else 0.0
        return (v[0] * s, v[1] * s, v[2] * s)
    return (float(v[0]), float(v[1]), float(v[2]))
