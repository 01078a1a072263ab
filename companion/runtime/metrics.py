"""Flight metrics of DESIGN.md §8 from a logged flight (arrays at the control rate)."""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from slungload_core.maths import G

METRIC_KEYS = (
    "trajectory", "controller", "profile", "seed", "duration_s", "window_start_s", "load_rmse_m",
    "load_max_err_m", "quad_rmse_m", "cable_err_rms_rad", "attitude_psi_rms", "disturbance_true_n",
    "disturbance_est_n", "thrust_saturation_fraction", "max_tilt_deg", "exit", "wall_s",
    "realtime_factor",
)


def window_start_for(trajectory: str) -> float:
    """RMS windows of the seed: t ≥ 30 s (Lissajous), t ≥ 20 s (circle), else t ≥ 10 s."""
    return {"lissajous": 30.0, "circle": 20.0}.get(trajectory, 10.0)


def quad_reference(p_L_ref: np.ndarray, a_L_ref: np.ndarray, cable_length: float) -> np.ndarray:
    """Where the vehicle is for a perfectly tracked reference (differential flatness).

    The load's acceleration a = g e3 − T q/m_L fixes q = (g e3 − a)/‖g e3 − a‖, so
    x_Q^ref = x_L^d − ℓ q. Shapes (N, 3).
    """
    d = np.array([0.0, 0.0, G]) - a_L_ref
    q = d / np.linalg.norm(d, axis=1, keepdims=True)
    return p_L_ref - cable_length * q


def compute_metrics(
    log: Mapping[str, np.ndarray], *, window_start_s: float, cable_length: float,
) -> dict[str, float]:
    """Accuracy metrics over t ≥ window_start_s, or over the whole log when it ends before
    window_start_s (a short flight); ``window_start_s`` in the result is the window's real start.

    Keys of ``log`` used: t, p_L, p_L_ref, a_L_ref, p_Q, q, q_d, psi_att, R_ned_frd (N,3,3),
    saturated (N,) bool. Non-finite samples make the metric NaN (reported, not hidden).
    """
    t = np.asarray(log["t"])
    w = t >= window_start_s - 1e-9
    if not np.any(w):
        w = np.ones_like(t, dtype=bool)
        window_start_s = float(t[0]) if len(t) else math.nan
    e = np.linalg.norm(log["p_L"] - log["p_L_ref"], axis=1)[w]
    qref = quad_reference(log["p_L_ref"], log["a_L_ref"], cable_length)
    eq = np.linalg.norm(log["p_Q"] - qref, axis=1)[w]
    cosang = np.clip(np.sum(log["q"] * log["q_d"], axis=1), -1.0, 1.0)[w]
    ang = np.arccos(cosang)
    psi = np.asarray(log["psi_att"])[w]
    tilt = np.degrees(np.arccos(np.clip(np.asarray(log["R_ned_frd"])[:, 2, 2], -1.0, 1.0)))
    return {
        "window_start_s": float(window_start_s),
        "load_rmse_m": float(np.sqrt(np.mean(e**2))),
        "load_max_err_m": float(np.max(e)),
        "quad_rmse_m": float(np.sqrt(np.mean(eq**2))),
        "cable_err_rms_rad": float(np.sqrt(np.mean(ang**2))),
        "attitude_psi_rms": float(np.sqrt(np.mean(psi**2))),
        "thrust_saturation_fraction": float(np.mean(np.asarray(log["saturated"], dtype=float))),
        "max_tilt_deg": float(np.max(tilt)) if len(tilt) else math.nan,
    }
