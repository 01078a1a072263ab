"""Issue #9 item 4 through a real `sim-bridge` process: short mocap outages mid-circle are flown
through and the track completes -- a 0.5 s blackout of both bodies and a 2 s occlusion of the
load marker -- scored against the bridge's truth outside [fault start, fault end + 2 s]; the
JSON reports the outage and the RMS window it left out (DESIGN.md §9).

Issue #13 (a companion CPU-starvation stall): the blackout flight also stops the companion's
process (SIGSTOP, not the bridge) for 0.1 s of wall time 4 s into the track, 0.3 s of the
simulation at the suite's 3x: no setpoint goes out meanwhile and the vehicle holds the last
body rate. Before the fix the slung-load law ran away after it (tilt 45 deg, load off the
fence; companion.control.slungload's rate feedforward gate); now the track completes, the stall
is reported as an outage (``loop_stall``) and left out of the figures like one."""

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

BAR = 0.030  # [m] load RMSE outside the outage and the 2 s after it
FAULT_T = 25.0  # [s] bridge (= companion, on the bridge's sim clock) time of the fault
# sitl() port indices: MAVLink 14800 + 2 i (14870, 14872), zenoh 7480 + i (7515, 7516); unused elsewhere
PORTS = {"blackout": 35, "occlusion": 36}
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


def fly_through(tmp_path, kind: str, fault: str, duration: float, stall: bool = False):
    """A 26 s circle with ``fault`` mid-track (and with ``stall`` the companion stopped at
    STALL_AT): completed, landed and disarmed, the outage reported and excluded, both RMS
    figures within BAR; returns (metrics, flight-log events)."""
    args = ("--trajectory", "circle", "--duration", "26", "--fault", fault)
    if stall:
        m, p, tt = sitl_with_stall(tmp_path, PORTS[kind], STALL_AT, STALL_WALL_S, *args)
    else:
        m, p = sitl(tmp_path, PORTS[kind], *args)
    cm = {k: "-" if m.get(k) is None else f"{m[k] * 100:.2f}" for k in ("load_rmse_m", "load_rmse_track_m")}
    print(f"{kind} {duration:g} s: load RMSE {cm['load_rmse_m']} cm (window), {cm['load_rmse_track_m']} cm (track), "
          f"outages {m.get('outages')}, exit {m['exit']}")
    assert m["exit"] == "completed" and p.returncode == 0, (m["exit"], p.stderr[-3000:])
    landed_and_disarmed(m)
    if stall:
        check_stall(m, tt)
    check_outage(m, duration)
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


def check_outage(m: dict, duration: float) -> None:
    """One outage, where and as long as the fault, and its exclusion window [start, end + 2 s]."""
    (o,) = m["outages"]
    t0 = m["track_start_s"]
    assert o[0] + t0 == pytest.approx(FAULT_T, abs=0.03), (o, t0)  # the last frame before the fault
    assert o[1] - o[0] == pytest.approx(duration, abs=0.04), o
    assert m["rmse_excluded"] == [[o[0], pytest.approx(o[1] + 2.0, abs=1e-6)]]


def test_a_half_second_blackout_mid_circle_is_flown_through_and_the_track_completes(tmp_path):
    """... and a 0.1 s wall stop of the companion's process 4 s into the track (issue #13)."""
    m, ev = fly_through(tmp_path, "blackout", f"mocap_blackout@{FAULT_T:g}:0.5", 0.5, stall=True)
    kinds = [k for _, k, _ in ev]
    assert {"coast", "mocap_back", "reacquire", "rejoin", "loop_stall"} <= set(kinds), kinds
    assert kinds.count("loop_stall") == 1, [x for x in ev if x[1] == "loop_stall"]
    assert "mocap_lost" not in kinds and "land_request" not in kinds  # not the brake-and-land path
    phases = [x for _, k, x in ev if k == "phase"]
    assert "track -> coast" in phases and "reacquire -> track" in phases and "track -> goto_land" in phases
    assert not any("brake" in x for x in phases)
    assert m["counters"].get("level_steps", 0) == 0  # the slung-load law flew throughout


def test_a_two_second_load_occlusion_mid_circle_is_flown_through_on_the_vehicle_pose(tmp_path):
    m, ev = fly_through(tmp_path, "occlusion", f"load_occlusion@{FAULT_T:g}:2", 2.0)
    kinds = [k for _, k, _ in ev]
    assert {"coast_load", "mocap_back", "reacquire", "rejoin"} <= set(kinds), kinds
    assert "coast" not in kinds and "mocap_lost" not in kinds and "land_request" not in kinds
    assert m["counters"]["observer_vehicle_frames"] >= 150  # ~200 vehicle poses corrected the model meanwhile
