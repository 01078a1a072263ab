"""Fuzz runner for the parsers of outside input (issue #13 item 3).

    python tests/fuzz/run.py [--n 100000] [--seed S] [--json] [--list] [target ...]
    python3 dev.py fuzz [same arguments]

Each target is a module ``tests/fuzz/targets/<name>.py`` with ``NAME``, ``strategy()`` (a
hypothesis strategy of inputs: valid ones mutated, and raw bytes) and ``check(data) -> str``
(feeds one input to the real parser and returns ``"accepted"`` or ``"rejected: <reason>"``), and
optionally ``setup()`` / ``teardown()``.  The runner drives the strategy with hypothesis
(generate phase only: no shrinking, no example database, no deadline), counts every outcome by
reason, and records an exception that escapes ``check`` as a crash (its type, message and the
input's repr, the first 20 kept) without stopping the run.  The exit code is 1 if any target
crashed, else 0; the report (one block per target, or one JSON object with ``--json``) gives
inputs, crashes, inputs/s and the outcomes by reason.  A progress line goes to stderr every 5 s.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path
from types import ModuleType

from hypothesis import HealthCheck, Phase, given, seed, settings

TARGETS_DIR = Path(__file__).resolve().parent / "targets"
MAX_CRASHES_KEPT = 20


@dataclass
class Report:
    name: str
    inputs: int = 0
    crashes: int = 0
    seconds: float = 0.0
    outcomes: Counter = field(default_factory=Counter)
    crash_samples: list = field(default_factory=list)

    @property
    def rate(self) -> float:
        return self.inputs / self.seconds if self.seconds > 0 else 0.0

    def as_dict(self) -> dict:
        return {"target": self.name, "inputs": self.inputs, "crashes": self.crashes,
                "seconds": round(self.seconds, 2), "inputs_per_s": round(self.rate, 1),
                "outcomes": dict(sorted(self.outcomes.items())), "crash_samples": self.crash_samples}


def load_targets(names: list[str] | None = None) -> list[ModuleType]:
    """The target modules in tests/fuzz/targets (sorted by file name), or those named."""
    mods = []
    for path in sorted(TARGETS_DIR.glob("*.py")):
        if path.name.startswith("_"):
            continue
        spec = importlib.util.spec_from_file_location(f"fuzz_target_{path.stem}", path)
        assert spec is not None and spec.loader is not None
        mod = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(mod)
        for attr in ("NAME", "strategy", "check"):
            if not hasattr(mod, attr):
                raise SystemExit(f"fuzz: {path} has no {attr}")
        mods.append(mod)
    if names:
        known = {m.NAME: m for m in mods}
        unknown = [n for n in names if n not in known]
        if unknown:
            raise SystemExit(f"fuzz: unknown target(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
        mods = [known[n] for n in names]
    return mods


def run_target(mod: ModuleType, n: int, seed_value: int = 0, *, progress_s: float = 5.0,
               stream=sys.stderr) -> Report:
    """Drive ``mod.strategy()`` through ``mod.check`` for ``n`` inputs (hypothesis may stop
    earlier when the strategy's space is exhausted: ``inputs`` says how many ran)."""
    rep = Report(mod.NAME)
    if hasattr(mod, "setup"):
        mod.setup()
    t0 = last = time.monotonic()

    @seed(seed_value)
    @settings(max_examples=n, database=None, deadline=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck), print_blob=False)
    @given(mod.strategy())
    def drive(data) -> None:
        nonlocal last
        rep.inputs += 1
        try:
            outcome = mod.check(data)
        except Exception as exc:  # noqa: BLE001 - a crash is what we count, then go on
            rep.crashes += 1
            rep.outcomes["CRASH: " + type(exc).__name__] += 1
            if len(rep.crash_samples) < MAX_CRASHES_KEPT:
                rep.crash_samples.append({"error": f"{type(exc).__name__}: {exc}"[:500], "input": repr(data)[:2000],
                                          "where": traceback.format_exc(limit=-3)[-1500:]})
            return
        if not isinstance(outcome, str) or not (outcome == "accepted" or outcome.startswith("rejected")):
            rep.crashes += 1
            rep.outcomes["CRASH: bad outcome"] += 1
            if len(rep.crash_samples) < MAX_CRASHES_KEPT:
                rep.crash_samples.append({"error": f"check returned {outcome!r}", "input": repr(data)[:2000]})
            return
        rep.outcomes[outcome] += 1
        now = time.monotonic()
        if progress_s and now - last >= progress_s:
            last = now
            print(f"fuzz {mod.NAME}: {rep.inputs}/{n} inputs, {rep.crashes} crashes, "
                  f"{rep.inputs / (now - t0):.0f}/s", file=stream, flush=True)

    try:
        drive()
    finally:
        rep.seconds = time.monotonic() - t0
        if hasattr(mod, "teardown"):
            mod.teardown()
    return rep


def format_report(rep: Report) -> str:
    lines = [f"{rep.name}: {rep.inputs} inputs in {rep.seconds:.1f} s ({rep.rate:.0f}/s), {rep.crashes} crashes"]
    for reason, count in sorted(rep.outcomes.items(), key=lambda kv: -kv[1]):
        lines.append(f"  {count:8d}  {reason}")
    for c in rep.crash_samples[:5]:
        lines.append(f"  crash: {c['error']}\n    input: {c['input'][:300]}")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="fuzz", description=__doc__.split("\n\n")[0])
    ap.add_argument("targets", nargs="*", help="target names (default: all)")
    ap.add_argument("--n", type=int, default=100_000, help="inputs per target (default 100000)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="one JSON object on stdout")
    ap.add_argument("--list", action="store_true", help="list the targets and exit")
    args = ap.parse_args(argv)
    if args.n < 1:
        ap.error("--n must be >= 1")
    mods = load_targets(args.targets or None)
    if args.list:
        print("\n".join(m.NAME for m in mods))
        return 0
    reports = []
    for mod in mods:
        rep = run_target(mod, args.n, args.seed)
        reports.append(rep)
        if not args.json:
            print(format_report(rep), flush=True)
    if args.json:
        print(json.dumps({"n": args.n, "seed": args.seed, "targets": [r.as_dict() for r in reports]}))
    return 1 if any(r.crashes for r in reports) else 0


if __name__ == "__main__":
    sys.exit(main())
