"""Issue #9 item 4 through a real `sim-bridge` process: short mocap outages mid-circle are flown
through and the track completes -- a 0.5 s blackout of both bodies and a 2 s occlusion of the
load marker -- scored against the bridge's truth outside [fault start, fault end + 2 s]; the
JSON reports the outage and the RMS window it left out (DESIGN.md §9).

Issue #13 (a companion CPU-starvation stall): the blackout flight also stops the companion's
process (SIGSTOP, not the bridge) for 0.1 s of wall time 4 s into the track, 0.3 s of the
simulation at the suite's 3x: no setpoint goes out meanwhile and the vehicle holds the last
body rate. Before the fix the slung-load law ran away after it (tilt 45 deg, load off the
fence; companion.control.slungload's rate feedforward gate); now the track completes, the stall
is reported as an outage (``loop_stall``) and left out of the figures like one.

Suite time: the three outages are flown in ONE 32 s circle (the stall at 4 s of the track, the
blackout at 25 s, the occlusion at 31 s of the bridge's clock, each judged on its own slice of
the flight log's events), not one flight each: 1 flight instead of 2 (the track 6 s longer, so
the RMS window, t >= 20 s of the track, keeps about as many seconds outside the outages)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import threading
import time

import pytest

from tests.sitl.test_companion_sitl import SPEED, VENV_BIN, _events, _ports, landed_and_disarmed, sitl

pytestmark = [pytest.mark.sitl, pytest.mark.slow]

BAR = 0.030  # [m] load RMSE outside the outages and the 2 s after each
FAULT_T = 25.0  # [s] bridge (= companion, on the bridge's sim clock) time of the blackout
OCCLUSION_T = 31.0  # [s] bridge time of the load occlusion: after the blackout's 2 s re-join
DURATION = 32.0  # [s] of circle: the occlusion and its re-join end before the track's last 9 s
# sitl() port indices: MAVLink 14800 + 2 i (14870), zenoh 7480 + i (7515); unused elsewhere
PORTS = {"outages": 35}
STALL_AT = 4.0  # [s] of the track (progress line) when the blackout flight's companion is stopped
STALL_WALL_S = 0.1  # [s] wall time it stays stopped (x SPEED of the simulation)


def sitl_with_stall(tmp_path, i: int, at_track_s: float, stall_wall_s: float, *args: str,
                    timeout: float = 240.0) -> tuple[dict, subprocess.CompletedProcess, float]:
    """`sitl` as a Popen whose companion process is SIGSTOPped for ``stall_wall_s`` [s wall] once
    its progress line (every 0.1 s wall) shows the track at ``at_track_s``; returns (metrics,
    the finished process, the track time [s] the line showed at the stop)."""
    mav, zen = _ports(i)
    out = tmp_path / "out"
    cmd = [str(VENV_BIN / "companion"), "sitl", "--json", "--no-plots", "--speed", f"{SPEED:g}", "--out", str(out),
           "--mavlink-port", str(mav), "--zenoh-port", str(zen), *args]
    env = dict(os.environ, COMPANION_PROGRESS_S="0.1")
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
    err: list[str] = []
    stopped: list[float] = []

    def watch() -> None:
        assert p.stderr is not None
        for ln in p.stderr:
            err.append(ln)
            if stopped or "phase track" not in ln or " / " not in ln:
                continue
            tt = float(ln.split("t = ", 1)[1].split(" / ", 1)[0])
            if tt >= at_track_s:
                os.kill(p.pid, signal.SIGSTOP)
                time.sleep(stall_wall_s)
                os.kill(p.pid, signal.SIGCONT)
                stopped.append(tt)

    th = threading.Thread(target=watch, daemon=True)
    th.start()
    try:
        stdout, _ = p.communicate(timeout=timeout)
    finally:
        if p.poll() is None:
            p.kill()
    th.join(5.0)
    done = subprocess.CompletedProcess(cmd, p.returncode, stdout, "".join(err))
    lines = [ln for ln in stdout.splitlines() if ln.startswith("{")]
    assert lines, f"no metrics printed (exit {p.returncode}):\n{stdout[-2000:]}\n{done.stderr[-4000:]}"
    assert stopped, f"the track never reached {at_track_s} s:\n{done.stderr[-3000:]}"
    return json.loads(lines[-1]), done, stopped[0]


def fly_through(tmp_path, faults: list[tuple[str, float, float]], stall: bool = False):
    """A DURATION s circle with ``faults`` ((spec, bridge time, duration) each, in time order)
    mid-track (and with ``stall`` the companion stopped at STALL_AT): completed, landed and
    disarmed, each outage reported and excluded, both RMS figures within BAR; returns
    (metrics, flight-log events)."""
    args = ["--trajectory", "circle", "--duration", f"{DURATION:g}"]
    for spec, _, _ in faults:
        args += ["--fault", spec]
    if stall:
        m, p, tt = sitl_with_stall(tmp_path, PORTS["outages"], STALL_AT, STALL_WALL_S, *args)
    else:
        m, p = sitl(tmp_path, PORTS["outages"], *args)
    cm = {k: "-" if m.get(k) is None else f"{m[k] * 100:.2f}" for k in ("load_rmse_m", "load_rmse_track_m")}
    print(f"{[f for f, _, _ in faults]}: load RMSE {cm['load_rmse_m']} cm (window), {cm['load_rmse_track_m']} cm "
          f"(track), outages {m.get('outages')}, track start {m.get('track_start_s')}, exit {m['exit']}")
    assert m["exit"] == "completed" and p.returncode == 0, (m["exit"], p.stderr[-3000:])
    landed_and_disarmed(m)
    if stall:
        check_stall(m, tt)
    check_outages(m, [(at, d) for _, at, d in faults])
    assert m["load_rmse_m"] <= BAR and m["load_rmse_track_m"] <= BAR, m
    ev = _events(tmp_path / "out")
    return m, ev


def check_stall(m: dict, at_track_s: float) -> None:
    """The stall: the first outage, about where the progress line showed the stop and about as
    long as STALL_WALL_S x SPEED of the simulation (the process also misses the time it takes to
    stop and to catch up); left out of the figures with the 2 s after it. Removed from ``m``
    (outages, rmse_excluded) for `check_outage`."""
    o, ex = m["outages"].pop(0), m["rmse_excluded"].pop(0)
    assert at_track_s - 0.1 <= o[0] <= at_track_s + 1.0, (o, at_track_s)
    assert STALL_WALL_S * SPEED * 0.8 <= o[1] - o[0] <= STALL_WALL_S * SPEED + 0.5, o
    assert ex == [o[0], pytest.approx(o[1] + 2.0, abs=1e-6)]


def check_outages(m: dict, faults: list[tuple[float, float]]) -> None:
    """One outage per fault ((bridge time, duration) each, in order), where and as long as the
    fault, and its exclusion window [start, end + 2 s]."""
    assert len(m["outages"]) == len(faults), (m["outages"], faults)
    t0 = m["track_start_s"]
    for o, ex, (at, duration) in zip(m["outages"], m["rmse_excluded"], faults, strict=True):
        assert o[0] + t0 == pytest.approx(at, abs=0.03), (o, t0, at)  # the last frame before the fault
        assert o[1] - o[0] == pytest.approx(duration, abs=0.04), o
        assert ex == [o[0], pytest.approx(o[1] + 2.0, abs=1e-6)]


def test_a_blackout_a_load_occlusion_and_a_process_stall_mid_circle_are_flown_through(tmp_path):
    """A 0.5 s blackout of both bodies (the slung-load law coasts on the model), then a 2 s
    occlusion of the load marker (flown on the vehicle pose, no coast), and before both a 0.1 s
    wall stop of the companion's process 4 s into the track (issue #13): one flight, each
    outage's events judged on the slice of the log between its fault and the next one."""
    m, ev = fly_through(tmp_path, [(f"mocap_blackout@{FAULT_T:g}:0.5", FAULT_T, 0.5),
                                   (f"load_occlusion@{OCCLUSION_T:g}:2", OCCLUSION_T, 2.0)], stall=True)
    kinds = [k for _, k, _ in ev]
    # the blackout (and the stall before it): everything logged before the occlusion
    blackout = [k for t, k, _ in ev if t < OCCLUSION_T - 0.05]
    assert {"coast", "mocap_back", "reacquire", "rejoin", "loop_stall"} <= set(blackout), blackout
    assert kinds.count("loop_stall") == 1, [x for x in ev if x[1] == "loop_stall"]
    assert "mocap_lost" not in kinds and "land_request" not in kinds  # not the brake-and-land path
    phases = [x for _, k, x in ev if k == "phase"]
    assert "track -> coast" in phases and "reacquire -> track" in phases and "track -> goto_land" in phases
    assert not any("brake" in x for x in phases)
    assert m["counters"].get("level_steps", 0) == 0  # the slung-load law flew throughout
    # the occlusion: everything logged from it on -- re-acquired on the vehicle pose, no coast
    occlusion = [k for t, k, _ in ev if t >= OCCLUSION_T - 0.05]
    assert {"coast_load", "mocap_back", "reacquire", "rejoin"} <= set(occlusion), occlusion
    assert "coast" not in occlusion, occlusion
    assert m["counters"]["observer_vehicle_frames"] >= 150  # ~200 vehicle poses corrected the model meanwhile
