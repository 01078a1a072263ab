"""Typed values passed into and out of the controllers (NED world, FRD body, SI units)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import numpy.typing as npt

from slungload_core.maths import G


def _vec(name: str, value: npt.ArrayLike, shape: tuple[int, ...] = (3,)) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"expected `{name}` to have shape {shape}, got {arr.shape}")
    # sum() of finite floats is finite unless it overflows; NaN/inf always propagate.
    if not math.isfinite(sum(arr.ravel().tolist())) and not np.all(np.isfinite(arr)):
        raise ValueError(f"`{name}` must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True, slots=True)
class VehicleModel:
    """What the controller knows of the vehicle (its *model*, not the plant's truth).

    m_Q, m_L [kg]; cable_length ℓ [m]; inertia_diag J [kg m²] (FRD principal axes); g [m/s²].
    """

    m_Q: float
    m_L: float
    cable_length: float
    inertia_diag: tuple[float, float, float]
    g: float = G

    def __post_init__(self) -> None:
        for name in ("m_Q", "m_L", "cable_length", "g"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"VehicleModel.{name} must be finite and > 0, got {v}")
        if len(self.inertia_diag) != 3 or min(self.inertia_diag) <= 0:
            raise ValueError(f"VehicleModel.inertia_diag must be 3 positive values, got {self.inertia_diag}")

    @property
    def m_T(self) -> float:
        return self.m_Q + self.m_L


@dataclass(frozen=True, slots=True)
class SlungLoadGains:
    """Gains of the slung-load controller (DESIGN.md §5, seed §4.5), units in brackets.

    k_x [1/s²], k_v [1/s]: load translation PD (9). k_q [1/s²], k_omega [1/s]: cable PD (12).
    k_R [1/s]: finite-time attitude gain in φ; p ∈ (1, 2); lam: distinct positive weights of Ψ.
    k_omega_b [1/s]: angular-velocity error gain of the torque law (8).
    g_I [1/kg·…], k_xI [1/s], k_qI [1/s]: disturbance estimator (14); delta_max [N]: its bound
    across the thrust axis (body x, y), delta_max_z [N] along it (None: delta_max, the seed's
    ball): a mass or thrust error lands on body z and needs a looser bound than a side force.
    e_x_max [m], e_v_max [m/s]: the saturated PD's scales in (9) (0 = the seed's linear PD).
    g_c, c_max [N/(m/s)²]: adaptation gain and bound of the vehicle's drag coefficient ĉ_Q
    (companion.control.external; 0 = off).
    force_floor [N]: Assumption 2 floor on ‖F_c‖ and ‖F‖.
    delta_gate_x [m], delta_gate_v [m/s], delta_gate_q [rad], delta_gate_omega [rad/s]: the
    estimator's anti-windup gates (0 position/direction gate = off); delta_gate_hold_s [s] the
    longest either gate holds (0 = no limit); see SlungLoadController.
    """

    k_x: float
    k_v: float
    k_q: float
    k_omega: float
    k_R: float
    k_omega_b: float
    p: float
    lam: tuple[float, float, float]
    g_I: float
    k_xI: float
    k_qI: float
    delta_max: float
    force_floor: float
    delta_gate_x: float = 0.0
    delta_gate_v: float = 0.0
    delta_gate_q: float = 0.0
    delta_gate_omega: float = 0.0
    delta_gate_hold_s: float = 0.0
    delta_max_z: float | None = None
    e_x_max: float = 0.0
    e_v_max: float = 0.0
    g_c: float = 0.0
    c_max: float = 0.2

    def __post_init__(self) -> None:
        if not (1.0 < self.p < 2.0):
            raise ValueError(f"gains.p must satisfy 1 < p < 2, got {self.p}")
        lam = tuple(self.lam)
        if len(lam) != 3 or min(lam) <= 0 or len(set(lam)) != 3:
            raise ValueError(f"gains.lambda must be 3 distinct positive values, got {lam}")
        for name in ("k_x", "k_v", "k_q", "k_omega", "k_R", "k_omega_b", "force_floor"):
            if not getattr(self, name) > 0:
                raise ValueError(f"gains.{name} must be > 0, got {getattr(self, name)}")
        if self.delta_max_z is not None and not self.delta_max_z >= 0:
            raise ValueError(f"gains.delta_max_z must be >= 0, got {self.delta_max_z}")
        for name in ("g_I", "k_xI", "k_qI", "delta_max", "g_c", "c_max", "e_x_max", "e_v_max"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"gains.{name} must be >= 0, got {getattr(self, name)}")


@dataclass(frozen=True, slots=True)
class ControlState:
    """The state a controller acts on, at time t [s].

    p_L_ned, v_L_ned: load position [m] / velocity [m/s]. q: unit cable direction quad→load.
    omega_L_ned: cable angular velocity ω_L = q × q̇ [rad/s] (⊥ q). R_ned_frd: attitude.
    omega_frd: body rates [rad/s]. p_Q_ned / v_Q_ned: vehicle position / velocity (used by the
    quad-only baseline; for the slung-load law they follow from the load and cable).
    """

    t: float
    p_L_ned: np.ndarray
    v_L_ned: np.ndarray
    q: np.ndarray
    omega_L_ned: np.ndarray
    R_ned_frd: np.ndarray
    omega_frd: np.ndarray
    p_Q_ned: np.ndarray
    v_Q_ned: np.ndarray

    def __post_init__(self) -> None:
        for name in ("p_L_ned", "v_L_ned", "q", "omega_L_ned", "omega_frd", "p_Q_ned", "v_Q_ned"):
            object.__setattr__(self, name, _vec(name, getattr(self, name)))
        object.__setattr__(self, "R_ned_frd", _vec("R_ned_frd", self.R_ned_frd, (3, 3)))
        nq = float(np.linalg.norm(self.q))
        if abs(nq - 1.0) > 1e-6:
            raise ValueError(f"`q` must be a unit vector, got norm {nq:.9f}")

    @classmethod
    def from_floats(cls, t: float, p_L_ned: Sequence[float], v_L_ned: Sequence[float], q: Sequence[float],
                    omega_L_ned: Sequence[float], R_rows: Sequence[Sequence[float]], omega_frd: Sequence[float],
                    p_Q_ned: Sequence[float], v_Q_ned: Sequence[float]) -> ControlState:
        """The same state and checks from 3-sequences of floats (``R_rows``: three rows), with
        one finiteness check over all of them instead of one per field: the control step's
        path from the observer's prediction."""
        vecs = (p_L_ned, v_L_ned, q, omega_L_ned, omega_frd, p_Q_ned, v_Q_ned, *R_rows)
        # the constructor's arguments (it converts them to arrays), for its errors
        fields: tuple[Any, ...] = (p_L_ned, v_L_ned, q, omega_L_ned, R_rows, omega_frd, p_Q_ned, v_Q_ned)
        if len(R_rows) != 3 or any(len(v) != 3 for v in vecs):
            return cls(t, *fields)  # the errors
        total = 0.0
        for v in vecs:
            total += v[0] + v[1] + v[2]
        nq = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2])
        if not math.isfinite(total) or abs(nq - 1.0) > 1e-6:
            return cls(t, *fields)  # the errors
        self = object.__new__(cls)
        arr = np.array
        for name, v in (("p_L_ned", p_L_ned), ("v_L_ned", v_L_ned), ("q", q), ("omega_L_ned", omega_L_ned),
                        ("omega_frd", omega_frd), ("p_Q_ned", p_Q_ned), ("v_Q_ned", v_Q_ned)):
            object.__setattr__(self, name, arr(v, dtype=float))
        object.__setattr__(self, "R_ned_frd", arr(R_rows, dtype=float))
        object.__setattr__(self, "t", t)
        return self


class ReferenceJet(Protocol):
    """What the controllers read of a reference sample (companion.trajectory.reference.RefJet):
    the position's derivatives 0..6 [m/s^k, NED] as rows, shape (7, 3), and the heading's
    derivatives 0..6 [rad/s^k], shape (7,)."""

    @property
    def p_ned_derivs(self) -> np.ndarray: ...

    @property
    def yaw_derivs(self) -> np.ndarray: ...


@dataclass(frozen=True, slots=True)
class ControlOutput:
    """A controller's command plus the diagnostics the logs and metrics need.

    thrust_n [N] collective thrust f (16); omega_cmd_frd [rad/s] rate-law command;
    torque_frd [N m] torque-law command (zeros for the rate law). F_ned: desired total force
    (13) [N]; q_d: desired cable direction; R_d_ned_frd: desired attitude (15);
    omega_d_frd: ω_b^d [rad/s]; psi_att: Ψ(R_e) (the V₁ of the figures); e_x, e_v [m, m/s];
    e_q, e_omega: cable errors; delta_hat_frd: Δ̄ [N] after this step's update;
    force_floor_active: Assumption 2 guard engaged this step.
    """

    thrust_n: float
    omega_cmd_frd: np.ndarray
    torque_frd: np.ndarray
    F_ned: np.ndarray
    q_d: np.ndarray
    R_d_ned_frd: np.ndarray
    omega_d_frd: np.ndarray
    psi_att: float
    e_x: np.ndarray
    e_v: np.ndarray
    e_q: np.ndarray
    e_omega: np.ndarray
    delta_hat_frd: np.ndarray
    force_floor_active: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
