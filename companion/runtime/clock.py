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
    is_sim = False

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


# [s wall] no tick for this long: the simulator is dead, the clock runs on by itself. Longer than
# any stall of a live bridge: one of 0.78 s on a loaded 2-core machine (the soak) was past the
# old 0.5 s, so the companion's clock ran 0.28 s x speed ahead of the paused world and then
# stood still until the simulator caught up (the trajectory ahead of the load, mocap "stale").
# A bridge that really died is also caught by its process exit and by the link's heartbeat.
DEAD_AFTER_WALL_S = 2.0


class SimClock:
    """The simulator's clock (``<namespace>/sim/clock``, float64 simulated seconds, published by
    sim-bridge every 10 ms), for `companion sitl`: like ROS's use_sim_time, every duration the
    companion measures is then in simulated seconds, whatever the speed-up — and a simulator
    that stalls for a moment stalls the companion's clock with it, so its trajectory does not
    run ahead of a paused world. Between ticks the clock interpolates at ``speed`` x wall time
    for at most ``hold_s`` [s simulated]; if ticks stop for longer than ``dead_after_wall_s`` [s
    wall] (the simulator died) it runs on at ``speed`` x wall time, continuously, so the
    companion's timeouts still expire. Before the first tick it runs from 0 at ``speed``."""

    __slots__ = ("scale", "hold_s", "dead_after", "_sub", "_t", "_mono", "_lock", "ticks", "_last")
    is_sim = True

    def __init__(self, session, namespace: str = "mocap", *, speed: float = 1.0, hold_s: float = 0.025,
                 dead_after_wall_s: float = DEAD_AFTER_WALL_S) -> None:
        import struct
        import threading

        self.scale = float(speed)
        self.hold_s, self.dead_after = float(hold_s), float(dead_after_wall_s)
        self._t, self._mono = 0.0, time.monotonic()
        self._last = 0.0  # never run backwards (a tick may land just behind the interpolation)
        self._lock = threading.Lock()
        self.ticks = 0
        unpack = struct.Struct("<d").unpack

        def on_tick(sample) -> None:
            try:
                (t,) = unpack(sample.payload.to_bytes())
            except Exception:  # noqa: BLE001 - a bad tick is ignored
                return
            now = time.monotonic()
            with self._lock:
                if t >= self._t:
                    self._t, self._mono = t, now
                    self.ticks += 1

        self._sub = session.declare_subscriber(f"{namespace}/sim/clock", on_tick)

    def __call__(self) -> float:
        with self._lock:
            t, mono = self._t, self._mono
            el = (time.monotonic() - mono) * self.scale
            dead = self.dead_after * self.scale
            v = t + min(el, self.hold_s) if el <= dead else t + self.hold_s + (el - dead)
            if v < self._last:
                v = self._last
            self._last = v
        return v

    @property
    def origin(self) -> float:
        """Sim time is the bridge's own time: the offset to it is zero (see `sitl.time_offset`)."""
        return float("nan")

    def wall(self, dt: float) -> float:
        return dt / self.scale

    def close(self) -> None:
        try:
            self._sub.undeclare()
        except Exception:  # noqa: BLE001 - close never raises (the session may be gone already)
            pass
