"""The companion's clock: monotonic seconds, optionally scaled for a faster-than-real-time SITL.

In the arena ``scale = 1``. ``companion sitl --speed X`` runs sim-bridge X times faster than
real time; the companion then runs its clock X times faster too, so every duration it measures
(mocap freshness, link-rate budget, failsafe timers, setpoint ages) is in the simulation's
seconds and the flight is the same flight, just sooner. Only the runtime reads it; the
controller gets ``dt`` and times as arguments.
"""

from __future__ import annotations

import time


class ScaledClock:
    __slots__ = ("scale", "_t0")

    def __init__(self, scale: float = 1.0, *, origin: float | None = None) -> None:
        if not (scale > 0.0 and scale < 1e3):
            raise ValueError(f"clock scale: expected 0 < scale < 1000, got {scale!r}")
        self.scale = float(scale)
        self._t0 = time.monotonic() if origin is None else float(origin)

    def __call__(self) -> float:
        return (time.monotonic() - self._t0) * self.scale

    @property
    def origin(self) -> float:
        """time.monotonic() at clock time 0."""
        return self._t0

    def wall(self, dt: float) -> float:
        """Wall seconds of ``dt`` clock seconds (for sleeps and timeouts)."""
        return dt / self.scale
