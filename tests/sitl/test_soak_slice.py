"""Issue #13 item 6: a 2-minute slice of the soak (`python -m slungload_tools.soak --minutes 2
--json`) as a real process: one sim-bridge, one companion flying mission after mission with
random faults; the summary must show missions flown, none crashed, hung or raising, and the
companion's threads and open files back at their level after every mission (no per-mission
leak), its anonymous memory not growing beyond a generous bound."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

MINUTES = 2.0
SPEED = 10.0  # the soak's own speed (issue #13: 1 h of missions at 10x)
MIN_MISSIONS = 8  # ~6 s wall per mission at 10x on a quiet 2-core machine (about 20 in 2 min)
ANON_MB_PER_MIN = 10.0  # generous: the first missions still load code and fill caches


@pytest.mark.timeout(300)
def test_two_minute_soak_slice_flies_missions_without_crash_or_leak(tmp_path):
    out = tmp_path / "soak"
    cmd = [sys.executable, "-m", "slungload_tools.soak", "--minutes", f"{MINUTES:g}", "--speed", f"{SPEED:g}", "--json",
           "--out", str(out),
           "--mavlink-port", "15960", "--zenoh-port", "17967"]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=280)
    lines = [ln for ln in p.stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no summary (exit {p.returncode}):\n{p.stderr[-4000:]}"
    s = json.loads(lines[-1])
    print(f"soak slice: {s['missions']} missions, exits {s['exits']}, faults {s['faults_injected']}, "
          f"{s['achieved_speed']}x")  # pytest -rP
    assert s["missions"] >= MIN_MISSIONS, s["exits"]
    assert s["crashes"] == 0 and s["hangs"] == 0 and s["tracebacks"] == 0, (s["exits"], p.stderr[-3000:])
    assert s["bad_exits"] == 0, s["exits"]
    # the faults' legitimate endings (a failsafe landing, landed early) and a refusal happen; most
    # missions fly their circle to the end, on one bridge (battery swaps, take-off beside the load)
    assert s["exits"].get("completed", 0) >= 0.6 * s["missions"], s["exits"]
    assert s["bridge_restarts"] <= 1, (s["bridge_restarts"], s["exits"])
    assert s["duration_s"] <= MINUTES * 60 + 30, s["duration_s"]
    assert s["faults_injected"], "no fault reached a track"
    rows = list(__import__("csv").DictReader((out / "soak.csv").open(encoding="utf-8")))
    flown = [r for r in rows if r.get("self_threads")]
    warm = flown[s["warmup_missions"]:] if len(flown) > s["warmup_missions"] + 1 else flown[1:]
    first, last = warm[0], warm[-1]
    for key in ("self_threads", "self_fds"):
        assert abs(int(last[key]) - int(first[key])) <= 1, (key, [r[key] for r in flown])
    grew = float(last["self_anon_mb"]) - float(first["self_anon_mb"])
    assert grew < ANON_MB_PER_MIN * MINUTES, [r["self_anon_mb"] for r in flown]
    assert (out / "figures" / "soak.png").stat().st_size > 10_000
    assert (out / "samples.csv").read_text(encoding="utf-8").count("\n") >= 1 + int(MINUTES * 60 / 10) - 2
