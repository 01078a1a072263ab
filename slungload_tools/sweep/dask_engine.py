"""The Dask engine (``companion sweep --dask tcp://HOST:PORT``): the same cases on an existing
Dask distributed cluster, through ``dask.distributed.Client`` (the library's futures, its
rescheduling of a lost worker's tasks and its cancellation; no scheduler of ours).

Each case is one ``client.submit(fly_case, ...)``, ``pure=False``: the function the local
engine's processes run (slungload_tools.sweep.engine.fly_case), given the config's contents
(each layer's TOML tables, read here), never paths, so a worker without the spec's files flies
it; the workers need only the package installed.  The case stops itself at its deadline (a
check in the sim loop, which works on a worker's thread where no signal can reach it) and is
recorded as ``timeout``; a case that raises is recorded with its error; a task whose worker died
is rescheduled by the scheduler (``distributed.scheduler.allowed-failures``) and, failing that,
recorded as ``error: KilledWorker: ...``.  Outcomes reach ``on_done`` as they finish
(``as_completed``); Ctrl-C cancels the futures (a case already flying on a worker's thread runs
on until it ends or meets its deadline: Dask cannot stop a thread)."""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from slungload_tools.sweep.engine import Job, Outcome, fly_case, read_layers

EXTRA = "cluster"  # pyproject.toml's extra with dask[distributed]
CONNECT_TIMEOUT_S = 10.0  # [s] to reach the scheduler


class DaskUnavailable(RuntimeError):
    """dask.distributed is not installed, or the scheduler cannot be reached; the message says which."""


def dask_missing() -> str | None:
    """None when dask.distributed imports, else the one-line error naming the extra."""
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        return f"--dask needs dask.distributed ({exc}); install it with: pip install 'slungload-companion[{EXTRA}]'"
    return None


def run_dask(jobs: Sequence[Job], *, address: str, profile: str, on_done: Callable[[Outcome], None]) -> None:
    """Fly ``jobs`` on the Dask cluster whose scheduler is at ``address``; ``on_done`` (in this
    process, one call at a time) gets each outcome as it finishes.  Raises DaskUnavailable
    before any case when dask is missing or the scheduler does not answer; interrupted, cancels
    the futures and re-raises."""
    why = dask_missing()
    if why is not None:
        raise DaskUnavailable(why)
    from distributed import Client, as_completed

    if not jobs:
        return
    try:
        client = Client(address, timeout=CONNECT_TIMEOUT_S, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise DaskUnavailable(f"--dask {address}: cannot reach the scheduler ({type(exc).__name__}: {exc})") from None
    try:
        cache: dict[Path, Any] = {}
        by_key = {}
        futs = []
        for j in jobs:
            try:
                layers = read_layers(j.paths, cache)
            except Exception as exc:  # noqa: BLE001 - a case file gone since the spec was checked
                msg = f"error: {type(exc).__name__}: {exc}"
                on_done(Outcome(j.case_id, msg, {}, 0.0, msg))
                continue
            f = client.submit(fly_case, j.case_id, layers, j.overrides, profile, j.timeout_s,
                              pure=False, key=f"sweep-{j.case_id}-{time.time_ns()}")
            by_key[f.key] = j.case_id
            futs.append(f)
        try:
            for f in as_completed(futs, loop=client.loop):
                if f.status == "finished":
                    on_done(f.result())
                else:  # the task itself failed: its worker was lost too often, or it could not run
                    why = f.exception()
                    msg = f"error: {type(why).__name__}: {why}"
                    on_done(Outcome(by_key[f.key], msg, {}, math.nan, msg))
        except BaseException:
            client.cancel(futs)
            raise
    finally:
        client.close()
