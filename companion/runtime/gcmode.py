"""Garbage-collector settings for the control loops.

The control step allocates thousands of small acyclic objects (jet nodes and tuples) that
reference counting frees at once; the default gen-0 threshold (700 allocations) then wakes the
cyclic collector every few steps for nothing, which shows as a fat p90/p99 in step times. The
loops raise the threshold while they run and restore it afterwards. Nothing is disabled: a
real cycle is still collected, just less often.
"""

from __future__ import annotations

import contextlib
import gc

LOOP_GEN0_THRESHOLD = 100_000


@contextlib.contextmanager
def loop_gc():
    """Collect once, freeze everything that exists (``gc.freeze``: the startup heap — modules,
    zenoh/MAVSDK/pymavlink objects — is never scanned again, so a rare full collection stays
    short instead of stalling the loop for tens of milliseconds), raise the gen-0 threshold."""
    old = gc.get_threshold()
    gc.collect()
    gc.freeze()
    gc.set_threshold(LOOP_GEN0_THRESHOLD, old[1], old[2])
    try:
        yield
    finally:
        gc.set_threshold(*old)
        gc.unfreeze()
