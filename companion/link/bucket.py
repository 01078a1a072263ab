"""`TokenBucket`: the setpoint rate limiter of the link (latest-wins, never a queue).

Tokens accrue at `rate_hz` per second of the caller's clock; a frame may go out when the
bucket holds >= 1 token and then takes one. A step that finds no token sends nothing and
keeps nothing: the next step sends its own, newer, setpoint.

Why the bucket holds 1.5 tokens and not 1 ("burst of one frame"): the control loop offers a
setpoint every 10 ms, so a 45 Hz token (22.2 ms) is found up to 10 ms late. A bucket capped
at exactly 1 token throws that lateness away and sends every third step (33 Hz instead of
45). Holding up to 1.5 tokens keeps the fraction, so the average is `rate_hz` exactly, while
at most one frame can go at once and the next one no sooner than half an interval later
(11.1 ms at 45 Hz: never in two consecutive 100 Hz steps). After a pause the bucket is full
(1.5) and sends once, then settles back to the rate: no catch-up burst.

Times are the caller's (the companion clock, possibly scaled in SITL); a clock that steps
back is treated as no elapsed time.
"""

from __future__ import annotations

import math


class TokenBucket:
    """Rate limiter: at most `rate_hz` frames per second on average, one at a time.

    Args:
        rate_hz: token rate [1/s], > 0.
        capacity: most tokens held, >= 1 (1.5 default: see the module docstring).
    """

    __slots__ = ("rate_hz", "capacity", "_tokens", "_t")

    def __init__(self, rate_hz: float, capacity: float = 1.5) -> None:
        if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"TokenBucket.rate_hz: expected a finite rate > 0 Hz, got {rate_hz!r}")
        if not (isinstance(capacity, (int, float)) and math.isfinite(capacity)
                and capacity >= 1.0):
            raise ValueError(f"TokenBucket.capacity: expected >= 1 token, got {capacity!r}")
        self.rate_hz = float(rate_hz)
        self.capacity = float(capacity)
        self._tokens = self.capacity          # the first offer goes out
        self._t: float | None = None

    def _level(self, t: float) -> float:
        if self._t is None or t <= self._t:
            return self._tokens
        x = self._tokens + (t - self._t) * self.rate_hz
        return x if x < self.capacity else self.capacity

    def ready(self, t: float) -> bool:
        """Would `take(t)` succeed? (No state change.)"""
        return self._level(t) >= 1.0

    def take(self, t: float) -> bool:
        """Take a token at time t [s] if there is one; returns whether a frame may go."""
        x = self._level(t)
        if self._t is None or t > self._t:
            self._t = t
        if x >= 1.0:
            self._tokens = x - 1.0
            return True
        self._tokens = x
        return False

    @property
    def tokens(self) -> float:
        """Tokens held at the last `take` (diagnostics)."""
        return self._tokens
