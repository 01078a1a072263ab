"""`Plant`: the stepped two-body simulator with its emulated autopilot inner loop.

Each step (dt [s], inputs held over the step):

  * ``step_torque(dt, thrust_n, torque_frd)``: ideal actuators. f [N] and M [N m, FRD] are
    applied directly (times thrust_factor(t): thrust_gain and battery sag), no motors, no
    mixer, no clipping; for the torque-level `theory` profile.
  * ``step_motors_off(dt)``: disarmed: the motors spin down to exactly 0 N (lag, then
    stopped below MOTOR_STOP_N), the rate integrator is zeroed.
  * ``step_rates(dt, omega_cmd_frd, thrust_norm)``: rate PID -> desired torque, collective
    f_cmd = max_thrust u (linear) or max_thrust u² (quadratic), u = clamp(thrust_norm, 0, 1),
    X-quad mixer with per-motor saturation, first-order motors, then times thrust_factor(t)
    (see `rate_loop.py`). The mixer works in thrust units: the autopilot knows the curve
    (PX4 THR_MDL_FAC calibrated); thrust_gain and battery sag are what it does not know.

Then the rigid-body + cable ODE (`dynamics.py`) is integrated by RK4 or RK2, the quaternion
renormalized, and the unilateral constraints handled by `hybrid.py`: the cable goes slack
when its tension would be negative and taut again, with a momentum exchange (inelastic, or
restitution `cable_restitution`), when the load reaches the cable length; the quad lands on
its legs and the load rests on the ground (`contact.py`) when `ground_z_ned` is set. Each
switch is located inside the step, the step finished in the new mode, and recorded in
``cable_events`` / ``ground_events`` with the kinetic energy before/after and the impulse.

Hot path: in flight (no ground contact) a step is one integrator call plus two
comparisons of the stage tensions and two of the heights; a taut step ends with the
momentum-conserving projection onto the constraint (`dynamics.make_constraint`), a slack
step with one gap evaluation. Any switch, or a body on the ground, takes `Hybrid.advance`.
With numba (`slungload_core.jit.ENABLED`, the ``rk2`` integrator) the taut in-flight rate-loop
step runs compiled (`kernels.step_rates_n`, bit-identical), and `step_rates_n` runs k steps
with held inputs in one call; the Python code here stays the reference and the fallback.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.plant.dynamics import I_TENSION, make_constraint, make_derivative, normalize_quat
from sim_bridge.plant.equilibrium import hover_state as _hover_state
from sim_bridge.plant.equilibrium import landed_state as _landed_state
from sim_bridge.plant.events import CableEvent, GroundEvent
from sim_bridge.plant.hybrid import BAND, Hybrid
from sim_bridge.plant.integrators import INTEGRATORS
from sim_bridge.plant.kernels import P_GAIN as _P_GAIN
from sim_bridge.plant.kernels import plant_vector
from sim_bridge.plant.kernels import step_rates_n as _step_rates_n
from sim_bridge.plant.params import PlantParams
from sim_bridge.plant.rate_loop import Motors, RateLoop, XMixer
from sim_bridge.plant.state import PlantState, quat_from_rotation, rotation_from_quat
from slungload_core import jit

_KERNEL_WARM = False  # the compiled step has been called once in this process (Plant._warm_kernel)

DT_MAX = 0.05          # [s] largest accepted step; the plant is meant for <= 1 ms
MOTOR_STOP_N = 1e-9    # [N] a stopped motor spinning down below this is at rest (0 N)
_GAP_TOL = 1e-6        # [m] a taut initial state must be on the constraint to this


class Plant:
    """Quadrotor + cable + point load simulator (see module docstring).

    Args:
        params: vehicle and impairment parameters.
        state: initial state; ``motor_thrust_n`` are actual thrusts and also initialize the
            rate-loop integrator so that the autopilot keeps producing the state's torque
            (bumpless start from e.g. `hover_state`).
        integrator: ``"rk4"`` or ``"rk2"`` (`integrators.py`).

    Contact at the start follows from the geometry (`PlantState.quad_landed` and
    ``load_on_ground`` are outputs): with a ground, a body within 1e-6 m of its rest height
    (quad CoM at ground_z_ned - landing_gear_height, load at ground_z_ned) and at rest is
    on the ground (snapped onto it), anything else flies.

    Raises:
        ValueError: unknown integrator, or a taut state off the cable constraint by more than
            1e-6 m, or a slack state with the cable stretched beyond its length, or a body
            below the ground by more than 1e-6 m.
    """

    __slots__ = ("_params", "_integrator", "_step", "_deriv", "_gap", "_project", "_s", "_t",
                 "_hy", "_u", "_rate", "_mixer", "_motors", "_torque_path", "_fmax_total",
                 "_quadratic", "_gain", "_sag_rate", "_sag_t0", "_thrust_applied", "_saturated", "_T_step", "_fault_scale",
                 "_f_ext", "_kvec")

    def __init__(self, params: PlantParams, state: PlantState, *, integrator: str = "rk4") -> None:
        if not isinstance(params, PlantParams) or not isinstance(state, PlantState):
            raise TypeError(f"Plant: expected (PlantParams, PlantState), got "
                            f"({type(params).__name__}, {type(state).__name__})")
        if integrator not in INTEGRATORS:
            raise ValueError(f"Plant: integrator expected one of {sorted(INTEGRATORS)}, "
                             f"got {integrator!r}")
        self._params = params
        self._integrator = integrator
        self._step = INTEGRATORS[integrator]
        self._f_ext = [0.0, 0.0, 0.0]     # external force on the CoM [N, NED], shared below
        self._deriv = make_derivative(params, self._f_ext)
        self._gap, self._project = make_constraint(params)
        self._s = (state.p_Q_ned.tolist() + state.v_Q_ned.tolist()
                   + quat_from_rotation(state.R_ned_frd).tolist() + state.omega_frd.tolist()
                   + state.p_L_ned.tolist() + state.v_L_ned.tolist())
        self._t = float(state.t)
        gap = self._gap(self._s)
        if state.cable_taut:
            if abs(gap) > _GAP_TOL:
                raise ValueError(f"Plant: taut state expected |p_L - p_A| = l within "
                                 f"{_GAP_TOL} m, got gap {gap:.3g} m")
            self._project(self._s)
        elif gap > 0.0:
            raise ValueError(f"Plant: slack state expected |p_L - p_A| <= l, got gap {gap:.3g} m")
        self._hy = Hybrid(params, self._step, self._deriv, self._project, taut=state.cable_taut,
                          external=self._f_ext)
        self._hy.place(self._s, _GAP_TOL)
        self._fmax_total = float(params.max_thrust)
        self._quadratic = params.thrust_curve == "quadratic"
        self._gain = float(params.thrust_gain)
        self._fault_scale = 1.0
        self._sag_rate = params.thrust_gain * params.battery_sag / 120.0
        self._sag_t0 = 0.0  # [s] plant time the pack was fresh (`fresh_pack`)
        self._rate = RateLoop(params)
        self._mixer = XMixer(params)
        k = params.thrust_factor(self._t)
        nominal = state.motor_thrust_n / k if k > 0.0 else np.zeros(4)
        self._motors = Motors(params, tuple(nominal.tolist()))
        f, mx, my, mz = self._mixer.allocate(*state.motor_thrust_n.tolist())
        self._u = (f, mx, my, mz)
        self._thrust_applied = f
        self._saturated = False
        self._T_step = 0.0
        self._torque_path = False
        self._sync_rate_loop()
        # the compiled step's parameters (kernels.py); None: the Python path only
        self._kvec = plant_vector(params) if jit.ENABLED and integrator == "rk2" else None
        if self._kvec is not None:
            self._warm_kernel()

    def _warm_kernel(self) -> None:
        """Load (or compile) the compiled step now, once per process, on a throwaway copy of
        this state: numba loads a kernel's machine code at its first call, and the first
        taut in-flight step is the lift-off (measured 1.66 s under load, 45 µs after): a
        bridge must not stall there (it paused the mocap stream into `mocap_lost` at load ≥ 7)."""
        global _KERNEL_WARM
        if _KERNEL_WARM or self._kvec is None:
            return
        _KERNEL_WARM = True
        mo, rl, dt = self._motors, self._rate, 1e-3
        x = np.array(self._s + [*rl.loop_state, mo.m1, mo.m2, mo.m3, mo.m4])
        a, b = mo.lag(dt)
        _step_rates_n(x, self._kvec, 1, dt, 0.0, 0.0, 0.0, 0.5, self._t, 1.0, 0.0, 0.0, 0.0,
                      math.inf, math.inf, a, b)  # x is a copy: nothing of this plant changes

    # ------------------------------------------------------------------ hot path (1 kHz)

    def step_torque(self, dt: float, thrust_n: float, torque_frd) -> None:
        """Advance dt [s] with total thrust [N] and body torque [N m, FRD, 3 floats] applied."""
        try:
            tx, ty, tz = torque_frd
            tx = float(tx)
            ty = float(ty)
            tz = float(tz)
            thrust_n = float(thrust_n)
        except (TypeError, ValueError):
            raise ValueError(f"Plant.step_torque: expected thrust_n a number and torque_frd 3 "
                             f"numbers, got {thrust_n!r}, {torque_frd!r}") from None
        chk = thrust_n + tx + ty + tz
        if not 0.0 < dt <= DT_MAX or chk - chk != 0.0:      # x - x != 0 <=> x is nan/inf
            self._reject("step_torque", dt, thrust_n=thrust_n, torque_frd=(tx, ty, tz))
        k = (self._gain - self._sag_rate * (self._t + 0.5 * dt)) * self._fault_scale
        if k < 0.0:
            k = 0.0
        self._torque_path = True
        self._saturated = False
        self._advance(dt, k * thrust_n, k * tx, k * ty, k * tz)

    def step_rates(self, dt: float, omega_cmd_frd, thrust_norm: float) -> None:
        """Advance dt [s] with body-rate command [rad/s, FRD, 3 floats] and throttle [0..1]
        (clamped; `PlantParams.throttle_for` inverts the curve)."""
        wcx, wcy, wcz, u = self._rate_inputs(dt, omega_cmd_frd, thrust_norm)
        if self._kvec is not None and self._compiled_steps(dt, 1, wcx, wcy, wcz, u)[0]:
            return
        self._step_rates(dt, wcx, wcy, wcz, u)

    def step_rates_n(self, dt: float, n: int, omega_cmd_frd, thrust_norm: float) -> int:
        """n `step_rates` steps of dt [s] with the same inputs, in one compiled call where
        the fast path allows (`kernels.step_rates_n`), the same results; returns how many of
        the n steps the mixer saturated (`saturated` is the last one's)."""
        wcx, wcy, wcz, u = self._rate_inputs(dt, omega_cmd_frd, thrust_norm)
        sat = 0
        while n > 0:
            if self._kvec is not None:
                k, ks = self._compiled_steps(dt, n, wcx, wcy, wcz, u)
                n -= k
                sat += ks
                if n == 0:
                    break
            self._step_rates(dt, wcx, wcy, wcz, u)
            sat += self._saturated
            n -= 1
        return sat

    def _compiled_steps(self, dt: float, n: int, wcx: float, wcy: float, wcz: float,
                        u: float) -> tuple[int, int]:
        """Up to n steps by the compiled kernel; (steps made, saturated among them). 0 steps
        when the fast path does not apply (torque path, slack cable, a body on the ground)
        or the next step needs the slow path."""
        hy = self._hy
        if self._torque_path or not (hy.fast and hy.taut):
            return 0, 0
        mo = self._motors
        rl = self._rate
        x = np.array(self._s + [*rl.loop_state, mo.m1, mo.m2, mo.m3, mo.m4])
        a, b = mo.lag(dt)
        ext = self._f_ext
        k, ks, sat, T, t, f, mx, my, mz = _step_rates_n(
            x, self._kvec, n, dt, wcx, wcy, wcz, u, self._t, self._fault_scale,
            ext[0], ext[1], ext[2], hy.z_quad_event, hy.z_load_event, a, b)
        if k:
            xs = x.tolist()
            self._s = xs[:19]
            rl.set_loop_state(*xs[19:25])
            mo.m1, mo.m2, mo.m3, mo.m4 = xs[25:29]
            self._t = t
            self._T_step = T
            self._u = (f, mx, my, mz)
            self._thrust_applied = f
            self._saturated = sat
        return k, ks

    def _rate_inputs(self, dt: float, omega_cmd_frd, thrust_norm: float
                     ) -> tuple[float, float, float, float]:
        """step_rates' inputs as floats, checked (dt in range, finite)."""
        try:
            wcx, wcy, wcz = omega_cmd_frd
            wcx = float(wcx)
            wcy = float(wcy)
            wcz = float(wcz)
            u = float(thrust_norm)
        except (TypeError, ValueError):
            raise ValueError(f"Plant.step_rates: expected omega_cmd_frd 3 numbers and "
                             f"thrust_norm a number, got {omega_cmd_frd!r}, "
                             f"{thrust_norm!r}") from None
        chk = u + wcx + wcy + wcz
        if not 0.0 < dt <= DT_MAX or chk - chk != 0.0:
            self._reject("step_rates", dt, thrust_norm=u, omega_cmd_frd=(wcx, wcy, wcz))
        return wcx, wcy, wcz, u

    def _step_rates(self, dt: float, wcx: float, wcy: float, wcz: float, u: float) -> None:
        """The Python step (the reference for `kernels.py`)."""
        if self._torque_path:
            self._torque_path = False
            self._motors = Motors(self._params, self._mixer.unmix(*self._nominal_u()))
            self._sync_rate_loop()
        s = self._s
        tx, ty, tz = self._rate.update(dt, wcx, wcy, wcz, s[10], s[11], s[12],
                                       self._hy.quad_landed)
        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        fc = self._fmax_total * (u * u if self._quadratic else u)
        mixer = self._mixer
        c1, c2, c3, c4, self._saturated = mixer.mix(fc, tx, ty, tz)
        m1, m2, m3, m4 = self._motors.update(dt, c1, c2, c3, c4)
        f, mx, my, mz = mixer.allocate(m1, m2, m3, m4)
        k = (self._gain - self._sag_rate * (self._t + 0.5 * dt)) * self._fault_scale
        if k < 0.0:
            k = 0.0
        self._advance(dt, k * f, k * mx, k * my, k * mz)

    def step_motors_off(self, dt: float) -> None:
        """Advance dt [s] with the motors stopped (disarmed, terminated): every motor is
        commanded 0 N and spins down through its lag (exactly 0 N once all four are below
        MOTOR_STOP_N), no rate loop; its integrator is reset (PX4 and ArduPilot zero it
        while disarmed), so arming starts from rest."""
        if not (isinstance(dt, (int, float)) and 0.0 < dt <= DT_MAX):
            self._reject("step_motors_off", dt)
        if self._torque_path:
            self._torque_path = False
            self._motors = Motors(self._params, self._mixer.unmix(*self._nominal_u()))
        s = self._s
        self._rate.reset((s[10], s[11], s[12]), (0.0, 0.0, 0.0))
        mo = self._motors
        m1, m2, m3, m4 = mo.update(dt, 0.0, 0.0, 0.0, 0.0)
        if mo.m1 < MOTOR_STOP_N and mo.m2 < MOTOR_STOP_N and mo.m3 < MOTOR_STOP_N \
                and mo.m4 < MOTOR_STOP_N:
            mo.m1 = mo.m2 = mo.m3 = mo.m4 = 0.0
        self._saturated = False
        f, mx, my, mz = self._mixer.allocate(m1, m2, m3, m4)
        if self._sag_rate:  # motors off: the pack does not sag (its origin moves on with t)
            self._set_sag_origin(self._sag_t0 + dt)
        k = (self._gain - self._sag_rate * (self._t + 0.5 * dt)) * self._fault_scale
        if k < 0.0:
            k = 0.0
        self._advance(dt, k * f, k * mx, k * my, k * mz)

    def _advance(self, dt: float, f: float, mx: float, my: float, mz: float) -> None:
        hy = self._hy
        if hy.fast:
            taut = hy.taut
            s, T_start, T_end = self._step(self._deriv, self._s, dt, f, mx, my, mz, taut)
            if s[2] < hy.z_quad_event and s[15] < hy.z_load_event:
                if taut:
                    if T_start >= 0.0 and T_end >= 0.0:      # the common case, inlined
                        normalize_quat(s)
                        self._project(s)
                        self._s = s
                        self._T_step = T_start
                        self._t += dt
                        self._u = (f, mx, my, mz)
                        self._thrust_applied = f
                        return
                else:
                    normalize_quat(s)
                    if self._gap(s) < BAND:
                        self._commit(s, T_start, dt, f, mx, my, mz)
                        return
        s, T_start = hy.advance(self._s, self._t, dt, f, mx, my, mz)
        self._commit(s, T_start, dt, f, mx, my, mz)

    def _commit(self, s: list, T_start: float, dt: float, f: float, mx: float, my: float,
                mz: float) -> None:
        self._s = s
        self._T_step = T_start
        self._t += dt
        self._u = (f, mx, my, mz)
        self._thrust_applied = f

    # ------------------------------------------------------------------ slow path

    def state(self, *, exact_tension: bool = True) -> PlantState:
        """Snapshot (numpy arrays); tension evaluated at this state with the last inputs, or
        (``exact_tension=False``, one derivative evaluation cheaper) the tension at the start
        of the last step."""
        s = self._s
        hy = self._hy
        T = 0.0
        if hy.taut:
            T = hy.deriv(s, *self._u, True)[I_TENSION] if exact_tension else self._T_step
            T = max(0.0, T)
        if self._torque_path:
            motors = self._mixer.unmix(*self._u)
        else:
            k = self._params.thrust_factor(self._t - self._sag_t0)
            mo = self._motors
            motors = (k * mo.m1, k * mo.m2, k * mo.m3, k * mo.m4)
        if not all(map(math.isfinite, s)):            # only a diverged simulation gets here
            raise FloatingPointError(f"Plant.state: non-finite state at t = {self._t} s: {s}")
        return PlantState._trusted(
            self._t, np.array(s[0:3]), np.array(s[3:6]), rotation_from_quat(s[6:10]),
            np.array(s[10:13]), np.array(s[13:16]), np.array(s[16:19]), np.array(motors),
            hy.taut, float(T), hy.quad_landed, hy.load_on_ground)

    @staticmethod
    def hover_state(params: PlantParams, p_L_ned, yaw: float = 0.0) -> PlantState:
        """Equilibrium with the load at p_L_ned [m, NED], heading yaw [rad] (`equilibrium.py`)."""
        return _hover_state(params, p_L_ned, yaw)

    @staticmethod
    def landed_state(params: PlantParams, p_Q_ned_xy, yaw: float = 0.0) -> PlantState:
        """Standing on the ground at horizontal position p_Q_ned_xy [m, NED (x, y)], level,
        heading yaw [rad], motors off, the load resting on the ground under the attachment
        point, cable slack (`equilibrium.landed_state`; needs ``params.ground_z_ned``)."""
        return _landed_state(params, p_Q_ned_xy, yaw)

    @property
    def params(self) -> PlantParams:
        return self._params

    @property
    def integrator(self) -> str:
        return self._integrator

    @property
    def t(self) -> float:
        """Plant time [s]."""
        return self._t

    @property
    def cable_taut(self) -> bool:
        return self._hy.taut

    @property
    def quad_landed(self) -> bool:
        """True while the quad stands on the ground (pinned, `contact.py`)."""
        return self._hy.quad_landed

    @property
    def load_on_ground(self) -> bool:
        """True while the load rests on the ground."""
        return self._hy.load_on_ground

    @property
    def cable_events(self) -> list[CableEvent]:
        """Every cable switch so far, in order: (t, kind, energy_before, energy_after,
        impulse), kind "slack" | "taut" | "bounce", kinetic energies [J], impulse [N s]
        (`hybrid.CableEvent`). The plant only appends: a reader may keep an index."""
        return self._hy.cable_events

    @property
    def ground_events(self) -> list[GroundEvent]:
        """Every ground switch so far: (t, body, kind, energy_before, energy_after,
        impulse), body "quad" | "load", kind "touchdown" | "liftoff" (`hybrid.GroundEvent`)."""
        return self._hy.ground_events

    def fresh_pack(self) -> None:
        """A charged battery from now on: the sag (``PlantParams.battery_sag``, thrust lost per
        120 s of flight) counts from zero again (sim-bridge's ``<ns>/sim/battery_swap``). The
        sag counts flight time only: `step_motors_off` moves its origin on by dt (no current,
        no sag), so a bridge left standing does not weaken its pack.

        k(t) = g (1 - s (t - t0) / 120) = (g + r t0) - r t with r = g s / 120: the compiled step
        keeps its plant-time argument, the gain term carries t0 (bit-identical to the Python
        step, which uses the same expression)."""
        self._set_sag_origin(self._t)

    def _set_sag_origin(self, t0: float) -> None:
        self._sag_t0 = t0
        self._gain = float(self._params.thrust_gain) + self._sag_rate * t0
        if self._kvec is not None:
            self._kvec[_P_GAIN] = self._gain

    def set_thrust_loss(self, fraction: float) -> None:
        """Fault injection: the motors deliver (1 - fraction) of their thrust (and torque)."""
        if not 0.0 <= fraction <= 1.0:
            raise ValueError(f"Plant.set_thrust_loss: expected a fraction in [0, 1], got {fraction!r}")
        self._fault_scale = 1.0 - float(fraction)

    def set_external_force(self, force_ned) -> None:
        """Fault injection: an external force [N, NED, 3 numbers] on the quad's CoM from the
        next step on (a gust; (0, 0, 0) removes it). Every mode's dynamics read the same
        force (`dynamics.make_derivative`)."""
        try:
            fx, fy, fz = (float(v) for v in force_ned)
        except (TypeError, ValueError):
            raise ValueError(f"Plant.set_external_force: expected 3 numbers [N, NED], "
                             f"got {force_ned!r}") from None
        if not (math.isfinite(fx) and math.isfinite(fy) and math.isfinite(fz)):
            raise ValueError(f"Plant.set_external_force: expected finite values, "
                             f"got {(fx, fy, fz)!r}")
        ext = self._f_ext
        ext[0], ext[1], ext[2] = fx, fy, fz

    @property
    def external_force_ned(self) -> tuple[float, float, float]:
        """The external force on the quad's CoM [N, NED] (`set_external_force`)."""
        ext = self._f_ext
        return (ext[0], ext[1], ext[2])

    def pose(self) -> tuple[tuple, tuple, tuple]:
        """(p_Q_ned, quat_ned_frd (w, x, y, z), p_L_ned) as float tuples: what a mocap sees."""
        s = self._s
        return (s[0], s[1], s[2]), (s[6], s[7], s[8], s[9]), (s[13], s[14], s[15])

    @property
    def quat_ned_frd(self) -> tuple[float, float, float, float]:
        """Attitude quaternion (w, x, y, z), NED←FRD, as integrated (no conversion)."""
        s = self._s
        return (s[6], s[7], s[8], s[9])

    @property
    def thrust_applied_n(self) -> float:
        """Total thrust actually applied during the last step [N] (after gain, sag, motors)."""
        return self._thrust_applied

    @property
    def saturated(self) -> bool:
        """True if the mixer clipped or desaturated the last step_rates command."""
        return self._saturated

    @property
    def rate_integrator(self) -> tuple[float, float, float]:
        """Rate-loop integrator [rad/s^2], FRD."""
        return self._rate.integrator

    def _nominal_u(self) -> tuple[float, float, float, float]:
        """Last applied (f, M) divided by the thrust factor: what the motors were asked for."""
        k = self._params.thrust_factor(self._t - self._sag_t0)
        if k <= 0.0:
            return (0.0, 0.0, 0.0, 0.0)
        f, mx, my, mz = self._u
        return (f / k, mx / k, my / k, mz / k)

    def _sync_rate_loop(self) -> None:
        """Preload the rate integrator with the angular acceleration the motors now produce."""
        mo = self._motors
        _, tx, ty, tz = self._mixer.allocate(mo.m1, mo.m2, mo.m3, mo.m4)
        w = np.array(self._s[10:13])
        J = self._params.J
        alpha = np.linalg.solve(J, np.array([tx, ty, tz]) - np.cross(w, J @ w))
        self._rate.reset(tuple(w.tolist()), tuple(alpha.tolist()))

    def _reject(self, where: str, dt: float, **inputs) -> None:
        if not (isinstance(dt, (int, float)) and 0.0 < dt <= DT_MAX):
            raise ValueError(f"Plant.{where}: dt expected in (0, {DT_MAX}] s, got {dt!r}")
        for name, value in inputs.items():
            values = value if isinstance(value, tuple) else (value,)
            if not all(math.isfinite(v) for v in values):
                raise ValueError(f"Plant.{where}: {name} expected finite, got {value!r}")
        raise ValueError(f"Plant.{where}: inputs {inputs!r} overflow")
