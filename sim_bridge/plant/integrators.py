"""Fixed-step integrators over the plant's float state list (see `dynamics.py` for the layout).

Each stepper is ``step(deriv, s, h, f, mx, my, mz, taut) -> (s_new, T_start, T_end)``:
inputs are held constant over the step (zero-order hold), ``T_start`` is the unclamped cable
tension at the start of the step and ``T_end`` an estimate of it at the end from the stages
already computed (no extra evaluation): rk4 the last stage k4 (at s + h k3), rk2 the linear
extrapolation 2 T(k2) - T(k1) through the midpoint. The plant goes slack from their signs
and locates the zero of T inside the step (`hybrid.py`). Stage states are plain lists built
by comprehension over ``zip(s, k)``: a derivative is longer than the 19-float
state (the tension at index 19, the contact forces at 20-23 of `contact.py`'s), and zip
stopping at the state's end is what drops those extras (ruff's B905 is off for this module:
``strict=False`` costs a keyword call per stage, a few per cent of the step).

  * ``rk4``: classic 4-stage Runge-Kutta, 4 derivative evaluations, O(h^4); the reference
    for the torque-level `theory` profile.
  * ``rk2``: explicit midpoint, 2 evaluations, O(h^2); for the rate-loop profiles, where the
    1 kHz step is short against every plant time constant and the per-step constraint
    projection removes the drift a 2nd-order method would otherwise accumulate on |p_L - p_A|.

Measured accuracy: `sim_bridge/plant/__init__.py`; speed: BENCHMARKS.md (`companion bench`).
"""

from __future__ import annotations

from collections.abc import Callable

from sim_bridge.plant.dynamics import I_TENSION, Deriv

Stepper = Callable[[Deriv, list, float, float, float, float, float, bool],
                   tuple[list, float, float]]


def rk4(deriv: Deriv, s: list, h: float, f: float, mx: float, my: float, mz: float,
        taut: bool) -> tuple[list, float, float]:
    """One classic RK4 step of size h [s]."""
    k1 = deriv(s, f, mx, my, mz, taut)
    h2 = 0.5 * h
    k2 = deriv([a + h2 * b for a, b in zip(s, k1)], f, mx, my, mz, taut)
    k3 = deriv([a + h2 * b for a, b in zip(s, k2)], f, mx, my, mz, taut)
    k4 = deriv([a + h * b for a, b in zip(s, k3)], f, mx, my, mz, taut)
    h6 = h / 6.0
    return ([a + h6 * (b1 + 2.0 * (b2 + b3) + b4)
             for a, b1, b2, b3, b4 in zip(s, k1, k2, k3, k4)],
            k1[I_TENSION], k4[I_TENSION])


def rk2(deriv: Deriv, s: list, h: float, f: float, mx: float, my: float, mz: float,
        taut: bool) -> tuple[list, float, float]:
    """One explicit-midpoint RK2 step of size h [s]."""
    k1 = deriv(s, f, mx, my, mz, taut)
    h2 = 0.5 * h
    k2 = deriv([a + h2 * b for a, b in zip(s, k1)], f, mx, my, mz, taut)
    T0 = k1[I_TENSION]
    return [a + h * b for a, b in zip(s, k2)], T0, 2.0 * k2[I_TENSION] - T0


INTEGRATORS: dict[str, Stepper] = {"rk4": rk4, "rk2": rk2}
