"""Ground contact and cable impulses: contact-mode derivatives (with Coulomb friction of the
load), the cable line impulse with contact-restricted mobilities, kinetic energy (floats).

Ground: the plane z_ned = z_g (`PlantParams.ground_z_ned`; NED, so "below ground" is z > z_g).
Contacts are unilateral constraints switched by `hybrid.py`; here is what holds inside a mode.

  * Quad landed: it stands on its legs with the CoM at z_g - landing_gear_height, pinned
    (v_Q = 0, ω = 0, attitude held: the legs stop sliding and tipping). The vertical force the
    ground must supply is N_Q = m_Q a⁰_Qz + T n_z (a⁰_Q: the free acceleration from thrust,
    gravity, Δ, drag; +T n the cable pull on the quad).
  * Load on the ground: z_L = z_g, v_Lz = a_Lz = 0, normal force N_L = m_L a⁰_Lz - T n_z
    (a⁰_L: gravity and drag). Coulomb friction μ = ground_friction, two modes:
      - sliding (LOAD_SLIDE): the force -μ N_L û opposes the slide direction û = `slip_dir`,
        the velocity direction at the start of the (sub)step, held over it (following the
        stage velocities instead, RK stages straddling v = 0 cancel the friction and a
        slow load creeps forever; held, the speed falls linearly through 0 and `hybrid`
        locates the stop);
      - stuck (LOAD_STUCK): pinned; the ground holds the horizontal force
        h = m_L a⁰_Lh - T n_h the load would move with, as long as |h| <= μ N_L.

Cable with contacts. While taut the tension keeps C̈ = 0 for C = (|d|² - l²)/2 as in
`dynamics.py`, with each body's response to the line force restricted by its contact. Load:
a_L = a⁰_L - T M_L n, where M_L n = n/m_L (air), (n_x - μ n_z û_x, n_y - μ n_z û_y, 0)/m_L
(sliding: horizontal, and the pull's vertical share n_z unloads the friction), 0 (stuck);
quad: p̈_A = a⁰_A + T (n/m_Q + R(β × r)), β = J⁻¹(r × n_b), or p̈_A = 0 when landed. Then

    T = [n·(a⁰_L - a⁰_A) + |ḋ|²/|d|] / w,   w = n·M_L n + w_Q,
    w_Q = 1/m_Q + (r × n_b)·J⁻¹(r × n_b)  (free quad), 0 (landed)

(a⁰_L of a sliding load includes the friction -μ N⁰ û/m_L of the normal force without the
cable). For free bodies w is the inverse of the reduced mass of the pair along the line:
1/μ = 1/m_L + 1/m_Q + (r × n_b)·J⁻¹(r × n_b), the last term the attachment offset's lever.

Line impulse (`make_line_impulse`): an impulse P along n, -P n on the load, +P n on the quad
at A, changes the radial relative velocity v_r = n·ḋ by -P w (here the load's impulsive
mobility is n/m_L, (n_x, n_y, 0)/m_L on the ground, 0 stuck). P = (1 + e) v_r / w gives
v_r⁺ = -e v_r (e = 0: perfectly inelastic, the projection of a taut step and the jerk). The
kinetic energy changes by the impulse times the mean of the before/after velocities at the
points it acts on: ΔK = -P (v_r + v_r⁺)/2 = -½ (1 - e²) μ v_r² <= 0, the loss of a jerk;
linear momentum and angular momentum about any point are unchanged (equal and opposite
impulses on one line), unless a body is held by the ground (which then absorbs its share).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim_bridge.plant.dynamics import Deriv, make_derivative, make_geometry, make_lever
from sim_bridge.plant.params import PlantParams
from slungload_core.maths import quat_to_R9, quat_unit

LOAD_AIR, LOAD_SLIDE, LOAD_STUCK = 0, 1, 2     # load contact modes
I_NORMAL_LOAD = 20       # contact derivative: N_L [N] (load on the ground), else 0
I_NORMAL_QUAD = 21       # contact derivative: N_Q [N] (quad landed), else 0
I_HOLD = 22              # contact derivative: h_x, h_y [N] at 22, 23 (load stuck), else 0
W_MIN = 1e-9             # [1/kg] below this the line is immobile (both bodies held): no force
_ZEROS13 = (0.0,) * 13


def make_contact_derivative(params: PlantParams, *, load_mode: int, quad_landed: bool,
                            slip_dir: list | None = None, external: list | None = None) -> Deriv:
    """``deriv(s, f, mx, my, mz, taut) -> list`` of 24: the 19 state derivatives, the
    unclamped tension T (index 19), N_L (20), N_Q (21), h_x, h_y (22, 23), for one contact
    mode (module docstring). ``slip_dir``: a 2-list, the unit slide direction û of a
    sliding load (read at each call, set by the caller per step). ``external``: the plant's
    external-force list [N, NED] on the quad CoM, passed on to `dynamics.make_derivative`
    (the same object, so every mode feels the same force). Not a hot path: built on
    `dynamics.make_derivative` (free accelerations)."""
    base = make_derivative(params, external)
    m_q, m_l = float(params.m_Q), float(params.m_L)
    inv_mq, inv_ml = 1.0 / m_q, 1.0 / m_l
    mu = float(params.ground_friction)
    (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = np.linalg.inv(params.J).tolist()
    rx, ry, rz = params.attachment_offset_frd.tolist()
    has_r = bool(rx or ry or rz) and not quad_landed
    lever = bool(rx or ry or rz)
    stuck = load_mode == LOAD_STUCK
    direction = slip_dir if slip_dir is not None else [1.0, 0.0]
    sqrt = math.sqrt

    def deriv(s, f, mx, my, mz, taut):
        d = list(base(s, f, mx, my, mz, False))
        n_q = n_l = h_x = h_y = 0.0
        fx = fy = 0.0                                  # μ û of a sliding load
        if quad_landed:
            n_q = m_q * d[5]
            d[0:13] = _ZEROS13
        if load_mode:
            n_l = m_l * d[18]
            d[15] = 0.0
            d[18] = 0.0
            if stuck:
                h_x, h_y = m_l * d[16], m_l * d[17]
                d[13] = d[14] = d[16] = d[17] = 0.0
            elif n_l > 0.0:
                fx, fy = mu * direction[0], mu * direction[1]
                d[16] -= fx * n_l * inv_ml
                d[17] -= fy * n_l * inv_ml
        T = 0.0
        if taut:
            dx, dy, dz = s[13] - s[0], s[14] - s[1], s[15] - s[2]
            vx, vy, vz = s[16] - s[3], s[17] - s[4], s[18] - s[5]
            ax = ay = az = 0.0                       # a⁰_A
            if not quad_landed:
                ax, ay, az = d[3], d[4], d[5]
            if lever:
                # R(q/|q|): a stage quaternion need not be unit
                r11, r12, r13, r21, r22, r23, r31, r32, r33 = quat_to_R9(quat_unit(s[6:10]))
                dx -= r11 * rx + r12 * ry + r13 * rz
                dy -= r21 * rx + r22 * ry + r23 * rz
                dz -= r31 * rx + r32 * ry + r33 * rz
            if has_r:
                wx, wy, wz = s[10], s[11], s[12]
                ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
                vx -= r11 * ux + r12 * uy + r13 * uz
                vy -= r21 * ux + r22 * uy + r23 * uz
                vz -= r31 * ux + r32 * uy + r33 * uz
                al_x, al_y, al_z = d[10], d[11], d[12]
                bx = (al_y * rz - al_z * ry) + (wy * uz - wz * uy)   # α⁰ × r + ω × (ω × r)
                by = (al_z * rx - al_x * rz) + (wz * ux - wx * uz)
                bz = (al_x * ry - al_y * rx) + (wx * uy - wy * ux)
                ax += r11 * bx + r12 * by + r13 * bz
                ay += r21 * bx + r22 * by + r23 * bz
                az += r31 * bx + r32 * by + r33 * bz
            inv = 1.0 / sqrt(dx * dx + dy * dy + dz * dz)
            nx, ny, nz = dx * inv, dy * inv, dz * inv
            if stuck:                                                # M_L n
                mlx = mly = mlz = 0.0
            elif load_mode:
                mlx, mly, mlz = (nx - fx * nz) * inv_ml, (ny - fy * nz) * inv_ml, 0.0
            else:
                mlx, mly, mlz = nx * inv_ml, ny * inv_ml, nz * inv_ml
            w = nx * mlx + ny * mly + nz * mlz
            if not quad_landed:
                w += inv_mq
                if has_r:
                    nbx = r11 * nx + r21 * ny + r31 * nz
                    nby = r12 * nx + r22 * ny + r32 * nz
                    nbz = r13 * nx + r23 * ny + r33 * nz
                    ex, ey, ez = ry * nbz - rz * nby, rz * nbx - rx * nbz, rx * nby - ry * nbx
                    betx = i11 * ex + i12 * ey + i13 * ez
                    bety = i21 * ex + i22 * ey + i23 * ez
                    betz = i31 * ex + i32 * ey + i33 * ez
                    w += ex * betx + ey * bety + ez * betz
            if w > W_MIN:
                T = (nx * (d[16] - ax) + ny * (d[17] - ay) + nz * (d[18] - az)
                     + (vx * vx + vy * vy + vz * vz) * inv) / w
                if T > 0.0:
                    d[16] -= T * mlx
                    d[17] -= T * mly
                    d[18] -= T * mlz
                    n_l -= T * nz
                    n_q += T * nz
                    h_x -= T * nx
                    h_y -= T * ny
                    if not quad_landed:
                        tq = T * inv_mq
                        d[3] += tq * nx
                        d[4] += tq * ny
                        d[5] += tq * nz
                        if has_r:
                            d[10] += T * betx
                            d[11] += T * bety
                            d[12] += T * betz
        d[19] = T
        d += (n_l, n_q, h_x if stuck else 0.0, h_y if stuck else 0.0)
        return d

    return deriv


def make_line_impulse(params: PlantParams) -> Callable[[list, float, int, bool], tuple]:
    """Return ``impulse(s, e, load_mode, quad_landed) -> (v_r, P, w)``.

    Modifies s in place (unit quaternion expected): positions moved along the line so that
    |p_L - p_A| = l (split by the translational mobilities, a held body does not move),
    then the impulse P = (1 + e) v_r / w along n (module docstring), v_r [m/s] the radial
    relative velocity before. ``e`` = 0 is the inelastic jerk / taut projection, -1 moves
    the positions only. Returns P = 0 (velocities untouched) when the line is immobile
    (w <= W_MIN).
    """
    l = float(params.cable_length)
    inv_mq, inv_ml = 1.0 / params.m_Q, 1.0 / params.m_L
    has_r = bool(params.attachment_offset_frd.any())
    geometry = make_geometry(params)
    lever = make_lever(params)
    sqrt = math.sqrt

    def impulse(s, e, load_mode, quad_landed):
        dx, dy, dz, vx, vy, vz, R = geometry(s)
        dist = sqrt(dx * dx + dy * dy + dz * dz)
        nx, ny, nz = dx / dist, dy / dist, dz / dist
        vr = nx * vx + ny * vy + nz * vz
        if load_mode == LOAD_STUCK:
            mlx = mly = mlz = 0.0
        else:
            mlx, mly = nx * inv_ml, ny * inv_ml
            mlz = 0.0 if load_mode else nz * inv_ml
        w_lin = nx * mlx + ny * mly + nz * mlz + (0.0 if quad_landed else inv_mq)
        if w_lin <= W_MIN:
            return vr, 0.0, 0.0
        delta = (dist - l) / w_lin
        s[13] -= delta * mlx
        s[14] -= delta * mly
        s[15] -= delta * mlz
        w = w_lin
        bx = by = bz = 0.0
        if not quad_landed:
            dq = delta * inv_mq
            s[0] += dq * nx
            s[1] += dq * ny
            s[2] += dq * nz
            if has_r:
                bx, by, bz, wr = lever(R, nx, ny, nz)
                w += wr
        p = (1.0 + e) * vr / w
        s[16] -= p * mlx
        s[17] -= p * mly
        s[18] -= p * mlz
        if not quad_landed:
            pq = p * inv_mq
            s[3] += pq * nx
            s[4] += pq * ny
            s[5] += pq * nz
            s[10] += p * bx
            s[11] += p * by
            s[12] += p * bz
        return vr, p, w

    return impulse


def make_kinetic_energy(params: PlantParams) -> Callable[[list], float]:
    """Return ``kinetic_energy(s) -> K [J]``: ½ m_Q|v_Q|² + ½ m_L|v_L|² + ½ ωᵀJω."""
    m_q, m_l = float(params.m_Q), float(params.m_L)
    (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = params.J.tolist()

    def kinetic_energy(s):
        vqx, vqy, vqz, wx, wy, wz = s[3], s[4], s[5], s[10], s[11], s[12]
        vlx, vly, vlz = s[16], s[17], s[18]
        jw = (wx * (j11 * wx + j12 * wy + j13 * wz) + wy * (j21 * wx + j22 * wy + j23 * wz)
              + wz * (j31 * wx + j32 * wy + j33 * wz))
        return 0.5 * (m_q * (vqx * vqx + vqy * vqy + vqz * vqz)
                      + m_l * (vlx * vlx + vly * vly + vlz * vlz) + jw)

    return kinetic_energy
