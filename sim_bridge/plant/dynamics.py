"""Two-body quadrotor + cable + point-load dynamics in plain Python floats (1 kHz hot path).

Model. Quadrotor rigid body (mass m_Q, inertia J about its CoM, pose p_Q, R = R_ned_frd,
body rate ω = omega_frd) and point load (m_L, p_L) joined by an inextensible massless cable of
length l attached at the body-fixed point r = attachment_offset_frd, p_A = p_Q + R r.
While taut, n = (p_L - p_A)/|p_L - p_A| (= q of DESIGN §4 when r = 0) and, with f the total
thrust, M the rotor torque, Δ the body-frame disturbance, D_Q, D_L the drag forces:

    m_L a_L = m_L g e3 - T n + D_L                                         load, (2)
    m_Q a_Q = m_Q g e3 - f R e3 + R Δ + F_e + T n + D_Q                    quad, (1)
    J ω̇     = -ω × Jω + M + r × (Rᵀ T n)                                   (7)
    Ṙ       = R [ω]^                                                       (6)

F_e [N, NED] is an external force on the quad's CoM (a gust, `sim_bridge.faults`), read at
every evaluation from a caller-owned 3-list ``external`` (`make_derivative`): the plant keeps
one such list and hands the same object to every derivative it builds (this one and the
contact-mode ones of `contact.py`, which start from it), so the force enters one set of
equations and every mode sees it, including the tension and the ground normal forces.

Deviation: (7) is printed in the seed as ``J ω̇ = J ω × ω + M``; the rigid body is
``J ω̇ = -ω × Jω + M`` (DESIGN §4), which is what is integrated here.

Tension. With d = p_L - p_A, the constraint C = (|d|² - l²)/2 = 0 held for all t needs
C̈ = d·d̈ + |ḋ|² = 0, i.e. n·(a_L - p̈_A) = -|ḋ|²/|d|, where

    p̈_A = a_Q + R(ω̇ × r) + R(ω × (ω × r)),  ḋ = v_L - v_Q - R(ω × r).

Split each acceleration into a tension-free part (superscript 0) and the part linear in T:
a_L = a_L⁰ - (T/m_L) n, a_Q = a_Q⁰ + (T/m_Q) n, ω̇ = α⁰ + T β with β = J⁻¹(r × n_b),
n_b = Rᵀ n. Then n·R(β × r) = (r × n_b)·J⁻¹(r × n_b) and the scalar linear equation gives

    T = [n·(a_L⁰ - a_Q⁰ - R(α⁰ × r) - R(ω × (ω × r))) + |ḋ|²/|d|] / w,
    w = 1/m_L + 1/m_Q + (r × n_b)·J⁻¹(r × n_b)  > 0    (inverse effective mass along n).

If T < 0 the cable cannot push: T is clamped to 0 and the bodies are free (slack; the
switch itself is `hybrid.py`'s).

Check against the seed for r = 0 (no drag). Then a_L⁰ - a_Q⁰ = -(F + RΔ)/m_Q with F = -f R e3
(1), and |ḋ| = l|q̇| = l|ω_L|, so T = (m_L/m_T)(m_Q l|ω_L|² - q·(F + RΔ)) and

    m_T(a_L - g e3) = -(m_T/m_L) T q = -m_Q l |ω_L|² q + Π∥_q(F + RΔ)            (3)
    ω̇_L = q × q̈ = q × (a_L - a_Q)/l = -(1/(m_Q l)) q × (F + RΔ)
        = -(1/(m_Q l)) q × Π⊥_q(F + RΔ)                                          (5)

(the T terms are along q and drop out of q × ·). tests/unit/sim_bridge compares both.

State layout (a list of 19 floats, "s"):
    0-2 p_Q_ned, 3-5 v_Q_ned, 6-9 quat_wxyz (Hamilton, FRD->NED), 10-12 omega_frd,
    13-15 p_L_ned, 16-18 v_L_ned.
``deriv(s, f, mx, my, mz, taut)`` returns the 19 derivatives followed by the unclamped
tension T (index 19, 0 if not taut). The quaternion obeys q̇ = ½ q ⊗ (0, ω) (6); the rotation
is built as R(q/|q|) so unnormalized RK stage quaternions still give exact rotations.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from sim_bridge.plant.params import PlantParams
from slungload_core.maths import quat_to_R9, quat_unit

Deriv = Callable[[list, float, float, float, float, bool], tuple]
STATE_LEN = 19
I_TENSION = 19


def make_free_accelerations(params: PlantParams, external: list) -> Callable[..., tuple]:
    """``free(f, r13, r23, r33, R, v_Q, v_L) -> (a_Q⁰, a_L⁰)`` [m/s², NED, 6 floats]: the
    accelerations without the cable, from thrust and gravity (1), the external force F_e
    (``external``, read at each call), the disturbance R Δ (R: the 9 rows, needed only if
    Δ ≠ 0) and quadratic drag D = -c |v - w| (v - w) relative to the wind w."""
    g = float(params.g)
    inv_mq = 1.0 / params.m_Q
    dxm, dym, dzm = (params.disturbance_frd * inv_mq).tolist()
    has_d = bool(dxm or dym or dzm)
    wnx, wny, wnz = params.wind_ned.tolist()
    cq = params.drag_quad * inv_mq
    cl = params.drag_load * (1.0 / params.m_L)
    sqrt = math.sqrt
    ext = external

    def free(f, r13, r23, r33, R, vqx, vqy, vqz, vlx, vly, vlz):
        fq = f * inv_mq
        aqx = -fq * r13                       # (1): F = -f R e3
        aqy = -fq * r23
        aqz = g - fq * r33
        fex, fey, fez = ext
        if fex or fey or fez:                 # F_e / m_Q, external force on the CoM
            aqx += fex * inv_mq
            aqy += fey * inv_mq
            aqz += fez * inv_mq
        alx = 0.0
        aly = 0.0
        alz = g
        if has_d:                             # R Δ / m_Q
            r11, r12, _, r21, r22, _, r31, r32, _ = R
            aqx += r11 * dxm + r12 * dym + r13 * dzm
            aqy += r21 * dxm + r22 * dym + r23 * dzm
            aqz += r31 * dxm + r32 * dym + r33 * dzm
        if cq:                                # quadratic drag, relative to the wind
            ux = vqx - wnx
            uy = vqy - wny
            uz = vqz - wnz
            k = cq * sqrt(ux * ux + uy * uy + uz * uz)
            aqx -= k * ux
            aqy -= k * uy
            aqz -= k * uz
        if cl:
            ux = vlx - wnx
            uy = vly - wny
            uz = vlz - wnz
            k = cl * sqrt(ux * ux + uy * uy + uz * uz)
            alx -= k * ux
            aly -= k * uy
            alz -= k * uz
        return aqx, aqy, aqz, alx, aly, alz

    return free


def make_cable_tension(params: PlantParams) -> Callable[..., tuple]:
    """``cable(s, R, a_L⁰ - a_Q⁰, α⁰) -> (T, n, β)`` for a taut cable: the tension T [N] that
    keeps C̈ = 0 (module docstring, "Tension"; unclamped, for the slack switch), the cable
    direction n (NED) and β = J⁻¹(r × n_b) [1/(kg m)] (0 if r = 0; R: the 9 rows, needed only
    if r ≠ 0). The caller applies it where T > 0 (a cable cannot push)."""
    inv_mq = 1.0 / params.m_Q
    inv_ml = 1.0 / params.m_L
    w_lin = inv_mq + inv_ml
    (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = np.linalg.inv(params.J).tolist()
    rx, ry, rz = params.attachment_offset_frd.tolist()
    has_r = bool(rx or ry or rz)
    sqrt = math.sqrt

    def cable(s, R, relx, rely, relz, ax, ay, az):
        (pqx, pqy, pqz, vqx, vqy, vqz, _, _, _, _, wx, wy, wz,
         plx, ply, plz, vlx, vly, vlz) = s
        ddx = plx - pqx
        ddy = ply - pqy
        ddz = plz - pqz
        dvx = vlx - vqx
        dvy = vly - vqy
        dvz = vlz - vqz
        if has_r:
            r11, r12, r13, r21, r22, r23, r31, r32, r33 = R
            ddx -= r11 * rx + r12 * ry + r13 * rz          # d = p_L - p_Q - R r
            ddy -= r21 * rx + r22 * ry + r23 * rz
            ddz -= r31 * rx + r32 * ry + r33 * rz
            ux = wy * rz - wz * ry                         # ω × r
            uy = wz * rx - wx * rz
            uz = wx * ry - wy * rx
            dvx -= r11 * ux + r12 * uy + r13 * uz          # ḋ = v_L - v_Q - R(ω × r)
            dvy -= r21 * ux + r22 * uy + r23 * uz
            dvz -= r31 * ux + r32 * uy + r33 * uz
        inv = 1.0 / sqrt(ddx * ddx + ddy * ddy + ddz * ddz)
        nx = ddx * inv
        ny = ddy * inv
        nz = ddz * inv
        w = w_lin
        if has_r:
            bx = (ay * rz - az * ry) + (wy * uz - wz * uy)  # α⁰ × r + ω × (ω × r)
            by = (az * rx - ax * rz) + (wz * ux - wx * uz)
            bz = (ax * ry - ay * rx) + (wx * uy - wy * ux)
            relx -= r11 * bx + r12 * by + r13 * bz
            rely -= r21 * bx + r22 * by + r23 * bz
            relz -= r31 * bx + r32 * by + r33 * bz
            nbx = r11 * nx + r21 * ny + r31 * nz           # n_b = Rᵀ n
            nby = r12 * nx + r22 * ny + r32 * nz
            nbz = r13 * nx + r23 * ny + r33 * nz
            ex = ry * nbz - rz * nby                       # r × n_b
            ey = rz * nbx - rx * nbz
            ez = rx * nby - ry * nbx
            betx = i11 * ex + i12 * ey + i13 * ez          # β = J⁻¹(r × n_b)
            bety = i21 * ex + i22 * ey + i23 * ez
            betz = i31 * ex + i32 * ey + i33 * ez
            w += ex * betx + ey * bety + ez * betz
        T = (nx * relx + ny * rely + nz * relz
             + (dvx * dvx + dvy * dvy + dvz * dvz) * inv) / w
        if has_r:
            return T, nx, ny, nz, betx, bety, betz
        return T, nx, ny, nz, 0.0, 0.0, 0.0

    return cable


def make_derivative(params: PlantParams, external: list | None = None) -> Deriv:
    """Return ``deriv(s, f, mx, my, mz, taut) -> 20-tuple`` for these parameters.

    f: total rotor thrust actually applied [N] along -z_FRD; (mx, my, mz): rotor torque about
    the CoM [N m], FRD; taut: True if the cable constraint is active. ``external``: a list
    [F_x, F_y, F_z] [N, NED], the external force on the quad's CoM, read at each call (the
    caller changes it in place; None: a private zero force).

    ``deriv`` is the rigid body's own part, the attitude R(q) (the whole R only where r or Δ
    needs it, else its thrust axis R e3), J ω̇ = M - ω × Jω (7) and the kinematics ṗ = v,
    q̇ = ½ q ⊗ (0, ω) (6), around the forces without the cable (`make_free_accelerations`)
    and, while taut, the cable's pull T n (`make_cable_tension`); slack: free bodies, T = 0.
    """
    ext = [0.0, 0.0, 0.0] if external is None else external
    if not (isinstance(ext, list) and len(ext) == 3):
        raise ValueError(f"make_derivative: external expected a list of 3 floats [N, NED], "
                         f"got {external!r}")
    free = make_free_accelerations(params, ext)
    cable = make_cable_tension(params)
    has_r = bool(params.attachment_offset_frd.any())
    full_r = has_r or bool(params.disturbance_frd.any())
    inv_mq = 1.0 / params.m_Q
    inv_ml = 1.0 / params.m_L
    (j11, j12, j13), (j21, j22, j23), (j31, j32, j33) = params.J.tolist()
    (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = np.linalg.inv(params.J).tolist()

    def deriv(s, f, mx, my, mz, taut):
        (_, _, _, vqx, vqy, vqz, qw, qx, qy, qz, wx, wy, wz,
         _, _, _, vlx, vly, vlz) = s
        # R(q/|q|) = maths.quat_to_R9(quat_unit(q)), and below q̇ = ½ q ⊗ (0, ω) =
        # ½ maths.quat_mul(q, (0, ω)), written out. Inline: the calls here cost about 8 % (R)
        # and 4 % (q̇) of the step, which evaluates deriv 2 (rk2) or 4 (rk4) times.
        c = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)       # R(q/|q|)
        cx = c * qx
        cy = c * qy
        xx = cx * qx
        yy = cy * qy
        xz = cx * qz
        yz = cy * qz
        wxq = cx * qw
        wyq = cy * qw
        r13 = xz + wyq                                          # the thrust axis R e3
        r23 = yz - wxq
        r33 = 1.0 - xx - yy
        R = None
        if full_r:                                              # the rest of R, for r and Δ
            zz = c * qz * qz
            xy = cx * qy
            wzq = c * qz * qw
            R = (1.0 - yy - zz, xy - wzq, r13, xy + wzq, 1.0 - xx - zz, r23, xz - wyq, yz + wxq, r33)
        aqx, aqy, aqz, alx, aly, alz = free(f, r13, r23, r33, R, vqx, vqy, vqz, vlx, vly, vlz)
        hx = j11 * wx + j12 * wy + j13 * wz   # J ω
        hy = j21 * wx + j22 * wy + j23 * wz
        hz = j31 * wx + j32 * wy + j33 * wz
        tx = mx - (wy * hz - wz * hy)         # M - ω × Jω, (7) physical form
        ty = my - (wz * hx - wx * hz)
        tz = mz - (wx * hy - wy * hx)
        ax = i11 * tx + i12 * ty + i13 * tz
        ay = i21 * tx + i22 * ty + i23 * tz
        az = i31 * tx + i32 * ty + i33 * tz
        T = 0.0
        if taut:
            T, nx, ny, nz, bx, by, bz = cable(s, R, alx - aqx, aly - aqy, alz - aqz, ax, ay, az)
            if T > 0.0:                       # the cable pulls: -T n on the load, +T n at A
                tl = T * inv_ml
                tq = T * inv_mq
                alx -= tl * nx
                aly -= tl * ny
                alz -= tl * nz
                aqx += tq * nx
                aqy += tq * ny
                aqz += tq * nz
                if has_r:
                    ax += T * bx
                    ay += T * by
                    az += T * bz
        return (vqx, vqy, vqz, aqx, aqy, aqz,                   # q̇: (6)
                -0.5 * (qx * wx + qy * wy + qz * wz), 0.5 * (qw * wx + qy * wz - qz * wy),
                0.5 * (qw * wy - qx * wz + qz * wx), 0.5 * (qw * wz + qx * wy - qy * wx),
                ax, ay, az, vlx, vly, vlz, alx, aly, alz, T)

    return deriv


def make_geometry(params: PlantParams) -> Callable[[list], tuple]:
    """Return ``geometry(s) -> (dx, dy, dz, vx, vy, vz, R)``: d = p_L - p_A [m] and
    ḋ = v_L - v_Q - R(ω × r) [m/s] (NED floats), R_ned_frd as a row-major 9-tuple
    (`slungload_core.maths.quat_to_R9`; None if r = 0). Expects a unit quaternion in s
    (committed states are normalized)."""
    rx, ry, rz = params.attachment_offset_frd.tolist()
    has_r = bool(rx or ry or rz)

    def geometry(s):
        dx, dy, dz = s[13] - s[0], s[14] - s[1], s[15] - s[2]
        vx, vy, vz = s[16] - s[3], s[17] - s[4], s[18] - s[5]
        R = None
        if has_r:
            R = quat_to_R9(s[6:10])
            r11, r12, r13, r21, r22, r23, r31, r32, r33 = R
            wx, wy, wz = s[10], s[11], s[12]
            ux, uy, uz = wy * rz - wz * ry, wz * rx - wx * rz, wx * ry - wy * rx
            dx -= r11 * rx + r12 * ry + r13 * rz
            dy -= r21 * rx + r22 * ry + r23 * rz
            dz -= r31 * rx + r32 * ry + r33 * rz
            vx -= r11 * ux + r12 * uy + r13 * uz
            vy -= r21 * ux + r22 * uy + r23 * uz
            vz -= r31 * ux + r32 * uy + r33 * uz
        return dx, dy, dz, vx, vy, vz, R

    return geometry


def make_lever(params: PlantParams) -> Callable[[tuple, float, float, float], tuple]:
    """Return ``lever(R, nx, ny, nz) -> (β_x, β_y, β_z, (r × n_b)·β)`` for the attachment offset.

    With n the cable direction (NED), n_b = Rᵀ n, β = J⁻¹(r × n_b) is the body angular-velocity
    change per unit impulse along n, and (r × n_b)·β the rotational part of the line's
    mobility (added to 1/m_Q + 1/m_L). R: R_ned_frd row-major, 9 floats (as `make_geometry`
    returns it). Used by every impulse along the cable (drift projection, jerk); the tension
    solve in ``deriv`` inlines the same terms.
    """
    (i11, i12, i13), (i21, i22, i23), (i31, i32, i33) = np.linalg.inv(params.J).tolist()
    rx, ry, rz = params.attachment_offset_frd.tolist()

    def lever(R, nx, ny, nz):
        r11, r12, r13, r21, r22, r23, r31, r32, r33 = R
        nbx = r11 * nx + r21 * ny + r31 * nz
        nby = r12 * nx + r22 * ny + r32 * nz
        nbz = r13 * nx + r23 * ny + r33 * nz
        ex, ey, ez = ry * nbz - rz * nby, rz * nbx - rx * nbz, rx * nby - ry * nbx
        bx = i11 * ex + i12 * ey + i13 * ez
        by = i21 * ex + i22 * ey + i23 * ez
        bz = i31 * ex + i32 * ey + i33 * ez
        return bx, by, bz, ex * bx + ey * by + ez * bz

    return lever


def make_constraint(params: PlantParams) -> tuple[Callable[[list], float], Callable[[list], None]]:
    """Return ``(gap, project)`` for the cable constraint |p_L - p_A| = l.

    ``gap(s)`` -> |p_L - p_A| - l [m] (> 0: the cable would be stretched).
    ``project(s)`` modifies the state list in place (unit quaternion expected):
      * positions: move p_Q by +(m_L/m_T) δ n and p_L by -(m_Q/m_T) δ n, δ = gap, so the
        system CoM does not move and |p_L - p_A| = l exactly;
      * velocities: remove the radial relative velocity v_r = n·ḋ of the attachment point and
        the load with an impulse P = v_r / w along n (w as in the tension, module docstring):
        v_L -= P n/m_L, v_Q += P n/m_Q, ω += P J⁻¹(r × n_b). The equal and opposite impulses
        act along the cable line, so linear momentum and angular momentum about any point are
        conserved. Applied every taut step in flight this is the drift correction (the jerk
        of a slack cable and the contact cases are `contact.make_line_impulse`, the same
        impulse with restitution and ground-restricted mobilities).
    """
    m_q, m_l = params.m_Q, params.m_L
    l = params.cable_length
    inv_mq, inv_ml = 1.0 / m_q, 1.0 / m_l
    sq, sl = m_l / (m_q + m_l), m_q / (m_q + m_l)
    has_r = bool(params.attachment_offset_frd.any())
    sqrt = math.sqrt

    _geometry = make_geometry(params)
    lever = make_lever(params)

    def gap(s):
        dx, dy, dz, _, _, _, _ = _geometry(s)
        return sqrt(dx * dx + dy * dy + dz * dz) - l

    def project(s):
        dx, dy, dz, vx, vy, vz, R = _geometry(s)
        dist = sqrt(dx * dx + dy * dy + dz * dz)
        nx, ny, nz = dx / dist, dy / dist, dz / dist
        delta = dist - l
        s[0] += sq * delta * nx
        s[1] += sq * delta * ny
        s[2] += sq * delta * nz
        s[13] -= sl * delta * nx
        s[14] -= sl * delta * ny
        s[15] -= sl * delta * nz
        vr = nx * vx + ny * vy + nz * vz
        w = inv_mq + inv_ml
        if has_r:
            bx, by, bz, wr = lever(R, nx, ny, nz)
            w += wr
            p = vr / w
            s[10] += p * bx
            s[11] += p * by
            s[12] += p * bz
        else:
            p = vr / w
        pl, pq = p * inv_ml, p * inv_mq
        s[16] -= pl * nx
        s[17] -= pl * ny
        s[18] -= pl * nz
        s[3] += pq * nx
        s[4] += pq * ny
        s[5] += pq * nz

    return gap, project


def normalize_quat(s: list) -> None:
    """Renormalize the attitude quaternion s[6:10] in place (keeps R orthonormal)."""
    s[6:10] = quat_unit(s[6:10])
