"""Side-by-side speed of the in-process simulator: this tree against a base commit.

    python -m slungload_tools.bench_sim --base c5bbd58 --runs 5

Makes a git worktree of ``--base`` in a temporary directory (same venv, ``PYTHONPATH`` at the
worktree), then flies the 60 s paper-lab Lissajous (`--duration`) alternately on the base and
on this tree, each flight in a fresh process, ``--runs`` times each. Before the timed runs:
one flight of this tree with ``SLUNGLOAD_NO_JIT=1`` (the pure-Python reference; it must give
this tree's JIT results exactly) and one JIT flight after clearing numba's cache
(``__pycache__/*.nbi|*.nbc`` under the tree and the generated law's in
``slungload_core.jit.source_cache_dir()``: the cold compile, reported apart; that flight runs
with ``SLUNGLOAD_JIT_LAW=compile`` so the law is compiled once and the timed flights load it
from numba's cache, as every later flight of the same law does; slungload_tools.law_jit). Reports, per
side, the median and p90 of the flight's own ``wall_s`` (what ``companion sim`` reports), of
``cpu_s`` and of the whole process (interpreter start, imports, the JIT's cache load), the
ratios base/new, the load average before and after, and whether the metrics (all but the
timings) and every log column agree: JIT vs NO_JIT exactly, and base vs new (they may differ
only where the base's results differ from this tree's for reasons outside the JIT).
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from slungload_core import jit

ROOT = Path(__file__).resolve().parents[1]
TIMING = ("wall_s", "realtime_factor", "cpu_s")

# Runs in the tree under test (this one or the base worktree): the run_sim and config
# entry points moved between commits, so both locations are tried.
DRIVER = r'''
import hashlib, json, sys, time
t0 = time.perf_counter()
jit_on = False
if sys.argv[5] == "tools":
    from slungload_core.config import load_config, profile_path, trajectory_path
    from slungload_tools.sim import run_sim
    from slungload_core import jit
    jit_on = jit.ENABLED
else:  # before slungload_core / slungload_tools existed
    from companion.config import load_config, profile_path
    from companion.cli import trajectory_path
    from companion.runtime.sim import run_sim
import numpy as np
t_import = time.perf_counter() - t0
cfg = load_config([profile_path(sys.argv[2]), trajectory_path(sys.argv[3])],
                  {"trajectory": {"duration": float(sys.argv[4])}})
r = run_sim(cfg)
log = {k: hashlib.sha256(np.ascontiguousarray(v).tobytes()).hexdigest() + str(np.asarray(v).shape)
       for k, v in r.log.items() if k != "window_start"}
import companion, sim_bridge
sources = [m.__file__ for m in (companion, sim_bridge, sys.modules[run_sim.__module__])]
json.dump({"metrics": r.metrics, "log": log, "jit": jit_on, "import_s": t_import,
           "sources": sources}, open(sys.argv[1], "w"), default=str)
'''


def _flight(tree: Path, out: Path, args: argparse.Namespace, *, no_jit: bool = False,
            compile_law: bool = False) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("SLUNGLOAD_NO_JIT", "SLUNGLOAD_JIT_LAW")}
    env["PYTHONPATH"] = str(tree)
    if no_jit:
        env["SLUNGLOAD_NO_JIT"] = "1"
    if compile_law:  # slungload_tools.law_jit: compile the generated law if numba's cache lacks it
        env["SLUNGLOAD_JIT_LAW"] = "compile"
    t0 = time.perf_counter()
    layout = "tools" if (tree / "slungload_tools" / "sim.py").exists() else "runtime"
    subprocess.run([sys.executable, "-c", DRIVER, str(out), args.profile, args.trajectory, str(args.duration),
                    layout], cwd=tree, env=env, check=True)
    res = json.loads(out.read_text())
    res["process_s"] = time.perf_counter() - t0
    wrong = [s for s in res["sources"] if not s.startswith(str(tree))]
    if wrong:
        raise RuntimeError(f"bench_sim: the flight in {tree} imported {wrong}: PYTHONPATH did not win")
    return res


def _differences(a: dict, b: dict) -> list[str]:
    ma, mb = a["metrics"], b["metrics"]
    out = [f"metric {k}" for k in sorted(set(ma) | set(mb)) if k not in TIMING and ma.get(k) != mb.get(k)]
    return out + [f"log {k}" for k in sorted(set(a["log"]) | set(b["log"])) if a["log"].get(k) != b["log"].get(k)]


def _clear_jit_cache(tree: Path) -> int:
    n = 0
    for pattern in ("*.nbi", "*.nbc"):
        for f in tree.glob(f"**/__pycache__/{pattern}"):
            if ".venv" not in f.parts:
                f.unlink()
                n += 1
        for f in (jit.source_cache_dir() / "__pycache__").glob(f"slungload_law_*{pattern[1:]}"):  # the law's
            f.unlink()
            n += 1
    return n


def _stats(xs: list[float]) -> str:
    p90 = sorted(xs)[min(len(xs) - 1, int(round(0.9 * (len(xs) - 1))))]
    return f"median {statistics.median(xs):.3f} s, p90 {p90:.3f} s ({', '.join(f'{x:.2f}' for x in xs)})"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m slungload_tools.bench_sim", description=__doc__.split("\n\n")[0])
    ap.add_argument("--base", default="c5bbd58", help="commit to compare against (default c5bbd58)")
    ap.add_argument("--runs", type=int, default=5, help="timed flights per side (default 5)")
    ap.add_argument("--profile", default="paper-lab")
    ap.add_argument("--trajectory", default="lissajous")
    ap.add_argument("--duration", type=float, default=60.0, help="[s] flight length (default 60)")
    ap.add_argument("--with-no-jit", action="store_true",
                    help="also time this tree with SLUNGLOAD_NO_JIT=1 in each round (base, NO_JIT, new)")
    ap.add_argument("--json", type=Path, help="also write the raw results here")
    args = ap.parse_args(argv)
    tmp = Path(tempfile.mkdtemp(prefix="bench_sim_"))
    base_tree = tmp / "base"
    subprocess.run(["git", "worktree", "add", "--detach", str(base_tree), args.base], cwd=ROOT, check=True,
                   stdout=subprocess.DEVNULL)
    try:
        print(f"load average before: {os.getloadavg()}")
        ref = _flight(ROOT, tmp / "nojit.json", args, no_jit=True)
        cleared = _clear_jit_cache(ROOT)
        cold = _flight(ROOT, tmp / "cold.json", args, compile_law=True)
        print(f"NO_JIT reference flight: wall_s {ref['metrics']['wall_s']:.3f} s (jit {ref['jit']})")
        print(f"cold JIT flight ({cleared} cache files cleared first): wall_s {cold['metrics']['wall_s']:.3f} s, "
              f"process {cold['process_s']:.3f} s")
        d = _differences(ref, cold)
        print(f"JIT vs NO_JIT: {'identical (metrics but timings, every log column)' if not d else d}")
        base_runs, new_runs, ref_runs = [], [], []
        for i in range(args.runs):
            base_runs.append(_flight(base_tree, tmp / f"base{i}.json", args))
            if args.with_no_jit:
                ref_runs.append(_flight(ROOT, tmp / f"nojit{i}.json", args, no_jit=True))
            new_runs.append(_flight(ROOT, tmp / f"new{i}.json", args))
        for key in ("wall_s", "cpu_s", "process_s"):
            b, n, r = ([x["metrics"][key] if key != "process_s" else x[key] for x in runs]
                       for runs in (base_runs, new_runs, ref_runs))
            print(f"{key:10s} base   {_stats(b)}")
            if r:
                print(f"{key:10s} NO_JIT {_stats(r)}")
            print(f"{key:10s} new    {_stats(n)}")
            print(f"{key:10s} ratio base/new of the medians: {statistics.median(b) / statistics.median(n):.3f}"
                  + (f"; NO_JIT/new {statistics.median(r) / statistics.median(n):.3f}, "
                     f"base/NO_JIT {statistics.median(b) / statistics.median(r):.3f}" if r else ""))
        d = _differences(base_runs[0], new_runs[0])
        print(f"base vs new: {'identical (metrics but timings, every log column)' if not d else d}")
        d = _differences(base_runs[0], ref)
        print(f"base vs this tree's NO_JIT: {'identical' if not d else d}")
        print(f"load average after: {os.getloadavg()}")
        if args.json:
            args.json.write_text(json.dumps({"reference": ref, "cold": cold, "base": base_runs, "new": new_runs,
                                             "no_jit": ref_runs},
                                            default=str, indent=1))
    finally:
        subprocess.run(["git", "worktree", "remove", "--force", str(base_tree)], cwd=ROOT, check=False)
        shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
