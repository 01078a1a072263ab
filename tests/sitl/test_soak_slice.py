"""Issue #13 item 6: a 2-minute slice of the soak as a real process (`python -m
slungload_tools.soak --mission-minutes 2 --speed 10 --json`): one sim-bridge, one companion
flying missions with the soak's random faults until they have flown 2 minutes (sim time) at
10x, the issue's "1 h of missions at 10x" cut to 2 minutes (`dev.py soak` flies the hour and
more). The summary must show the missions flown, none crashed, hung or raising, the companion's
threads and open files back at their level after each mission, and its anonymous memory within
a generous bound."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

MISSION_MINUTES = 2.0  # [min sim] of missions: two 26 s circles with take-off and landing (~60 s each)
SPEED = 10.0  # the soak's own speed (issue #13: 1 h of missions at 10x)
WALL_CAP_MIN = 3.0  # [min wall] --minutes: the slice takes ~15-25 s at 10x on the 2-core machine
ANON_MB = 20.0  # generous: the first missions still load code and fill caches


@pytest.mark.timeout(300)
def test_two_minute_soak_slice_flies_missions_without_crash_or_leak(tmp_path):
    out = tmp_path / "soak"
    cmd = [sys.executable, "-m", "slungload_tools.soak", "--minutes", f"{WALL_CAP_MIN:g}",
           "--mission-minutes", f"{MISSION_MINUTES:g}", "--speed", f"{SPEED:g}", "--json", "--out", str(out),
           "--mavlink-port", "15960", "--zenoh-port", "17967"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=280)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no summary (exit {p.returncode}):\n{p.stderr[-4000:]}"
    s = json.loads(lines[-1])
    print(f"soak slice: {s['missions']} missions, exits {s['exits']}, faults {s['faults_injected']}, "
          f"{s['achieved_speed']}x")  # pytest -rP
    assert s["sim_s"] >= MISSION_MINUTES * 60.0 and s["missions"] >= 2, (s["sim_s"], s["exits"])
    assert s["crashes"] == 0 and s["hangs"] == 0 and s["tracebacks"] == 0, (s["exits"], p.stderr[-3000:])
    assert s["bad_exits"] == 0, s["exits"]
    # seed 0: the second mission has a 1.7 s load occlusion in its track, flown through (coast)
    assert s["faults_injected"], "no fault reached a track"
    assert s["exits"].get("completed", 0) >= s["missions"] - 1, s["exits"]
    assert s["bridge_restarts"] == 0, (s["bridge_restarts"], s["exits"])
    assert s["duration_s"] <= WALL_CAP_MIN * 60.0, s["duration_s"]
    rows = list(__import__("csv").DictReader((out / "soak.csv").open(encoding="utf-8")))
    flown = [r for r in rows if r.get("self_threads")]
    first, last = flown[0], flown[-1]
    # the bridge's zenoh runtime starts and reaps worker threads on demand: 12-15 with no trend
    # over the hour at 10x (587 missions, slope -0.49 +- 0.27 /h; BENCHMARKS.md), so 12 -> 14
    # between two missions is its noise (one fresh-clone CI in two saw it), not a leak
    for key, noise in (("self_threads", 1), ("self_fds", 1), ("bridge_threads", 3), ("bridge_fds", 1)):
        assert abs(int(last[key]) - int(first[key])) <= noise, (key, [r[key] for r in flown])
    grew = float(last["self_anon_mb"]) - float(first["self_anon_mb"])
    assert grew < ANON_MB, [r["self_anon_mb"] for r in flown]
    assert (out / "figures" / "soak.png").stat().st_size > 10_000
    samples = (out / "samples.csv").read_text(encoding="utf-8").count("\n") - 1  # a sample every 10 s wall
    assert samples >= int(s["duration_s"] // 10.0) - 1, (samples, s["duration_s"])
