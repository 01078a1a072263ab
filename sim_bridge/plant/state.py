"""Plant state snapshot (`PlantState`) and the plant's quaternion <-> rotation conversions.

Quaternions are Hamilton (w, x, y, z) and rotate FRD vectors into NED:
``v_ned = R_ned_frd @ v_frd``, ``R_ned_frd = R(quat_wxyz)``. The conversions are numpy
wrappers of `slungload_core.maths` (``quat_to_R9``, ``quat_from_rows``); they are not in
the 1 kHz path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from sim_bridge.plant.params import _frozen_array
from slungload_core.maths import quat_from_rows, quat_to_R9, quat_unit

_ORTHO_TOL = 1e-6


def rotation_from_quat(quat_wxyz: np.ndarray | tuple[float, ...]) -> np.ndarray:
    """R_ned_frd (3, 3) of the Hamilton quaternion (w, x, y, z), (4,); need not be unit: R(q/|q|)
    (ZeroDivisionError for a zero quaternion)."""
    w, x, y, z = (float(v) for v in quat_wxyz)
    return np.array(quat_to_R9(quat_unit((w, x, y, z)))).reshape(3, 3)


def quat_from_rotation(R: np.ndarray) -> np.ndarray:
    """Unit Hamilton quaternion (w, x, y, z), w >= 0, (4,), of a rotation matrix (3, 3)
    (Shepperd's method, `slungload_core.maths.quat_from_rows`)."""
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"quat_from_rotation: expected R of shape (3, 3), got {R.shape}")
    return np.array(quat_from_rows(*R.ravel().tolist()))


@dataclass(frozen=True, slots=True)
class PlantState:
    """Snapshot of the two-body plant at time t (SI; arrays copied read-only, validated).

    Attributes:
        t: plant time [s].
        p_Q_ned, v_Q_ned: quadrotor CoM position [m] and velocity [m/s], NED, (3,).
        R_ned_frd: attitude, rotates FRD into NED, (3, 3) orthonormal, det +1 (tol 1e-6).
        omega_frd: body angular velocity [rad/s], FRD, (3,).
        p_L_ned, v_L_ned: load position [m] and velocity [m/s], NED, (3,).
        motor_thrust_n: actual thrust of motors 1..4 [N], (4,) (PX4 quad-X order, see
            `rate_loop.py`), after thrust_gain and battery sag.
        cable_taut: True while the cable constraint is active; False = slack (free bodies).
        tension_n: cable tension T [N], >= 0 (0 when slack).
        quad_landed: True while the quad stands on the ground (set by the plant; on input
            the plant decides contact from the geometry, see `Plant`).
        load_on_ground: True while the load rests on the ground (same).
    """

    t: float
    p_Q_ned: np.ndarray
    v_Q_ned: np.ndarray
    R_ned_frd: np.ndarray
    omega_frd: np.ndarray
    p_L_ned: np.ndarray
    v_L_ned: np.ndarray
    motor_thrust_n: np.ndarray
    cable_taut: bool
    tension_n: float
    quad_landed: bool = False
    load_on_ground: bool = False

    def __post_init__(self) -> None:
        own = "PlantState"
        if not (isinstance(self.t, (int, float)) and math.isfinite(self.t)):
            raise ValueError(f"{own}.t: expected a finite number, got {self.t!r}")
        for name in ("p_Q_ned", "v_Q_ned", "omega_frd", "p_L_ned", "v_L_ned"):
            object.__setattr__(self, name, _frozen_array(own, name, getattr(self, name), (3,)))
        R = _frozen_array(own, "R_ned_frd", self.R_ned_frd, (3, 3))
        ortho_err = float(np.abs(R.T @ R - np.eye(3)).max())
        if ortho_err > _ORTHO_TOL or np.linalg.det(R) <= 0.0:
            raise ValueError(f"{own}.R_ned_frd: expected a rotation (|R^T R - I| <= {_ORTHO_TOL}, "
                             f"det +1), got |R^T R - I| = {ortho_err:.3g}, "
                             f"det {np.linalg.det(R):.6g}")
        object.__setattr__(self, "R_ned_frd", R)
        object.__setattr__(self, "motor_thrust_n",
                           _frozen_array(own, "motor_thrust_n", self.motor_thrust_n, (4,)))
        for name in ("cable_taut", "quad_landed", "load_on_ground"):
            value = getattr(self, name)
            if not isinstance(value, (bool, np.bool_)):
                raise ValueError(f"{own}.{name}: expected bool, got {value!r}")
            object.__setattr__(self, name, bool(value))
        if not (isinstance(self.tension_n, (int, float)) and math.isfinite(self.tension_n)
                and self.tension_n >= 0.0):
            raise ValueError(f"{own}.tension_n: expected a finite number >= 0, "
                             f"got {self.tension_n!r}")
        if np.linalg.norm(self.p_L_ned - self.p_Q_ned) <= 0.0:
            raise ValueError(f"{own}: load and quadrotor coincide at {self.p_Q_ned.tolist()}")

    @classmethod
    def _trusted(cls, t: float, p_Q_ned: np.ndarray, v_Q_ned: np.ndarray, R_ned_frd: np.ndarray,
                 omega_frd: np.ndarray, p_L_ned: np.ndarray, v_L_ned: np.ndarray,
                 motor_thrust_n: np.ndarray, cable_taut: bool, tension_n: float,
                 quad_landed: bool = False, load_on_ground: bool = False) -> PlantState:
        """Build without validation, for the plant's own output (its invariants hold by
        construction: unit quaternion, finite state). Arrays are made read-only, not copied."""
        self = object.__new__(cls)
        for name, value in (("p_Q_ned", p_Q_ned), ("v_Q_ned", v_Q_ned), ("R_ned_frd", R_ned_frd),
                            ("omega_frd", omega_frd), ("p_L_ned", p_L_ned), ("v_L_ned", v_L_ned),
                            ("motor_thrust_n", motor_thrust_n)):
            value.flags.writeable = False
            object.__setattr__(self, name, value)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "cable_taut", cable_taut)
        object.__setattr__(self, "tension_n", tension_n)
        object.__setattr__(self, "quad_landed", quad_landed)
        object.__setattr__(self, "load_on_ground", load_on_ground)
        return self

    @property
    def q(self) -> np.ndarray:
        """Cable direction, unit vector from the quad CoM to the load, NED (3,) (DESIGN §5)."""
        d = self.p_L_ned - self.p_Q_ned
        return d / np.linalg.norm(d)

    @property
    def q_dot(self) -> np.ndarray:
        """d/dt q [1/s], NED (3,): Π⊥_q (v_L - v_Q) / |p_L - p_Q|."""
        d = self.p_L_ned - self.p_Q_ned
        dist = np.linalg.norm(d)
        q = d / dist
        dv = self.v_L_ned - self.v_Q_ned
        return (dv - q * (q @ dv)) / dist

    @property
    def omega_L(self) -> np.ndarray:
        """Cable angular velocity ω_L = q × q̇ [rad/s], NED (3,) (DESIGN eq. (4))."""
        return np.cross(self.q, self.q_dot)

    @property
    def quat_wxyz(self) -> np.ndarray:
        """Attitude as a unit Hamilton quaternion (w, x, y, z), w >= 0, (4,)."""
        return quat_from_rotation(self.R_ned_frd)
