"""Compiled fast path of `Plant.step_rates`: k plant steps with held inputs in one call.

`step_rates_n` runs, per step, exactly what the Python reference path runs for the common
in-flight case (the cable taut, no body on the ground, the rate-loop autopilot, ``rk2``):
`rate_loop.RateLoop.update` (PID, integrator clamp, derivative on measurement, J α + ω × Jω),
`XMixer.mix` (with its desaturation), `Motors.update` (first-order lag, mean thrust over the
step), `XMixer.allocate`, the thrust factor (thrust_gain, battery sag, thrust loss), the
`integrators.rk2` step of the taut `dynamics.make_derivative` (equations (1), (2), (6), (7)
and the tension solve of the `dynamics` module docstring), `dynamics.normalize_quat` and the
momentum-conserving projection `dynamics.make_constraint` — the same floating-point
operations in the same order, so the results are bit-identical (tests/unit/
test_jit_equivalence.py). It stops before the first step that needs the slow path — a
tension < 0 at either end of the step (the cable goes slack) or a height past a ground event
threshold — without committing it, and returns how many steps it made; `Plant` then takes
that step in Python (`hybrid.Hybrid.advance`).

Compiled by `slungload_core.jit.njit` (numba, cached) when available; `Plant` uses it only
then (``jit.ENABLED``), else the Python path runs alone. The parameters that the Python path
keeps in closure cells are one float64 vector (`plant_vector`, layout ``P_*`` below); the
state is one float64 vector ``x`` (`X_*`): the 19 floats of the plant state
(`dynamics.py`), the rate-loop integrator and previous rate, the four motor thrusts.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.plant.params import PlantParams
from slungload_core.jit import njit
from slungload_core.maths import quat_to_R9

_quat_to_R9 = njit(quat_to_R9)  # the one R(q) (slungload_core.maths), compiled

# x: the state vector
X_RATE = 19        # ix, iy, iz [rad/s^2], then px, py, pz the previous measured rate [rad/s]
X_MOTORS = 25      # m1..m4 [N], commanded units (before the thrust factor)
X_LEN = 29

# P: the parameter vector (plant_vector)
P_G, P_INV_MQ, P_INV_ML = 0, 1, 2
P_DM = 3           # Δ/m_Q (3)
P_HAS_D = 6
P_WIND = 7         # (3)
P_CQ, P_CL = 10, 11
P_J = 12           # (9), row-major
P_JI = 21          # J⁻¹ (9)
P_R = 30           # attachment offset r (3), FRD
P_HAS_R, P_FULL_R = 33, 34
P_W_LIN = 35       # 1/m_Q + 1/m_L
P_L, P_SQ, P_SL = 36, 37, 38
P_KP, P_KD, P_KI = 39, 42, 45
P_ILIM = 48
P_X4, P_Z4, P_FMIN, P_FMAX = 49, 50, 51, 52
P_ARM, P_KYAW = 53, 54
P_FMAX_TOTAL, P_QUADRATIC, P_GAIN, P_SAG = 55, 56, 57, 58
P_LEN = 59


def plant_vector(params: PlantParams) -> np.ndarray:
    """The kernel's parameter vector, each entry computed as the Python path computes it
    (`dynamics.make_free_accelerations`, `make_cable_tension`, `make_derivative`,
    `make_constraint`, `rate_loop`, `Plant.__init__`)."""
    P = np.zeros(P_LEN)
    inv_mq = 1.0 / params.m_Q
    inv_ml = 1.0 / params.m_L
    P[P_G] = float(params.g)
    P[P_INV_MQ] = inv_mq
    P[P_INV_ML] = inv_ml
    dm = (params.disturbance_frd * inv_mq).tolist()
    P[P_DM:P_DM + 3] = dm
    P[P_HAS_D] = float(bool(dm[0] or dm[1] or dm[2]))
    P[P_WIND:P_WIND + 3] = params.wind_ned.tolist()
    P[P_CQ] = params.drag_quad * inv_mq
    P[P_CL] = params.drag_load * (1.0 / params.m_L)
    P[P_J:P_J + 9] = params.J.ravel().tolist()
    P[P_JI:P_JI + 9] = np.linalg.inv(params.J).ravel().tolist()
    r = params.attachment_offset_frd.tolist()
    P[P_R:P_R + 3] = r
    has_r = bool(r[0] or r[1] or r[2])
    P[P_HAS_R] = float(has_r)
    P[P_FULL_R] = float(has_r or bool(params.disturbance_frd.any()))
    P[P_W_LIN] = inv_mq + inv_ml
    m_q, m_l = params.m_Q, params.m_L
    P[P_L] = params.cable_length
    P[P_SQ] = m_l / (m_q + m_l)
    P[P_SL] = m_q / (m_q + m_l)
    P[P_KP:P_KP + 3] = params.rate_kp.tolist()
    P[P_KD:P_KD + 3] = params.rate_kd.tolist()
    P[P_KI:P_KI + 3] = params.rate_ki.tolist()
    P[P_ILIM] = float(params.rate_i_limit)
    a = params.arm_length / math.sqrt(2.0)
    k = float(params.yaw_moment_coeff)
    P[P_X4] = 1.0 / (4.0 * a)
    P[P_Z4] = 1.0 / (4.0 * k)
    P[P_FMIN] = params.thrust_from_throttle(params.idle_throttle) / 4.0
    P[P_FMAX] = params.max_thrust / 4.0
    P[P_ARM] = a
    P[P_KYAW] = k
    P[P_FMAX_TOTAL] = float(params.max_thrust)
    P[P_QUADRATIC] = float(params.thrust_curve == "quadratic")
    P[P_GAIN] = float(params.thrust_gain)
    P[P_SAG] = params.thrust_gain * params.battery_sag / 120.0
    return P


@njit
def _min4(a: float, b: float, c: float, d: float) -> float:
    """Python's ``min(a, b, c, d)``: the first of the smallest (a later one must be < to win)."""
    m = a
    if b < m:
        m = b
    if c < m:
        m = c
    if d < m:
        m = d
    return m


@njit
def _mix(P, f, tx, ty, tz):
    """`rate_loop.XMixer.mix`, the same operations."""
    fmax = P[P_FMAX]
    fmin = P[P_FMIN]
    X = tx * P[P_X4]
    Y = ty * P[P_X4]
    Z = tz * P[P_Z4]
    c = 0.25 * f
    m1 = c - X + Y + Z
    m2 = c + X - Y + Z
    m3 = c + X + Y - Z
    m4 = c - X - Y - Z
    if (fmin <= m1 <= fmax and fmin <= m2 <= fmax and fmin <= m3 <= fmax
            and fmin <= m4 <= fmax):
        return m1, m2, m3, m4, False
    spread = abs(X) + abs(Y)
    if 2.0 * spread > fmax - fmin:
        k = 0.5 * (fmax - fmin) / spread
        X *= k
        Y *= k
        spread = 0.5 * (fmax - fmin)
    if c < fmin + spread:
        c = fmin + spread
    elif c > fmax - spread:
        c = fmax - spread
    m1 = c - X + Y
    m2 = c + X - Y
    m3 = c + X + Y
    m4 = c - X - Y
    if Z > 0.0:
        zmax = _min4(fmax - m1, fmax - m2, m3 - fmin, m4 - fmin)
        if Z > zmax:
            Z = 0.0 if 0.0 > zmax else zmax               # max(zmax, 0.0)
    elif Z < 0.0:
        zmax = _min4(m1 - fmin, m2 - fmin, fmax - m3, fmax - m4)
        if -Z > zmax:
            Z = -(0.0 if 0.0 > zmax else zmax)
    return m1 + Z, m2 + Z, m3 - Z, m4 - Z, True


@njit
def _deriv_taut(s, f, mx, my, mz, P, fex, fey, fez, k):
    """`dynamics.make_derivative`'s ``deriv(s, f, mx, my, mz, True)`` into k (20 floats:
    the derivatives, then the unclamped tension), with `make_free_accelerations` and
    `make_cable_tension` inlined; (fex, fey, fez) the external force [N, NED]."""
    vqx, vqy, vqz = s[3], s[4], s[5]
    qw, qx, qy, qz = s[6], s[7], s[8], s[9]
    wx, wy, wz = s[10], s[11], s[12]
    vlx, vly, vlz = s[16], s[17], s[18]
    c = 2.0 / (qw * qw + qx * qx + qy * qy + qz * qz)
    cx = c * qx
    cy = c * qy
    xx = cx * qx
    yy = cy * qy
    xz = cx * qz
    yz = cy * qz
    wxq = cx * qw
    wyq = cy * qw
    r13 = xz + wyq
    r23 = yz - wxq
    r33 = 1.0 - xx - yy
    r11 = r12 = r21 = r22 = r31 = r32 = 0.0
    if P[P_FULL_R] != 0.0:
        zz = c * qz * qz
        xy = cx * qy
        wzq = c * qz * qw
        r11 = 1.0 - yy - zz
        r12 = xy - wzq
        r21 = xy + wzq
        r22 = 1.0 - xx - zz
        r31 = xz - wyq
        r32 = yz + wxq
    # make_free_accelerations: (1), F_e, R Δ, drag
    inv_mq = P[P_INV_MQ]
    g = P[P_G]
    fq = f * inv_mq
    aqx = -fq * r13
    aqy = -fq * r23
    aqz = g - fq * r33
    if fex != 0.0 or fey != 0.0 or fez != 0.0:
        aqx += fex * inv_mq
        aqy += fey * inv_mq
        aqz += fez * inv_mq
    alx = 0.0
    aly = 0.0
    alz = g
    if P[P_HAS_D] != 0.0:
        dxm, dym, dzm = P[P_DM], P[P_DM + 1], P[P_DM + 2]
        aqx += r11 * dxm + r12 * dym + r13 * dzm
        aqy += r21 * dxm + r22 * dym + r23 * dzm
        aqz += r31 * dxm + r32 * dym + r33 * dzm
    wnx, wny, wnz = P[P_WIND], P[P_WIND + 1], P[P_WIND + 2]
    cq = P[P_CQ]
    if cq != 0.0:
        ux = vqx - wnx
        uy = vqy - wny
        uz = vqz - wnz
        kk = cq * math.sqrt(ux * ux + uy * uy + uz * uz)
        aqx -= kk * ux
        aqy -= kk * uy
        aqz -= kk * uz
    cl = P[P_CL]
    if cl != 0.0:
        ux = vlx - wnx
        uy = vly - wny
        uz = vlz - wnz
        kk = cl * math.sqrt(ux * ux + uy * uy + uz * uz)
        alx -= kk * ux
        aly -= kk * uy
        alz -= kk * uz
    # J ω̇ = M - ω × Jω (7)
    j11, j12, j13 = P[P_J], P[P_J + 1], P[P_J + 2]
    j21, j22, j23 = P[P_J + 3], P[P_J + 4], P[P_J + 5]
    j31, j32, j33 = P[P_J + 6], P[P_J + 7], P[P_J + 8]
    i11, i12, i13 = P[P_JI], P[P_JI + 1], P[P_JI + 2]
    i21, i22, i23 = P[P_JI + 3], P[P_JI + 4], P[P_JI + 5]
    i31, i32, i33 = P[P_JI + 6], P[P_JI + 7], P[P_JI + 8]
    hx = j11 * wx + j12 * wy + j13 * wz
    hy = j21 * wx + j22 * wy + j23 * wz
    hz = j31 * wx + j32 * wy + j33 * wz
    tx = mx - (wy * hz - wz * hy)
    ty = my - (wz * hx - wx * hz)
    tz = mz - (wx * hy - wy * hx)
    ax = i11 * tx + i12 * ty + i13 * tz
    ay = i21 * tx + i22 * ty + i23 * tz
    az = i31 * tx + i32 * ty + i33 * tz
    # make_cable_tension (module docstring of dynamics.py, "Tension")
    has_r = P[P_HAS_R] != 0.0
    relx = alx - aqx
    rely = aly - aqy
    relz = alz - aqz
    ddx = s[13] - s[0]
    ddy = s[14] - s[1]
    ddz = s[15] - s[2]
    dvx = vlx - vqx
    dvy = vly - vqy
    dvz = vlz - vqz
    rx, ry, rz = P[P_R], P[P_R + 1], P[P_R + 2]
    ux = uy = uz = 0.0
    if has_r:
        ddx -= r11 * rx + r12 * ry + r13 * rz
        ddy -= r21 * rx + r22 * ry + r23 * rz
        ddz -= r31 * rx + r32 * ry + r33 * rz
        ux = wy * rz - wz * ry
        uy = wz * rx - wx * rz
        uz = wx * ry - wy * rx
        dvx -= r11 * ux + r12 * uy + r13 * uz
        dvy -= r21 * ux + r22 * uy + r23 * uz
        dvz -= r31 * ux + r32 * uy + r33 * uz
    inv = 1.0 / math.sqrt(ddx * ddx + ddy * ddy + ddz * ddz)
    nx = ddx * inv
    ny = ddy * inv
    nz = ddz * inv
    w = P[P_W_LIN]
    betx = bety = betz = 0.0
    if has_r:
        bx = (ay * rz - az * ry) + (wy * uz - wz * uy)
        by = (az * rx - ax * rz) + (wz * ux - wx * uz)
        bz = (ax * ry - ay * rx) + (wx * uy - wy * ux)
        relx -= r11 * bx + r12 * by + r13 * bz
        rely -= r21 * bx + r22 * by + r23 * bz
        relz -= r31 * bx + r32 * by + r33 * bz
        nbx = r11 * nx + r21 * ny + r31 * nz
        nby = r12 * nx + r22 * ny + r32 * nz
        nbz = r13 * nx + r23 * ny + r33 * nz
        ex = ry * nbz - rz * nby
        ey = rz * nbx - rx * nbz
        ez = rx * nby - ry * nbx
        betx = i11 * ex + i12 * ey + i13 * ez
        bety = i21 * ex + i22 * ey + i23 * ez
        betz = i31 * ex + i32 * ey + i33 * ez
        w += ex * betx + ey * bety + ez * betz
    T = (nx * relx + ny * rely + nz * relz
         + (dvx * dvx + dvy * dvy + dvz * dvz) * inv) / w
    if T > 0.0:
        tl = T * P[P_INV_ML]
        tq = T * inv_mq
        alx -= tl * nx
        aly -= tl * ny
        alz -= tl * nz
        aqx += tq * nx
        aqy += tq * ny
        aqz += tq * nz
        if has_r:
            ax += T * betx
            ay += T * bety
            az += T * betz
    k[0] = vqx
    k[1] = vqy
    k[2] = vqz
    k[3] = aqx
    k[4] = aqy
    k[5] = aqz
    k[6] = -0.5 * (qx * wx + qy * wy + qz * wz)
    k[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    k[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    k[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    k[10] = ax
    k[11] = ay
    k[12] = az
    k[13] = vlx
    k[14] = vly
    k[15] = vlz
    k[16] = alx
    k[17] = aly
    k[18] = alz
    k[19] = T


@njit
def _project(s, P):
    """`dynamics.normalize_quat` then `make_constraint`'s ``project`` (with `make_geometry`,
    `make_lever`, `maths.quat_to_R9`), in place on the 19 floats of s."""
    w, x, y, z = s[6], s[7], s[8], s[9]
    n = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
    s[6] = w * n
    s[7] = x * n
    s[8] = y * n
    s[9] = z * n
    dx, dy, dz = s[13] - s[0], s[14] - s[1], s[15] - s[2]
    vx, vy, vz = s[16] - s[3], s[17] - s[4], s[18] - s[5]
    has_r = P[P_HAS_R] != 0.0
    r11 = r12 = r13 = r21 = r22 = r23 = r31 = r32 = r33 = 0.0
    rx, ry, rz = P[P_R], P[P_R + 1], P[P_R + 2]
    if has_r:
        r11, r12, r13, r21, r22, r23, r31, r32, r33 = _quat_to_R9((s[6], s[7], s[8], s[9]))
        ox, oy, oz = s[10], s[11], s[12]
        ux, uy, uz = oy * rz - oz * ry, oz * rx - ox * rz, ox * ry - oy * rx
        dx -= r11 * rx + r12 * ry + r13 * rz
        dy -= r21 * rx + r22 * ry + r23 * rz
        dz -= r31 * rx + r32 * ry + r33 * rz
        vx -= r11 * ux + r12 * uy + r13 * uz
        vy -= r21 * ux + r22 * uy + r23 * uz
        vz -= r31 * ux + r32 * uy + r33 * uz
    dist = math.sqrt(dx * dx + dy * dy + dz * dz)
    nx, ny, nz = dx / dist, dy / dist, dz / dist
    delta = dist - P[P_L]
    sq, sl = P[P_SQ], P[P_SL]
    s[0] += sq * delta * nx
    s[1] += sq * delta * ny
    s[2] += sq * delta * nz
    s[13] -= sl * delta * nx
    s[14] -= sl * delta * ny
    s[15] -= sl * delta * nz
    vr = nx * vx + ny * vy + nz * vz
    inv_mq, inv_ml = P[P_INV_MQ], P[P_INV_ML]
    wt = inv_mq + inv_ml
    if has_r:
        nbx = r11 * nx + r21 * ny + r31 * nz
        nby = r12 * nx + r22 * ny + r32 * nz
        nbz = r13 * nx + r23 * ny + r33 * nz
        ex, ey, ez = ry * nbz - rz * nby, rz * nbx - rx * nbz, rx * nby - ry * nbx
        bx = P[P_JI] * ex + P[P_JI + 1] * ey + P[P_JI + 2] * ez
        by = P[P_JI + 3] * ex + P[P_JI + 4] * ey + P[P_JI + 5] * ez
        bz = P[P_JI + 6] * ex + P[P_JI + 7] * ey + P[P_JI + 8] * ez
        wt += ex * bx + ey * by + ez * bz
        p = vr / wt
        s[10] += p * bx
        s[11] += p * by
        s[12] += p * bz
    else:
        p = vr / wt
    pl, pq = p * inv_ml, p * inv_mq
    s[16] -= pl * nx
    s[17] -= pl * ny
    s[18] -= pl * nz
    s[3] += pq * nx
    s[4] += pq * ny
    s[5] += pq * nz


@njit
def step_rates_n(x, P, n, dt, wcx, wcy, wcz, u, t, fault, fex, fey, fez, z_quad_event,
                 z_load_event, lag_a, lag_b):
    """Up to n `Plant.step_rates` steps of dt [s] with the held inputs (body-rate command
    [rad/s, FRD], throttle u), updating x in place (state, rate loop, motors) and stopping
    before a step that needs the slow path (not committed).

    t: plant time [s] at the start; fault: the thrust-loss scale; (fex, fey, fez) the
    external force [N, NED]; z_*_event: the ground thresholds [m, NED] (`hybrid.Hybrid`);
    lag_a, lag_b: the motors' discrete lag coefficients for dt (`Motors.lag`).
    Returns (steps made, how many of them saturated, the last one's saturated flag, its
    tension at the start [N], the plant time after them [s], the applied f [N], M [N m])."""
    s = np.empty(19)
    st = np.empty(19)
    k1 = np.empty(20)
    k2 = np.empty(20)
    kpx, kpy, kpz = P[P_KP], P[P_KP + 1], P[P_KP + 2]
    kdx, kdy, kdz = P[P_KD], P[P_KD + 1], P[P_KD + 2]
    kix, kiy, kiz = P[P_KI], P[P_KI + 1], P[P_KI + 2]
    lim = P[P_ILIM]
    j11, j12, j13 = P[P_J], P[P_J + 1], P[P_J + 2]
    j21, j22, j23 = P[P_J + 3], P[P_J + 4], P[P_J + 5]
    j31, j32, j33 = P[P_J + 6], P[P_J + 7], P[P_J + 8]
    arm, kyaw = P[P_ARM], P[P_KYAW]
    u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
    fc = P[P_FMAX_TOTAL] * (u * u if P[P_QUADRATIC] != 0.0 else u)
    h2 = 0.5 * dt
    done = 0
    nsat = 0
    sat = False
    T_step = 0.0
    f = mx = my = mz = 0.0
    for _ in range(n):
        wx, wy, wz = x[10], x[11], x[12]
        # RateLoop.update (landed = False)
        ex = wcx - wx
        ey = wcy - wy
        ez = wcz - wz
        ix = x[X_RATE] + kix * ex * dt
        iy = x[X_RATE + 1] + kiy * ey * dt
        iz = x[X_RATE + 2] + kiz * ez * dt
        ix = lim if ix > lim else (-lim if ix < -lim else ix)
        iy = lim if iy > lim else (-lim if iy < -lim else iy)
        iz = lim if iz > lim else (-lim if iz < -lim else iz)
        px, py, pz = x[X_RATE + 3], x[X_RATE + 4], x[X_RATE + 5]
        rdt = 1.0 / dt
        aax = kpx * ex + ix - kdx * (wx - px) * rdt
        aay = kpy * ey + iy - kdy * (wy - py) * rdt
        aaz = kpz * ez + iz - kdz * (wz - pz) * rdt
        hx = j11 * wx + j12 * wy + j13 * wz
        hy = j21 * wx + j22 * wy + j23 * wz
        hz = j31 * wx + j32 * wy + j33 * wz
        tx = j11 * aax + j12 * aay + j13 * aaz + (wy * hz - wz * hy)
        ty = j21 * aax + j22 * aay + j23 * aaz + (wz * hx - wx * hz)
        tz = j31 * aax + j32 * aay + j33 * aaz + (wx * hy - wy * hx)
        c1, c2, c3, c4, sat_k = _mix(P, fc, tx, ty, tz)
        # Motors.update
        m1, m2, m3, m4 = x[X_MOTORS], x[X_MOTORS + 1], x[X_MOTORS + 2], x[X_MOTORS + 3]
        d1, d2, d3, d4 = c1 - m1, c2 - m2, c3 - m3, c4 - m4
        n1 = m1 + lag_a * d1
        n2 = m2 + lag_a * d2
        n3 = m3 + lag_a * d3
        n4 = m4 + lag_a * d4
        m1, m2, m3, m4 = m1 + lag_b * d1, m2 + lag_b * d2, m3 + lag_b * d3, m4 + lag_b * d4
        # XMixer.allocate, then the thrust factor
        fk = m1 + m2 + m3 + m4
        mxk = arm * (-m1 + m2 + m3 - m4)
        myk = arm * (m1 - m2 + m3 - m4)
        mzk = kyaw * (m1 + m2 - m3 - m4)
        kf = (P[P_GAIN] - P[P_SAG] * (t + 0.5 * dt)) * fault
        if kf < 0.0:
            kf = 0.0
        fk = kf * fk
        mxk = kf * mxk
        myk = kf * myk
        mzk = kf * mzk
        # integrators.rk2, taut
        for i in range(19):
            s[i] = x[i]
        _deriv_taut(s, fk, mxk, myk, mzk, P, fex, fey, fez, k1)
        for i in range(19):
            st[i] = s[i] + h2 * k1[i]
        _deriv_taut(st, fk, mxk, myk, mzk, P, fex, fey, fez, k2)
        for i in range(19):
            st[i] = s[i] + dt * k2[i]
        T0 = k1[19]
        T1 = 2.0 * k2[19] - T0
        if not (st[2] < z_quad_event and st[15] < z_load_event and T0 >= 0.0 and T1 >= 0.0):
            break                                      # the slow path (Hybrid.advance)
        _project(st, P)
        for i in range(19):
            x[i] = st[i]
        x[X_RATE] = ix
        x[X_RATE + 1] = iy
        x[X_RATE + 2] = iz
        x[X_RATE + 3] = wx
        x[X_RATE + 4] = wy
        x[X_RATE + 5] = wz
        x[X_MOTORS] = n1
        x[X_MOTORS + 1] = n2
        x[X_MOTORS + 2] = n3
        x[X_MOTORS + 3] = n4
        t += dt
        T_step = T0
        f, mx, my, mz = fk, mxk, myk, mzk
        sat = sat_k
        nsat += sat_k
        done += 1
    return done, nsat, sat, T_step, t, f, mx, my, mz
