"""`dev.py soak` (issue #13 item 6): mission after mission through ONE long-lived `sim-bridge`
process and ONE long-lived companion (this process), with random faults, watching for leaks.

    python -m slungload_tools.soak [--minutes 60] [--mission-minutes M] [--speed S] [--seed N]
                                   [--out out/soak] [--profile paper-lab] [--track-s 26] [--json]

Length: ``--minutes`` of wall time (default 60: at the default 10x about 10 h of missions), or
with ``--mission-minutes M`` until the missions have flown M minutes of sim time (whichever
comes first): issue #13's "1 h of missions at 10x" is ``--mission-minutes 60`` (6 wall minutes),
its CI slice ``--mission-minutes 2`` (tests/sitl/test_soak_slice.py).

The bridge (``sim-bridge run --start landed --speed S --params-file configs/px4-offboard.params``:
the vehicle set up as the README's "Flying in your lab" sets up a real one, COM_OF_LOSS_T 0.5 s
among them; its own ports on 127.0.0.1, started
by slungload_tools.sitl's ``BridgeProcess``/``bridge_args`` as `companion sitl` does, pinned to
the first core, this process to the others) runs the whole soak; the companion flies
``companion.runtime.app.fly`` again and again on the bridge's sim clock (``SimClock`` on one
zenoh session that lives as long as the soak): connect, preflight, arm, take off, a
``--track-s`` circle, land, disarm; the next mission re-arms from where the last one landed.
Every mission opens (and must close) its own link, mocap session, flight log and Foxglove scene,
so whatever one of them leaks accumulates here.

Faults: with probability 0.5 per mission one fault (kind, start in the track, duration, value
all drawn from ``--seed``) is put on ``<ns>/sim/fault`` when the track starts; the kinds and
ranges are in ``FAULTS`` (the ranges the tests exercise: short outages flown through, longer
ones end in a failsafe landing, which is a legitimate exit; ``crashed``, a hang or a traceback
never is).

Output in ``--out``: ``soak.csv`` (a row per mission: wall and sim time, exit, fault, the true
load RMSE over the circle's metric window from the bridge's ground truth, control-step compute
p50/p99, mocap-arrival → setpoint-sent p99, lag, and RSS [MB] / open fds / threads of both
processes measured after the mission), ``samples.csv`` (the same resources every 10 s),
``summary.json`` and ``figures/soak.png``.

Lag: ``lag_s`` = speed x wall time elapsed − sim time elapsed since the first tick [s sim],
i.e. how far the sim clock has slipped behind its nominal pace (the bridge slips instead of
catching up, ``--slip-after 20``); the bridge's own slip count and max lag are read from its
stop line at the end.

Growth (the exit code): for each resource of each process the least-squares slope over the
missions of the second half of the run (warm-up excluded) times the run's duration is "growth
beyond noise" when it exceeds both 3 x its standard error (times the duration) and an absolute
floor (``FLOORS``: 5 MB RSS, 2 fds, 1 thread). Exit 0 when no mission crashed, hung or raised
and nothing grew; else 1, naming what did (on stderr and in ``summary.json``'s ``verdict``).

Memory, this process (the companion): ``self_anon_mb`` is the anonymous RSS after each mission,
measured after ``malloc_trim(0)`` has given glibc's free pages back (``self_anon_pre_trim_mb``
before it), with glibc's mmap threshold pinned at 128 kB (`fix_malloc_thresholds`): without
both, RSS also counts the heap that glibc keeps after freeing (it swung 106-155 MB from mission
to mission, and its floor rose as the heap fragmented). What is in use is judged on its own:
``malloc_used_mb`` (malloc's bytes in use over all arenas: numpy, the native libraries, big
Python buffers) and ``pymalloc_used_mb`` (Python's small-object blocks), each with a 5 MB floor
(``HEAP_FLOORS``); ``malloc_free_mb`` and ``pymalloc_arenas`` are the allocators' own keep.
``gc_max_ms`` is the longest collection during the mission, ``loop_stalls`` the loop stalls.
"""

from __future__ import annotations

import argparse
import csv
import ctypes
import faulthandler
import gc
import io
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

# kind -> (start offset in the track [s], duration [s], value range or None); the ranges the
# tests exercise (tests/sitl/test_companion_sitl*.py, test_bridge_faults.py): outages up to the
# coast limits are flown through, longer ones land (blackout > 0.6 s, occlusion > 2.1 s, link
# loss > 1.5 s: the vehicle's failsafe); a thrust loss of 5-15 % and a gust of 0.05-0.2 N the
# law rides out (a gust's load error is its own transient, tests/closed_loop/test_gust.py)
FAULTS: dict[str, tuple[tuple[float, float], tuple[float, float], tuple[float, float] | None]] = {
    "mocap_blackout": ((3.0, 16.0), (0.1, 0.9), None),
    "load_occlusion": ((3.0, 16.0), (0.3, 2.0), None),
    "link_loss": ((3.0, 16.0), (0.3, 2.5), None),
    "thrust_loss": ((3.0, 16.0), (0.2, 0.6), (0.05, 0.15)),
    "gust": ((3.0, 16.0), (0.5, 2.0), (0.05, 0.2)),
}
FAULT_P = 0.5
# The soak's overlay on the profile (both processes read it): the circle's duration. The profile's
# battery sag and the mission's land_offset_m stay as they are: each mission starts with a
# battery swap (``<ns>/sim/battery_swap``, a charged pack as a lab puts in between flights; one
# pack sags to no thrust in 40 min of flight at paper-lab's 0.05) and takes off from where the
# last one landed, beside the load (the take-off climbs to a point over the load).
SOAK_OVERLAY = """[trajectory]
duration = {track_s!r}
"""
FLOORS = {"anon_mb": 5.0, "fds": 2.0, "threads": 1.0}  # [MB], [-], [-] over the whole run
HEAP_FLOORS = {"malloc_used_mb": 5.0, "pymalloc_used_mb": 5.0}  # [MB] this process's bytes in use (heap_stats)
BAD_EXITS = ("crashed", "diverged", "hung", "traceback", "left armed")
DEFAULT_SPEED = 10.0  # issue #13's speed; flies on a quiet 2-core machine (BENCHMARKS.md "The soak")
SAMPLE_EVERY_S = 10.0  # [s wall]
BIG_CONTAINER_B = 256 * 1024  # [B] --objects: the Python containers this big are listed
RESTART_TILT_DEG = 15.0  # [deg] a vehicle left lying this tilted (a 27 deg one: every later take-off failed)
MISSION_COLUMNS = ("mission", "bridge", "wall_s", "sim_s", "mission_wall_s", "exit", "exit_kind", "fault", "load_rmse_m",
                   "step_p50_ms", "step_p99_ms", "arrival_sent_p99_ms", "period_p99_ms", "lag_s", "mission_lag_s",
                   "self_rss_mb", "self_anon_mb", "self_fds", "self_threads", "bridge_rss_mb", "bridge_anon_mb", "bridge_fds",
                   "bridge_threads", "self_anon_pre_trim_mb", "py_blocks", "pymalloc_arenas", "pymalloc_used_mb", "malloc_used_mb", "malloc_free_mb", "gc_max_ms",
                   "gc_full", "loop_stalls", "tilt_deg", "loadavg", "py_threads")
SAMPLE_COLUMNS = ("wall_s", "sim_s", "lag_s", "self_rss_mb", "self_anon_mb", "self_fds", "self_threads",
                  "bridge_rss_mb", "bridge_anon_mb", "bridge_fds", "bridge_threads", "loadavg")


def proc_stats(pid: int | str = "self") -> tuple[float, int, int, float]:
    """(RSS [MB] from /proc/PID/status VmRSS, open fds, threads, anonymous RSS [MB] RssAnon)
    of a process; NaN/-1 if it is gone. RssAnon is the leak signal: VmRSS also counts the
    shared libraries' file pages, which the kernel drops and reloads under memory pressure
    (seen: the companion's VmRSS 206 -> 116 MB within a minute, with other tests running)."""
    try:
        rss_kb, anon_kb, threads = math.nan, math.nan, -1
        with open(f"/proc/{pid}/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmRSS:"):
                    rss_kb = float(line.split()[1])
                elif line.startswith("RssAnon:"):
                    anon_kb = float(line.split()[1])
                elif line.startswith("Threads:"):
                    threads = int(line.split()[1])
        return rss_kb / 1024.0, len(os.listdir(f"/proc/{pid}/fd")), threads, anon_kb / 1024.0
    except OSError:
        return math.nan, -1, -1, math.nan


class _Mallinfo2(ctypes.Structure):
    _fields_ = [(n, ctypes.c_size_t) for n in ("arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks",
                                                 "fsmblks", "uordblks", "fordblks", "keepcost")]


def heap_stats() -> tuple[int, float, float]:
    """Where this process's heap is: (Python's allocated blocks ``sys.getallocatedblocks()``,
    glibc malloc's bytes in use and bytes free but kept [MB], summed over all arenas by
    ``mallinfo2``; NaN where there is no glibc >= 2.33). Growth in "in use" is a leak of
    someone's allocations (Python's or a native library's); growth in "free" with "in use" flat
    is the allocator keeping freed memory (fragmentation), not a leak."""
    used = free = math.nan
    try:
        libc = ctypes.CDLL(None)
        fn = libc.mallinfo2
        fn.restype = _Mallinfo2
        m = fn()
        used, free = (m.uordblks + m.hblkhd) / 2**20, m.fordblks / 2**20
    except (OSError, AttributeError):
        pass
    return sys.getallocatedblocks(), used, free


def pymalloc_stats() -> tuple[int, float]:
    """(pymalloc's arenas now allocated, the bytes in its allocated blocks [MB]) from
    ``sys._debugmallocstats`` (CPython; printed to fd 2, read back through a temporary file);
    (-1, NaN) if unavailable. Arenas (1 MiB mmaps, outside malloc) return to the OS only when
    every block in them is free: arenas up with blocks flat is fragmentation."""
    import tempfile

    fn = getattr(sys, "_debugmallocstats", None)
    if fn is None:
        return -1, math.nan
    with tempfile.TemporaryFile() as tmp:
        sys.stderr.flush()
        saved = os.dup(2)
        try:
            os.dup2(tmp.fileno(), 2)
            fn()
        finally:
            os.dup2(saved, 2)
            os.close(saved)
        tmp.seek(0)
        text = tmp.read().decode("ascii", "replace")
    arenas, used = -1, math.nan
    for line in text.splitlines():
        key, _, val = line.partition("=")
        if key.strip() == "# arenas allocated current":
            arenas = int(val.replace(",", ""))
        elif key.strip().startswith("# bytes in allocated blocks"):
            used = int(val.replace(",", "")) / 2**20
    return arenas, used


M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters (malloc.h)
MMAP_THRESHOLD_B = 128 * 1024  # [B] glibc's initial value, made fixed (no dynamic raise)


def fix_malloc_thresholds() -> bool:
    """Pin glibc's mmap threshold at its initial 128 kB (and the trim threshold with it). By
    default glibc raises the threshold to the size of every mmapped chunk freed, up to 32 MB:
    after the first freed flight-log chunk or truth read, blocks of that size come from the heap
    and their freed space stays in the process (seen: malloc's free-but-kept bytes 17 -> 55 MB in
    10 minutes, anonymous RSS with them, in-use bytes flat). False where there is no glibc."""
    try:
        libc = ctypes.CDLL(None)
        return bool(libc.mallopt(M_MMAP_THRESHOLD, MMAP_THRESHOLD_B)) and bool(
            libc.mallopt(M_TRIM_THRESHOLD, 2 * MMAP_THRESHOLD_B))
    except (OSError, AttributeError):
        return False


def malloc_trim() -> bool:
    """Give glibc's free heap pages back to the OS (``malloc_trim(0)``); False where there is none."""
    try:
        return bool(ctypes.CDLL(None).malloc_trim(0))
    except (OSError, AttributeError):
        return False


class GcWatch:
    """The cyclic collector's pauses while installed (``gc.callbacks``): the longest [ms] and
    the number of full (generation 2) collections since the last `take`."""

    def __init__(self) -> None:
        self._t0 = 0.0
        self.max_s, self.full = 0.0, 0

    def __call__(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter()
        else:
            self.max_s = max(self.max_s, time.perf_counter() - self._t0)
            self.full += info.get("generation") == 2

    def take(self) -> tuple[float, int]:
        out = (self.max_s * 1e3, self.full)
        self.max_s, self.full = 0.0, 0
        return out


def exit_kind(exit_text: str) -> str:
    """A short category of a mission's exit: ``completed``, ``landed early``, ``vehicle_failsafe``,
    ``crashed``, ``hung``, ``traceback`` ... (the text before the first ':')."""
    head = exit_text.split(":", 1)[0].strip()
    for k in ("vehicle_failsafe", "vehicle lost"):
        if head.startswith(k):
            return k
    return head


FLOWN_EXITS = ("completed", "landed early", "vehicle_failsafe")  # a flight that ended on the ground


def needs_fresh_bridge(rows: list[dict]) -> bool:
    """After the last of ``rows``: a bad exit, the vehicle left tilted > RESTART_TILT_DEG, a
    preflight refusal (the load left lying at the cable's length from the vehicle: seen after
    a completed mission, then 44 refusals in a row), or two missions in a row that did not fly
    (refused, no vehicle, ...): the next mission would start from the same wreck."""
    last = rows[-1]
    if last["exit_kind"] in BAD_EXITS or last.get("tilt_deg", 0.0) > RESTART_TILT_DEG:
        return True
    if last["exit_kind"] == "preflight failed":
        return True
    return len(rows) >= 2 and all(r["exit_kind"] not in FLOWN_EXITS for r in rows[-2:])


def draw_fault(rng: np.random.Generator) -> dict | None:
    """One fault for a mission (None with probability 1 − FAULT_P): the JSON of the bridge's
    fault key with ``start`` relative to the track's start [s] (``offset``)."""
    if rng.random() >= FAULT_P:
        return None
    kind = list(FAULTS)[int(rng.integers(len(FAULTS)))]
    (s0, s1), (d0, d1), vr = FAULTS[kind]
    f: dict = {"kind": kind, "offset": round(float(rng.uniform(s0, s1)), 2),
               "duration": round(float(rng.uniform(d0, d1)), 2)}
    if kind == "thrust_loss" and vr is not None:
        f["value"] = round(float(rng.uniform(*vr)), 3)
    elif kind == "gust" and vr is not None:
        a = float(rng.uniform(0.0, 2 * math.pi))
        n = float(rng.uniform(*vr))
        f["value"] = [round(n * math.cos(a), 3), round(n * math.sin(a), 3), 0.0]
    return f


def fault_label(f: dict | None) -> str:
    if f is None:
        return ""
    v = f.get("value")
    val = "" if v is None else "=" + (",".join(f"{x:g}" for x in v) if isinstance(v, list) else f"{v:g}")
    return f"{f['kind']}{val}@track+{f['offset']:g}:{f['duration']:g}"


class TruthTail:
    """Reads the bridge's growing truth CSV incrementally (only complete lines since the last
    read), so each mission is judged on its own rows without re-reading an hour of them."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self.pos = 0
        self.columns: list[str] | None = None
        self.meta: dict = {}

    def read_new(self) -> dict | None:
        if not self.path.exists():
            return None
        with self.path.open("rb") as f:
            f.seek(self.pos)
            data = f.read()
        end = data.rfind(b"\n")
        if end < 0:
            return None
        self.pos += end + 1
        data = data[:end]
        while self.columns is None and data:  # the file's first lines: '# {meta}', then the header
            line, _, data = data.partition(b"\n")
            text = line.decode("utf-8", errors="replace")
            if text.startswith("#"):
                self.meta = json.loads(text[1:])
            elif text:
                self.columns = text.split(",")
        if self.columns is None or not data.strip():
            return None
        try:  # numpy's C parser: no Python object per field (168k a mission, and the heap they fragment)
            return self._parse_fast(data)
        except ValueError:  # a ragged row (a bridge killed mid-line): field by field
            return self._parse_rows(data)

    def _parse_fast(self, data: bytes) -> dict:
        cols = self.columns
        assert cols is not None
        mode_i = cols.index("mode") if "mode" in cols else -1
        num = [i for i in range(len(cols)) if i != mode_i]
        arr = np.loadtxt(io.BytesIO(data), delimiter=",", usecols=num, ndmin=2, dtype=float)
        out: dict = {cols[i]: arr[:, j] for j, i in enumerate(num)}
        if mode_i >= 0:
            out["mode"] = np.loadtxt(io.BytesIO(data), delimiter=",", usecols=[mode_i], dtype=str, ndmin=1)
        return out

    def _parse_rows(self, data: bytes) -> dict:
        cols = self.columns
        assert cols is not None
        rows = [ln.split(",") for ln in data.decode("utf-8", errors="replace").splitlines() if ln]
        out: dict = {}
        for i, name in enumerate(cols):
            vals = [r[i] if i < len(r) else "nan" for r in rows]
            out[name] = np.array(vals) if name == "mode" else np.array(vals, dtype=float)
        return out


@dataclass
class Soak:
    out: Path
    minutes: float  # [min wall] the longest the soak runs
    speed: float
    seed: int
    profile: str
    track_s: float
    mission_minutes: float | None = None  # [min sim] stop once the missions have flown this long
    mavlink_port: int = 15940
    zenoh_port: int = 17947
    session: Any = None  # the zenoh session of the sim clock and the fault key
    clock: Any = None    # companion.runtime.clock.SimClock on the current bridge
    objects: bool = False  # --objects: count live objects by type after each mission
    objects_base: dict | None = None
    objects_grown: dict | None = None
    rows: list = field(default_factory=list)
    keep_logs: set = field(default_factory=set)
    samples: list = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)
    stop: threading.Event = field(default_factory=threading.Event)

    # -- set up -------------------------------------------------------------------------------
    def run(self) -> dict:
        from slungload_core.config import CONFIG_DIR, load_config, profile_path, trajectory_path
        from slungload_tools.sitl import SitlOptions

        self.out.mkdir(parents=True, exist_ok=True)
        (self.out / "logs").mkdir(exist_ok=True)
        conf = self.out / "soak-track.toml"
        conf.write_text(SOAK_OVERLAY.format(track_s=self.track_s), encoding="utf-8")
        extra = (trajectory_path("circle"), conf)
        self.cfg = load_config([profile_path(self.profile), *extra], {"sim": {"seed": self.seed}})
        opts = SitlOptions(config_paths=extra, profile=self.profile, speed=self.speed, out_dir=self.out,
                           mavlink_remote_port=self.mavlink_port, mavlink_bind_port=self.mavlink_port + 40,
                           zenoh_port=self.zenoh_port, seed=self.seed,
                           bridge_args=("--params-file", str(CONFIG_DIR / "px4-offboard.params")))
        self._opts = opts
        self._cpus = sorted(os.sched_getaffinity(0))
        self._split = len(self._cpus) >= 2
        self.wall0 = time.monotonic()
        self.bridge_restarts, self.sim_done, self.lag_base = 0, 0.0, 0.0
        self.bridge_stops: list[dict] = []
        self.malloc_fixed = fix_malloc_thresholds()
        self.gcw = GcWatch()
        gc.callbacks.append(self.gcw)
        try:
            self._start_bridge()
            sampler = threading.Thread(target=self._sampler, name="soak-sampler", daemon=True)
            sampler.start()
            self._missions()
        finally:
            gc.callbacks.remove(self.gcw)
            self.stop.set()
            self.duration_s = time.monotonic() - self.wall0
            self._stop_bridge()
            if self._split:
                os.sched_setaffinity(0, set(self._cpus))
            self._write_csvs()
        summary = self.summary()
        (self.out / "summary.json").write_text(json.dumps(summary, indent=1, default=str), encoding="utf-8")
        try:
            self.figure()
        except Exception as exc:  # noqa: BLE001 - a figure must not hide the verdict
            say(f"figure failed: {exc}")
        return summary

    def _start_bridge(self) -> None:
        """A `sim-bridge run` (its n-th start: ``bridge<n>.log``, ``truth<n>/``), its sim clock
        on a zenoh session of this process; the lag and sim-time bases re-anchored."""
        from companion.mocap.zenoh_source import open_mocap_session
        from companion.runtime.clock import SimClock
        from slungload_tools.sitl import BridgeProcess, bridge_args

        n = self.bridge_restarts
        truth_dir = self.out / f"truth{n}"
        self.bridge = BridgeProcess(bridge_args(self._opts, truth_dir), self.out / f"bridge{n}.log",
                                    cpus={self._cpus[0]} if self._split else None)
        if self._split:
            os.sched_setaffinity(0, set(self._cpus[1:]))
        self.truth = TruthTail(truth_dir / "truth0.csv")
        say(self.bridge.wait_ready(30.0))
        self.session = open_mocap_session(connect=(f"tcp/127.0.0.1:{self.zenoh_port}",))
        self.clock = SimClock(self.session, speed=self.speed)
        self.fault_key = f"{self.cfg.bridge.namespace}/sim/fault"
        t_wait = time.monotonic() + 10.0
        while self.clock.ticks == 0 and time.monotonic() < t_wait:
            time.sleep(0.01)
        self.sim0, self.mono0 = self.clock(), time.monotonic()

    def _stop_bridge(self) -> None:
        if self.clock is not None:
            self.lag_base = self.lag()
            self.sim_done += self.clock() - self.sim0
            self.clock.close()
        if self.session is not None:
            self.session.close()
        self.clock = self.session = None
        code = self.bridge.stop(10.0)
        stop = self.bridge_stop_line(self.bridge.log_path)
        stop["exit_code"] = code
        self.bridge_stops.append(stop)

    def lag(self) -> float:
        """[s sim] the sim clock behind speed x wall time, summed over the bridges so far."""
        if self.clock is None:
            return self.lag_base
        return self.lag_base + self.speed * (time.monotonic() - self.mono0) - (self.clock() - self.sim0)

    def sim_total(self) -> float:
        return self.sim_done + (self.clock() - self.sim0 if self.clock is not None else 0.0)

    # -- the missions -------------------------------------------------------------------------
    def _missions(self) -> None:
        rng = np.random.default_rng(self.seed)
        deadline = self.wall0 + self.minutes * 60.0
        walls: list[float] = []
        stop_on: list[int] = []  # SIGINT/SIGTERM between missions (during one, fly() lands on them)
        old = {sig: signal.signal(sig, lambda signum, frame: stop_on.append(signum))
               for sig in (signal.SIGINT, signal.SIGTERM)}
        try:
            self._mission_loop(rng, deadline, walls, stop_on)
        finally:
            for sig, h in old.items():
                signal.signal(sig, h)

    def _mission_loop(self, rng, deadline: float, walls: list[float], stop_on: list[int]) -> None:
        k = 0
        while True:
            est = float(np.median(walls)) if walls else 0.0
            if time.monotonic() + est > deadline or not self.bridge.alive():
                break
            if stop_on or (self.rows and self.rows[-1]["exit"].endswith(("interrupted", "terminated"))):
                say("stopped by a signal")
                self.interrupted = True
                break
            fault = draw_fault(rng)
            t0 = time.monotonic()
            row = self._mission(k, fault)
            walls.append(time.monotonic() - t0)
            self.rows.append(row)
            self._write_csvs()  # as it goes: a killed soak keeps its rows
            say(f"mission {k:4d}  {row['wall_s'] / 60:6.2f} min  sim {row['sim_s']:8.1f} s  {row['exit'][:60]:60s}  "
                f"fault {row['fault'] or '-':38s} rmse {_cm(row['load_rmse_m'])}  step p99 {row['step_p99_ms']:.2f} ms  "
                f"lag {row['lag_s']:6.2f} s  self {row['self_anon_mb']:.0f} MB anon/{row['self_fds']} fds/"
                f"{row['self_threads']} thr  bridge {row['bridge_anon_mb']:.0f} MB/{row['bridge_fds']}/"
                f"{row['bridge_threads']}  load {row['loadavg']:.1f}")
            if row["exit_kind"] == "hung":
                break
            if self.mission_minutes is not None and self.sim_total() >= self.mission_minutes * 60.0:
                break
            k += 1
            if needs_fresh_bridge(self.rows):
                # the vehicle is not standing disarmed over a slack load: every later mission would
                # start from the wreck, so a fresh bridge (the companion process goes on)
                say(f"mission {k - 1} left the vehicle {row['exit_kind']} (tilt {row.get('tilt_deg', 0):.0f} deg): "
                    "restarting the sim-bridge")
                self._stop_bridge()
                self.bridge_restarts += 1
                self._start_bridge()
        if not self.bridge.alive():
            say(f"sim-bridge exited with code {self.bridge.proc.returncode} during the soak")

    def _mission(self, k: int, fault: dict | None) -> dict:
        from companion.runtime.app import fly

        clock = self.clock
        t_start = time.monotonic()
        lag_start = self.lag()
        hang_wall = max(120.0, 400.0 / self.speed)  # [s wall] a mission is ~60 s of sim time
        published: list[float] = []

        def on_phase(t: float, phase) -> None:
            if str(phase) == "track" and fault is not None and not published:
                msg = {k2: v for k2, v in fault.items() if k2 != "offset"}
                msg["start"] = float(t) + fault["offset"]
                self.session.put(self.fault_key, json.dumps(msg))
                published.append(float(t))

        def progress(msg: str) -> None:
            pass

        progress.on_phase = on_phase  # type: ignore[attr-defined]
        hung: list[str] = []

        def abort() -> str | None:
            if not self.bridge.alive():
                return f"sim-bridge exited with code {self.bridge.proc.returncode} mid-flight"
            if time.monotonic() - t_start > hang_wall:
                hung.append(f"hung: mission still flying after {hang_wall:.0f} s wall")
                return hung[0]
            return None

        watchdog = threading.Timer(3 * hang_wall, self._hang_dump, args=(k,))
        watchdog.daemon = True
        watchdog.start()
        log_path = self.out / "logs" / f"mission{k:04d}.mcap"
        self.session.put(f"{self.cfg.bridge.namespace}/sim/battery_swap", b"{}")  # a charged pack
        app = None
        try:
            app = fly(self.cfg, clock=clock, log_path=log_path, backend="pymavlink",
                      url=f"udpin:127.0.0.1:{self.mavlink_port}", profile=self.profile,
                      connect=(f"tcp/127.0.0.1:{self.zenoh_port}",), on_progress=progress, abort=abort)
            exit_text = hung[0] if hung else app.exit
        except Exception:  # noqa: BLE001 - a traceback is a finding, recorded, the soak goes on
            tb = traceback.format_exc()
            (self.out / f"traceback-mission{k:04d}.txt").write_text(tb, encoding="utf-8")
            exit_text = "traceback: " + tb.strip().splitlines()[-1]
        finally:
            watchdog.cancel()
        res = app.result if app is not None else None
        gc_max_ms, gc_full = self.gcw.take()  # the mission's own collections, before the soak's
        gc.collect()
        time.sleep(0.3)  # threads that were told to stop finish (the link's, zenoh's callbacks)
        if self.objects:
            self._count_objects(k)
        rmse, left_armed, tilt = self._judge(res)
        if left_armed and exit_kind(exit_text) not in BAD_EXITS:
            exit_text = "left armed: " + exit_text
        if res is not None:
            verdict = self._crash_verdict
            if verdict and not exit_text.startswith(("crashed:", "diverged:")):
                exit_text = f"{verdict} (companion: {exit_text})"
        timing = res.timing if res is not None else {}
        now = time.monotonic()
        sim_now = self.sim_total()
        lag = self.lag()
        s_rss, s_fds, s_thr, s_anon = proc_stats()
        b_rss, b_fds, b_thr, b_anon = proc_stats(self.bridge.proc.pid)
        py_blocks, m_used, m_free = heap_stats()
        arenas, pm_used = pymalloc_stats()
        s_anon_pre = s_anon
        if malloc_trim():  # the allocator's free pages go back, as between a service's jobs: module docstring
            s_anon = proc_stats()[3]
        self.gcw.take()
        stalls = sum(1 for e in (res.events if res is not None else ()) if e[1] == "loop_stall")
        if exit_kind(exit_text) not in ("completed", "vehicle_failsafe"):
            self.keep_logs.add(k)
        if k >= 3:  # keep the first, the last three and the flight log of every mission not completed
            old = self.out / "logs" / f"mission{k - 3:04d}.mcap"
            if k - 3 > 0 and k - 3 not in self.keep_logs and old.exists():
                old.unlink()
        return {"mission": k, "wall_s": round(now - self.wall0, 3), "sim_s": round(sim_now, 3),
                "mission_wall_s": round(now - t_start, 3), "exit": exit_text, "exit_kind": exit_kind(exit_text),
                "fault": fault_label(fault) if (fault is not None and published) else
                ("(not injected: no track) " + fault_label(fault) if fault is not None else ""),
                "load_rmse_m": rmse, "step_p50_ms": _ms(timing, "compute_s", "p50"),
                "step_p99_ms": _ms(timing, "compute_s", "p99"),
                "arrival_sent_p99_ms": _ms(timing, "arrival_to_send_s", "p99"),
                "period_p99_ms": _ms(timing, "period_s", "p99"),
                "lag_s": round(lag, 4), "mission_lag_s": round(lag - lag_start, 4),
                "self_rss_mb": round(s_rss, 2), "self_fds": s_fds, "self_threads": s_thr,
                "bridge_rss_mb": round(b_rss, 2), "bridge_fds": b_fds, "bridge_threads": b_thr,
                "self_anon_mb": round(s_anon, 2), "bridge_anon_mb": round(b_anon, 2),
                "self_anon_pre_trim_mb": round(s_anon_pre, 2), "gc_max_ms": round(gc_max_ms, 2), "gc_full": gc_full,
                "loop_stalls": stalls, "py_blocks": py_blocks, "pymalloc_arenas": arenas,
                "pymalloc_used_mb": round(pm_used, 3), "malloc_used_mb": round(m_used, 3), "malloc_free_mb": round(m_free, 3),
                "bridge": self.bridge_restarts, "tilt_deg": round(tilt, 1), "loadavg": os.getloadavg()[0],
                "py_threads": " ".join(sorted(t.name for t in threading.enumerate()))}

    _crash_verdict: str | None = None

    def _count_objects(self, k: int) -> None:
        """``--objects``: the live Python objects by type after mission k (gc.get_objects,
        ~0.5 s, between missions); the summary lists the types that grew most since the first
        mission after the warm-up (``objects_grown``)."""
        counts: dict[str, int] = {}
        big = []
        for o in gc.get_objects():
            t = type(o)
            if t in (dict, set, list, bytearray):
                n = sys.getsizeof(o)
                if n >= BIG_CONTAINER_B:
                    sample = list(o)[:3] if not isinstance(o, bytearray) else []
                    big.append((n, t.__name__, len(o), repr(sample)[:160]))
            name = f"{t.__dict__.get('__module__', getattr(t, '__module__', '?'))}.{t.__qualname__}"
            counts[name] = counts.get(name, 0) + 1
        if k == 3 or self.objects_base is None:
            self.objects_base = counts
        base = self.objects_base
        grown = sorted(((n - base.get(t, 0), t) for t, n in counts.items()), reverse=True)[:15]
        self.objects_grown = {"since_mission": 3, "at_mission": k, "total": sum(counts.values()),
                              "top": {t: d for d, t in grown if d > 0},
                              "big_containers": [f"{t} of {ln} ({n / 2**20:.2f} MB): {smp}" for n, t, ln, smp in sorted(big)[::-1][:8]]}
        if big:
            say(f"mission {k}: containers >= {BIG_CONTAINER_B // 1024} kB: " + "; ".join(
                f"{t}[{ln}] {n / 2**20:.2f} MB {smp[:80]}" for n, t, ln, smp in sorted(big)[::-1][:4]))

    def _judge(self, res) -> tuple[float | None, bool, float]:
        """(true load RMSE over the metric window [m] or None, the vehicle left armed, its final
        tilt [deg]) from this mission's new truth rows; sets ``_crash_verdict`` (a ground contact
        while carried)."""
        from companion.runtime.app import trajectory_of
        from slungload_tools.sitl import carry_windows, outage_windows, truth_metrics, truth_verdict

        self._crash_verdict = None
        truth = self.truth.read_new()
        if truth is None or not len(truth["t"]):
            return None, False, 0.0
        left_armed = bool(truth["armed"][-1])
        qx, qy = float(truth["q_x"][-1]), float(truth["q_y"][-1])
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (qx * qx + qy * qy)))))
        if res is None:
            return None, left_armed, tilt
        cfg = self.cfg
        windows = carry_windows(res.events, res.t_end)
        if cfg.world.ground:
            self._crash_verdict = truth_verdict(truth, windows, t_map_offset=0.0, ground_z_ned=cfg.world.ground_z_ned,
                                                landing_gear_m=cfg.world.landing_gear_height)
        if res.track_t0 is None or res.track_t1 is None:
            return None, left_armed, tilt
        excluded = outage_windows(res.outages, res.track_t0)[1] if res.outages else []
        m = truth_metrics(truth, trajectory_of(cfg), t_map_offset=0.0, track_t0=res.track_t0, track_t1=res.track_t1,
                          kind=cfg.trajectory.kind, cable_length=float(self.truth.meta.get("cable_length",
                                                                                         cfg.plant.cable.length)),
                          control=None, excluded=excluded)
        r = m.get("load_rmse_m")
        return (None if r is None or not math.isfinite(r) else float(r)), left_armed, tilt

    def _hang_dump(self, k: int) -> None:
        """A mission blocked past 3 x its limit (abort() is no longer even polled): stacks to
        ``hang.txt``, what there is written, exit 1."""
        with (self.out / "hang.txt").open("w", encoding="utf-8") as f:
            f.write(f"mission {k} blocked\n")
            faulthandler.dump_traceback(f, all_threads=True)
        self.rows.append({"mission": k, "wall_s": time.monotonic() - self.wall0, "exit": "hung: blocked",
                          "exit_kind": "hung"})
        say(f"mission {k} blocked: stacks in {self.out / 'hang.txt'}; stopping")
        try:
            self.stop.set()
            self._write_csvs()
            (self.out / "summary.json").write_text(json.dumps(self.summary(), indent=1, default=str),
                                                  encoding="utf-8")
        finally:
            self.bridge.stop(5.0)
            os._exit(1)

    def _sampler(self) -> None:
        while not self.stop.wait(SAMPLE_EVERY_S):
            now = time.monotonic()
            try:
                sim, lag = self.sim_total(), self.lag()
            except Exception:  # noqa: BLE001 - a bridge restarting right now: next sample
                continue
            s, b = proc_stats(), proc_stats(self.bridge.proc.pid)
            with self.lock:
                self.samples.append({"wall_s": round(now - self.wall0, 3), "sim_s": round(sim, 3),
                                     "lag_s": round(lag, 4),
                                     "self_rss_mb": round(s[0], 2), "self_fds": s[1], "self_threads": s[2],
                                     "self_anon_mb": round(s[3], 2), "bridge_anon_mb": round(b[3], 2),
                                     "bridge_rss_mb": round(b[0], 2), "bridge_fds": b[1], "bridge_threads": b[2],
                                     "loadavg": os.getloadavg()[0]})

    # -- output -------------------------------------------------------------------------------
    def _write_csvs(self) -> None:
        for name, cols, rows in (("soak.csv", MISSION_COLUMNS, self.rows), ("samples.csv", SAMPLE_COLUMNS, self.samples)):
            with (self.out / name).open("w", newline="", encoding="utf-8") as f:
                w = csv.DictWriter(f, fieldnames=list(cols), extrasaction="ignore")
                w.writeheader()
                with self.lock:
                    for r in rows:
                        w.writerow(r)

    @staticmethod
    def bridge_stop_line(path: Path) -> dict:
        """The bridge's stop line: sim time, wall time, max lag [ms] (and slips if it says)."""
        try:
            text = path.read_text(encoding="utf-8", errors="replace")
        except OSError:
            return {}
        for line in text.splitlines():
            if line.startswith("sim-bridge: stopped at"):
                d: dict = {"line": line}
                try:
                    d["sim_s"] = float(line.split("t = ")[1].split(" s")[0])
                    d["wall_s"] = float(line.split("after ")[1].split(" s")[0])
                    d["max_lag_ms"] = float(line.split("max lag ")[1].split(" ms")[0])
                except (IndexError, ValueError):
                    pass
                return d
        return {}

    def summary(self) -> dict:
        rows = [r for r in self.rows if "self_rss_mb" in r]
        kinds: dict[str, int] = {}
        for r in self.rows:
            kinds[r["exit_kind"]] = kinds.get(r["exit_kind"], 0) + 1
        bad = {k: v for k, v in kinds.items() if k in BAD_EXITS}
        faults: dict[str, int] = {}
        for r in rows:
            if r["fault"] and not r["fault"].startswith("("):
                kind = r["fault"].split("=")[0].split("@")[0]
                faults[kind] = faults.get(kind, 0) + 1
        warm = min(3, max(0, len(rows) - 2))  # the first missions load code and warm caches
        metrics: dict = {}
        grew: list[str] = []
        dur_h = getattr(self, "duration_s", 0.0) / 3600.0
        judged = [(f"{who}_{res}", floor, rows[warm:]) for who in ("self", "bridge") for res, floor in FLOORS.items()]
        judged += [(key, floor, [r for r in rows[warm:] if not _nan(r.get(key, math.nan))])  # in use: a leak shows
                   for key, floor in HEAP_FLOORS.items()]                                # here even where RSS hides it
        for key, floor, sel in judged:
            st = growth_stats([r["wall_s"] for r in sel], [r[key] for r in sel], dur_h)
            st["floor"] = floor
            st["grew"] = bool(st.get("growth") is not None and st["growth"] > floor
                              and st["growth"] > 3.0 * st["growth_se"])
            if sel:
                st["first"], st["last"] = sel[0][key], sel[-1][key]
            metrics[key] = st
            if st["grew"]:
                grew.append(f"{key} +{st['growth']:.3g} over the run (slope {st['slope_per_h']:.3g}/h ± "
                            f"{st['slope_se_per_h']:.3g}, floor {floor:g})")
        for key in ("self_rss_mb", "self_anon_pre_trim_mb", "bridge_rss_mb", "py_blocks", "pymalloc_arenas", "malloc_free_mb", "gc_max_ms", "loadavg", "step_p99_ms", "arrival_sent_p99_ms", "period_p99_ms", "lag_s", "mission_lag_s", "load_rmse_m"):
            sel = [r for r in rows[warm:] if r.get(key) is not None and not _nan(r[key])]
            metrics[key] = growth_stats([r["wall_s"] for r in sel], [r[key] for r in sel], dur_h)
        sim_span = self.sim_total()
        wall_span = getattr(self, "duration_s", time.monotonic() - self.wall0)
        verdict = []
        if bad:
            verdict.append("bad exits: " + ", ".join(f"{k} x{v}" for k, v in bad.items()))
        verdict += grew
        if getattr(self, "interrupted", False):
            verdict.append("interrupted by a signal (not a full run)")
        return {"missions": len(self.rows), "exits": kinds, "bad_exits": sum(bad.values()),
                "crashes": kinds.get("crashed", 0), "hangs": kinds.get("hung", 0), "tracebacks": kinds.get("traceback", 0),
                "faults_injected": faults, "duration_s": round(getattr(self, "duration_s", 0.0), 2),
                "speed": self.speed, "achieved_speed": round(sim_span / wall_span, 3) if wall_span > 0 else None,
                "sim_s": round(sim_span, 2), "mission_minutes": self.mission_minutes, "seed": self.seed, "profile": self.profile, "track_s": self.track_s,
                "warmup_missions": warm, "bridge_restarts": self.bridge_restarts, "bridge_stops": self.bridge_stops,
                "metrics": metrics,
                "growth_rule": "slope over the second half of the missions x duration > 3 x its standard error "
                               "and > the floor (MB / fds / threads)",
                "objects_grown": self.objects_grown,
                "interrupted": getattr(self, "interrupted", False), "verdict": verdict or ["ok"], "ok": not verdict}

    def figure(self) -> Path:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(5, 1, figsize=(9, 13), sharex=True)
        rows = [r for r in self.rows if "self_rss_mb" in r]
        smp = self.samples
        for ax, res, unit in zip(axes[:3], ("anon_mb", "fds", "threads"), ("anonymous RSS [MB]", "open fds", "threads"),
                                 strict=True):
            for who, colour in (("self", "C0"), ("bridge", "C1")):
                name = "companion" if who == "self" else "sim-bridge"
                ax.plot([s["wall_s"] / 60 for s in smp], [s[f"{who}_{res}"] for s in smp], colour, lw=0.8,
                        label=f"{name} (every {SAMPLE_EVERY_S:g} s)")
                ax.plot([r["wall_s"] / 60 for r in rows], [r[f"{who}_{res}"] for r in rows], colour + ".", ms=3,
                        label=f"{name} (after each mission)")
            if res == "anon_mb":
                for who, colour in (("self", "C0"), ("bridge", "C1")):
                    ax.plot([x["wall_s"] / 60 for x in smp], [x[f"{who}_rss_mb"] for x in smp], colour + "--", lw=0.6,
                            label=("companion" if who == "self" else "sim-bridge") + " VmRSS (with file pages)")
            ax.set_ylabel(unit)
            ax.legend(fontsize=7)
        axes[3].plot([r["wall_s"] / 60 for r in rows], [r["step_p99_ms"] for r in rows], "C0.", ms=3,
                     label="control step compute p99")
        axes[3].plot([r["wall_s"] / 60 for r in rows], [r["arrival_sent_p99_ms"] for r in rows], "C2.", ms=3,
                     label="mocap arrival -> sent p99")
        axes[3].set_ylabel("[ms wall]")
        axes[3].legend(fontsize=7)
        axes[4].plot([s["wall_s"] / 60 for s in smp], [s["lag_s"] for s in smp], "C3", lw=0.8,
                     label="sim clock behind speed x wall")
        axes[4].set_ylabel("lag [s sim]")
        load = axes[4].twinx()
        load.plot([x["wall_s"] / 60 for x in smp], [x["loadavg"] for x in smp], "0.6", lw=0.6)
        load.set_ylabel("load average (1 min, grey)")
        axes[4].set_xlabel("wall time [min]")
        axes[4].legend(fontsize=7)
        axes[0].set_title(f"soak: {len(self.rows)} missions at {self.speed:g}x, seed {self.seed}")
        fig.tight_layout()
        path = self.out / "figures" / "soak.png"
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path, dpi=90)
        plt.close(fig)
        return path


def growth_stats(t_s, y, dur_h: float) -> dict:
    """Least-squares slope of ``y`` against ``t_s`` [s wall] over the SECOND half of the points
    (per hour, with its standard error), its growth over ``dur_h`` hours, and the medians of
    the first and last quarters of all the points."""
    t = np.asarray(t_s, float) / 3600.0
    v = np.asarray(y, float)
    ok = np.isfinite(t) & np.isfinite(v)
    t, v = t[ok], v[ok]
    n = len(v)
    d: dict = {"n": int(n)}
    if n >= 4:
        q = max(1, n // 4)
        d["first_quarter_median"] = float(np.median(v[:q]))
        d["last_quarter_median"] = float(np.median(v[-q:]))
    th, vh = t[n // 2:], v[n // 2:]
    if len(vh) >= 3 and np.ptp(th) > 0:
        A = np.column_stack([th - th.mean(), np.ones(len(th))])
        coef, *_ = np.linalg.lstsq(A, vh, rcond=None)
        resid = vh - A @ coef
        s2 = float(resid @ resid) / max(1, len(vh) - 2)
        se = math.sqrt(s2 / float(((th - th.mean()) ** 2).sum()))
        d["slope_per_h"], d["slope_se_per_h"] = float(coef[0]), se
        d["growth"], d["growth_se"] = float(coef[0]) * dur_h, se * dur_h
    return d


def _ms(timing: dict, key: str, q: str) -> float:
    v = (timing or {}).get(key) or {}
    x = v.get(q)
    return round(float(x) * 1e3, 4) if x is not None else math.nan


def _cm(x) -> str:
    return "   -   " if x is None else f"{x * 100:5.2f} cm"


def _nan(x) -> bool:
    return isinstance(x, float) and not math.isfinite(x)


def say(msg: str) -> None:
    print(f"soak: {msg}", file=sys.stderr, flush=True)


def main(argv=None) -> int:
    """Speed: the default is ``DEFAULT_SPEED`` (10x): on a quiet 2-core machine the missions fly
    (the companion's 100 Hz loop is then 1 kHz wall beside the bridge's physics, each on its own
    core); under other load they starve (a 0.1 s wall stall is 1 s of sim time), so compare
    runs only on a quiet machine (BENCHMARKS.md "The soak")."""
    p = argparse.ArgumentParser(prog="python -m slungload_tools.soak", description=__doc__.split("\n\n")[0])
    p.add_argument("--minutes", type=float, default=60.0, help="wall minutes of missions (default 60)")
    p.add_argument("--mission-minutes", type=float, default=None, metavar="M",
                   help="stop once the missions have flown M minutes of sim time (e.g. 60: '1 h of missions')")
    p.add_argument("--speed", type=float, default=DEFAULT_SPEED, help=f"times real time (default {DEFAULT_SPEED:g})")
    p.add_argument("--seed", type=int, default=0, help="faults and the bridge's impairments (default 0)")
    p.add_argument("--out", type=Path, default=Path("out/soak"), help="output directory (default out/soak)")
    p.add_argument("--profile", default="paper-lab", help="simulation profile (configs/sim/; default paper-lab)")
    p.add_argument("--track-s", type=float, default=26.0, help="circle duration per mission [s sim] (default 26)")
    p.add_argument("--mavlink-port", type=int, default=15940, help="companion's MAVLink port (bridge sends here)")
    p.add_argument("--zenoh-port", type=int, default=17947, help="bridge's zenoh listen port")
    p.add_argument("--objects", action="store_true",
                   help="count the live Python objects by type after each mission (leak hunting; summary objects_grown)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    a = p.parse_args(argv)
    if not (a.minutes > 0 and math.isfinite(a.minutes)):
        p.error(f"--minutes: expected a positive number, got {a.minutes}")
    if a.mission_minutes is not None and not (a.mission_minutes > 0 and math.isfinite(a.mission_minutes)):
        p.error(f"--mission-minutes: expected a positive number, got {a.mission_minutes}")
    if not (0 < a.speed <= 20):
        p.error(f"--speed: expected 0 < speed <= 20, got {a.speed}")
    soak = Soak(out=a.out, minutes=a.minutes, speed=a.speed, seed=a.seed, profile=a.profile, track_s=a.track_s,
                mission_minutes=a.mission_minutes,
                mavlink_port=a.mavlink_port, zenoh_port=a.zenoh_port, objects=a.objects)
    limit = "" if a.mission_minutes is None else f" or {a.mission_minutes:g} min of missions (sim)"
    say(f"{a.minutes:g} min{limit} of missions at {a.speed:g}x ({a.profile}, {a.track_s:g} s circle, seed {a.seed}); "
        f"output in {a.out}")
    s = soak.run()
    say(f"{s['missions']} missions in {s['duration_s'] / 60:.1f} min at {s['achieved_speed']}x; exits {s['exits']}; "
        f"{'; '.join(s['verdict'])}")
    if a.json:
        print(json.dumps(s, default=str))
    return 0 if s["ok"] else 1


if __name__ == "__main__":
    sys.exit(main())
