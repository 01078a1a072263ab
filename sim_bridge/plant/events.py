"""Switch records and event location helpers of the hybrid plant (`hybrid.py`).

`CableEvent` / `GroundEvent` are what `Plant.cable_events` / `Plant.ground_events` hold (one
per switch, appended in time order). `hermite` and `illinois` locate a free -> constrained
event inside a step: the cubic Hermite interpolant through the step's end values and
derivatives (error O(H⁴)) and its first crossing found by the Illinois variant of false
position (superlinear, bracketing, so it cannot leave [0, 1]); `hermite_crossing` is the
two for one coordinate reaching a level. `locate_zero_tension` finds
where a taut cable's tension crosses zero by regula falsi on re-integrated states.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

from sim_bridge.plant.dynamics import I_TENSION, normalize_quat

ROOT_ITER = 60
T_ITER = 8


class CableEvent(NamedTuple):
    """One cable switch: t [s]; kind "slack" | "taut" (jerk, cable taut after) | "bounce"
    (jerk with restitution, slack after); kinetic energy of both bodies before/after [J];
    impulse magnitude along the cable [N s]."""
    t: float
    kind: str
    energy_before: float
    energy_after: float
    impulse: float


class GroundEvent(NamedTuple):
    """One ground switch: t [s]; body "quad" | "load"; kind "touchdown" | "liftoff", or for
    the load on the ground "slip" | "stick" (static friction gives way / the slide stops);
    kinetic energy before/after [J]; impulse of the ground on the body [N s]."""
    t: float
    body: str
    kind: str
    energy_before: float
    energy_after: float
    impulse: float


def illinois(fun: Callable[[float], float], f0: float, f1: float) -> float:
    """Root θ in [0, 1] of fun with fun(0) = f0 < 0 <= fun(1) = f1; 0 if f0 >= 0."""
    if f0 >= 0.0:
        return 0.0
    a, b, fa, fb = 0.0, 1.0, f0, f1
    side = 0
    for _ in range(ROOT_ITER):
        x = (a * fb - b * fa) / (fb - fa)
        fx = fun(x)
        if fx >= 0.0:
            b, fb = x, fx
            if side == 1:
                fa *= 0.5
            side = 1
        else:
            a, fa = x, fx
            if side == -1:
                fb *= 0.5
            side = -1
        if b - a < 1e-14 or fx == 0.0:
            break
    return b


def hermite(y0: float, v0: float, y1: float, v1: float, H: float, th: float) -> float:
    """Cubic Hermite through (0, y0, ẏ = v0) and (H, y1, ẏ = v1), at time th·H."""
    t2 = th * th
    t3 = t2 * th
    return ((2.0 * t3 - 3.0 * t2 + 1.0) * y0 + (t3 - 2.0 * t2 + th) * H * v0
            + (3.0 * t2 - 2.0 * t3) * y1 + (t3 - t2) * H * v1)


def hermite_crossing(y0: float, v0: float, y1: float, v1: float, H: float, level: float) -> float:
    """θ in [0, 1] where the `hermite` interpolant of a coordinate over a step of H [s] first
    reaches ``level`` from below (y0 < level <= y1; 0 if y0 >= level), by `illinois`."""
    return illinois(lambda th: hermite(y0, v0, y1, v1, H, th) - level, y0 - level, y1 - level)


def locate_zero_tension(step, deriv, s: list, rem: float, T0: float, u: tuple):
    """Where the tension of the taut integration from s (tension T0 >= 0 there) over rem [s]
    with inputs u = (f, mx, my, mz) crosses zero: (tau, state at tau on the T < 0 side),
    or (rem, None) if T is still >= 0 at the end. Regula falsi on states integrated again
    from s (one step each)."""
    def tension_at(tau):
        st = step(deriv, s, tau, *u, True)[0]
        normalize_quat(st)
        return deriv(st, *u, True)[I_TENSION], st

    lo, T_lo = 0.0, T0
    T_hi, s_hi = tension_at(rem)
    hi = rem
    if T_hi >= 0.0:
        return rem, None
    for _ in range(T_ITER):
        tau = (lo * T_hi - hi * T_lo) / (T_hi - T_lo)
        if not lo < tau < hi:
            break
        T_tau, s_tau = tension_at(tau)
        if T_tau < 0.0:
            hi, T_hi, s_hi = tau, T_tau, s_tau
        else:
            lo, T_lo = tau, T_tau
        if hi - lo < 1e-12 * rem or -T_hi < 1e-12:
            break
    return hi, s_hi
