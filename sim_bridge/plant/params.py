"""Physical and autopilot parameters of the simulated vehicle (`PlantParams`).

All quantities SI; frames in the names (``_frd`` body, ``_ned`` world). The defaults are the
project's default vehicle (DESIGN.md §7: Blade 200QX-like, m_Q 0.21 kg, arm 0.11 m); the
values DESIGN leaves open are chosen here:

These match configs/default.toml where it has the key (the configs are the source of truth;
these defaults let tests and benches build a vehicle without a config).

=====================  ======================  ==============================================
field                  default                 why
=====================  ======================  ==============================================
J                      diag(3.0, 3.0, 5.5)e-4  4 motors of ~8 g at 0.078 m from each axis
                       [kg m^2]                (1.9e-4) + frame/battery (~1e-4)
max_thrust             6.0 [N]                 thrust/weight ≈ 2.35 with the load
motor_time_constant    0.03 [s]                the `paper-lab` motor lag
thrust_curve           "quadratic"             fixed-pitch props: thrust ∝ rpm² ∝ throttle²
yaw_moment_coeff       0.016 [m]               rotor drag torque / thrust of small props
m_L, cable_length      0.05 [kg], 0.5 [m]      a light load on a short cable
drag_quad, drag_load   0, 0 [N/(m/s)^2]        ideal by default; realistic ≈ 0.01, 0.003
rate_kp/ki/kd          (28,28,20)/(5,5,3)/     rate-loop -3 dB bandwidth ≈ 28 rad/s
                       (0.4,0.4,0.3)           (roll/pitch), ≈ 21 rad/s (yaw) with the
                                               30 ms motors; see `rate_loop.py`
rate_i_limit           100 [rad/s^2]           > 16 rad/s^2 needed to hold the 1 cm
                                               attachment-offset torque at hover
cable_restitution      0 [-]                   a cable jerk is perfectly inelastic along the
                                               line (a slack rope does not bounce back)
ground_z_ned           None [m]                no ground (free space: the taut-cable tests,
                                               the in-process sim); sim-bridge sets 0.0
landing_gear_height    0.05 [m]                CoM height above the ground when landed
ground_friction        0.5 [-]                 Coulomb μ of the load on the ground
idle_throttle          0.05 [-]                armed motors spin at least at this throttle
                                               (15 mN in all): PX4 PWM_MAIN_MIN, ArduPilot
                                               MOT_SPIN_ARM; disarmed they stop (0 N)
=====================  ======================  ==============================================

Rate-loop gains act on angular acceleration (the loop output is multiplied by J), so they
are vehicle-independent: ``rate_kp`` [1/s], ``rate_ki`` [1/s^2], ``rate_kd`` [-],
``rate_i_limit`` [rad/s^2] per axis (symmetric clamp of the integrator).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from slungload_core.maths import G

THRUST_CURVES = ("linear", "quadratic")


def _frozen_array(owner: str, name: str, value: object, shape: tuple[int, ...]) -> np.ndarray:
    """Copy `value` to a read-only float array of `shape`, or raise ValueError naming it."""
    arr = np.array(value, dtype=float)
    if arr.shape != shape:
        raise ValueError(f"{owner}.{name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{owner}.{name}: expected finite values, got {arr.tolist()}")
    arr.setflags(write=False)
    return arr


def _check_scalar(owner: str, name: str, value: float, *, lo: float, lo_open: bool,
                  hi: float = math.inf) -> None:
    """Raise ValueError unless `value` is a finite number in (lo|[lo, hi]."""
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok:
        ok = (value > lo if lo_open else value >= lo) and value <= hi
    if not ok:
        bracket = "(" if lo_open else "["
        raise ValueError(f"{owner}.{name}: expected a finite number in {bracket}{lo}, {hi}], "
                         f"got {value!r}")


def _diag3(a: float, b: float, c: float) -> np.ndarray:
    return np.diag([a, b, c])


@dataclass(frozen=True, slots=True)
class PlantParams:
    """Vehicle, cable, load, impairment and rate-loop parameters (SI, frozen, validated).

    Attributes:
        m_Q: quadrotor mass [kg], > 0.
        m_L: load mass [kg], > 0 (point mass).
        J: quadrotor inertia about its CoM in FRD [kg m^2]; shape (3,) (diagonal) or (3, 3)
            (symmetric positive definite); stored as (3, 3).
        arm_length: CoM-to-motor distance [m], motors of the X quad at ±45° from the nose.
        max_thrust: total thrust at full throttle, all four motors [N]; each motor is limited
            to ``max_thrust / 4``.
        thrust_curve: the vehicle's throttle->thrust curve, ``"linear"`` (f = max_thrust u)
            or ``"quadratic"`` (f = max_thrust u^2), u = thrust_norm in [0, 1].
        motor_time_constant: first-order motor thrust lag [s], >= 0 (0 = instantaneous).
        yaw_moment_coeff: rotor reaction torque per newton of thrust [m], > 0 (the mixer
            divides by it: without it there is no yaw authority).
        cable_length: inextensible massless cable length l [m], > 0.
        attachment_offset_frd: cable attachment point relative to the quad CoM, FRD [m], (3,).
        disturbance_frd: force Delta constant in the body frame [N], (3,) (DESIGN Assumption 1).
        thrust_gain: actual / commanded rotor thrust [-], > 0 (e.g. 0.9).
        battery_sag: thrust loss per 120 s of flight [-]: factor ``1 - battery_sag t / 120 s``
            (>= 0), t the time flown (motors on) since the pack was fresh (`Plant.fresh_pack`,
            sim-bridge's ``<ns>/sim/battery_swap``).
        wind_ned: wind velocity, NED [m/s], (3,), acting through drag on both bodies.
        drag_quad, drag_load: quadratic drag c in F = -c |v - wind| (v - wind) [N/(m/s)^2].
        rate_kp, rate_ki, rate_kd: per-axis rate PID gains on angular acceleration, (3,)
            [1/s], [1/s^2], [-]; derivative acts on the measured rate.
        rate_i_limit: rate integrator clamp [rad/s^2], >= 0 (0 disables the integrator).
        g: gravity [m/s^2], >= 0 (NED: +g e3). g = 0 is allowed for conservation tests.
        cable_restitution: coefficient e in [0, 1) of the cable jerk: the radial relative
            velocity v_r of load and attachment point becomes -e v_r (0 = perfectly
            inelastic, the cable is taut afterwards; e > 0 bounces back slack). `hybrid.py`.
        ground_z_ned: height of the ground plane z_ned = ground_z_ned [m] (NED: the ground
            is at the largest z), or None for no ground at all.
        landing_gear_height: height [m] of the quad CoM above the ground when it stands on
            its legs, >= 0.
        ground_friction: Coulomb friction coefficient μ [-] of the load sliding on the
            ground, >= 0 (the landed quad does not slide: its legs hold it).
        idle_throttle: throttle [0, 1) each motor keeps while the motors run (armed idle,
            the mixer's floor, `rate_loop.XMixer`); `Plant.step_motors_off` stops them.
    """

    m_Q: float = 0.21
    m_L: float = 0.05
    J: np.ndarray = field(default_factory=lambda: _diag3(3.0e-4, 3.0e-4, 5.5e-4))
    arm_length: float = 0.11
    max_thrust: float = 6.0
    thrust_curve: str = "quadratic"
    motor_time_constant: float = 0.03
    yaw_moment_coeff: float = 0.016
    cable_length: float = 0.5
    attachment_offset_frd: np.ndarray = field(default_factory=lambda: np.zeros(3))
    disturbance_frd: np.ndarray = field(default_factory=lambda: np.zeros(3))
    thrust_gain: float = 1.0
    battery_sag: float = 0.0
    wind_ned: np.ndarray = field(default_factory=lambda: np.zeros(3))
    drag_quad: float = 0.0
    drag_load: float = 0.0
    rate_kp: np.ndarray = field(default_factory=lambda: np.array([28.0, 28.0, 20.0]))
    rate_ki: np.ndarray = field(default_factory=lambda: np.array([5.0, 5.0, 3.0]))
    rate_kd: np.ndarray = field(default_factory=lambda: np.array([0.4, 0.4, 0.3]))
    rate_i_limit: float = 100.0
    g: float = G
    cable_restitution: float = 0.0
    ground_z_ned: float | None = None
    landing_gear_height: float = 0.05
    ground_friction: float = 0.5
    idle_throttle: float = 0.05

    def __post_init__(self) -> None:
        own = "PlantParams"
        for name in ("m_Q", "m_L", "arm_length", "max_thrust", "yaw_moment_coeff",
                     "cable_length", "thrust_gain"):
            _check_scalar(own, name, getattr(self, name), lo=0.0, lo_open=True)
        for name in ("motor_time_constant", "battery_sag", "drag_quad", "drag_load", "g",
                     "rate_i_limit", "landing_gear_height", "ground_friction"):
            _check_scalar(own, name, getattr(self, name), lo=0.0, lo_open=False)
        _check_scalar(own, "idle_throttle", self.idle_throttle, lo=0.0, lo_open=False, hi=0.999)
        e = self.cable_restitution
        if not (isinstance(e, (int, float)) and not isinstance(e, bool) and 0.0 <= e < 1.0):
            raise ValueError(f"{own}.cable_restitution: expected a number in [0, 1), got {e!r}")
        z = self.ground_z_ned
        if z is not None and not (isinstance(z, (int, float)) and not isinstance(z, bool)
                                  and math.isfinite(z)):
            raise ValueError(f"{own}.ground_z_ned: expected None or a finite number, got {z!r}")
        if self.thrust_curve not in THRUST_CURVES:
            raise ValueError(f"{own}.thrust_curve: expected one of {THRUST_CURVES}, "
                             f"got {self.thrust_curve!r}")
        J = np.array(self.J, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        if J.shape != (3, 3):
            raise ValueError(f"{own}.J: expected shape (3,) or (3, 3), got {J.shape}")
        symmetric = np.allclose(J, J.T, rtol=0.0, atol=1e-12 * np.abs(J).max())
        if not np.all(np.isfinite(J)) or not symmetric:
            raise ValueError(f"{own}.J: expected a finite symmetric matrix, got {J.tolist()}")
        if np.linalg.eigvalsh(J).min() <= 0.0:
            raise ValueError(f"{own}.J: expected positive definite, eigenvalues "
                             f"{np.linalg.eigvalsh(J).tolist()}")
        J.setflags(write=False)
        object.__setattr__(self, "J", J)
        for name in ("attachment_offset_frd", "disturbance_frd", "wind_ned",
                     "rate_kp", "rate_ki", "rate_kd"):
            object.__setattr__(self, name, _frozen_array(own, name, getattr(self, name), (3,)))
        for name in ("rate_kp", "rate_ki", "rate_kd"):
            if np.any(getattr(self, name) < 0.0):
                raise ValueError(f"{own}.{name}: expected non-negative gains, "
                                 f"got {getattr(self, name).tolist()}")
        if np.linalg.norm(self.attachment_offset_frd) >= self.cable_length:
            raise ValueError(f"{own}.attachment_offset_frd: expected |offset| < cable_length "
                             f"{self.cable_length}, got {self.attachment_offset_frd.tolist()}")

    @property
    def m_T(self) -> float:
        """Total mass m_Q + m_L [kg]."""
        return self.m_Q + self.m_L

    def thrust_from_throttle(self, thrust_norm: float) -> float:
        """Commanded total thrust [N] for throttle u in [0, 1] (clamped), before thrust_factor."""
        u = min(1.0, max(0.0, float(thrust_norm)))
        return self.max_thrust * (u * u if self.thrust_curve == "quadratic" else u)

    def throttle_for(self, thrust_n: float) -> float:
        """Inverse of `thrust_from_throttle`: throttle u in [0, 1] commanding thrust_n [N]."""
        x = min(1.0, max(0.0, float(thrust_n) / self.max_thrust))
        return math.sqrt(x) if self.thrust_curve == "quadratic" else x

    def thrust_factor(self, t: float) -> float:
        """Actual/commanded thrust after t [s] of flight on the pack: thrust_gain (1 - battery_sag t/120) >= 0."""
        return self.thrust_gain * max(0.0, 1.0 - self.battery_sag * t / 120.0)
