"""Internal flight controllers of the emulated autopilot (hold, land, takeoff, climb-rate and
attitude setpoints), run at the autopilot's control tick (~100 Hz) on the plant's true
state. Plain floats (hot path); NED world, FRD body, quaternions (w, x, y, z) NED<-FRD.

Cascade as in PX4 `mc_pos_control` / ArduPilot `AC_PosControl`, simplified:

    v_sp  = k_p (p_sp - p) + v_ff                      (|v_xy| <= vxy_max, vz in [-up, dn])
    a_sp  = k_v (v_sp - v) + I,  I' = k_i (v_sp - v)    (per axis, only while |v_sp - v|
                                                         < 0.5 m/s, vertically also |v_sp|
                                                         < 0.5 m/s: the integrator learns the
                                                         hover offset, it does not wind up
                                                         in climbs and transients)
    F     = m_T (a_sp - g e3)                          (thrust vector [N], NED; tilt-limited)
    b3_d  = -F/|F|, heading yaw_sp  ->  q_d            (DESIGN (15) construction)
    ω_cmd = 2 K sign(q_e,w) q_e,xyz,  q_e = q* ⊗ q_d    (PX4 AttitudeControl P law, clamped)
    f     = -F · b3  (projection on the current body z), u = u_hover (f / W)^(1/2 or 1)

The force -> throttle map inverts the vehicle's thrust curve (quadratic or linear) calibrated
by the hover throttle u_hover at the weight W = m_T g, as an autopilot calibrated with
MPC_THR_HOVER / MOT_THST_HOVER does; the vertical integrator absorbs thrust gain and sag.
The load is not modelled by these loops (the companion's controller does that): they hover
the vehicle with its load hanging, which is what the real autopilots do in HOLD and LAND.
"""

from __future__ import annotations

import math

from slungload_core.maths import G, quat_from_rows, quat_mul

_I_BAND = 0.5             # [m/s] velocity integrators run only inside this error band


def quat_from_b3_yaw(b3x: float, b3y: float, b3z: float, yaw: float) -> tuple:
    """q_d whose body z axis is the unit vector b3 (NED) with heading yaw [rad] (DESIGN (15))."""
    cx, cy = math.cos(yaw), math.sin(yaw)
    # b2 = b3 x c, c = (cx, cy, 0)
    b2x, b2y, b2z = -b3z * cy, b3z * cx, b3x * cy - b3y * cx
    n = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    if n < 1e-6:                      # b3 horizontal along the heading: any b2 will do
        b2x, b2y, b2z, n = -cy, cx, 0.0, 1.0
    b2x, b2y, b2z = b2x / n, b2y / n, b2z / n
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    return quat_from_rows(b1x, b2x, b3x, b1y, b2y, b3y, b1z, b2z, b3z)


def yaw_of(q: tuple) -> float:
    """Heading [rad] (ZYX yaw) of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


def tilt_cos(q: tuple) -> float:
    """cos(tilt) = R_33: the body z axis against the vertical."""
    _, x, y, _ = q
    return 1.0 - 2.0 * (x * x + y * y)


def body_z(q: tuple) -> tuple[float, float, float]:
    """Third column of R_ned_frd (the body z axis in NED)."""
    w, x, y, z = q
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def _clamp(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


class FlightController:
    """Position / velocity / attitude cascade (module docstring). Floats only.

    Args:
        m_T: total mass the loops hover [kg]; hover_u: throttle holding m_T g [0, 1];
        quadratic: the vehicle's thrust curve (True: f ∝ u², False: f ∝ u).
    """

    __slots__ = ("m", "weight", "hover_u", "quadratic", "kp_xy", "kp_z", "kv_xy", "kv_z",
                 "ki_xy", "ki_z", "i_max", "vxy_max", "vz_up", "vz_dn", "tilt_max",
                 "att_p", "rate_max", "ix", "iy", "iz", "vz_cmd")

    def __init__(self, m_T: float, hover_u: float, quadratic: bool) -> None:
        self.m = m_T
        self.weight = m_T * G
        self.hover_u = hover_u
        self.quadratic = quadratic
        self.kp_xy, self.kp_z = 0.95, 1.0              # [1/s] MPC_XY_P, MPC_Z_P
        self.kv_xy, self.kv_z = 1.8, 4.0               # [1/s] MPC_*_VEL_P_ACC
        self.ki_xy, self.ki_z = 0.4, 2.0               # [1/s^2] MPC_*_VEL_I_ACC
        self.i_max = 4.0                               # [m/s^2] horizontal integrators
        # the vertical integrator may cancel gravity (thrust down to 0 on the ground)
        self.vxy_max, self.vz_up, self.vz_dn = 2.0, 3.0, 1.5   # [m/s]
        self.tilt_max = math.radians(45.0)
        self.att_p = (6.5, 6.5, 2.8)                   # [1/s] MC_ROLL_P, MC_PITCH_P, MC_YAW_P
        self.rate_max = (3.84, 3.84, 3.49)             # [rad/s] 220, 220, 200 deg/s
        self.ix = self.iy = self.iz = 0.0
        self.vz_cmd = 0.0                              # [m/s, NED] last vertical speed setpoint

    def reset(self, *, vertical: bool = False) -> None:
        """Zero the horizontal velocity integrators (on mode entry); the vertical one is the
        hover-thrust correction and persists across modes unless ``vertical`` (on the ground)."""
        self.ix = self.iy = 0.0
        if vertical:
            self.iz = 0.0

    # ------------------------------------------------------------------ building blocks

    def throttle_for(self, f_n: float) -> float:
        """Throttle [0, 1] for thrust f_n [N] through the hover-calibrated curve."""
        if f_n <= 0.0:
            return 0.0
        r = f_n / self.weight
        u = self.hover_u * (math.sqrt(r) if self.quadratic else r)
        return 1.0 if u > 1.0 else u

    def thrust_for(self, u: float) -> float:
        """Thrust [N] the curve gives for throttle u (inverse of `throttle_for`)."""
        r = u / self.hover_u
        return self.weight * (r * r if self.quadratic else r)

    def attitude(self, q: tuple, q_sp: tuple, ff: tuple = (0.0, 0.0, 0.0)) -> tuple:
        """Body-rate command [rad/s, FRD] tracking q_sp from q, plus feed-forward rates ff."""
        cw, cx, cy, cz = q
        ew, ex, ey, ez = quat_mul((cw, -cx, -cy, -cz), q_sp)
        k = 2.0 if ew >= 0.0 else -2.0
        kr, kp, ky = self.att_p
        rr, rp, ry = self.rate_max
        return (_clamp(k * kr * ex + ff[0], -rr, rr), _clamp(k * kp * ey + ff[1], -rp, rp),
                _clamp(k * ky * ez + ff[2], -ry, ry))

    def _vertical(self, dt: float, vz: float, vz_sp: float) -> float:
        """Vertical acceleration setpoint [m/s^2, NED] from the velocity PI."""
        e = vz_sp - vz
        self.vz_cmd = vz_sp
        if abs(e) < _I_BAND and abs(vz_sp) < _I_BAND:  # learn the hover offset near hover only
            self.iz = _clamp(self.iz + self.ki_z * e * dt, -G, G)
        return self.kv_z * e + self.iz

    # ------------------------------------------------------------------ loops

    def position(self, dt: float, p: tuple, v: tuple, q: tuple, yaw_sp: float, *,
                 p_sp: tuple | None = None, v_ff: tuple = (0.0, 0.0, 0.0),
                 vz_sp: float | None = None) -> tuple[tuple, float]:
        """(rates [rad/s], throttle) holding p_sp [m, NED] (or flying v_ff alone when p_sp is
        None); vz_sp [m/s, NED] overrides the vertical position loop (land, climb)."""
        if p_sp is not None:
            vx = self.kp_xy * (p_sp[0] - p[0]) + v_ff[0]
            vy = self.kp_xy * (p_sp[1] - p[1]) + v_ff[1]
            vz = self.kp_z * (p_sp[2] - p[2]) + v_ff[2]
        else:
            vx, vy, vz = v_ff
        if vz_sp is not None:
            vz = vz_sp
        h = math.hypot(vx, vy)
        if h > self.vxy_max:
            vx, vy = vx * self.vxy_max / h, vy * self.vxy_max / h
        vz = _clamp(vz, -self.vz_up, self.vz_dn)
        ex, ey = vx - v[0], vy - v[1]
        if abs(ex) < _I_BAND:
            self.ix = _clamp(self.ix + self.ki_xy * ex * dt, -self.i_max, self.i_max)
        if abs(ey) < _I_BAND:
            self.iy = _clamp(self.iy + self.ki_xy * ey * dt, -self.i_max, self.i_max)
        ax = self.kv_xy * ex + self.ix
        ay = self.kv_xy * ey + self.iy
        az = self._vertical(dt, v[2], vz)
        fz = self.m * (az - G)                       # thrust vector F = m (a - g e3)
        if fz > -0.1 * self.weight:                  # keep some upward thrust (never invert)
            fz = -0.1 * self.weight
        fx, fy = self.m * ax, self.m * ay
        fh = math.hypot(fx, fy)
        fh_max = -fz * math.tan(self.tilt_max)
        if fh > fh_max:
            fx, fy = fx * fh_max / fh, fy * fh_max / fh
        n = math.sqrt(fx * fx + fy * fy + fz * fz)
        q_sp = quat_from_b3_yaw(-fx / n, -fy / n, -fz / n, yaw_sp)
        bx, by, bz = body_z(q)
        f = -(fx * bx + fy * by + fz * bz)
        return self.attitude(q, q_sp), self.throttle_for(f)

    def climb(self, dt: float, v: tuple, q: tuple, q_sp: tuple, vz_sp: float,
              ff: tuple = (0.0, 0.0, 0.0)) -> tuple[tuple, float]:
        """(rates, throttle) tracking attitude q_sp with a climb-rate loop on vz_sp [m/s,
        NED] (ArduPilot GUIDED_NOGPS without GUID_OPTIONS bit 3; ALT_HOLD with q_sp level)."""
        az = self._vertical(dt, v[2], _clamp(vz_sp, -self.vz_up, self.vz_dn))
        c = tilt_cos(q)
        f = self.m * (G - az) / (c if c > 0.5 else 0.5)        # angle boost
        return self.attitude(q, q_sp, ff), self.throttle_for(f)
