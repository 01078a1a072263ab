"""The local engine: ``workers`` reused processes (forkserver children, the simulator preloaded),
each flying one case at a time with a deadline; and ``fly_case``, the one function that flies a
case, in these processes and on a Dask worker alike (slungload_tools.sweep.dask_engine).

A ``ThreadPoolExecutor`` of ``workers`` threads (the library's futures, no scheduler of ours)
gives each thread one process of its own; the thread sends it a case down a pipe and waits for
the answer.  The case stops itself at its deadline (``fly_case``: a check in the sim loop) and is
recorded as ``timeout``; a case that raises as ``error: <Type>: <msg>``; the process stays and
flies the thread's next case.  Only a process that dies (a segfault, ``os._exit``, an OOM kill)
or does not answer by the deadline plus a grace (``hard_deadline_s``: stuck outside the sim
loop) is killed, its case recorded, and a new process started for the thread's next case; the
other threads' cases never notice.  Reusing the processes saves, per case, the fork, the
interpreter's start and exit and the first-call costs: 16 hovers of 12 s on 1 worker, the sweep's
wall less the flights' (run_sim's own timer) fell from 157-175 ms a case to 12 ms, plus one start
of ≈ 0.5 s per sweep (the forkserver's imports, each worker's first case)."""

from __future__ import annotations

import gc
import multiprocessing as mp
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_PRELOAD = ["slungload_core.config", "slungload_tools.sim"]

Layers = list[tuple[str, dict[str, Any]]]  # (source, TOML tables): slungload_core.config.load_config_layers


@dataclass
class Outcome:
    """A finished case: ``exit`` (the flight's, or ``timeout`` / ``error: ...``), its §8
    metrics (empty without a flight), ``wall_s`` [s] (the case's start to its answer, in the
    process that flew it) and ``error``."""

    case_id: str
    exit: str
    metrics: dict[str, Any]
    wall_s: float
    error: str


class CaseTimeout(Exception):
    """Raised in the sim loop of a case past its deadline."""


def fly_case(case_id: str, layers: Layers, overrides: Mapping[str, Mapping[str, object]], profile: str,
             timeout_s: float) -> Outcome:
    """Load the layered config from its contents, fly it with ``run_sim``, stop it at
    ``timeout_s`` [s] of wall time (checked at each ``run_sim`` progress call: every 5 s of
    simulated time); never raises: any failure of the case is its outcome."""
    t0 = time.perf_counter()
    deadline = t0 + timeout_s

    def check(_t: float, _duration: float) -> None:
        if time.perf_counter() > deadline:
            raise CaseTimeout

    try:
        from slungload_core.config import load_config_layers
        from slungload_tools.sim import run_sim

        res = run_sim(load_config_layers(layers, overrides), profile=profile, progress=check)
        return Outcome(case_id, res.exit, dict(res.metrics), time.perf_counter() - t0, "")
    except CaseTimeout:
        wall = time.perf_counter() - t0
        return Outcome(case_id, "timeout", {}, wall, f"over its {timeout_s:g} s deadline; stopped at {wall:.1f} s")
    except BaseException as exc:  # noqa: BLE001 - any failure of the case is its result
        msg = f"error: {type(exc).__name__}: {exc}"
        return Outcome(case_id, msg, {}, time.perf_counter() - t0, msg)


def read_layers(paths: Sequence[Path], cache: dict[Path, Any] | None = None) -> Layers:
    """The files' contents for ``fly_case`` (``cache``: files already read, the sweep's shared
    base configs).  A missing or broken file raises ConfigError naming it."""
    from slungload_core.config import read_layer

    out: Layers = []
    for p in paths:
        if cache is not None and p in cache:
            data = cache[p]
        else:
            data = read_layer(p)
            if cache is not None:
                cache[p] = data
        out.append((str(p), data))
    return out


def hard_deadline_s(timeout_s: float) -> float:
    """When a case that did not stop itself is killed [s]: ``timeout_s`` plus a grace for the
    sim loop's check (every 5 s of simulated time, the first after run_sim's preflight of the
    whole plan) and a loaded machine."""
    return timeout_s + 5.0 + 0.1 * timeout_s


FULL_GC_EVERY = 50  # cases between two full collections in a worker process


def _serve(conn) -> None:
    """A worker process: fly each case received until the pipe closes.

    Before a case the worker freezes its heap (``gc.freeze``), so run_sim's ``gc.collect``
    (companion.runtime.gcmode.loop_gc) scans nothing instead of the whole heap of the imported
    modules (≈ 30-50 ms a case here); a finished case leaves no cyclic garbage (``gc.collect()``
    after one finds 0 objects), and every ``FULL_GC_EVERY``-th case collects in full anyway."""
    n = 0
    while True:
        try:
            args = conn.recv()
        except (EOFError, OSError):
            return
        if n % FULL_GC_EVERY:
            gc.freeze()
        n += 1
        conn.send(fly_case(*args))


def _context():
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


POLL_S = 0.25  # [s] a waiting thread looks at the sweep's stop event this often


class _Worker:
    """One reused process and its pipe; started on first use and after a kill.  ``stop``: set
    when the sweep is interrupted; a thread waiting for its case's answer then kills the
    process and returns at once (it does not rely on the pipe's EOF reaching it)."""

    def __init__(self, ctx, stop: threading.Event | None = None) -> None:
        self.ctx = ctx
        self.stop = stop or threading.Event()
        self.proc: Any = None
        self.conn: Any = None

    def _start(self) -> None:
        self.conn, child = self.ctx.Pipe(duplex=True)
        self.proc = self.ctx.Process(target=_serve, args=(child,), daemon=True)
        self.proc.start()
        child.close()

    def run(self, case_id: str, layers: Layers, overrides: dict, profile: str, timeout_s: float) -> Outcome:
        t0 = time.perf_counter()
        if self.proc is None:
            self._start()
        try:
            self.conn.send((case_id, layers, overrides, profile, timeout_s))
            end = time.monotonic() + hard_deadline_s(timeout_s)
            while not self.conn.poll(max(0.0, min(POLL_S, end - time.monotonic()))):
                if self.stop.is_set():
                    self.kill()
                    return Outcome(case_id, "error: interrupted", {}, time.perf_counter() - t0, "error: interrupted")
                if time.monotonic() >= end:
                    break
            else:
                return self.conn.recv()
            self.kill()
            return Outcome(case_id, "timeout", {}, time.perf_counter() - t0,
                           f"no answer within {hard_deadline_s(timeout_s):g} s; killed")
        except (EOFError, OSError):  # the process died without an answer (or was killed: Ctrl-C)
            code = self.kill()
            return Outcome(case_id, f"error: died with exit code {code}", {}, time.perf_counter() - t0,
                           f"error: died with exit code {code}")

    def kill(self) -> int | None:
        """Kill the process (if any); the next case starts a new one.  Returns its exit code."""
        proc, conn, self.proc, self.conn = self.proc, self.conn, None, None
        if proc is None:
            return None
        if proc.is_alive():
            proc.kill()
        proc.join(5.0)
        conn.close()
        return proc.exitcode


@dataclass
class Job:
    """What a case needs: its config layers, the overrides applied last, and its deadline [s]."""

    case_id: str
    paths: list[Path]
    overrides: dict
    timeout_s: float


def run_local(jobs: Sequence[Job], *, profile: str, workers: int,
              on_done: Callable[[Outcome], None]) -> None:
    """Fly ``jobs`` on ``workers`` processes at a time; ``on_done`` (in this process, one call at
    a time) gets each outcome as it finishes.  Interrupted (Ctrl-C), it cancels the cases not
    started, kills the running ones (their outcomes are dropped: ``--resume`` flies them) and
    re-raises."""
    if not jobs:
        return
    ctx = _context()
    local = threading.local()
    made: list[_Worker] = []
    lock = threading.Lock()
    stop = threading.Event()
    cache: dict[Path, Any] = {}

    def run(job: Job) -> Outcome:
        w = getattr(local, "worker", None)
        if w is None:
            w = local.worker = _Worker(ctx, stop)
            with lock:
                made.append(w)
        try:
            with lock:
                layers = read_layers(job.paths, cache)
        except Exception as exc:  # noqa: BLE001 - a case file gone since the spec was checked
            msg = f"error: {type(exc).__name__}: {exc}"
            return Outcome(job.case_id, msg, {}, 0.0, msg)
        return w.run(job.case_id, layers, job.overrides, profile, job.timeout_s)

    try:
        with ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="sweep") as pool:
            futs = [pool.submit(run, j) for j in jobs]
            try:
                for f in as_completed(futs):
                    on_done(f.result())
            except BaseException:
                stop.set()  # the waiting threads kill their processes and return within POLL_S
                for f in futs:
                    f.cancel()
                with lock:
                    for w in made:
                        proc = w.proc
                        if proc is not None and proc.is_alive():
                            proc.kill()
                raise
    finally:
        for w in made:
            w.kill()
