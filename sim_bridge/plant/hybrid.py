"""The plant's switching: the cable as a unilateral constraint and ground contact, with the
switches located inside the step (`Hybrid`, used by `Plant`; floats, not numpy).

Modes: cable taut or slack; load in the air, sliding or stuck on the ground; quad flying or
landed (`contact.py`: the physics inside each mode). Each switch has one criterion, used
both to check a state and to locate the event inside a step, and one side it leaves the
state on:

  ========================  ===================================  =========================
  switch                    criterion (check = event function)   after the switch
  ========================  ===================================  =========================
  cable taut -> slack       T < 0 (the tension the taut mode      gap 0 and v_r = 0, the
                            needs, `dynamics`/`contact`)          gap accelerates inward
  cable slack -> taut       gap = |p_L - p_A| - l >= BAND         gap 0, jerk v_r -> -e v_r
  load air -> ground        z_L - z_g >= BAND                     z_L = z_g, v_Lz = 0
  load ground -> air        N_L < 0 (taut: a_Lz < 0 if released)  v_Lz = 0, accelerating up
  load sliding -> stuck     v_h·û <= 0 (the slide stops)          v_h = 0
  load stuck -> sliding     |h| > μ N_L (taut: and it would       v_h = 0, accelerating
                            accelerate along h if sliding)        along h
  quad flying -> landed     z_Q - (z_g - h_gear) >= BAND          pinned, v = ω = 0
  quad landed -> flying     N_Q < 0 (taut: a_Qz < 0 if released)  v = 0, accelerating up
  ========================  ===================================  =========================

BAND = 1e-9 m is the hysteresis: a body or cable released at the boundary (gap 0, zero
approach speed) must cross it before the contact closes again, so T or N at rounding level
(free fall, weightless hover) does not switch at every step, and every switch leaves the
state strictly on the far side of the criterion of the mode it enters: an event located at
t_e cannot be re-detected at t_e (the freeze of simulators that locate on one test and
check on another). Where a mode holds a body in more directions than the contact releases
(landed quad, stuck load: pinned), its force check would overstate the pull that frees it,
so the check asks the mode it would enter ("would it move away if released?").

Location inside a step of size H (inputs held): free -> constrained events from the cubic
Hermite interpolant of the gap vector d (or of z) through the step's end points and
velocities (O(H⁴)), solved by the Illinois method; the first part of the step is integrated
again up to t_e, the event applied, the rest integrated in the new mode. taut -> slack: T
is continuous there, so its zero is refined by regula falsi on re-integrated states (taken
on the T < 0 side); a slide stops where the speed along its direction, linear over the step
under constant friction, crosses zero. The result does not depend on where step boundaries
fall beyond the integrator's own error (tests/unit/sim_bridge/test_cable_*.py). At most
MAX_EVENTS switches per step; more (never seen in tests) finishes the step in the current
mode, touchdowns applied at its end, and counts `overflows`.

Impacts (cable jerk, touchdown) are resolved in `impacts.py`; REST_SPEED = 0.01 m/s is the
velocity counterpart of BAND there (a slower impact leaves a resting contact).

Bookkeeping: `cable_events` and `ground_events` (`events.py`) collect one record per switch
with the kinetic energy before/after and the impulse magnitude [N s] (the jerk's
ΔK = -½ (1 - e²) μ v_r², `contact.py`; a touchdown's record includes the cable's share).
"""

from __future__ import annotations

import math

from sim_bridge.plant.contact import (
    I_HOLD,
    I_NORMAL_LOAD,
    I_NORMAL_QUAD,
    LOAD_AIR,
    LOAD_SLIDE,
    LOAD_STUCK,
    make_contact_derivative,
    make_kinetic_energy,
    make_line_impulse,
)
from sim_bridge.plant.dynamics import I_TENSION, make_geometry, normalize_quat
from sim_bridge.plant.events import CableEvent, GroundEvent, hermite, hermite_crossing, illinois, locate_zero_tension
from sim_bridge.plant.impacts import BAND, Impacts
from sim_bridge.plant.params import PlantParams

MAX_EVENTS = 12            # switches per step


class Hybrid(Impacts):
    """Modes, event location and bookkeeping of one plant (module docstring).

    ``external`` is the plant's external-force list (`dynamics.make_derivative`), shared by
    ``base_deriv`` and every contact-mode derivative built here.

    Attributes read by `Plant` on its hot path: ``taut``, ``fast`` (no body on the ground:
    the plain `dynamics` derivative and projection apply), ``z_quad_event`` and
    ``z_load_event`` (touchdown thresholds; +inf without ground), ``deriv`` (the current
    mode's derivative).
    """

    __slots__ = ("load_mode", "quad_landed", "fast", "cable_events", "ground_events",
                 "overflows", "z_quad_event", "z_load_event", "deriv", "_step", "_derivs",
                 "_project", "_impulse", "_ke", "_geometry", "_l", "_e", "_mu", "_ground",
                 "_zg", "_zq", "_m_q", "_m_l", "_slip_dir", "_resting")

    def __init__(self, params: PlantParams, step, base_deriv, project, *, taut: bool,
                 external: list | None = None) -> None:
        self._step = step
        self._project = project
        self._impulse = make_line_impulse(params)
        self._ke = make_kinetic_energy(params)
        self._geometry = make_geometry(params)
        self._l = float(params.cable_length)
        self._e = float(params.cable_restitution)
        self._mu = float(params.ground_friction)
        self._m_q, self._m_l = float(params.m_Q), float(params.m_L)
        z_ground = params.ground_z_ned
        self._ground = z_ground is not None
        self._zg = float(z_ground) if z_ground is not None else math.inf
        self._zq = self._zg - params.landing_gear_height
        self.z_load_event = self._zg + BAND
        self.z_quad_event = self._zq + BAND
        self._slip_dir = [1.0, 0.0]
        self._resting = set()             # bodies that touched down slowly in this step
        self._derivs = {(LOAD_AIR, False): base_deriv}
        if self._ground:
            for lm in (LOAD_AIR, LOAD_SLIDE, LOAD_STUCK):
                for ql in (False, True):
                    if lm or ql:
                        self._derivs[(lm, ql)] = make_contact_derivative(
                            params, load_mode=lm, quad_landed=ql, slip_dir=self._slip_dir,
                            external=external)
        self.taut = bool(taut)
        self.cable_events: list[CableEvent] = []
        self.ground_events: list[GroundEvent] = []
        self.overflows = 0
        self._set_contact(LOAD_AIR, False)

    @property
    def load_on_ground(self) -> bool:
        return self.load_mode != LOAD_AIR

    # ------------------------------------------------------------------ modes

    def _set_contact(self, load_mode: int, quad_landed: bool) -> None:
        self.load_mode = load_mode
        self.quad_landed = quad_landed
        self.fast = not (load_mode or quad_landed)
        self.deriv = self._derivs[(load_mode, quad_landed)]

    def _ground_load(self, s: list) -> int:
        """Mode of a load put on the ground with state s: sliding if it moves, else stuck."""
        speed = math.sqrt(s[16] * s[16] + s[17] * s[17])
        if speed == 0.0:
            return LOAD_STUCK
        self._slip_dir[0], self._slip_dir[1] = s[16] / speed, s[17] / speed
        return LOAD_SLIDE

    def place(self, s: list, tol: float) -> None:
        """Initial contact from the geometry (in place): a body within tol [m] of its rest
        height and at rest (speeds <= tol per second) is on the ground, snapped onto it.

        Raises:
            ValueError: a body below the ground by more than tol.
        """
        if not self._ground:
            return
        if s[2] > self._zq + tol or s[15] > self._zg + tol:
            raise ValueError(f"Plant: expected the quad CoM at z_ned <= {self._zq:.6g} m and "
                             f"the load at z_ned <= {self._zg:.6g} m (ground), got "
                             f"{s[2]:.6g} m and {s[15]:.6g} m")
        quad = s[2] >= self._zq - tol and max(map(abs, s[3:6] + s[10:13])) <= tol
        load = s[15] >= self._zg - tol and abs(s[18]) <= tol
        if quad:
            s[2] = self._zq
            s[3:6] = [0.0, 0.0, 0.0]
            s[10:13] = [0.0, 0.0, 0.0]
        if load:
            s[15] = self._zg
            s[18] = 0.0
        self._set_contact(self._ground_load(s) if load else LOAD_AIR, quad)

    # ------------------------------------------------------------------ stepping

    def advance(self, s: list, t: float, H: float, f: float, mx: float, my: float,
                mz: float) -> tuple[list, float]:
        """State after a step of H [s] from s (unchanged) at time t, switches located
        inside; returns (new state, the tension at the start of the step)."""
        step = self._step
        u = (f, mx, my, mz)
        rem = H
        T_start = None
        self._resting.clear()
        for _ in range(MAX_EVENTS):
            deriv = self.deriv
            taut = self.taut
            if self.load_mode == LOAD_SLIDE:
                self._ground_load(s)                 # slide direction of this (sub)step
            k = deriv(s, f, mx, my, mz, taut)
            T0 = k[I_TENSION]
            if T_start is None:
                T_start = T0
            if self._release(k, s, t, u):
                continue
            s1, _, T1 = step(deriv, s, rem, f, mx, my, mz, taut)
            normalize_quat(s1)
            if taut and T1 < 0.0:
                tau, s_e = locate_zero_tension(step, deriv, s, rem, T0, u)
                if s_e is not None:
                    t += tau
                    rem -= tau
                    s = self._finish(s_e)
                    self._cable_event(t, "slack", s, s, 0.0)
                    self.taut = False
                    continue
            s1 = self._finish(s1)
            theta, which = self._first_touch(s, s1, rem)
            if which is None:
                return s1, T_start
            tau = theta * rem
            s_e = step(deriv, s, tau, f, mx, my, mz, taut)[0]
            normalize_quat(s_e)
            s = self._finish(s_e)
            t += tau
            rem -= tau
            self._apply(which, s, t)
            if rem <= 0.0:
                return s, T_start
        self.overflows += 1                # never seen in tests: finish unlocated
        assert T_start is not None         # set by the first of the MAX_EVENTS >= 1 passes
        s1 = step(self.deriv, s, rem, f, mx, my, mz, self.taut)[0]
        normalize_quat(s1)
        s1 = self._finish(s1)
        for which, i, level, held in (("load", 15, self.z_load_event, self.load_on_ground),
                                      ("quad", 2, self.z_quad_event, self.quad_landed)):
            if not held and s1[i] >= level:
                self._apply(which, s1, t + rem)
        return s1, T_start

    def _release(self, k, s, t, u) -> bool:
        """Constrained -> free switches checked at a (sub)step start from its derivative k;
        True if the mode changed (module docstring's table)."""
        taut = self.taut
        if taut and k[I_TENSION] < 0.0:
            self._cable_event(t, "slack", s, s, 0.0)
            self.taut = False
            return True
        lm, ql = self.load_mode, self.quad_landed
        if lm and "load" not in self._resting:
            n_l = k[I_NORMAL_LOAD]
            if (self._derivs[(LOAD_AIR, ql)](s, *u, True)[18] < 0.0 if taut else n_l < 0.0):
                self._ground_event(t, "load", "liftoff", s, s, 0.0)
                self._set_contact(LOAD_AIR, ql)
                return True
            if lm == LOAD_STUCK:
                hx, hy = k[I_HOLD], k[I_HOLD + 1]
                h = math.sqrt(hx * hx + hy * hy)
                if h > self._mu * n_l and self._slips(s, u, hx / h, hy / h):
                    self._ground_event(t, "load", "slip", s, s, 0.0)
                    self._set_contact(LOAD_SLIDE, ql)
                    return True
        if ql and "quad" not in self._resting:
            leaves = (self._derivs[(lm, False)](s, *u, True)[5] < 0.0 if taut
                      else k[I_NORMAL_QUAD] < 0.0)
            if leaves:
                self._ground_event(t, "quad", "liftoff", s, s, 0.0)
                self._set_contact(lm, False)
                return True
        return False

    def _slips(self, s, u, ux, uy) -> bool:
        """Would the stuck load accelerate along (ux, uy) if sliding? (slip_dir set)."""
        self._slip_dir[0], self._slip_dir[1] = ux, uy
        if not self.taut:                  # without the cable |h| > μ N is the answer
            return True
        k = self._derivs[(LOAD_SLIDE, self.quad_landed)](s, *u, True)
        return k[16] * ux + k[17] * uy > 0.0

    def _finish(self, s: list) -> list:
        """Contact and cable constraints at the end of a (sub)step (s in place)."""
        if self.load_mode:
            s[15] = self._zg
            s[18] = 0.0
        if self.taut:
            if self.fast:
                self._project(s)
            else:
                self._impulse(s, 0.0, self.load_mode, self.quad_landed)
        return s

    def _first_touch(self, s: list, s1: list, H: float) -> tuple[float, str | None]:
        """Earliest free -> constrained event in the step s -> s1 of H [s]: (θ, which)."""
        best, which = 2.0, None
        if not self.taut:
            gx, gy, gz, gvx, gvy, gvz, _ = self._geometry(s1)
            if math.sqrt(gx * gx + gy * gy + gz * gz) - self._l >= BAND:
                d0 = self._geometry(s)
                target = self._l + BAND

                def gap_fun(th):
                    x = hermite(d0[0], d0[3], gx, gvx, H, th)
                    y = hermite(d0[1], d0[4], gy, gvy, H, th)
                    z = hermite(d0[2], d0[5], gz, gvz, H, th)
                    return math.sqrt(x * x + y * y + z * z) - target

                best = illinois(gap_fun, gap_fun(0.0), gap_fun(1.0))
                which = "cable"
        for body, i, level, held in (("load", 15, self.z_load_event, self.load_on_ground),
                                     ("quad", 2, self.z_quad_event, self.quad_landed)):
            if not held and s1[i] >= level:
                th = hermite_crossing(s[i], s[i + 3], s1[i], s1[i + 3], H, level)
                if th < best:
                    best, which = th, body
        if self.load_mode == LOAD_SLIDE:           # the slide stops: v_h·û crosses 0
            ux, uy = self._slip_dir
            a, b = s[16] * ux + s[17] * uy, s1[16] * ux + s1[17] * uy
            if b <= 0.0:
                th = a / (a - b) if a > 0.0 else 1.0
                if th < best:
                    best, which = th, "stick"
        return min(best, 1.0), which
