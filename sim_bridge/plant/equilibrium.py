"""Initial states of the two-body plant: exact hover equilibrium, any taut state, landed.

`taut_state` builds a state on the cable constraint from the load's position and velocity,
the cable direction q and its angular velocity ω_L (the companion's variables), so that
|p_L - p_A| = l and the radial relative velocity is zero.

Hover equilibrium (cable taut, everything at rest):

At rest (v = 0, ω = 0) with wind w the drag on each body is D = c |w| w (F = -c|v - w|(v - w)).
Load: 0 = m_L g e3 - T n + D_L  ->  T n = m_L g e3 + D_L, so T = |m_L g e3 + D_L| and n follows.
Quad: 0 = m_Q g e3 - f R e3 + R Δ + T n + D_Q  ->  R (f e3 - Δ) = W := m_Q g e3 + T n + D_Q.
Rotations keep length, so |f e3 - Δ| = |W| gives f = Δ_z + sqrt(|W|² - Δ_x² - Δ_y²). The
attitude is R = R_1 R_b: R_b is the smallest rotation taking b = (f e3 - Δ)/|W| to e3 (body
frame), R_1 the rotation with third column W/|W| and heading `yaw` built as in DESIGN (15).
Torque: 0 = M + r × (Rᵀ T n) (ω = 0, no gyroscopic term) -> M = -r × (Rᵀ T n), which the
motors produce with a differential thrust. With Δ = 0, w = 0, r = 0 this is the familiar
hover f = m_T g, level attitude, T = m_L g, n = e3, motors at m_T g / 4 each.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.plant.dynamics import I_TENSION, make_derivative
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.rate_loop import XMixer
from sim_bridge.plant.state import PlantState


def _smallest_rotation(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation matrix taking unit vector a onto unit vector b (a != -b) by the shortest arc."""
    v = np.cross(a, b)
    c = float(a @ b)
    vx = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _heading_frame(r3: np.ndarray, yaw: float) -> np.ndarray:
    """[r1 r2 r3] with r3 given and r1 the projection of (cos yaw, sin yaw, 0), DESIGN (15)."""
    r1d = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    r2 = np.cross(r3, r1d)
    r2 /= np.linalg.norm(r2)
    r1 = np.cross(r2, r3)
    return np.column_stack([r1, r2, r3])


def hover_state(params: PlantParams, p_L_ned: np.ndarray, yaw: float = 0.0) -> PlantState:
    """Equilibrium state with the load at p_L_ned [m, NED] and heading yaw [rad], at t = 0.

    Accounts for Δ, wind drag and the attachment offset (module docstring). Motor thrusts
    are the actual thrusts (thrust_factor(0) included in the feasibility check).

    Raises:
        ValueError: if no taut-cable equilibrium exists (e.g. g = 0 and no wind), if the
            attitude would be more than 80° from level, or if a motor would need a thrust
            outside [0, thrust_factor(0) max_thrust/4].
    """
    p_L = np.array(p_L_ned, dtype=float)
    if p_L.shape != (3,) or not np.all(np.isfinite(p_L)):
        raise ValueError(f"hover_state: p_L_ned expected finite shape (3,), got {p_L.tolist()}")
    if not math.isfinite(yaw):
        raise ValueError(f"hover_state: yaw expected finite, got {yaw!r}")
    e3 = np.array([0.0, 0.0, 1.0])
    w = params.wind_ned
    speed = float(np.linalg.norm(w))
    T_n = params.m_L * params.g * e3 + params.drag_load * speed * w
    T = float(np.linalg.norm(T_n))
    if T <= 0.0:
        raise ValueError("hover_state: no taut equilibrium (zero gravity and wind on the load)")
    n = T_n / T
    W = params.m_Q * params.g * e3 + T_n + params.drag_quad * speed * w
    Wn = float(np.linalg.norm(W))
    dx, dy, dz = params.disturbance_frd.tolist()
    disc = Wn * Wn - dx * dx - dy * dy
    if disc <= 0.0:
        raise ValueError(f"hover_state: lateral disturbance {params.disturbance_frd.tolist()} N "
                         f"exceeds the weight to balance {Wn:.3f} N")
    f = dz + math.sqrt(disc)
    b = (f * e3 - params.disturbance_frd) / Wn
    r3 = W / Wn
    if r3[2] < math.cos(math.radians(80.0)) or b[2] <= -1.0 + 1e-9:
        raise ValueError(f"hover_state: equilibrium attitude too far from level (z axis {r3})")
    R = _heading_frame(r3, yaw) @ _smallest_rotation(b, e3)
    M = -np.cross(params.attachment_offset_frd, R.T @ T_n)
    mixer = XMixer(params)
    motors = np.array(mixer.unmix(f, *M.tolist()))
    fmax = params.thrust_factor(0.0) * params.max_thrust / 4.0
    if motors.min() < 0.0 or motors.max() > fmax:
        raise ValueError(f"hover_state: motor thrusts {motors.round(4).tolist()} N outside "
                         f"[0, {fmax:.4f}] N")
    p_A = p_L - params.cable_length * n
    return PlantState(
        t=0.0, p_Q_ned=p_A - R @ params.attachment_offset_frd, v_Q_ned=np.zeros(3),
        R_ned_frd=R, omega_frd=np.zeros(3), p_L_ned=p_L, v_L_ned=np.zeros(3),
        motor_thrust_n=motors, cable_taut=True, tension_n=T)


def taut_state(params: PlantParams, *, p_L_ned, q, R_ned_frd=None, omega_frd=None,
               v_L_ned=None, omega_L=None, motor_thrust_n=None, t: float = 0.0) -> PlantState:
    """Taut state with the load at p_L_ned [m] and cable direction q (unit, NED).

    The attachment point is at p_L - l q, the quad CoM at p_A - R r; velocities follow from
    v_L [m/s], ω_L [rad/s] (component along q ignored) and ω [rad/s, FRD]:
    v_A = v_L - l ω_L × q, v_Q = v_A - R(ω × r). Defaults: level, at rest, motors at
    m_T g / 4 each (actual thrust). tension_n is evaluated for those motor thrusts.
    """
    q = np.array(q, dtype=float)
    if q.shape != (3,) or not np.all(np.isfinite(q)) or np.linalg.norm(q) == 0.0:
        raise ValueError(f"taut_state: q expected a finite non-zero (3,), got {q.tolist()}")
    q = q / np.linalg.norm(q)
    R = np.eye(3) if R_ned_frd is None else np.asarray(R_ned_frd, dtype=float)
    w = np.zeros(3) if omega_frd is None else np.asarray(omega_frd, dtype=float)
    v_L = np.zeros(3) if v_L_ned is None else np.asarray(v_L_ned, dtype=float)
    w_L = np.zeros(3) if omega_L is None else np.asarray(omega_L, dtype=float)
    motors = (np.full(4, params.m_T * params.g / 4.0) if motor_thrust_n is None
              else np.asarray(motor_thrust_n, dtype=float))
    p_L = np.asarray(p_L_ned, dtype=float)
    r = params.attachment_offset_frd
    l = params.cable_length
    p_A = p_L - l * q
    v_A = v_L - l * np.cross(w_L, q)
    p_Q = p_A - R @ r
    v_Q = v_A - R @ np.cross(w, r)
    state = PlantState(t=t, p_Q_ned=p_Q, v_Q_ned=v_Q, R_ned_frd=R, omega_frd=w, p_L_ned=p_L,
                       v_L_ned=v_L, motor_thrust_n=motors, cable_taut=True, tension_n=0.0)
    f, mx, my, mz = XMixer(params).allocate(*motors.tolist())
    s = (p_Q.tolist() + v_Q.tolist() + state.quat_wxyz.tolist() + w.tolist() + p_L.tolist()
         + v_L.tolist())
    T = make_derivative(params)(s, f, mx, my, mz, True)[I_TENSION]
    return PlantState(t=t, p_Q_ned=p_Q, v_Q_ned=v_Q, R_ned_frd=R, omega_frd=w, p_L_ned=p_L,
                      v_L_ned=v_L, motor_thrust_n=motors, cable_taut=True,
                      tension_n=max(0.0, float(T)))


def landed_state(params: PlantParams, p_Q_ned_xy, yaw: float = 0.0) -> PlantState:
    """Landed start at t = 0: the quad level on its legs, heading yaw [rad], its CoM at
    (p_Q_ned_xy [m], ground_z_ned - landing_gear_height), at rest with the motors off; the
    load at rest on the ground straight under the attachment point; cable slack.

    Raises:
        ValueError: no ground (``params.ground_z_ned`` is None), bad inputs, or an
            attachment point that is not above the ground within one cable length.
    """
    if params.ground_z_ned is None:
        raise ValueError("landed_state: expected params.ground_z_ned set (a ground), got None")
    xy = np.array(p_Q_ned_xy, dtype=float)
    if xy.shape != (2,) or not np.all(np.isfinite(xy)):
        raise ValueError(f"landed_state: p_Q_ned_xy expected finite shape (2,), got "
                         f"{np.asarray(p_Q_ned_xy).tolist()}")
    if not math.isfinite(yaw):
        raise ValueError(f"landed_state: yaw expected finite, got {yaw!r}")
    c, s = math.cos(yaw), math.sin(yaw)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    z_g = float(params.ground_z_ned)
    p_Q = np.array([xy[0], xy[1], z_g - params.landing_gear_height])
    p_A = p_Q + R @ params.attachment_offset_frd
    drop = z_g - p_A[2]
    if not 0.0 < drop < params.cable_length:
        raise ValueError(f"landed_state: expected the attachment point 0 < h < cable_length "
                         f"{params.cable_length} m above the ground, got h = {drop:.6g} m "
                         f"(landing_gear_height {params.landing_gear_height} m)")
    p_L = np.array([p_A[0], p_A[1], z_g])
    return PlantState(t=0.0, p_Q_ned=p_Q, v_Q_ned=np.zeros(3), R_ned_frd=R,
                      omega_frd=np.zeros(3), p_L_ned=p_L, v_L_ned=np.zeros(3),
                      motor_thrust_n=np.zeros(4), cable_taut=False, tension_n=0.0,
                      quad_landed=True, load_on_ground=True)
