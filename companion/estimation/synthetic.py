"""Deterministic synthetic mocap streams with analytic truth, for estimator tests and benchmarks.

``slung_lissajous_truth``: the seed's Lissajous load path ``x_L = (sin 0.5t, sin t,
0.25 cos 0.5t) + (0, 0, -altitude)`` [m, NED], a cable swinging like a 2-axis pendulum
(``q = (sin th cos ph, sin ph, cos th cos ph)``, ``th = 0.25 sin(3.1 t)``,
``ph = 0.15 sin(2.9 t + 0.7)``), ``x_Q = x_L - l q``, and a ZYX-Euler vehicle attitude with
slow and fast components (body rates up to 1.45 rad/s). Every derivative is analytic.

``constant_rate_truth``: ``q(t) = q0 ⊗ Exp(omega_frd t)``, a constant body rate.

``sample_frames``: noisy ``MocapFrame`` s at chosen samples: Gaussian position noise per
axis, attitude noise ``q_meas = q ⊗ Exp(n)`` with ``n ~ N(0, att_sigma^2 I)`` in FRD, random
quaternion sign, and random frame drops, from a fixed seed.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from companion.estimation.types import MocapFrame
from slungload_core.geometry.so3 import quat_mul


@dataclass(frozen=True, slots=True)
class MotionTruth:
    """Analytic motion sampled at ``t``, shape (N,); vectors (N, 3) NED, quaternions (N, 4)."""

    t: np.ndarray
    p_L_ned: np.ndarray
    v_L_ned: np.ndarray
    a_L_ned: np.ndarray
    p_Q_ned: np.ndarray
    v_Q_ned: np.ndarray
    a_Q_ned: np.ndarray
    quat_ned_frd: np.ndarray
    omega_frd: np.ndarray
    q: np.ndarray
    q_dot: np.ndarray


def quat_exp_np(r: np.ndarray) -> np.ndarray:
    """Row-wise unit quaternion of rotation vectors, (N, 3) [rad] -> (N, 4)."""
    r = np.asarray(r, dtype=float)
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    s = 0.5 * np.sinc(theta / (2.0 * np.pi))  # sin(theta/2)/theta, well-defined at 0
    return np.concatenate([np.cos(0.5 * theta), s * r], axis=-1)


def _zyx_quat_and_rate(phi, phid, th, thd, psi, psid) -> tuple[np.ndarray, np.ndarray]:
    """Quaternion of ``Rz(psi) Ry(th) Rx(phi)`` and the FRD body rate from Euler rates."""
    cp, sp = np.cos(0.5 * phi), np.sin(0.5 * phi)
    ct, st = np.cos(0.5 * th), np.sin(0.5 * th)
    cs, ss = np.cos(0.5 * psi), np.sin(0.5 * psi)
    quat = np.stack([cp * ct * cs + sp * st * ss,
                     sp * ct * cs - cp * st * ss,
                     cp * st * cs + sp * ct * ss,
                     cp * ct * ss - sp * st * cs], axis=-1)
    omega = np.stack([phid - psid * np.sin(th),
                      thd * np.cos(phi) + psid * np.sin(phi) * np.cos(th),
                      -thd * np.sin(phi) + psid * np.cos(phi) * np.cos(th)], axis=-1)
    return quat, omega


def slung_lissajous_truth(t: np.ndarray, *, cable_length: float = 1.0,
                          altitude: float = 1.5) -> MotionTruth:
    """The module docstring's load/cable/vehicle motion at times ``t`` [s], shape (N,)."""
    t = np.asarray(t, dtype=float)
    s5, c5, s1, c1 = np.sin(0.5 * t), np.cos(0.5 * t), np.sin(t), np.cos(t)
    zero = np.zeros_like(t)
    p_L = np.stack([s5, s1, 0.25 * c5 - altitude], axis=-1)
    v_L = np.stack([0.5 * c5, c1, -0.125 * s5], axis=-1)
    a_L = np.stack([-0.25 * s5, -s1, -0.0625 * c5], axis=-1)

    w_th, w_ph = 3.1, 2.9
    th, thd, thdd = (0.25 * np.sin(w_th * t), 0.25 * w_th * np.cos(w_th * t),
                     -0.25 * w_th ** 2 * np.sin(w_th * t))
    arg = w_ph * t + 0.7
    ph, phd, phdd = (0.15 * np.sin(arg), 0.15 * w_ph * np.cos(arg),
                     -0.15 * w_ph ** 2 * np.sin(arg))
    st, ct, sp, cp = np.sin(th), np.cos(th), np.sin(ph), np.cos(ph)
    q = np.stack([st * cp, sp, ct * cp], axis=-1)
    dq_th = np.stack([ct * cp, zero, -st * cp], axis=-1)
    dq_ph = np.stack([-st * sp, cp, -ct * sp], axis=-1)
    dq_thth = np.stack([-st * cp, zero, -ct * cp], axis=-1)
    dq_thph = np.stack([-ct * sp, zero, st * sp], axis=-1)
    dq_phph = np.stack([-st * cp, -sp, -ct * cp], axis=-1)
    thd_, phd_ = thd[:, None], phd[:, None]
    q_dot = dq_th * thd_ + dq_ph * phd_
    q_ddot = (dq_thth * thd_ ** 2 + 2.0 * dq_thph * thd_ * phd_ + dq_phph * phd_ ** 2
              + dq_th * thdd[:, None] + dq_ph * phdd[:, None])
    l = cable_length

    phi = 0.25 * np.sin(3.0 * t) + 0.04 * np.sin(11.0 * t)
    phid = 0.75 * np.cos(3.0 * t) + 0.44 * np.cos(11.0 * t)
    tha = 0.2 * np.sin(2.5 * t + 0.5) + 0.03 * np.sin(13.0 * t + 1.0)
    thad = 0.5 * np.cos(2.5 * t + 0.5) + 0.39 * np.cos(13.0 * t + 1.0)
    psi, psid = 0.5 * np.sin(0.7 * t), 0.35 * np.cos(0.7 * t)
    quat, omega = _zyx_quat_and_rate(phi, phid, tha, thad, psi, psid)
    return MotionTruth(t=t, p_L_ned=p_L, v_L_ned=v_L, a_L_ned=a_L,
                       p_Q_ned=p_L - l * q, v_Q_ned=v_L - l * q_dot, a_Q_ned=a_L - l * q_ddot,
                       quat_ned_frd=quat, omega_frd=omega, q=q, q_dot=q_dot)


def constant_rate_truth(t: np.ndarray, *, omega_frd: tuple[float, float, float],
                        quat0_ned_frd: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0),
                        p_Q_ned: tuple[float, float, float] = (0.0, 0.0, -1.0),
                        cable_length: float = 1.0) -> MotionTruth:
    """Vehicle at rest at ``p_Q_ned`` rotating at constant body rate; load hanging below it."""
    t = np.asarray(t, dtype=float)
    n = t.shape[0]
    omega = np.broadcast_to(np.asarray(omega_frd, dtype=float), (n, 3)).copy()
    quat0 = np.broadcast_to(np.asarray(quat0_ned_frd, dtype=float), (n, 4))
    quat = quat_mul(quat0, quat_exp_np(omega * t[:, None]))
    zeros = np.zeros((n, 3))
    p_Q = np.broadcast_to(np.asarray(p_Q_ned, dtype=float), (n, 3)).copy()
    q = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (n, 3)).copy()
    return MotionTruth(t=t, p_L_ned=p_Q + cable_length * q, v_L_ned=zeros, a_L_ned=zeros,
                       p_Q_ned=p_Q, v_Q_ned=zeros, a_Q_ned=zeros, quat_ned_frd=quat,
                       omega_frd=omega, q=q, q_dot=zeros)


def sample_frames(truth: MotionTruth, *, pos_sigma: float = 5e-4,
                  att_sigma_rad: float = 0.0034906585039886592, drop_fraction: float = 0.005,
                  seed: int = 1, flip_signs: bool = True) -> tuple[list[MocapFrame], np.ndarray]:
    """Noisy frames of ``truth``; returns ``(frames, kept)`` with ``kept`` the sample indices.

    ``pos_sigma`` [m] per axis, ``att_sigma_rad`` [rad] per FRD axis (default 0.2 deg).
    The first sample is never dropped. Every random draw is made for every sample (dropped
    or not, flipped or not), so the noise at a sample depends only on ``seed`` and the sigmas.
    """
    rng = np.random.default_rng(seed)
    n = int(truth.t.shape[0])
    n_L = rng.normal(0.0, pos_sigma, (n, 3))
    n_Q = rng.normal(0.0, pos_sigma, (n, 3))
    n_att = rng.normal(0.0, att_sigma_rad, (n, 3))
    flip = rng.random(n) < 0.5
    sign = np.where(flip, -1.0, 1.0) if flip_signs else np.ones(n)
    drop = rng.random(n) < drop_fraction
    drop[0] = False
    quat = quat_mul(truth.quat_ned_frd, quat_exp_np(n_att)) * sign[:, None]
    quat /= np.linalg.norm(quat, axis=1, keepdims=True)
    p_L = truth.p_L_ned + n_L
    p_Q = truth.p_Q_ned + n_Q
    kept = np.flatnonzero(~drop)
    frames = [MocapFrame(t_capture=float(truth.t[i]), p_quad_ned=p_Q[i],
                         quat_ned_frd=quat[i], p_load_ned=p_L[i]) for i in kept]
    return frames, kept
