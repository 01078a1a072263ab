"""`ThrustCurve`: total thrust [N] <-> the normalized thrust 0..1 that SET_ATTITUDE_TARGET and
MAVSDK's AttitudeRate carry (DESIGN.md §5, "Thrust to MAVLink").

The autopilot maps the normalized value to motor outputs; what thrust that gives is the
vehicle's curve, which the companion only believes (`kind` and `f_max_n`). Two shapes:

    linear     f = f_max u          u = f / f_max
    quadratic  f = f_max u^2        u = sqrt(f / f_max)    (fixed-pitch props: f ~ rpm^2)

`f_max_n` is the total thrust at u = 1, either configured (``from_max_thrust``) or calibrated
from the hover throttle at the total flying mass (``from_hover``: u_hover holds m_T g, so
f_max = m_T g / u_hover, or / u_hover^2). A mismatch with the real vehicle shows up as a
steady thrust error that the disturbance estimate Δ̄_z absorbs.

Saturation: `to_norm` clamps to [0, 1] (negative and oversized demands), `to_newtons` clamps
u the same way; `saturated(f)` tells the caller that the demand was clipped. Non-finite input
raises ValueError (a NaN must never reach the wire).

Plain floats, no numpy: `to_norm` runs on every setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from slungload_core.maths import G

KINDS = ("linear", "quadratic")


@dataclass(frozen=True, slots=True)
class ThrustCurve:
    """Belief about the vehicle's throttle curve (module docstring).

    Attributes:
        kind: "linear" or "quadratic".
        f_max_n: total thrust at normalized thrust 1 [N], > 0 and finite.
    """

    kind: str = "quadratic"
    f_max_n: float = 6.0

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"ThrustCurve.kind: expected one of {KINDS}, got {self.kind!r}")
        f = self.f_max_n
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not math.isfinite(f) \
                or f <= 0.0:
            raise ValueError(f"ThrustCurve.f_max_n: expected a finite thrust > 0 N, got {f!r}")
        object.__setattr__(self, "f_max_n", float(f))

    # ------------------------------------------------------------------ construction

    @classmethod
    def from_max_thrust(cls, max_thrust_n: float, kind: str = "quadratic") -> "ThrustCurve":
        """The curve through (1, max_thrust_n)."""
        return cls(kind, max_thrust_n)

    @classmethod
    def from_hover(cls, hover_throttle: float, mass_kg: float, kind: str = "quadratic", *,
                   g: float = G) -> "ThrustCurve":
        """The curve on which `hover_throttle` (0, 1] holds `mass_kg` (the total flying mass,
        vehicle + load) against gravity g [m/s^2]."""
        u = hover_throttle
        if isinstance(u, bool) or not isinstance(u, (int, float)) or not 0.0 < u <= 1.0:
            raise ValueError(f"ThrustCurve.from_hover: hover_throttle expected in (0, 1], "
                             f"got {u!r}")
        if not (isinstance(mass_kg, (int, float)) and math.isfinite(mass_kg) and mass_kg > 0.0):
            raise ValueError(f"ThrustCurve.from_hover: mass_kg expected > 0, got {mass_kg!r}")
        if kind not in KINDS:
            raise ValueError(f"ThrustCurve.kind: expected one of {KINDS}, got {kind!r}")
        w = mass_kg * g
        return cls(kind, w / (u * u if kind == "quadratic" else u))

    @classmethod
    def from_config(cls, cfg) -> "ThrustCurve":
        """From a `slungload_core.config.Config`: ``[vehicle] hover_throttle`` (> 0: calibrated at
        vehicle + load mass, g = `slungload_core.maths.G`) else ``[vehicle] max_thrust``; shape
        ``[vehicle] thrust_curve``. Same numbers as the in-process sim's throttle map."""
        v = cfg.vehicle
        if v.hover_throttle > 0:
            return cls.from_hover(v.hover_throttle, v.mass + cfg.load.mass, v.thrust_curve)
        return cls.from_max_thrust(v.max_thrust, v.thrust_curve)

    # ------------------------------------------------------------------ maps

    def to_norm(self, f_n: float) -> float:
        """Normalized thrust in [0, 1] for a total thrust demand f_n [N] (clamped)."""
        if f_n - f_n != 0.0:                   # NaN or inf
            raise ValueError(f"ThrustCurve.to_norm: expected a finite thrust [N], got {f_n!r}")
        x = f_n / self.f_max_n
        if x <= 0.0:
            return 0.0
        if x >= 1.0:
            return 1.0
        return math.sqrt(x) if self.kind == "quadratic" else x

    def to_newtons(self, u: float) -> float:
        """Total thrust [N] the curve gives at normalized thrust u (clamped to [0, 1])."""
        if u - u != 0.0:
            raise ValueError(f"ThrustCurve.to_newtons: expected a finite u, got {u!r}")
        u = 0.0 if u < 0.0 else (1.0 if u > 1.0 else u)
        return self.f_max_n * (u * u if self.kind == "quadratic" else u)

    def saturated(self, f_n: float) -> bool:
        """True if `to_norm(f_n)` clips (f_n <= 0 or f_n >= f_max_n)."""
        return not 0.0 < f_n < self.f_max_n
