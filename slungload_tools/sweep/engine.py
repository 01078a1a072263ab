"""The local engine: each case flown in its own process (forkserver, the simulator preloaded)
with a wall deadline, at most ``workers`` at once.

A ``ThreadPoolExecutor`` of ``workers`` threads (the library's futures, no scheduler of ours)
each starts one ``multiprocessing`` Process per case and waits for its answer until the
deadline; a case over it is killed (SIGKILL) and recorded as ``timeout``, a case that raises
as ``error: <Type>: <msg>``, and the sweep goes on.  A forked child of the preloaded
forkserver starts in milliseconds, so the per-case process costs little."""

from __future__ import annotations

import multiprocessing as mp
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Any

_PRELOAD = ["slungload_core.config", "slungload_tools.sim"]


@dataclass
class Outcome:
    """A finished case: ``exit`` (the flight's, or ``timeout`` / ``error: ...``), its §8
    metrics (empty without a flight), ``wall_s`` [s] (process start to answer) and ``error``."""

    case_id: str
    exit: str
    metrics: dict[str, Any]
    wall_s: float
    error: str


def _child(conn, paths: list[str], overrides: dict, profile: str) -> None:
    """In the case's process: load the layered config, fly it, send back the metrics."""
    try:
        from slungload_core.config import load_config
        from slungload_tools.sim import run_sim

        cfg = load_config([Path(p) for p in paths], overrides)
        res = run_sim(cfg, profile=profile)
        conn.send(("ok", res.exit, dict(res.metrics)))
    except BaseException as exc:  # noqa: BLE001 - any failure of the case is its result
        conn.send(("error", f"error: {type(exc).__name__}: {exc}", {}))
    finally:
        conn.close()


def _context():
    ctx = mp.get_context("forkserver")
    ctx.set_forkserver_preload(_PRELOAD)
    return ctx


def run_case(ctx, case_id: str, paths: Sequence[Path], overrides: dict, profile: str, timeout_s: float,
             live: set | None = None) -> Outcome:
    """Fly one case in a new process; kill it at ``timeout_s`` [s] of wall time.  ``live``: a set
    the running process is kept in (so an interrupted sweep can kill it)."""
    t0 = time.perf_counter()
    recv, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_child, args=(send, [str(p) for p in paths], overrides, profile), daemon=True)
    proc.start()
    if live is not None:
        live.add(proc)
    send.close()
    try:
        if recv.poll(timeout_s):
            try:
                status, exit_, metrics = recv.recv()
            except EOFError:  # the child died without an answer (a segfault, os._exit, OOM kill)
                proc.join(5.0)
                status, exit_, metrics = "error", f"error: died with exit code {proc.exitcode}", {}
            err = exit_ if status == "error" else ""
            return Outcome(case_id, exit_, metrics, time.perf_counter() - t0, err)
        return Outcome(case_id, "timeout", {}, time.perf_counter() - t0, f"no answer within {timeout_s:g} s; killed")
    finally:
        recv.close()
        if proc.is_alive():
            proc.kill()
        proc.join(5.0)
        if live is not None:
            live.discard(proc)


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
    live: set = set()
    with ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="sweep") as pool:
        futs = [pool.submit(run_case, ctx, j.case_id, j.paths, j.overrides, profile, j.timeout_s, live)
                for j in jobs]
        try:
            for f in as_completed(futs):
                on_done(f.result())
        except BaseException:
            for f in futs:
                f.cancel()
            for proc in list(live):
                proc.kill()
            raise
