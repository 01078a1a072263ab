"""Timing statistics of the real-time loop: control-step compute time, mocap arrival → setpoint
bytes sent, period between steps, overruns. Medians and p99 over the whole flight (bounded
reservoir of the most recent samples)."""

from __future__ import annotations

from collections import deque
from typing import Any


def percentile(xs, p: float) -> float:
    """Nearest-rank percentile p ∈ [0, 100] of a sequence (nan if empty)."""
    v = sorted(xs)
    if not v:
        return float("nan")
    k = min(len(v) - 1, max(0, int(round(p / 100.0 * (len(v) - 1)))))
    return float(v[k])


class TimingStats:
    __slots__ = ("compute", "a2s", "age", "period", "last_period", "_t_prev", "overruns", "steps", "sent",
                 "_period_nominal")

    def __init__(self, maxlen: int = 200_000, period_nominal: float = 0.01) -> None:
        self.compute: deque[float] = deque(maxlen=maxlen)
        self.a2s: deque[float] = deque(maxlen=maxlen)
        self.age: deque[float] = deque(maxlen=maxlen)
        self.period: deque[float] = deque(maxlen=maxlen)
        self.last_period = 0.0
        self._t_prev: float | None = None
        self.overruns = self.steps = self.sent = 0
        self._period_nominal = period_nominal

    def add(self, t: float, compute_s: float, arrival_to_send_s: float | None, sent: bool,
            age_s: float | None = None) -> None:
        """One step: compute time [s wall], mocap arrival → bytes sent [s wall] (None: not
        sent or timer step), ``age_s``: setpoint computed → bytes sent [s wall]."""
        self.steps += 1
        self.compute.append(compute_s)
        if compute_s > self._period_nominal:
            self.overruns += 1
        if arrival_to_send_s is not None:
            self.a2s.append(arrival_to_send_s)
        if sent:
            self.sent += 1
        if age_s is not None:
            self.age.append(age_s)
        if self._t_prev is not None:
            self.last_period = t - self._t_prev
            self.period.append(self.last_period)
        self._t_prev = t

    def summary(self) -> dict[str, Any]:
        out: dict[str, Any] = {"steps": self.steps, "sent": self.sent, "overruns": self.overruns}
        for name, xs in (("compute_s", self.compute), ("arrival_to_send_s", self.a2s), ("setpoint_age_s", self.age),
                         ("period_s", self.period)):
            out[name] = {"p50": percentile(xs, 50), "p99": percentile(xs, 99), "max": max(xs) if xs else float("nan"),
                         "n": len(xs)}
        return out
