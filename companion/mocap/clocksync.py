"""Mocap host clock -> companion clock: the offset from the fastest delivery in a window.

Mocap capture stamps (PoseStamped header stamps) are on the mocap host's clock; the real-time
loop runs on the companion's clock (an injectable ``clock()``: ``time.monotonic`` on a vehicle,
possibly a scaled clock in SITL). For every sample we know its arrival time on the companion
clock, so

    d = t_arrival - stamp = offset + latency,        latency >= min_latency_s >= 0

and the offset (companion time minus mocap time) is estimated as

    offset = min over a sliding window of d  -  min_latency_s.

Assumption (document it in arena setups): the fastest delivery in the window had the known
minimum latency ``min_latency_s`` (default 0: the fastest sample is taken as instantaneous; a
mocap system with a known pipeline delay, e.g. VICON's ~3 ms processing, should configure it,
otherwise every capture time is that much too late and ages read that much too small).

Properties (tests/unit/mocap/test_clocksync.py):
- Jitter: the min rejects any latency above the fastest one; with n samples in the window the
  error is the smallest of n latency excesses (on loopback: microseconds).
- Drift (the two crystals run at slightly different rates, r s/s): the min lags by at most
  r * window_s (100 ppm and 1 s: 0.1 ms), and follows the drift with that lag.
- Forward step (mocap clock jumps ahead: d drops by the step): a drop of more than
  ``step_tol_s`` below the current minimum is *held*, not admitted (`observe` returns False:
  the caller rejects the sample as ``future_stamp``), so one garbage stamp cannot shift every
  later capture time; ``confirm_n`` consecutive held samples that agree with each other
  (within ``step_tol_s``) are a real step: the window restarts from them (``steps`` counts).
  A smaller drop is admitted at once (drift, a faster delivery than any seen so far). At
  start-up a first delivery slower than the next ones by more than ``step_tol_s`` looks the
  same: ``confirm_n - 1`` samples are refused and a step is counted, once.
- Backward step (mocap clock jumps back: d rises): the old minimum stays until it leaves the
  window, so for up to ``window_s`` capture times read too old by the step (the validator
  rejects those as ``stale`` if beyond its max age); then it recovers by itself. A step large
  enough to make stamps go backwards is seen by the validator, which calls `reset` (immediate
  recovery; ``resets`` counts).
- A gap longer than the window empties it: the next sample starts afresh, even after a step.

Cost: `observe` is O(1) amortized (monotonic deque of increasing minima); memory is
bounded by ``max_samples`` entries.
"""

from __future__ import annotations

import math
from collections import deque


def _check_positive(name: str, value: float, *, allow_zero: bool = False) -> float:
    ok = (not isinstance(value, bool) and isinstance(value, (int, float)) and math.isfinite(value)
          and (value >= 0.0 if allow_zero else value > 0.0))
    if not ok:
        raise ValueError(f"ClockSync.{name} expected a finite number {'>=' if allow_zero else '>'} "
                         f"0 [s], got {value!r}")
    return float(value)


class ClockSync:
    """Estimates ``offset = companion clock - mocap clock`` [s] (see module docstring).

    Args:
        window_s: sliding window [s] on the arrival (companion) clock; the time a backward
            step takes to clear by itself and the lag under drift scale with it.
        min_latency_s: known minimum capture-to-arrival latency [s], subtracted.
        step_tol_s: a delivery faster than the window's fastest by more than this [s] is held
            as a possible forward clock step.
        confirm_n: consecutive agreeing held samples that confirm a step (>= 1).
        max_samples: bound on the window's entries.

    Counters: observed (admitted samples), held (samples refused as too far in the future),
    steps (confirmed forward steps), resets (`reset` calls).
    Not thread-safe: the caller serializes (MocapInput holds its lock).
    """

    __slots__ = ("window_s", "min_latency_s", "step_tol_s", "confirm_n", "max_samples", "_win",
                 "_held", "observed", "held", "steps", "resets")

    def __init__(self, *, window_s: float = 1.0, min_latency_s: float = 0.0,
                 step_tol_s: float = 0.005, confirm_n: int = 3, max_samples: int = 4096) -> None:
        self.window_s = _check_positive("window_s", window_s)
        self.min_latency_s = _check_positive("min_latency_s", min_latency_s, allow_zero=True)
        self.step_tol_s = _check_positive("step_tol_s", step_tol_s)
        for name, v in (("confirm_n", confirm_n), ("max_samples", max_samples)):
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"ClockSync.{name} expected an int >= 1, got {v!r}")
        self.confirm_n, self.max_samples = confirm_n, max_samples
        self._win: deque[tuple[float, float]] = deque()     # (t_arrival, d), d increasing
        self._held: list[tuple[float, float]] = []
        self.observed = self.held = self.steps = self.resets = 0

    @property
    def offset(self) -> float | None:
        """Companion minus mocap clock [s], or None before the first sample."""
        win = self._win
        return win[0][1] - self.min_latency_s if win else None

    def observe(self, stamp_s: float, t_arrival: float) -> bool:
        """Take one sample's (capture stamp [s] mocap clock, arrival [s] companion clock).

        Returns False if the sample was held as a possible forward step (its stamp is further
        in the future than ``step_tol_s``; the caller should not trust it), True if admitted.
        """
        d = t_arrival - stamp_s
        win = self._win
        horizon = t_arrival - self.window_s
        while win and win[0][0] < horizon:
            win.popleft()
        if win and d < win[0][1] - self.step_tol_s:
            held = self._held
            if held and abs(d - held[0][1]) > self.step_tol_s:
                held.clear()                                 # not the same step: start over
            held.append((t_arrival, d))
            if len(held) < self.confirm_n:
                self.held += 1
                return False
            win.clear()
            for t, dh in held:
                self._push(t, dh)
            held.clear()
            self.steps += 1
            self.observed += 1
            return True
        if self._held:
            self._held.clear()
        self._push(t_arrival, d)
        self.observed += 1
        return True

    def _push(self, t: float, d: float) -> None:
        win = self._win
        while win and win[-1][1] >= d:
            win.pop()
        win.append((t, d))
        if len(win) > self.max_samples:
            win.popleft()

    def to_local(self, stamp_s: float) -> float:
        """A mocap-clock stamp [s] on the companion clock [s].

        Raises RuntimeError before the first sample (no offset yet).
        """
        win = self._win
        if not win:
            raise RuntimeError("ClockSync.to_local: no sample observed yet (offset unknown)")
        return stamp_s + win[0][1] - self.min_latency_s

    def age(self, stamp_s: float, now: float) -> float:
        """Age [s] at companion time ``now`` of a sample captured at mocap time ``stamp_s``."""
        return now - self.to_local(stamp_s)

    def reset(self) -> None:
        """Forget the window (the mocap clock was reset); the next sample starts afresh."""
        self._win.clear()
        self._held.clear()
        self.resets += 1
