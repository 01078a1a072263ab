"""Impacts of the hybrid plant: the cable jerk and the touchdowns (`Impacts`, a mixin of
`hybrid.Hybrid`, which owns the modes and the state; floats).

Impacts are inelastic along the contact normal (the ground always, with Coulomb impact
friction: a landing load's horizontal speed drops by up to μ times its vertical speed; the
cable unless `cable_restitution` e > 0). REST_SPEED = 0.01 m/s is the velocity
counterpart of BAND: an impact that would separate the bodies slower than it leaves a
resting contact, so no Zeno sequence of ever smaller hops starts. A cable rebound e v_r
below it is absorbed (inelastic, taut after); a jerk that would lift a grounded body off
slower leaves it on the ground, the ground taking the vertical share; a jerk pulling a quad
at its landed height into the ground lands it; a touchdown while taut leaves the cable taut
(projected) unless the stopped body now approaches the other faster than REST_SPEED (then
slack); a body touching down slower than it stays down for the rest of the step (its
release is checked from the next step on), which bounds a chain of micro-hops (two
contacts trading impulses) to a few events per step. Each impact is a projection of the
velocities onto the active constraints in the mass metric: kinetic energy never grows.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from sim_bridge.plant.contact import LOAD_AIR, LOAD_SLIDE, LOAD_STUCK
from sim_bridge.plant.events import CableEvent, GroundEvent

BAND = 1e-9                # [m] contact hysteresis (`hybrid` module docstring)
REST_SPEED = 0.01          # [m/s] slower impacts leave a resting contact (module docstring)


class Impacts:
    """Event application for `hybrid.Hybrid` (uses its modes, models and records).

    The attributes and the two mode methods below are declared here for the type checker;
    `hybrid.Hybrid` owns them (its ``__slots__``, ``__init__``, methods), except the slot
    ``taut`` (the cable mode), which the impacts switch and so is this class's."""

    __slots__ = ("taut",)

    taut: bool
    load_mode: int
    quad_landed: bool
    cable_events: list[CableEvent]
    ground_events: list[GroundEvent]
    _impulse: Callable[[list, float, int, bool], tuple]
    _ke: Callable[[list], float]
    _geometry: Callable[[list], tuple]
    _e: float
    _mu: float
    _m_q: float
    _m_l: float
    _zg: float
    _zq: float
    _resting: set[str]
    _set_contact: Callable[[int, bool], None]
    _ground_load: Callable[[list], int]

    def _apply(self, which: str, s: list, t: float) -> None:
        """Apply the located event `which` to the state s at time t (in place)."""
        k_before = self._ke(s)
        lm, ql = self.load_mode, self.quad_landed
        if which == "stick":
            impulse = self._m_l * math.sqrt(s[16] * s[16] + s[17] * s[17])
            s[16] = s[17] = 0.0
            self._set_contact(LOAD_STUCK, ql)
            self._ground_event(t, "load", "stick", None, s, impulse, k_before=k_before)
            return
        if which == "cable":
            self._jerk(s, t, k_before)
            return
        if which == "load":
            vz = abs(s[18])
            sp = math.sqrt(s[16] * s[16] + s[17] * s[17])
            dv_h = min(sp, self._mu * vz)       # Coulomb impact friction
            if dv_h > 0.0:
                s[16] *= 1.0 - dv_h / sp
                s[17] *= 1.0 - dv_h / sp
            impulse = self._m_l * math.sqrt(vz * vz + dv_h * dv_h)
            if vz < REST_SPEED:
                self._resting.add("load")
            s[15] = self._zg
            s[18] = 0.0
            self._set_contact(self._ground_load(s), ql)
        else:
            impulse = self._m_q * math.sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5])
            if s[5] < REST_SPEED:
                self._resting.add("quad")
            s[2] = self._zq
            s[3:6] = [0.0, 0.0, 0.0]
            s[10:13] = [0.0, 0.0, 0.0]
            self._set_contact(lm, True)
        slack = False
        if self.taut:        # the stopped body may leave the cable approaching: slack, or
            dx, dy, dz, vx, vy, vz, _ = self._geometry(s)         # resting: projected
            slack = dx * vx + dy * vy + dz * vz < -REST_SPEED * math.sqrt(dx * dx + dy * dy
                                                                           + dz * dz)
            if not slack:
                self._impulse(s, 0.0, self.load_mode, self.quad_landed)
        self._ground_event(t, which, "touchdown", None, s, impulse, k_before=k_before)
        if slack:
            self._cable_event(t, "slack", s, s, 0.0)
            self.taut = False

    def _jerk(self, s: list, t: float, k_before: float) -> None:
        """The slack cable reaches its length at time t: momentum exchange (in place).

        The ground only pushes. A jerk pulling a grounded body off it (load below the
        attachment point: n_z > 0; landed quad above the load: n_z < 0) lifts it off if it
        leaves faster than REST_SPEED, else the ground holds it (resting contact). A jerk
        pulling a flying quad that is still at its landed height into the ground (just
        taken off) lands it: the ground takes its share. Static friction holds no impulse:
        a stuck load is jerked sliding."""
        lm, ql = self.load_mode, self.quad_landed
        dx, dy, dz, vx, vy, vz, _ = self._geometry(s)
        vr = (dx * vx + dy * vy + dz * vz) / math.sqrt(dx * dx + dy * dy + dz * dz)
        if vr <= 0.0:                 # grazing: at the length but not separating, no jerk
            self._impulse(s, -1.0, lm, ql)                          # positions only
            return
        bounced = self._e * vr >= REST_SPEED           # else absorb the slow rebound
        e = self._e if bounced else 0.0
        lm_jerk = LOAD_SLIDE if lm == LOAD_STUCK else lm
        lift_load, lift_quad = bool(lm) and dz > 0.0, ql and dz < 0.0
        hold_quad = not ql and dz > 0.0 and s[2] >= self._zq - BAND
        if lift_load or lift_quad or hold_quad:
            trial = list(s)
            self._impulse(trial, e, LOAD_AIR if lift_load else lm_jerk, ql and not lift_quad)
            lift_load = lift_load and trial[18] < -REST_SPEED
            lift_quad = lift_quad and trial[5] < -REST_SPEED
            hold_quad = hold_quad and trial[5] > 0.0
        if hold_quad:
            k_q = self._ke(s)
            impulse = self._m_q * math.sqrt(s[3] * s[3] + s[4] * s[4] + s[5] * s[5])
            s[2] = self._zq
            s[3:6] = [0.0, 0.0, 0.0]
            s[10:13] = [0.0, 0.0, 0.0]
            self._ground_event(t, "quad", "touchdown", None, s, impulse, k_before=k_q)
            k_before = self._ke(s)
            ql = True
        _, p, _ = self._impulse(s, e, LOAD_AIR if lift_load else lm_jerk, ql and not lift_quad)
        self._cable_event(t, "bounce" if bounced else "taut", None, s, abs(p),
                          k_before=k_before)
        self.taut = not bounced
        for body, lifted in (("load", lift_load), ("quad", lift_quad)):
            if lifted:
                self._ground_event(t, body, "liftoff", s, s, 0.0)
        new_lm = LOAD_AIR if lift_load or not lm else self._ground_load(s)
        if lm == LOAD_SLIDE and new_lm == LOAD_STUCK:
            new_lm = LOAD_SLIDE           # keeps sliding (direction kept) until it stops
        self._set_contact(new_lm, ql and not lift_quad)

    # ------------------------------------------------------------------ records

    def _cable_event(self, t, kind, s_before, s_after, impulse, *, k_before=None):
        kb = self._ke(s_before) if k_before is None else k_before
        self.cable_events.append(CableEvent(t, kind, kb, self._ke(s_after), impulse))

    def _ground_event(self, t, body, kind, s_before, s_after, impulse, *, k_before=None):
        kb = self._ke(s_before) if k_before is None else k_before
        self.ground_events.append(GroundEvent(t, body, kind, kb, self._ke(s_after), impulse))
