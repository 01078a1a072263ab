"""Per-report-window figures of the bridge, and the one line that shows them.

Per body: published rate [Hz] and dropouts (frames in which the system did not report the
body, or reported NaN / a zero rotation). Timing, two figures that are ours to measure
(libmotioncapture gives no capture time, so the system's own latency is not among them):
``receipt spacing``: receipt-to-receipt interval of frames [ms], mean and max (the system's frame
period plus any stutter on the way); ``receipt->put``: receipt -> both zenoh puts done [ms], median and
max (worker pipe hop, encode, puts: what the bridge adds to the mocap's latency).
A configured body the system does not track is named, with the names it does track.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(slots=True)
class BodyCount:
    published: int = 0
    dropouts: int = 0


@dataclass(slots=True)
class BridgeStats:
    """Counts of the current window (`line` reports and restarts it) and of the whole run.

    bodies: {role ("quad"/"load"): mocap rigid-body name}.
    """

    bodies: dict[str, str]
    frames: int = 0
    total_frames: int = 0
    total: dict[str, BodyCount] = field(default_factory=dict)
    _win: dict[str, BodyCount] = field(default_factory=dict)
    _spacing: list[float] = field(default_factory=list)
    _proc: list[float] = field(default_factory=list)
    _t_prev: float | None = None

    def __post_init__(self) -> None:
        self.total = {r: BodyCount() for r in self.bodies}
        self._win = {r: BodyCount() for r in self.bodies}

    def add(self, t_receipt: float, t_done: float, sent: dict[str, bool]) -> None:
        """One frame received at ``t_receipt`` and published by ``t_done`` [s, monotonic];
        sent: {role: published this frame}."""
        self.frames += 1
        self.total_frames += 1
        for role, ok in sent.items():
            for c in (self._win[role], self.total[role]):
                if ok:
                    c.published += 1
                else:
                    c.dropouts += 1
        if self._t_prev is not None:
            self._spacing.append(t_receipt - self._t_prev)
        self._t_prev = t_receipt
        self._proc.append(t_done - t_receipt)

    def reconnected(self) -> None:
        """Forget the last receipt time (no spacing across a reconnect)."""
        self._t_prev = None

    def line(self, window_s: float, tracked: tuple[str, ...] | None) -> str:
        """The report of the window that lasted ``window_s`` [s]; restarts the window.

        tracked: the names the system tracks (None = not connected / no frame yet).
        """
        parts = [f"{self.frames / window_s:6.1f} frames/s ({self.total_frames} in all)"]
        for role, name in self.bodies.items():
            c = self._win[role]
            s = f"{role} '{name}' {c.published / window_s:6.1f} Hz, {c.dropouts} dropouts"
            if tracked is not None and name not in tracked:
                s += f" (NOT TRACKED by the system; it tracks: {', '.join(tracked) or 'nothing'})"
            parts.append(s)
        if self._spacing:
            sp = sorted(self._spacing)
            parts.append(f"receipt spacing {1e3 * sum(sp) / len(sp):.1f} ms mean, {1e3 * sp[-1]:.1f} max")
        if self._proc:
            pr = sorted(self._proc)
            parts.append(f"receipt->put {1e3 * pr[len(pr) // 2]:.2f} ms median, {1e3 * pr[-1]:.2f} max")
        self.frames = 0
        self._win = {r: BodyCount() for r in self.bodies}
        self._spacing.clear()
        self._proc.clear()
        return " | ".join(parts)
