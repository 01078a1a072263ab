"""Interface types of ``companion.estimation``: one mocap frame in, one estimated state out.

``MocapFrame`` is what the mocap layer hands over after converting ENU/FLU to NED/FRD
(``companion/frames.py``); ``EstimatedState`` is what the controller reads. Both are frozen
slotted dataclasses whose arrays are validated (shape, finite) at construction, with errors
that say what was expected and what arrived (STYLE.md).

``BadSampleError`` (a ``ValueError``) marks a frame the estimator refuses: non-finite data,
a non-unit quaternion, a capture stamp that does not increase, or the load marker on top of
the vehicle's. The real-time layer counts these and carries on with the next frame; the
estimator's state is left untouched by a rejected frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

# A quaternion whose norm differs from 1 by more than this is rejected, not renormalized:
# the mocap layer normalizes, so a larger error means a corrupted or mis-decoded sample.
QUAT_NORM_TOL = 1e-6

# Tolerance on |q| - 1 for the cable direction of an EstimatedState.
_UNIT_TOL = 1e-9


class BadSampleError(ValueError):
    """A mocap frame was rejected (non-finite, non-unit quaternion, stamp not increasing, ...)."""


def _check_array(owner: str, name: str, value: object, shape: tuple[int, ...],
                 error: type[ValueError]) -> None:
    """Raise ``error`` unless ``value`` is a finite real numpy array of ``shape``.

    Fast path: the sum of the elements as Python floats is finite iff every element is
    (NaN and inf propagate) unless finite elements overflow, which the slow path sorts out.
    """
    if not isinstance(value, np.ndarray):
        raise error(f"{owner}.{name}: expected numpy array of shape {shape}, "
                    f"got {type(value).__name__}")
    if value.shape != shape:
        raise error(f"{owner}.{name}: expected shape {shape}, got {value.shape}")
    if value.dtype.kind not in "fiu":
        raise error(f"{owner}.{name}: expected a real dtype, got {value.dtype}")
    if not math.isfinite(sum(value.ravel().tolist())) and not bool(np.isfinite(value).all()):
        raise error(f"{owner}.{name}: expected finite values, got {value.tolist()}")


def _as_frozen_float_array(owner: str, name: str, value: object,
                           shape: tuple[int, ...]) -> np.ndarray:
    """Copy ``value`` to a read-only float64 array of ``shape``; raise BadSampleError if unfit."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise BadSampleError(f"{owner}.{name}: expected real array of shape {shape}, "
                             f"got {value!r}") from exc
    _check_array(owner, name, arr, shape, BadSampleError)
    arr.flags.writeable = False
    return arr


@dataclass(frozen=True, slots=True)
class MocapFrame:
    """One complete mocap frame, already in NED/FRD.

    Attributes:
        t_capture: capture stamp [s]: on the companion clock when it comes from
            companion.mocap.input (clock-synchronised), else the mocap clock; increasing.
        p_quad_ned: vehicle position, shape (3,) [m], NED.
        quat_ned_frd: vehicle attitude, shape (4,), Hamilton (w, x, y, z), unit norm
            (within ``QUAT_NORM_TOL``); either sign.
        p_load_ned: load position, shape (3,) [m], NED (the load is a point).

    Arrays are copied to read-only float64 at construction. Raises ``BadSampleError``
    (a ``ValueError``) on wrong shapes, non-finite values or a non-unit quaternion.
    """

    t_capture: float
    p_quad_ned: np.ndarray
    quat_ned_frd: np.ndarray
    p_load_ned: np.ndarray

    def __post_init__(self) -> None:
        t = self.t_capture
        if isinstance(t, bool) or not isinstance(t, (int, float, np.floating, np.integer)):
            raise BadSampleError(f"MocapFrame.t_capture: expected float [s], got {t!r}")
        if not math.isfinite(t):
            raise BadSampleError(f"MocapFrame.t_capture: expected finite stamp, got {t!r}")
        object.__setattr__(self, "t_capture", float(t))
        for name, shape in (("p_quad_ned", (3,)), ("quat_ned_frd", (4,)), ("p_load_ned", (3,))):
            arr = _as_frozen_float_array("MocapFrame", name, getattr(self, name), shape)
            object.__setattr__(self, name, arr)
        w, x, y, z = self.quat_ned_frd.tolist()
        norm = math.sqrt(w * w + x * x + y * y + z * z)
        if abs(norm - 1.0) > QUAT_NORM_TOL:
            raise BadSampleError(f"MocapFrame.quat_ned_frd: expected unit norm "
                                 f"(tol {QUAT_NORM_TOL:g}), got norm {norm:.9g}")


_VEC3_FIELDS = ("p_L_ned", "v_L_ned", "a_L_ned", "p_Q_ned", "v_Q_ned", "a_Q_ned",
                "omega_frd", "q_ned", "q_dot_ned", "omega_L_ned")


@dataclass(frozen=True, slots=True)
class EstimatedState:
    """Vehicle, load and cable state at time ``t`` (= the latest capture stamp).

    Attributes (arrays shape (3,) unless noted; world vectors in NED):
        t: [s] capture stamp of the newest frame used.
        p_L_ned, v_L_ned, a_L_ned: load position [m], velocity [m/s], acceleration [m/s^2].
        p_Q_ned, v_Q_ned, a_Q_ned: vehicle position, velocity, acceleration.
        R_ned_frd: shape (3, 3), vehicle attitude, ``v_ned = R_ned_frd @ v_frd``.
        omega_frd: vehicle body rate [rad/s], FRD.
        q_ned: unit cable direction q, quad -> load, NED: ``q = (p_L - p_Q)/|p_L - p_Q|``.
        q_dot_ned: [1/s] cable direction rate, ``Pi_perp_q (v_L - v_Q) / l`` (DESIGN §5).
        omega_L_ned: [rad/s] cable angular velocity, NED, ``q x q_dot`` (perpendicular to q).
        cable_length_measured: ``|p_L - p_Q|`` [m].
        taut: ``|cable_length_measured - l| <= taut_tolerance``.

    The estimator returns read-only arrays. Raises ``ValueError`` (expected vs got) on a
    wrong shape, a non-finite value or a non-unit ``q_ned``.
    """

    t: float
    p_L_ned: np.ndarray
    v_L_ned: np.ndarray
    a_L_ned: np.ndarray
    p_Q_ned: np.ndarray
    v_Q_ned: np.ndarray
    a_Q_ned: np.ndarray
    R_ned_frd: np.ndarray
    omega_frd: np.ndarray
    q_ned: np.ndarray
    q_dot_ned: np.ndarray
    omega_L_ned: np.ndarray
    cable_length_measured: float
    taut: bool

    def __post_init__(self) -> None:
        if not isinstance(self.t, float) or not math.isfinite(self.t):
            raise ValueError(f"EstimatedState.t: expected finite float [s], got {self.t!r}")
        for name in _VEC3_FIELDS:
            _check_array("EstimatedState", name, getattr(self, name), (3,), ValueError)
        _check_array("EstimatedState", "R_ned_frd", self.R_ned_frd, (3, 3), ValueError)
        qx, qy, qz = self.q_ned.tolist()
        if abs(qx * qx + qy * qy + qz * qz - 1.0) > _UNIT_TOL:
            raise ValueError(f"EstimatedState.q_ned: expected unit vector, got {self.q_ned.tolist()}")
        length = self.cable_length_measured
        if not isinstance(length, float) or not math.isfinite(length) or length < 0.0:
            raise ValueError("EstimatedState.cable_length_measured: expected finite float "
                             f">= 0 [m], got {length!r}")
        if not isinstance(self.taut, bool):
            raise ValueError(f"EstimatedState.taut: expected bool, got {self.taut!r}")

    @classmethod
    def from_floats(cls, t: float, values: list[float], cable_length_measured: float, taut: bool) -> EstimatedState:
        """The state from its 39 floats in the estimator's order (p_L, p_Q, v_L, v_Q, a_L, a_Q,
        R row by row, ω, q, q̇, ω_L): one read-only buffer, each field a view of it, and the
        same checks as the constructor with one finiteness test over the buffer (the 100 Hz
        path; any failure is reported by the constructor itself)."""
        q = values[30:33]
        ok = (len(values) == 39 and isinstance(t, float) and math.isfinite(t + sum(values))
              and abs(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] - 1.0) <= _UNIT_TOL
              and isinstance(cable_length_measured, float) and math.isfinite(cable_length_measured)
              and cable_length_measured >= 0.0 and isinstance(taut, bool))
        buf = np.array(values, dtype=float)
        buf.flags.writeable = False
        fields = dict(p_L_ned=buf[0:3], v_L_ned=buf[6:9], a_L_ned=buf[12:15], p_Q_ned=buf[3:6], v_Q_ned=buf[9:12],
                      a_Q_ned=buf[15:18], R_ned_frd=buf[18:27].reshape(3, 3), omega_frd=buf[27:30], q_ned=buf[30:33],
                      q_dot_ned=buf[33:36], omega_L_ned=buf[36:39])
        if not ok:
            return cls(t=t, cable_length_measured=cable_length_measured, taut=taut, **fields)  # the errors
        self = object.__new__(cls)
        for name, value in fields.items():
            object.__setattr__(self, name, value)
        object.__setattr__(self, "t", t)
        object.__setattr__(self, "cable_length_measured", cable_length_measured)
        object.__setattr__(self, "taut", taut)
        return self
