"""Emulated autopilot inner loop: body-rate PID, X-quad mixer, first-order motors (floats).

Rate loop (like PX4 `mc_rate_control`), per FRD axis i, run once per plant step:

    e_i = ω_cmd,i - ω_i
    I_i <- clamp(I_i + ki_i e_i dt, ±rate_i_limit)
    α_i = kp_i e_i + I_i - kd_i (ω_i - ω_prev,i)/dt          (derivative on measurement)
    τ   = J α + ω × Jω                                         (desired torque [N m], FRD)

The gains are in angular-acceleration units, so they hold across vehicles. Per axis, with the
motor lag τ_m, the loop is ω/ω_cmd ≈ kp / (τ_m s² + (1 + kd) s + kp) (ki only adds a slow
zero near ki/kp): the defaults kp = 28, kd = 0.4 give ω_n = 30.6 rad/s, ζ = 0.76 on roll and
pitch; yaw kp = 20, kd = 0.3 give 25.8 rad/s, ζ = 0.84. Measured on the default vehicle
(30 ms motors, 1 kHz, hovering with the load, 1 rad/s step): 10-90 % rise time 75 ms roll and
pitch, 99 ms yaw; overshoot 3.4 % / 1.8 %, then a slow <1 % integrator tail; -3 dB bandwidth
28.5 rad/s roll/pitch, 21 rad/s yaw (tests/unit/sim_bridge/test_plant_rate_loop.py).
The integrator only clamps (no conditional integration), and holds its value while the
vehicle stands on the ground (``landed``; PX4's RateControl::update does not integrate while
landed either), so rate commands sent on the ground do not wind it up before takeoff.

Mixer: PX4 quad-X numbering, a = arm_length/√2, motor positions (x, y) in FRD and spin:
  1 front-right (+a, +a) CCW, 2 rear-left (-a, -a) CCW, 3 front-left (+a, -a) CW,
  4 rear-right (-a, +a) CW.
Thrust f_i acts along -z_FRD, so τ_x = -Σ y_i f_i, τ_y = Σ x_i f_i; a CCW rotor's drag
reaction is +z_FRD, τ_z = k Σ s_i f_i with s = (+1, +1, -1, -1), k = yaw_moment_coeff.
The allocation rows are orthogonal, so the inverse is f_i = f/4 + (B_xi τ_x + B_yi τ_y)/(4a)
+ s_i τ_z/(4k).

Saturation to [f_idle, f_max] per motor, f_max = max_thrust/4 (in commanded newtons),
f_idle = the thrust of one motor at ``idle_throttle`` (armed motors spin at idle, as PX4's
PWM_MAIN_MIN / ArduPilot's MOT_SPIN_ARM make them; 0 = no floor). A command whose exact
inverse (`unmix`) is inside [f_idle, f_max] on every motor is passed through unchanged.
Otherwise, priority roll/pitch > collective > yaw (airmode-like for roll/pitch):
  1. roll/pitch part ±(|X| + |Y|), X = τ_x/(4a), Y = τ_y/(4a): if its spread 2(|X|+|Y|)
     exceeds f_max - f_idle it is scaled down to fit (direction kept);
  2. the collective f/4 is shifted into [f_idle + |X|+|Y|, f_max - |X|-|Y|]: reduced when a
     motor would exceed f_max, raised when one would go below f_idle (keeps roll/pitch
     authority);
  3. the yaw part is reduced until every motor is inside [f_idle, f_max].
`saturated` is True when the command did not fit (the motors are not its exact inverse).
The fit is judged on the four motor thrusts themselves, not on the roll/pitch part alone
(a yaw demand can bring a motor back inside the range), and on the floats the motors get
(a yaw part below half an ulp of f_max at full collective fits). Motors off (disarmed) is
not a mixer state: `Plant.step_motors_off` commands 0 to every motor.

Motors: first-order lag on thrust, exact discretization m <- m + (c - m)(1 - e^(-dt/τ_m)); the
force applied during the step is the exact mean of m(t) over the step (ZOH-consistent):
m_mean = c + (m - c) τ_m/dt (1 - e^(-dt/τ_m)). τ_m = 0: instantaneous.
"""

from __future__ import annotations

import math

from sim_bridge.plant.params import PlantParams

MOTOR_POSITIONS_FRD = ((1.0, 1.0), (-1.0, -1.0), (1.0, -1.0), (-1.0, 1.0))  # (x, y) / a
MOTOR_SPIN = (1.0, 1.0, -1.0, -1.0)                                          # +1 = CCW


class RateLoop:
    """Body-rate PID producing the desired torque [N m], FRD. Floats only (hot path)."""

    __slots__ = ("_kp", "_ki", "_kd", "_ilim", "_J", "_ix", "_iy", "_iz", "_w_prev")

    def __init__(self, params: PlantParams) -> None:
        self._kp = tuple(params.rate_kp.tolist())
        self._ki = tuple(params.rate_ki.tolist())
        self._kd = tuple(params.rate_kd.tolist())
        self._ilim = float(params.rate_i_limit)
        self._J = tuple(params.J.ravel().tolist())
        self._ix = self._iy = self._iz = 0.0
        self._w_prev = (0.0, 0.0, 0.0)

    @property
    def integrator(self) -> tuple[float, float, float]:
        """Integrator state [rad/s^2], FRD."""
        return self._ix, self._iy, self._iz

    def reset(self, omega_frd: tuple[float, float, float],
              integrator: tuple[float, float, float]) -> None:
        """Set the previous measured rate [rad/s] and the integrator [rad/s^2] (clamped)."""
        lim = self._ilim
        self._ix, self._iy, self._iz = (min(lim, max(-lim, float(v))) for v in integrator)
        wx, wy, wz = omega_frd
        self._w_prev = (float(wx), float(wy), float(wz))

    @property
    def loop_state(self) -> tuple[float, float, float, float, float, float]:
        """(integrator [rad/s^2], previous measured rate [rad/s]), FRD: the whole state."""
        px, py, pz = self._w_prev
        return self._ix, self._iy, self._iz, px, py, pz

    def set_loop_state(self, ix: float, iy: float, iz: float,
                       px: float, py: float, pz: float) -> None:
        """Restore `loop_state` as is (no clamping: it came from this loop's own update,
        e.g. run by the compiled plant step, `kernels.py`)."""
        self._ix, self._iy, self._iz = ix, iy, iz
        self._w_prev = (px, py, pz)

    def update(self, dt: float, wcx: float, wcy: float, wcz: float,
               wx: float, wy: float, wz: float, landed: bool = False
               ) -> tuple[float, float, float]:
        """Desired torque [N m], FRD, from commanded and measured body rates [rad/s]
        (``landed``: hold the integrator)."""
        kpx, kpy, kpz = self._kp
        kdx, kdy, kdz = self._kd
        ex = wcx - wx
        ey = wcy - wy
        ez = wcz - wz
        if landed:
            ix, iy, iz = self._ix, self._iy, self._iz
        else:
            kix, kiy, kiz = self._ki
            lim = self._ilim
            ix = self._ix + kix * ex * dt
            iy = self._iy + kiy * ey * dt
            iz = self._iz + kiz * ez * dt
            ix = lim if ix > lim else (-lim if ix < -lim else ix)
            iy = lim if iy > lim else (-lim if iy < -lim else iy)
            iz = lim if iz > lim else (-lim if iz < -lim else iz)
            self._ix = ix
            self._iy = iy
            self._iz = iz
        px, py, pz = self._w_prev
        self._w_prev = (wx, wy, wz)
        rdt = 1.0 / dt
        ax = kpx * ex + ix - kdx * (wx - px) * rdt
        ay = kpy * ey + iy - kdy * (wy - py) * rdt
        az = kpz * ez + iz - kdz * (wz - pz) * rdt
        j11, j12, j13, j21, j22, j23, j31, j32, j33 = self._J
        hx = j11 * wx + j12 * wy + j13 * wz
        hy = j21 * wx + j22 * wy + j23 * wz
        hz = j31 * wx + j32 * wy + j33 * wz
        return (j11 * ax + j12 * ay + j13 * az + (wy * hz - wz * hy),
                j21 * ax + j22 * ay + j23 * az + (wz * hx - wx * hz),
                j31 * ax + j32 * ay + j33 * az + (wx * hy - wy * hx))


class XMixer:
    """Quad-X allocation between (f, τ) and motor thrusts 1..4 [N], with desaturation."""

    __slots__ = ("_a", "_k", "_fmax", "_fmin", "_x4", "_z4")

    def __init__(self, params: PlantParams) -> None:
        self._a = params.arm_length / math.sqrt(2.0)
        self._k = float(params.yaw_moment_coeff)
        self._fmax = params.max_thrust / 4.0
        self._fmin = params.thrust_from_throttle(params.idle_throttle) / 4.0
        self._x4 = 1.0 / (4.0 * self._a)
        self._z4 = 1.0 / (4.0 * self._k)

    def allocate(self, m1: float, m2: float, m3: float, m4: float
                 ) -> tuple[float, float, float, float]:
        """(f [N], τ_x, τ_y, τ_z [N m] FRD) produced by motor thrusts m1..m4 [N]."""
        a = self._a
        return (m1 + m2 + m3 + m4, a * (-m1 + m2 + m3 - m4), a * (m1 - m2 + m3 - m4),
                self._k * (m1 + m2 - m3 - m4))

    def unmix(self, f: float, tx: float, ty: float, tz: float
              ) -> tuple[float, float, float, float]:
        """Exact inverse of `allocate` (no saturation)."""
        c = 0.25 * f
        X = tx * self._x4
        Y = ty * self._x4
        Z = tz * self._z4
        return c - X + Y + Z, c + X - Y + Z, c + X + Y - Z, c - X - Y - Z

    @property
    def idle_thrust_n(self) -> float:
        """f_idle: the least thrust of one armed motor [N] (commanded units)."""
        return self._fmin

    def mix(self, f: float, tx: float, ty: float, tz: float
            ) -> tuple[float, float, float, float, bool]:
        """Motor thrust commands in [f_idle, max_thrust/4] and a saturated flag (module
        docstring)."""
        fmax = self._fmax
        fmin = self._fmin
        X = tx * self._x4
        Y = ty * self._x4
        Z = tz * self._z4
        c = 0.25 * f
        m1 = c - X + Y + Z                            # the exact inverse, as `unmix`
        m2 = c + X - Y + Z
        m3 = c + X + Y - Z
        m4 = c - X - Y - Z
        if (fmin <= m1 <= fmax and fmin <= m2 <= fmax and fmin <= m3 <= fmax
                and fmin <= m4 <= fmax):
            return m1, m2, m3, m4, False
        spread = abs(X) + abs(Y)
        if 2.0 * spread > fmax - fmin:                # 1. roll/pitch alone exceed the range
            k = 0.5 * (fmax - fmin) / spread
            X *= k
            Y *= k
            spread = 0.5 * (fmax - fmin)
        if c < fmin + spread:                         # 2. shift the collective
            c = fmin + spread
        elif c > fmax - spread:
            c = fmax - spread
        m1 = c - X + Y
        m2 = c + X - Y
        m3 = c + X + Y
        m4 = c - X - Y
        if Z > 0.0:                                   # 3. yaw with what is left
            zmax = min(fmax - m1, fmax - m2, m3 - fmin, m4 - fmin)
            if Z > zmax:
                Z = max(zmax, 0.0)
        elif Z < 0.0:
            zmax = min(m1 - fmin, m2 - fmin, fmax - m3, fmax - m4)
            if -Z > zmax:
                Z = -max(zmax, 0.0)
        return m1 + Z, m2 + Z, m3 - Z, m4 - Z, True


class Motors:
    """Four first-order thrust lags [N] (commanded units, before thrust_gain / battery)."""

    __slots__ = ("_tau", "_dt", "_a", "_b", "m1", "m2", "m3", "m4")

    def __init__(self, params: PlantParams, thrust_n: tuple[float, float, float, float]) -> None:
        self._tau = float(params.motor_time_constant)
        self._dt = -1.0
        self._a = self._b = 1.0
        self.m1, self.m2, self.m3, self.m4 = (float(v) for v in thrust_n)

    def lag(self, dt: float) -> tuple[float, float]:
        """(a, b) for a step of dt [s]: m <- m + (c - m) a, the step's mean m + (c - m) b
        (module docstring); computed once per dt."""
        if dt != self._dt:
            self._dt = dt
            if self._tau > 0.0:
                self._a = -math.expm1(-dt / self._tau)   # 1 - e^(-dt/τ)
                self._b = 1.0 - self._a * self._tau / dt  # mean = m + (c - m) b
            else:
                self._a = self._b = 1.0
        return self._a, self._b

    def update(self, dt: float, c1: float, c2: float, c3: float, c4: float
               ) -> tuple[float, float, float, float]:
        """Advance by dt [s] toward commands c1..c4 [N]; return the mean thrusts over the step."""
        a, b = self.lag(dt)
        m1, m2, m3, m4 = self.m1, self.m2, self.m3, self.m4
        d1, d2, d3, d4 = c1 - m1, c2 - m2, c3 - m3, c4 - m4
        self.m1 = m1 + a * d1
        self.m2 = m2 + a * d2
        self.m3 = m3 + a * d3
        self.m4 = m4 + a * d4
        return m1 + b * d1, m2 + b * d2, m3 + b * d3, m4 + b * d4
