"""The companion's mocap input stage: zenoh samples -> validated, assembled `MocapFrame`s.

    ZenohMocapSource callback (zenoh's thread)
      -> SampleValidator (convert to NED/FRD, check; rejections counted by reason)
      -> ClockSync (mocap stamps -> companion clock)
      -> FrameAssembler (vehicle + load of one capture -> MocapFrame, the moment both are in)
      -> on_frame(frame, t_arrival) on zenoh's thread, and/or the newest-frame slot read by
         wait_frame (a loop running one control step per frame); captures without the load
         (an occluded marker) -> on_vehicle_only, and/or a newest-pose slot that
         ``wait_frame(..., vehicle_only=True)`` also returns (as a `VehiclePose`).

``MocapFrame.t_capture`` is on the companion clock (``clock``; the one the source stamps
arrivals with), so ages and latencies compare with ``clock()`` directly. Configuration:
`MocapInputConfig` (frozen; `MocapInputConfig.from_mapping` for a TOML ``[mocap]`` table,
`MocapInputConfig.for_vehicle` for vehicle i's bodies "quad<i>"/"load<i>").

Thread model: zenoh may call back from more than one thread (one per link); `feed` runs under
one re-entrant lock, so samples are processed and frames delivered in order, and a callback
may call `stats` etc. Callbacks must be short (they hold up the next sample); their
exceptions are caught, counted in ``consumer_errors`` and logged once.

Cost: see `MocapInput.feed`.
"""

from __future__ import annotations

import logging
import math
import threading
import time
from dataclasses import dataclass, fields
from typing import Any, Callable, Mapping

import zenoh

from companion.estimation.types import MocapFrame
from companion.mocap.assembler import FrameAssembler, FrameCallback, VehicleOnlyCallback, VehiclePose
from companion.mocap.clocksync import ClockSync
from companion.mocap.validate import KINDS, SampleValidator
from companion.mocap.zenoh_source import (
    DEFAULT_CONNECT,
    KEY_STYLES,
    MAX_DOMAIN_ID,
    PoseSample,
    ZenohMocapSource,
    _check_endpoint,
    open_mocap_session,
)
from slungload_core.cdr import MALFORMED_REASONS

log = logging.getLogger(__name__)
FRAMES = ("enu", "ned")
MODES = ("peer", "client", "router")
_TIMING_N = 4096                       # samples kept for the timing percentiles in stats()


def _bad(name: str, expected: str, got: object) -> ValueError:
    return ValueError(f"MocapInputConfig.{name}: expected {expected}, got {got!r}")


def _finite_number(v: object) -> bool:
    """An int or float (not a bool) that is finite as a float (a 400-digit int is not)."""
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        return False
    try:
        return math.isfinite(v)
    except OverflowError:
        return False


def _check_chunk(name: str, value: object, *, multi: bool = False) -> None:
    s = value if isinstance(value, str) else ""  # not a string: not ok, as an empty one
    ok = bool(s) and not set("*$?#") & set(s)
    if ok and not multi:
        ok = "/" not in s
    if ok and multi:
        ok = not (s.startswith("/") or s.endswith("/") or "//" in s)
    if not ok:
        what = "a zenoh key prefix like 'mocap'" if multi else "a body name (no '/' or wildcards)"
        raise _bad(name, what, value)


@dataclass(frozen=True, slots=True)
class MocapInputConfig:
    """Mocap input settings (units in brackets; frames per DESIGN.md §3/§6).

    frame: "enu" (REP-103 ENU/FLU, converted) or "ned" (already NED/FRD).
    quad_body, load_body: body names (keys ``<namespace>/<body>/pose``).
    namespace: key prefix. key_style: zenoh key layout, one of `zenoh_source.KEY_STYLES`
    ("ros2dds" | "rmw_zenoh" | "named_poses" | "rmw_zenoh_named_poses"; zenoh_source's
    docstring). domain_id: ROS_DOMAIN_ID of the rmw_zenoh styles [0, 232].
    connect: zenoh endpoints (loopback unless allow_remote).
    mode: zenoh session mode "peer" | "client" | "router".
    max_age_s [s]: older samples (companion clock) are stale.
    max_speed_m_s [m/s], jump_margin_m [m]: the plausible-jump bound.
    relocate_n [-]: consecutive consistent jumps accepted as a relocation (>= 2).
    relocate_silence_s [s]: the least time the old track must have gone without an accepted
        sample before a relocation or a clock reset takes over (companion clock; the window
        is the larger of this and (n - 1/2) of the track's own sample intervals:
        `companion.mocap.validate`, ``rival_track``).
    max_position_m [m]: a coordinate beyond it is an ``implausible_position``.
    stamp_reset_n [-]: consecutive increasing backward stamps accepted as a clock reset (>= 2).
    quat_tol [-]: max |‖q‖ - 1| normalized away; more is rejected.
    stamp_match_tol_s [s]: vehicle/load stamps of one capture differ by at most this.
    clock_window_s [s], clock_min_latency_s [s], clock_step_tol_s [s], clock_confirm_n [-]:
        `ClockSync` settings (min_latency < max_age).
    """

    frame: str = "enu"
    quad_body: str = "quad"
    load_body: str = "load"
    namespace: str = "mocap"
    key_style: str = "ros2dds"
    domain_id: int = 0
    connect: tuple[str, ...] = DEFAULT_CONNECT
    mode: str = "peer"
    allow_remote: bool = False
    max_age_s: float = 0.05
    max_speed_m_s: float = 10.0
    jump_margin_m: float = 0.05
    relocate_n: int = 5
    relocate_silence_s: float = 0.02
    max_position_m: float = 1e4
    stamp_reset_n: int = 5
    quat_tol: float = 0.01
    stamp_match_tol_s: float = 0.002
    clock_window_s: float = 1.0
    clock_min_latency_s: float = 0.0
    clock_step_tol_s: float = 0.005
    clock_confirm_n: int = 3

    def __post_init__(self) -> None:
        if self.frame not in FRAMES:
            raise _bad("frame", f"one of {FRAMES}", self.frame)
        if self.mode not in MODES:
            raise _bad("mode", f"one of {MODES}", self.mode)
        _check_chunk("quad_body", self.quad_body)
        _check_chunk("load_body", self.load_body)
        if self.quad_body == self.load_body:
            raise _bad("load_body", f"a name other than quad_body {self.quad_body!r}",
                       self.load_body)
        _check_chunk("namespace", self.namespace, multi=True)
        if self.key_style not in KEY_STYLES:
            raise _bad("key_style", f"one of {KEY_STYLES}", self.key_style)
        if isinstance(self.domain_id, bool) or not isinstance(self.domain_id, int) \
                or not 0 <= self.domain_id <= MAX_DOMAIN_ID:
            raise _bad("domain_id", f"an int in [0, {MAX_DOMAIN_ID}] (ROS_DOMAIN_ID)",
                       self.domain_id)
        if not isinstance(self.allow_remote, bool):
            raise _bad("allow_remote", "a bool", self.allow_remote)
        if isinstance(self.connect, str) or not isinstance(self.connect, (tuple, list)):
            raise _bad("connect", "a sequence of endpoints like ('tcp/127.0.0.1:7447',)",
                       self.connect)
        try:
            object.__setattr__(self, "connect", tuple(_check_endpoint(e, self.allow_remote)
                                                      for e in self.connect))
        except ValueError as exc:
            raise ValueError(f"MocapInputConfig.connect: {exc}") from None
        for name, lo, incl in (("max_age_s", 0.0, False), ("max_speed_m_s", 0.0, False),
                               ("jump_margin_m", 0.0, True), ("stamp_match_tol_s", 0.0, True),
                               ("clock_window_s", 0.0, False), ("clock_min_latency_s", 0.0, True),
                               ("clock_step_tol_s", 0.0, False),
                               ("relocate_silence_s", 0.0, True), ("max_position_m", 0.0, False)):
            v = getattr(self, name)
            if not _finite_number(v) or not (v >= lo if incl else v > lo):
                raise _bad(name, f"a finite number {'>=' if incl else '>'} {lo:g}", v)
            object.__setattr__(self, name, float(v))
        if not _finite_number(self.quat_tol) or not 0.0 < self.quat_tol < 1.0:
            raise _bad("quat_tol", "a number in (0, 1)", self.quat_tol)
        for name, lo in (("relocate_n", 2), ("stamp_reset_n", 2), ("clock_confirm_n", 1)):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < lo:
                raise _bad(name, f"an int >= {lo}", v)
        if self.clock_min_latency_s >= self.max_age_s:
            raise _bad("clock_min_latency_s", f"less than max_age_s ({self.max_age_s:g} s)",
                       self.clock_min_latency_s)

    @classmethod
    def for_vehicle(cls, index: int, **overrides) -> "MocapInputConfig":
        """Config for vehicle ``index``: bodies "quad"/"load" for 0, "quad<i>"/"load<i>" else."""
        if isinstance(index, bool) or not isinstance(index, int) or index < 0:
            raise ValueError(f"vehicle index expected an int >= 0, got {index!r}")
        sfx = str(index) if index else ""
        return cls(**{"quad_body": f"quad{sfx}", "load_body": f"load{sfx}", **overrides})

    @classmethod
    def from_mapping(cls, data: Mapping[str, object], *,
                     section: str = "mocap") -> "MocapInputConfig":
        """From a TOML table; unknown keys are errors naming the key (``[section] key``)."""
        known = {f.name for f in fields(cls)}
        for k in data:
            if k not in known:
                raise ValueError(f"[{section}] {k}: unknown key (expected one of "
                                 f"{', '.join(sorted(known))})")
        kw: dict[str, Any] = dict(data)  # checked by __post_init__
        if isinstance(kw.get("connect"), list):
            kw["connect"] = tuple(kw["connect"])
        try:
            return cls(**kw)
        except ValueError as exc:
            raise ValueError(f"[{section}] {exc}") from None


class MocapInput:
    """Subscribes one vehicle's mocap bodies and delivers complete frames (module docstring).

    Args:
        cfg: settings. clock: companion clock [s] (arrival stamps, frame times, ages).
        on_frame: ``(frame, t_arrival)`` per complete frame, on zenoh's thread; t_arrival is
            when the sample completing it arrived (companion clock).
        on_vehicle_only: ``(t, p_quad_ned, quat_ned_frd)`` for captures without the load
            (`companion.mocap.assembler`).
        session: an open zenoh session to subscribe on (not closed by `close`); None = open
            `open_mocap_session(cfg.connect, mode, allow_remote)` (closed by `close`).
        subscribe: False = no zenoh at all; samples come only through `feed` (replay, tests).
    """

    def __init__(self, cfg: MocapInputConfig, *, clock: Callable[[], float],
                 on_frame: FrameCallback | None = None,
                 on_vehicle_only: VehicleOnlyCallback | None = None,
                 session: zenoh.Session | None = None, subscribe: bool = True) -> None:
        if not isinstance(cfg, MocapInputConfig):
            raise TypeError(f"cfg expected a MocapInputConfig, got {type(cfg).__name__}")
        if not callable(clock):
            raise TypeError(f"clock expected a callable returning seconds, got {clock!r}")
        self.cfg = cfg
        self._clock = clock
        self._on_frame = on_frame
        self._on_vehicle_only = on_vehicle_only
        self._lock = threading.RLock()
        self._slot_cv = threading.Condition(threading.Lock())
        self._slot: tuple[MocapFrame, float] | None = None
        self._slot_reader = False              # wait_frame called at least once
        self._vslot: tuple[VehiclePose, float] | None = None  # newest vehicle-only pose
        self._vslot_reader = False             # wait_frame(vehicle_only=True) called
        self._last: tuple[MocapFrame, float] | None = None
        self._closed = False
        self.clock_sync = ClockSync(window_s=cfg.clock_window_s,
                                    min_latency_s=cfg.clock_min_latency_s,
                                    step_tol_s=cfg.clock_step_tol_s,
                                    confirm_n=cfg.clock_confirm_n)
        self.validator = SampleValidator(cfg, self.clock_sync)
        self.assembler = FrameAssembler(
            match_tol_s=cfg.stamp_match_tol_s, to_local=self.clock_sync.to_local,
            on_frame=self._deliver, on_vehicle_only=self._deliver_vehicle_only)
        self.superseded = self.consumer_errors = self.internal_errors = 0
        self._proc = [0.0] * _TIMING_N         # [s] per-sample cost ring (perf_counter)
        self._lat = [0.0] * _TIMING_N          # [s] arrival -> on_frame, companion clock
        self._n_proc = self._n_lat = 0
        self._t_deliver = 0.0
        self._source: ZenohMocapSource | None = None
        self._own_session: zenoh.Session | None = None
        if subscribe:
            if session is None:
                session = open_mocap_session(connect=cfg.connect, mode=cfg.mode,
                                             allow_remote=cfg.allow_remote)
                self._own_session = session
            try:
                self._source = ZenohMocapSource(session, namespace=cfg.namespace,
                                                callback=self.feed, clock=clock,
                                                key_style=cfg.key_style,
                                                domain_id=cfg.domain_id)
            except BaseException:
                self.close()
                raise

    # ------------------------------------------------------------------ hot path
    def feed(self, sample: PoseSample) -> None:
        """Process one sample (zenoh's callback; also for replaying recorded samples, whose
        ``t_arrival`` must be on the same clock as ``clock``).

        Cost: ours, without the consumer's callback, is kept per sample in
        `stats()["proc_s"]`, and arrival -> on_frame in `stats()["latency_s"]`
        (tests/sitl/test_mocap_input.py prints its run). At 100 Hz over zenoh, caches are cold
        between samples, so a sample costs several times what a tight loop measures.
        """
        t0 = time.perf_counter()
        with self._lock:
            self._t_deliver = 0.0
            try:
                v = self.validator.check(sample)
                if v is not None:
                    self.assembler.add(v)
            except Exception:                              # noqa: BLE001 - never out of feed
                self._internal_error(sample)
            t1 = self._t_deliver or time.perf_counter()
            i = self._n_proc
            self._proc[i % _TIMING_N] = t1 - t0
            self._n_proc = i + 1

    def _deliver(self, frame: MocapFrame, t_arrival: float) -> None:
        self._t_deliver = time.perf_counter()
        now = self._clock()
        i = self._n_lat
        self._lat[i % _TIMING_N] = now - t_arrival
        self._n_lat = i + 1
        self._last = (frame, t_arrival)
        cv = self._slot_cv
        with cv:
            if self._slot is not None and self._slot_reader:
                self.superseded += 1
            self._slot = (frame, t_arrival)
            cv.notify()
        cb = self._on_frame
        if cb is not None:
            try:
                cb(frame, t_arrival)
            except Exception:                              # noqa: BLE001 - consumer's bug
                self._consumer_error("on_frame")

    def _deliver_vehicle_only(self, t: float, p: tuple, q: tuple) -> None:
        if self._vslot_reader:
            cv = self._slot_cv
            with cv:
                self._vslot = (VehiclePose(t, tuple(p), tuple(q)), self._clock())
                cv.notify()
        if self._on_vehicle_only is None:
            return
        try:
            self._on_vehicle_only(t, p, q)
        except Exception:                                  # noqa: BLE001 - consumer's bug
            self._consumer_error("on_vehicle_only")

    def _internal_error(self, sample: object) -> None:
        """An exception of our own validate -> assemble path on some input: a bug, counted
        in ``internal_errors`` (0 in every test and fuzz run), logged once, the sample
        dropped; the input goes on."""
        self.internal_errors += 1
        if self.internal_errors == 1:
            log.exception("mocap input: processing a sample raised (logged once, counted in "
                          "internal_errors; please report): %.200r", sample)

    def _consumer_error(self, what: str) -> None:
        self.consumer_errors += 1
        if self.consumer_errors == 1:
            log.exception("mocap input: %s callback raised (logged once, counted in "
                          "consumer_errors)", what)

    # ------------------------------------------------------------------ consumer side
    def wait_frame(self, timeout: float | None, *, vehicle_only: bool = False
                   ) -> tuple[MocapFrame | VehiclePose, float] | None:
        """The newest complete frame not yet taken, with its arrival time, waiting up to
        ``timeout`` [s of WALL time, not the companion clock; None = forever] for one; None on
        timeout or after `close`.

        Only the newest frame is kept: a frame replaced before it was taken counts in
        ``superseded`` (counted from the first call on, so a callback-only user sees 0).

        ``vehicle_only=True`` also wakes for a capture without the load and returns it as a
        `VehiclePose` (with the time it was handed over, companion clock) when no complete frame
        is waiting; only the newest is kept, and one not newer than a complete frame returned
        with it is dropped. Poses are kept from the first such call on. A vehicle half is known
        to be alone only when the next capture arrives (companion.mocap.assembler): one capture
        late.
        """
        cv = self._slot_cv
        with cv:
            self._slot_reader = True
            if vehicle_only:
                self._vslot_reader = True
            ready = (lambda: self._slot is not None or self._closed or self._vslot is not None) if vehicle_only \
                else (lambda: self._slot is not None or self._closed)
            if not ready():
                cv.wait_for(ready, timeout)
            out, self._slot = self._slot, None
            if not vehicle_only:
                return out
            if out is not None:
                if self._vslot is not None and self._vslot[0].t_capture <= out[0].t_capture:
                    self._vslot = None
                return out
            pose, self._vslot = self._vslot, None
            return pose

    def last_frame(self) -> tuple[MocapFrame, float] | None:
        """The newest frame delivered (taken or not) with its arrival time, or None."""
        return self._last

    def last_seen(self, body: str) -> float | None:
        """Arrival time [s] (companion clock) of ``body``'s last accepted sample; None if never.
        ``body`` is a configured body name or "quad"/"load"."""
        kind = {self.cfg.quad_body: "quad", self.cfg.load_body: "load"}.get(body, body)
        if kind not in KINDS:
            raise ValueError(f"body expected {self.cfg.quad_body!r} or {self.cfg.load_body!r}, "
                             f"got {body!r}")
        return self.validator.last_seen[kind]

    def stats(self) -> dict:
        """Counters and figures (a fresh dict):

        received / accepted: {quad body name: n, load body name: n}; rejected: {reason: n}
        with the keys of `companion.mocap.validate.REJECT_REASONS` ("malformed" and
        "non_finite" include the wire layer's counts); relocations, stamp_resets,
        clock_steps (forward steps), frames, incomplete, vehicle_only, late, superseded,
        consumer_errors, callback_errors (the source's), internal_errors (exceptions of the
        decode -> validate -> assemble path itself, caught and counted: a bug if not 0; the
        source's and `feed`'s),
        offset_s (companion - mocap clock, None before a sample), last_frame_age_s,
        proc_s and latency_s: {"n", "p50", "p99", "max"} over the last 4096 per-sample
        costs [s wall] / arrival->on_frame latencies [s companion clock].
        """
        src = self._source
        malformed = src.malformed if src is not None else dict.fromkeys(MALFORMED_REASONS, 0)
        with self._lock:
            va, asm, cs = self.validator, self.assembler, self.clock_sync
            names = {"quad": self.cfg.quad_body, "load": self.cfg.load_body}
            rejected = dict(va.rejected)
            rejected["non_finite"] += malformed.get("non_finite", 0)
            rejected["malformed"] += sum(n for r, n in malformed.items() if r != "non_finite")
            last = self._last
            out = {
                "received": {names[k]: n for k, n in va.received.items()},
                "accepted": {names[k]: n for k, n in va.accepted.items()},
                "rejected": rejected, "relocations": va.relocations,
                "stamp_resets": va.stamp_resets, "clock_steps": cs.steps,
                "frames": asm.frames, "incomplete": asm.incomplete,
                "vehicle_only": asm.vehicle_only, "late": asm.late,
                "superseded": self.superseded, "consumer_errors": self.consumer_errors,
                "callback_errors": src.callback_errors if src is not None else 0,
                "internal_errors": self.internal_errors
                + (src.internal_errors if src is not None else 0),
                "offset_s": cs.offset,
                "last_frame_age_s": None if last is None else self._clock() - last[0].t_capture,
                "proc_s": _summary(self._proc, self._n_proc),
                "latency_s": _summary(self._lat, self._n_lat),
            }
        return out

    def close(self) -> None:
        """Unsubscribe, close the session if this opened it, wake `wait_frame` (idempotent)."""
        if self._source is not None:
            self._source.close()
            self._source = None
        if self._own_session is not None:
            self._own_session.close()
            self._own_session = None
        with self._slot_cv:
            self._closed = True
            self._slot_cv.notify_all()

    def __enter__(self) -> "MocapInput":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _summary(ring: list[float], n: int) -> dict:
    vals = sorted(ring[:min(n, _TIMING_N)])
    if not vals:
        return {"n": 0, "p50": None, "p99": None, "max": None}
    m = len(vals)
    return {"n": n, "p50": vals[m // 2], "p99": vals[min(m - 1, int(0.99 * m))], "max": vals[-1]}
