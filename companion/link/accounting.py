"""`Accounting`: byte and frame counters of one link, the 1 s outgoing-rate window checked
against the configured budget, and the cost of sending setpoints.

Budget: every outgoing frame is recorded with its size and time; the window holds the last
1 s. While its sum exceeds the budget, the time between records adds to `over_budget_s`,
and a warning is logged (logger "companion.link") at most once per 5 s. Costs: the time
spent in submit() when it sent, kept for the last 4096 sends (p50 / p99 in `snapshot`).

Thread model: `out` / `setpoint` are called under the link's send lock; `inbound` from the
receiver thread only; `snapshot` from anywhere (it copies).
"""

from __future__ import annotations

import logging
import math
from array import array
from collections import deque

from companion.link.types import LinkStats

log = logging.getLogger("companion.link")
WINDOW_S = 1.0
_COSTS = 4096
_WARN_EVERY = 5.0
SETPOINT_BYTES = 51                  # SET_ATTITUDE_TARGET, MAVLink 2, unsigned
HEARTBEAT_BYTES = 21
COMMAND_BYTES = 45                   # COMMAND_LONG
RESEND_S = 0.05                      # MAVSDK Offboard resends the last setpoint every 50 ms


def _percentile(sorted_xs: list[float], p: float) -> float:
    """Nearest-rank percentile (p in (0, 1]) of a sorted, non-empty list."""
    return sorted_xs[min(len(sorted_xs), max(1, math.ceil(p * len(sorted_xs)))) - 1]


class Accounting:
    """Counters for `LinkStats` (module docstring). budget_bytes_s [B/s]."""

    def __init__(self, budget_bytes_s: float, *, estimated: bool = False) -> None:
        self.budget = float(budget_bytes_s)
        self.estimated = estimated
        self.sent = self.suppressed = self.rejected = 0
        self.bytes_out = self.bytes_in = 0
        self.heartbeats_sent = self.heartbeats_received = 0
        self.commands = self.acks = self.retries = 0
        self.last_send_t: float | None = None
        self.frame_bytes = 0
        self.over_budget_s = 0.0
        self._win: deque[tuple[float, int]] = deque()
        self._win_sum = 0
        self._last_t: float | None = None
        self._warn_t = -1e300
        self._costs = array("d", bytes(8 * _COSTS))
        self._n_costs = 0

    def out(self, t: float, nbytes: int) -> None:
        """An outgoing frame of nbytes at t [s]."""
        self.bytes_out += nbytes
        win = self._win
        win.append((t, nbytes))
        self._win_sum += nbytes
        while win and win[0][0] <= t - WINDOW_S:
            self._win_sum -= win.popleft()[1]
        if self._win_sum > self.budget:
            if self._last_t is not None and t > self._last_t:
                self.over_budget_s += min(WINDOW_S, t - self._last_t)
            if t - self._warn_t >= _WARN_EVERY:
                self._warn_t = t
                log.warning("link: %d B/s over the last %.0f s exceeds the budget of %.0f B/s "
                            "(%.1f s over budget so far)", self._win_sum, WINDOW_S, self.budget,
                            self.over_budget_s)
        self._last_t = t

    def setpoint(self, t: float, nbytes: int, cost_s: float) -> None:
        """A setpoint frame sent at t (caller's time) costing cost_s [s] inside submit()."""
        self.sent += 1
        self.last_send_t = t
        self.frame_bytes = nbytes
        self._costs[self._n_costs % _COSTS] = cost_s
        self._n_costs += 1

    def inbound(self, nbytes: int) -> None:
        self.bytes_in += nbytes

    def rate_out(self, now: float) -> float:
        """Outgoing [B/s] over the last WINDOW_S before `now`."""
        return sum(n for t, n in list(self._win) if t > now - WINDOW_S) / WINDOW_S

    def snapshot(self, now: float) -> LinkStats:
        n = min(self._n_costs, _COSTS)
        costs = sorted(self._costs[:n])
        return LinkStats(
            sent=self.sent, suppressed=self.suppressed, rejected=self.rejected,
            bytes_out=self.bytes_out, bytes_in=self.bytes_in, bytes_per_s_out=self.rate_out(now),
            budget_bytes_s=self.budget, over_budget_s=self.over_budget_s,
            heartbeats_sent=self.heartbeats_sent, heartbeats_received=self.heartbeats_received,
            commands=self.commands, acks=self.acks, retries=self.retries,
            last_send_t=self.last_send_t, setpoint_frame_bytes=self.frame_bytes,
            send_cost_p50_s=_percentile(costs, 0.5) if costs else None,
            send_cost_p99_s=_percentile(costs, 0.99) if costs else None,
            estimated_bytes=self.estimated)


class MavsdkTrafficModel:
    """What MAVSDK sends on its own, put into an `Accounting` (MAVSDK's wire is invisible
    from Python): after each setpoint, a resend of it every RESEND_S while no new one is
    set; a heartbeat a second from `start`; a COMMAND_LONG per command. Call under the
    owner's lock; `advance(now)` books what happened up to now."""

    def __init__(self, acc: Accounting) -> None:
        self.acc = acc
        self.last_set = -math.inf            # [s] last setpoint
        self._resends = 0                    # resends booked since last_set
        self._t0: float | None = None
        self._hb = 0

    def start(self, t: float) -> None:
        self._t0 = t

    def advance(self, now: float) -> None:
        acc = self.acc
        if self.last_set > -math.inf:
            k = int((now - self.last_set) / RESEND_S)
            for j in range(self._resends + 1, k + 1):
                acc.out(self.last_set + j * RESEND_S, SETPOINT_BYTES)
            self._resends = max(self._resends, k)
        if self._t0 is not None:
            n = int(now - self._t0) + 1
            for j in range(self._hb, n):
                acc.out(self._t0 + j, HEARTBEAT_BYTES)
            self._hb = max(self._hb, n)
            acc.heartbeats_sent = self._hb

    def setpoint(self, now: float) -> None:
        self.advance(now)
        self.last_set, self._resends = now, 0
        self.acc.out(now, SETPOINT_BYTES)

    def command(self, now: float) -> None:
        self.advance(now)
        self.acc.commands += 1
        self.acc.out(now, COMMAND_BYTES)
