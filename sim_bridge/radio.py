"""The radio between the companion and one emulated vehicle: the uplink impairments of the
profile (DESIGN.md §7: paper-lab 10 ms ± 3 ms, 0.5 % loss) applied by `VehicleEndpoint`.

What it carries (`LinkProfile.scope`): "setpoints" (SET_ATTITUDE_TARGET and
SET_POSITION_TARGET_LOCAL_NED, the stream the paper's 45 Hz radio carried) or "all" (every
handled message from the companion: commands, mode changes and parameters are delayed and
lost as well). Messages are decoded (and signature-checked) on arrival, held in a
`DelayLine` for ``latency ± jitter`` (uniform, sim time) or lost with ``loss``, and handed
back at the first loop step within half a step (`step`) of their arrival time, so the
applied delay has the configured mean (rounded to the step, not always up). The vehicle's
telemetry (downlink) is not impaired. Counters (in the endpoint's dict):
``link_emul_delayed``, ``link_emul_dropped``; `mean_delay_s` is the mean applied delay.
A perfect link (no latency, no loss) needs no Radio: the endpoint then handles every
message as it arrives.
"""

from __future__ import annotations

import math

from sim_bridge.impairments import DelayLine, LinkProfile


class Radio:
    """Uplink emulation of one endpoint (module docstring).

    Args:
        link: the impairments; rng: numpy Generator (seeded by the caller: sim.seed);
        step: the loop step [s] the endpoint is polled at; counters: the endpoint's dict.
    """

    __slots__ = ("_line", "_all", "_half", "_delay_sum", "_delivered", "_counters")

    def __init__(self, link: LinkProfile, rng, step: float, counters: dict) -> None:
        if rng is None:
            raise ValueError("Radio.rng: expected a numpy Generator, got None")
        self._line = DelayLine(latency=link.latency, jitter=link.jitter, loss=link.loss, rng=rng)
        self._all = link.scope == "all"
        self._half = 0.5 * float(step)
        self._delay_sum = 0.0
        self._delivered = 0
        self._counters = counters
        counters["link_emul_delayed"] = 0
        counters["link_emul_dropped"] = 0

    def carries(self, setpoint: bool) -> bool:
        """True if a message (a setpoint or not) goes over the radio."""
        return setpoint or self._all

    def send(self, t: float, handler, msg) -> None:
        """Put ``handler(t_delivery, msg)`` on the radio at arrival time t [s]."""
        key = "link_emul_delayed" if self._line.send(t, (t, handler, msg)) else "link_emul_dropped"
        self._counters[key] += 1

    def due(self, t: float) -> bool:
        return self._line.pending(t + self._half)

    def deliver(self, t: float) -> list:
        """[(handler, msg)] arriving by t (within half a step), in arrival order."""
        out = []
        for t_rx, handler, msg in self._line.deliver(t + self._half):
            self._delay_sum += t - t_rx
            self._delivered += 1
            out.append((handler, msg))
        return out

    @property
    def mean_delay_s(self) -> float:
        """Mean applied delay [s] of what was delivered (nan before the first)."""
        n = self._delivered
        return self._delay_sum / n if n else math.nan
