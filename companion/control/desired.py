"""Desired attitude (15) and its angular velocity / acceleration from a force jet.

Given the jet of the desired total force F [N, NED] and of the heading angle ψ [rad]:
  r3^d = −F/‖F‖,  r1^d = (cos ψ, sin ψ, 0),
  b2 = r3^d × r1^d / ‖r3^d × r1^d‖,  b1 = b2 × r3^d  (= −r3^d×(r3^d×r1^d)/‖·‖),    (15)
  R_d = [b1 b2 r3^d].
[ω_b^d]^ = R_dᵀ Ṙ_d has entries (R_dᵀṘ_d)_ij = b_i·ḃ_j, so
  ω_b^d = (b3·ḃ2, b1·ḃ3, b2·ḃ1),
and its jet follows from the jets of the b_i: coefficient 0 needs F up to order 1 (rate law),
coefficient 1 (ω̇_b^d, torque law) needs F up to order 2.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.control import jet
from companion.control.jet import Node, Vec


@dataclass(frozen=True, slots=True)
class DesiredAttitude:
    R_d: tuple  # row-major 3×3 nested tuples, R_ned_frd
    omega_d: Vec  # ω_b^d [rad/s, FRD]
    omegadot_d: Vec  # ω̇_b^d [rad/s², FRD] (zeros when not requested)
    floor_active: bool


def guarded(v: Node, floor: float, fallback: Vec) -> tuple[Node, bool]:
    """Assumption 2 guard: a jet whose value has norm ≥ ``floor``.

    If ‖v(t0)‖ < floor the order-0 value is pushed out to ``floor`` along its own direction (or
    ``fallback`` if it has none); higher orders are kept. Returns (jet, engaged).
    """
    x, y, z = v.get(0)
    n = math.sqrt(x * x + y * y + z * z)
    if n >= floor:
        return v, False
    if n > 1e-12:
        d = (x / n, y / n, z / n)
    else:
        d = fallback
    shift = (d[0] * floor - x, d[1] * floor - y, d[2] * floor - z)
    return jet.VSum([(1.0, v)], const=shift), True


def desired_attitude(F: Node, psi: Node, force_floor: float, *, with_rate_derivative: bool) -> DesiredAttitude:
    """R_d, ω_b^d (and ω̇_b^d if asked) from jets of F (NED) and ψ (module docstring)."""
    Fg, engaged = guarded(F, force_floor, (0.0, 0.0, -1.0))
    r3 = jet.normalize(Fg, -1.0)
    r1 = jet.Heading(psi)
    c = jet.Cross(r3, r1)
    cx, cy, cz = c.get(0)
    if cx * cx + cy * cy + cz * cz < 1e-12:  # thrust along the heading: keep any valid frame
        engaged = True
        r1 = jet.VConst([(0.0, 0.0, 1.0) if abs(r3.get(0)[2]) < 0.9 else (1.0, 0.0, 0.0)])
        c = jet.Cross(r3, r1)
    b2 = jet.normalize(c)
    b1 = jet.Cross(b2, r3)
    w1 = jet.Dot(r3, jet.Deriv(b2))
    w2 = jet.Dot(b1, jet.Deriv(r3))
    w3 = jet.Dot(b2, jet.Deriv(b1))
    B1, B2, B3 = b1.get(0), b2.get(0), r3.get(0)
    R_d = (
        (B1[0], B2[0], B3[0]),
        (B1[1], B2[1], B3[1]),
        (B1[2], B2[2], B3[2]),
    )
    omega_d = (w1.get(0), w2.get(0), w3.get(0))
    if with_rate_derivative:
        omegadot_d = (w1.get(1), w2.get(1), w3.get(1))
    else:
        omegadot_d = (0.0, 0.0, 0.0)
    return DesiredAttitude(R_d, omega_d, omegadot_d, engaged)
