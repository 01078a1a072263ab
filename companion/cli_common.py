"""What every ``companion`` command shares: the config layering of the command line, the
process exit code of a flight, the one-line messages on stderr, the words for the mission's
phases and the progress line of long work (`Progress`)."""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import TextIO

from slungload_core.config import load_config, profile_path, trajectory_path


def say(msg: str) -> None:
    print(f"companion: {msg}", file=sys.stderr, flush=True)


def exit_code(exit_reason: str, code: int) -> int:
    """The process exit code of a flight: 0 only for ``completed`` (DESIGN.md §9), else the
    flight's own non-zero code (1 when it has none)."""
    return 0 if exit_reason == "completed" else (code or 1)


def config_paths(args: argparse.Namespace) -> list[Path]:
    """profile → trajectory preset → --config files (in order), over configs/default.toml."""
    paths: list[Path] = []
    if getattr(args, "profile", None):
        paths.append(profile_path(args.profile))
    if getattr(args, "trajectory", None):
        paths.append(trajectory_path(args.trajectory))
    paths.extend(Path(p) for p in args.config)
    return paths


def flight_config(args: argparse.Namespace, *, trajectory: str | None = None, duration: float | None = None):
    """The config of a flight command: a trajectory preset first, then the command's layers."""
    paths = config_paths(args)
    if trajectory:
        paths.insert(0, trajectory_path(trajectory))
    over = {"trajectory": {"duration": duration}} if duration is not None else {}
    return load_config(paths, over)


# What each phase of the mission does (companion.runtime.mission_types.Phase), in words.
PHASE_WORDS = {
    "preflight": "waiting for fresh mocap and a live link", "arming": "arming the vehicle",
    "takeoff": "taking off", "liftoff": "lifting the load off the ground",
    "handover": "handing over to the slung-load controller", "goto_start": "moving the load to the start",
    "track": "following the trajectory", "goto_land": "moving to the landing point",
    "lower": "lowering the load", "release": "setting the load down", "sidestep": "stepping aside from the load",
    "descend": "descending", "descend_direct": "descending (load still hanging)", "touchdown": "touching down",
    "slack_hold": "cable slack: holding the vehicle", "brake": "braking", "lower_vehicle": "lowering the vehicle",
    "coast": "mocap gap: flying on the model", "coast_load": "load occluded: flying on the model",
    "reacquire": "mocap back: re-joining", "mocap_lost": "mocap lost: levelling at hover thrust",
    "recover": "mocap back: recovering", "vehicle_failsafe": "the vehicle's own failsafe has control",
    "autoland": "the autopilot lands", "done": "landed and disarmed",
}
PROGRESS_ENV = "COMPANION_PROGRESS_S"  # overrides the progress period [s] (tests; 0 < value)


def phase_line(t: float, phase: str) -> str:
    """"t =   12.3 s  track: following the trajectory"."""
    words = PHASE_WORDS.get(str(phase))
    return f"t = {t:7.1f} s  {phase}" + (f": {words}" if words else "")


class Progress:
    """One progress line of long work on ``stream`` (stderr): redrawn in place (carriage
    return) every 0.5 s when it is a TTY, else a plain line every 5 s (``COMPANION_PROGRESS_S``
    or ``period_s`` overrides either). A thread draws it; the work itself never prints per step.

    Called with a message, it prints that line (above the progress line on a TTY) unless
    ``quiet``; `on_phase(t, phase)` is the flight's phase hook (companion.runtime.flight: one
    call per phase change), `attach_clock(clock)` the flight's clock [s] whose advance against
    the wall clock is the real-time factor, `stage(text)` names the current step of a
    benchmark. ``track_s`` [s]: the track's length, for the percentage and the ETA.

        sitl: t = 12.0 / 40.0 s (30 %), phase track, 2.0x real time, ETA 14 s
    """

    def __init__(self, label: str, *, track_s: float | None = None, stream: TextIO | None = None,
                 tty: bool | None = None, period_s: float | None = None, quiet: bool = False) -> None:
        self.label, self.track_s, self.quiet = label, track_s, quiet
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)()) if tty is None else tty
        env = os.environ.get(PROGRESS_ENV, "")
        try:
            env_s = float(env) if env else None
        except ValueError:
            env_s = None
        self.period_s = period_s or (env_s if env_s and env_s > 0 else None) or (0.5 if self.tty else 5.0)
        self._clock: Callable[[], float] | None = None
        self._t0 = self._w0 = 0.0
        self._wall0 = time.monotonic()
        self._phase = ""
        self._t_phase0: float | None = None   # [s, flight clock] the first phase (mission t = 0)
        self._track_t0: float | None = None   # [s, flight clock] the track's start
        self._stage = ""
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._drawn = False
        self.lines = 0                          # progress lines drawn

    # ---------------------------------------------------------------- hooks
    def __call__(self, msg: str) -> None:
        if not self.quiet:
            self._write(f"companion: {msg}", keep=True)

    def on_phase(self, t: float, phase: str) -> None:
        if self._t_phase0 is None:
            self._t_phase0 = t
        if str(phase) == "track" and self._track_t0 is None:
            self._track_t0 = t
        self._phase = str(phase)
        self(phase_line(t - self._t_phase0, str(phase)))

    def attach_clock(self, clock: Callable[[], float]) -> None:
        self._clock = clock
        self._t0, self._w0 = clock(), time.monotonic()

    def stage(self, text: str) -> None:
        self._stage = text
        self(text)

    # ---------------------------------------------------------------- the line
    def line(self) -> str:
        """The progress line now (no newline)."""
        parts: list[str] = []
        clock = self._clock
        if clock is None:
            parts.append(f"{self._stage or 'working'}, {time.monotonic() - self._wall0:.0f} s elapsed")
            return f"{self.label}: " + ", ".join(parts)
        t = clock()
        wall = time.monotonic() - self._w0
        rtf = (t - self._t0) / wall if wall > 0 else 0.0
        if self._track_t0 is not None and self.track_s and self._phase in ("track", "coast", "coast_load",
                                                                             "reacquire"):
            tt = min(t - self._track_t0, self.track_s)
            parts.append(f"t = {tt:.1f} / {self.track_s:.1f} s ({100.0 * tt / self.track_s:.0f} %)")
            parts.append(f"phase {self._phase}")
            parts.append(f"{rtf:.1f}x real time")
            if rtf > 0:
                parts.append(f"ETA {(self.track_s - tt) / rtf:.0f} s")
        else:
            t0 = self._t_phase0 if self._t_phase0 is not None else self._t0
            parts.append(f"t = {t - t0:.1f} s")
            parts.append(f"phase {self._phase or 'connecting'}")
            parts.append(f"{rtf:.1f}x real time")
            if self._track_t0 is not None:
                parts.append("track done, landing")
        return f"{self.label}: " + ", ".join(parts)

    def _write(self, text: str, *, keep: bool) -> None:
        with self._lock:
            s = self.stream
            try:
                if self.tty:
                    s.write("\r\x1b[K" + text + ("\n" if keep else ""))
                    self._drawn = not keep
                else:
                    s.write(text + "\n")
                s.flush()
            except (OSError, ValueError):  # stderr closed: progress is not worth failing for
                pass

    def _run(self) -> None:
        while not self._stop.wait(self.period_s):
            try:
                text = self.line()
            except Exception:  # noqa: BLE001 - a clock that cannot be read yet (sim clock): next time
                continue
            self._write(text, keep=False)
            self.lines += 1

    def start(self) -> "Progress":
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name=f"progress-{self.label}", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop drawing (idempotent); on a TTY the line is cleared."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=2.0)
            self._thread = None
        if self.tty and self._drawn:
            self._write("", keep=False)

    def __enter__(self) -> "Progress":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
