"""The ONLY place with ENU<->NED, FLU<->FRD and quaternion-order conversions.

Mocap drivers and ROS speak REP-103: world ENU (x east, y north, z up), body FLU (x forward,
y left, z up), quaternions (x, y, z, w).  The companion works in world NED (x north, y east,
z down), body FRD (x forward, y right, z down), Hamilton quaternions (w, x, y, z)
(DESIGN.md §3).  Derivation:

    p_ned = T p_enu,   T = [[0, 1, 0], [1, 0, 0], [0, 0, -1]]   (swap x/y, flip z)
    v_frd = D v_flu,   D = diag(1, -1, -1)                       (flip y and z)
    v_ned = R_ned_frd v_frd = T R_enu_flu D^-1 v_frd   =>   R_ned_frd = T R_enu_flu D

(D^-1 = D).  T and D are themselves rotations: T is pi about (1, 1, 0)/sqrt(2) with quaternion
q_T = (0, 1, 1, 0)/sqrt(2), D is pi about x with q_D = (0, 1, 0, 0), so
q_ned_frd = q_T ⊗ q_enu_flu ⊗ q_D, which expands to

    (w, x, y, z)_ned_frd = ((w + z), (x + y), (x - y), (w - z)) / sqrt(2)     (overall sign free)

T = T^-1 and D = D^-1, so every map here is its own inverse; the inverse names exist so call
sites read in the direction of the data.  The quaternion maps are linear, so q and -q map to
q' and -q' (the same rotation).

Shapes: vectors (3,) or (N, 3); rotations (3, 3) or (N, 3, 3); quaternions (4,) or (N, 4).
"""

import math

import numpy as np

from slungload_core.geometry._validate import as_float_array

_S = 1.0 / math.sqrt(2.0)

T_NED_ENU = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
T_NED_ENU.flags.writeable = False
D_FRD_FLU = np.diag([1.0, -1.0, -1.0])
D_FRD_FLU.flags.writeable = False


# ----------------------------------------------------------------------------- world vectors
def p_ned_from_enu(p_enu: object) -> np.ndarray:
    """World vector ENU -> NED: (e, n, u) -> (n, e, -u).  Positions, velocities, forces."""
    p = as_float_array(p_enu, "p_enu", (3,), batch=True)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


def p_enu_from_ned(p_ned: object) -> np.ndarray:
    """World vector NED -> ENU: (n, e, d) -> (e, n, -d)."""
    p = as_float_array(p_ned, "p_ned", (3,), batch=True)
    return np.stack([p[..., 1], p[..., 0], -p[..., 2]], axis=-1)


# ----------------------------------------------------------------------------- body vectors
def v_frd_from_flu(v_flu: object) -> np.ndarray:
    """Body vector FLU -> FRD: (f, l, u) -> (f, -l, -u).  Body rates, offsets, forces."""
    v = as_float_array(v_flu, "v_flu", (3,), batch=True)
    out: np.ndarray = v * np.array([1.0, -1.0, -1.0])
    return out


def v_flu_from_frd(v_frd: object) -> np.ndarray:
    """Body vector FRD -> FLU: (f, r, d) -> (f, -r, -d)."""
    v = as_float_array(v_frd, "v_frd", (3,), batch=True)
    out: np.ndarray = v * np.array([1.0, -1.0, -1.0])
    return out


# ----------------------------------------------------------------------------- rotations
def R_ned_frd_from_R_enu_flu(R_enu_flu: object) -> np.ndarray:
    """Attitude ENU/FLU -> NED/FRD: R_ned_frd = T @ R_enu_flu @ D.  (..., 3, 3)."""
    R = as_float_array(R_enu_flu, "R_enu_flu", (3, 3), batch=True)
    return T_NED_ENU @ R @ D_FRD_FLU


def R_enu_flu_from_R_ned_frd(R_ned_frd: object) -> np.ndarray:
    """Attitude NED/FRD -> ENU/FLU: R_enu_flu = T @ R_ned_frd @ D.  (..., 3, 3)."""
    R = as_float_array(R_ned_frd, "R_ned_frd", (3, 3), batch=True)
    return T_NED_ENU @ R @ D_FRD_FLU


# ----------------------------------------------------------------------------- quaternions
def _swap_frames(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack([w + z, x + y, x - y, w - z], axis=-1) * _S


def quat_ned_frd_from_enu_flu(q_enu_flu_wxyz: object) -> np.ndarray:
    """Attitude quaternion (w, x, y, z) ENU/FLU -> NED/FRD (= q_T ⊗ q ⊗ q_D).  (..., 4).

    Preserves the norm and the sign choice (q and -q map to opposite outputs).
    """
    q = as_float_array(q_enu_flu_wxyz, "q_enu_flu_wxyz", (4,), batch=True)
    return _swap_frames(q)


def quat_enu_flu_from_ned_frd(q_ned_frd_wxyz: object) -> np.ndarray:
    """Attitude quaternion (w, x, y, z) NED/FRD -> ENU/FLU (the same involution).  (..., 4)."""
    q = as_float_array(q_ned_frd_wxyz, "q_ned_frd_wxyz", (4,), batch=True)
    return _swap_frames(q)


def quat_wxyz_from_xyzw(q_xyzw: object) -> np.ndarray:
    """Reorder (x, y, z, w) (ROS, scipy default) -> (w, x, y, z) (Hamilton scalar first)."""
    q = as_float_array(q_xyzw, "q_xyzw", (4,), batch=True)
    return np.concatenate([q[..., 3:], q[..., :3]], axis=-1)


def quat_xyzw_from_wxyz(q_wxyz: object) -> np.ndarray:
    """Reorder (w, x, y, z) -> (x, y, z, w) for ROS messages."""
    q = as_float_array(q_wxyz, "q_wxyz", (4,), batch=True)
    return np.concatenate([q[..., 1:], q[..., :1]], axis=-1)
