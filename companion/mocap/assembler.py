"""Pairs the vehicle pose and the load position of one capture into a `MocapFrame`.

A mocap system publishes each body of a capture separately, with the same header stamp. The
assembler holds at most ONE unmatched sample per body (bounded memory, no timers) and emits a
frame the moment the second half of a capture arrives, whichever body that is: no waiting
for the next capture. Halves match when their mocap stamps differ by at most
``match_tol_s``.

Frames carry ``t_capture`` on the COMPANION clock (``to_local(stamp)``, the clock sync of
`companion.mocap.clocksync`, evaluated at emission), the vehicle's stamp being the frame's.
Emitted frames have strictly increasing ``t_capture``; a completed pair that would not be
later than the last frame (a late half after a newer frame, a clock-sync step) is dropped and
counted in ``late``.

Incomplete captures (a half whose partner never comes: an occluded load, a lost packet) are
detected without a timer, assuming each body's samples arrive in stamp order (one zenoh
publisher per key): a half is given up when a newer sample of its own body arrives, or when a
newer sample of the other body shows its partner was skipped. Each half given up counts once
in ``incomplete`` (an occluded load: 1 per capture). A given-up VEHICLE half is passed to
``on_vehicle_only(t, p_quad_ned, quat_ned_frd)`` (plain float tuples, ``t`` companion clock)
if set and newer than every frame emitted so far: the take-off phase and a load occlusion
fly on the vehicle alone. It arrives one capture late (when the next one shows the load
missing); ``vehicle_only`` counts them.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from companion.estimation.types import MocapFrame
from companion.mocap.validate import ValidSample

FrameCallback = Callable[[MocapFrame, float], None]
VehicleOnlyCallback = Callable[[float, tuple, tuple], None]


@dataclass(frozen=True, slots=True)
class VehiclePose:
    """A vehicle pose whose load half never came (the load marker occluded): ``t_capture`` [s]
    companion clock, ``p_quad_ned`` [m] NED and ``quat_ned_frd`` (w, x, y, z) as plain float
    tuples (already validated by `companion.mocap.validate`)."""

    t_capture: float
    p_quad_ned: tuple
    quat_ned_frd: tuple


class FrameAssembler:
    """See module docstring.

    Args:
        match_tol_s: max stamp difference [s] of a vehicle and a load sample of one capture.
        to_local: mocap stamp [s] -> companion clock [s].
        on_frame: called with (frame, t_arrival of the sample that completed it).
        on_vehicle_only: optional, see module docstring.

    Counters: frames, incomplete, vehicle_only, late. Not thread-safe: the caller serializes;
    callbacks run inside `add` (their exceptions propagate to the caller).
    """

    __slots__ = ("match_tol_s", "_to_local", "_on_frame", "_on_vehicle_only", "_quad", "_load",
                 "_t_out", "_t_vehicle_out", "frames", "incomplete", "vehicle_only", "late")

    def __init__(self, *, match_tol_s: float, to_local: Callable[[float], float],
                 on_frame: FrameCallback,
                 on_vehicle_only: VehicleOnlyCallback | None = None) -> None:
        self.match_tol_s = float(match_tol_s)
        self._to_local = to_local
        self._on_frame = on_frame
        self._on_vehicle_only = on_vehicle_only
        self._quad: ValidSample | None = None
        self._load: ValidSample | None = None
        self._t_out = float("-inf")             # t_capture of the last frame emitted
        self._t_vehicle_out = float("-inf")     # ... of the last vehicle-only frame
        self.frames = self.incomplete = self.vehicle_only = self.late = 0

    def add(self, s: ValidSample) -> None:
        """Take one validated sample; may emit a frame (or a vehicle-only frame)."""
        is_quad = s.kind == "quad"
        other = self._load if is_quad else self._quad
        own = self._quad if is_quad else self._load
        tol = self.match_tol_s
        if other is not None:
            dt = s.stamp_s - other.stamp_s
            if -tol <= dt <= tol:                        # the second half: emit now
                self._quad = self._load = None
                if own is not None:
                    self._give_up(own)
                if is_quad:
                    self._emit(s, other, s.t_arrival)
                else:
                    self._emit(other, s, s.t_arrival)
                return
            if dt > tol:                                 # other's partner was skipped
                if is_quad:
                    self._load = None
                else:
                    self._quad = None
                self._give_up(other)
            else:                                        # s is older than other: too late
                self._give_up(s)
                return
        if own is not None:                              # a newer sample of the same body
            self._give_up(own)
        if is_quad:
            self._quad = s
        else:
            self._load = s

    def _emit(self, quad: ValidSample, load: ValidSample, t_arrival: float) -> None:
        t = self._to_local(quad.stamp_s)
        if not t > self._t_out:
            self.late += 1
            return
        frame = MocapFrame(t, np.asarray(quad.p_ned), np.asarray(quad.quat_ned_frd), np.asarray(load.p_ned))
        self._t_out = t
        self.frames += 1
        self._on_frame(frame, t_arrival)

    def _give_up(self, s: ValidSample) -> None:
        self.incomplete += 1
        cb = self._on_vehicle_only
        q = s.quat_ned_frd
        if cb is None or s.kind != "quad" or q is None:  # a quad sample always has its attitude
            return
        t = self._to_local(s.stamp_s)
        if t > self._t_out and t > self._t_vehicle_out:
            self._t_vehicle_out = t
            self.vehicle_only += 1
            cb(t, s.p_ned, q)
