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

from dataclasses import dataclass

from companion.control import jet
from companion.control.jet import Node, Vec


@dataclass(frozen=True, slots=True)
class DesiredAttitude:
    R_d: tuple[Vec, Vec, Vec]  # row-major 3×3 nested tuples, R_ned_frd
    omega_d: Vec  # ω_b^d [rad/s, FRD]
    omegadot_d: Vec  # ω̇_b^d [rad/s², FRD] (zeros when not requested)
    floor_active: bool


def guarded(v: Node, floor: float, fallback: Vec) -> jet.Guard:
    """Assumption 2 guard: a jet whose value has norm ≥ ``floor`` (see ``jet.Guard``)."""
    return jet.Guard(v, floor, fallback)


@dataclass(slots=True)
class AttitudeJets:
    """The jets of (15): columns b1, b2, r3 of R_d, ω_b^d components, and the guards."""

    b1: Node
    b2: Node
    r3: Node
    w: tuple[Node, Node, Node]
    force_guard: jet.Guard
    heading_guard: jet.HeadingFallback


def attitude_jets(F: Node, psi: Node, force_floor: float) -> AttitudeJets:
    """Build (not evaluate) the jets of R_d and ω_b^d from those of F (NED) and ψ."""
    Fg = guarded(F, force_floor, (0.0, 0.0, -1.0))
    r3 = jet.normalize(Fg, -1.0)
    r1 = jet.HeadingFallback(r3, jet.Heading(psi))
    b2 = jet.normalize(jet.Cross(r3, r1))
    b1 = jet.Cross(b2, r3)
    w = (jet.Dot(r3, jet.Deriv(b2)), jet.Dot(b1, jet.Deriv(r3)), jet.Dot(b2, jet.Deriv(b1)))
    return AttitudeJets(b1, b2, r3, w, Fg, r1)


def desired_attitude(F: Node, psi: Node, force_floor: float, *, with_rate_derivative: bool) -> DesiredAttitude:
    """R_d, ω_b^d (and ω̇_b^d if asked) from jets of F (NED) and ψ (module docstring)."""
    A = attitude_jets(F, psi, force_floor)
    B1, B2, B3 = A.b1.get(0), A.b2.get(0), A.r3.get(0)
    R_d = (
        (B1[0], B2[0], B3[0]),
        (B1[1], B2[1], B3[1]),
        (B1[2], B2[2], B3[2]),
    )
    w1, w2, w3 = A.w
    omega_d = (w1.get(0), w2.get(0), w3.get(0))
    if with_rate_derivative:
        omegadot_d = (w1.get(1), w2.get(1), w3.get(1))
    else:
        omegadot_d = (0.0, 0.0, 0.0)
    return DesiredAttitude(R_d, omega_d, omegadot_d, A.force_guard.engaged or A.heading_guard.engaged)
