"""A short slice of every fuzz target (issue #13 item 3; the long runs are `python3 dev.py fuzz`,
≥ 10⁵ inputs per target, figures in BENCHMARKS.md): 0 crashes, and both outcomes seen, so a
target whose inputs never reach the parser (all rejected) or never get refused fails here."""

from __future__ import annotations

import importlib.util
import os
import sys
import types
from pathlib import Path

import pytest
from hypothesis import strategies as st

HERE = Path(__file__).resolve().parent
_spec = importlib.util.spec_from_file_location("fuzz_run", HERE / "run.py")
assert _spec is not None and _spec.loader is not None
fuzz_run = importlib.util.module_from_spec(_spec)
sys.modules["fuzz_run"] = fuzz_run
_spec.loader.exec_module(fuzz_run)

SLICE_N = int(os.environ.get("FUZZ_SLICE_N", "400"))
TARGETS = fuzz_run.load_targets()


@pytest.mark.parametrize("mod", TARGETS, ids=[m.NAME for m in TARGETS])
def test_fuzz_slice(mod):
    rep = fuzz_run.run_target(mod, SLICE_N, seed_value=1, progress_s=0)
    assert rep.crashes == 0, fuzz_run.format_report(rep)
    assert rep.inputs >= min(SLICE_N, 100), rep.inputs
    accepted = rep.outcomes.get("accepted", 0)
    rejected = sum(v for k, v in rep.outcomes.items() if k.startswith("rejected"))
    assert accepted > 0 and rejected > 0, fuzz_run.format_report(rep)


def test_runner_counts_crashes_and_goes_on():
    """The runner itself: a check that raises on some inputs is counted, not fatal."""
    def check(x: int) -> str:
        _ = 1 // (x % 7)
        return "accepted" if x % 2 else "rejected: even"

    mod = types.SimpleNamespace(NAME="toy", strategy=lambda: st.integers(0, 1000), check=check)
    rep = fuzz_run.run_target(mod, 300, progress_s=0)
    assert rep.inputs == 300
    assert 0 < rep.crashes < rep.inputs
    assert rep.outcomes["CRASH: ZeroDivisionError"] == rep.crashes
    assert rep.outcomes["accepted"] > 0 and rep.outcomes["rejected: even"] > 0
    assert "ZeroDivisionError" in rep.crash_samples[0]["error"]
