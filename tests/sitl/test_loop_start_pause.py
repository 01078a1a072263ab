"""The flight loop's first step comes after a pause (the soak's finding, issue #13): entering the
loop, ``loop_gc`` collects the whole heap once before freezing it, 60-120 ms of wall time in the
soak's long-lived process; at 10x that is more than ``safety.vehicle_lost_s`` (1 s) of simulated
time, and the first step judged the ages of a heartbeat and a pose that had arrived meanwhile but
were not read yet: "vehicle lost" on the ground, in 11 of 209 missions of a 20-minute soak.

Here a real sim-bridge at 10x, its sim clock on zenoh, and `fly` in this process with a heap
big enough that one full collection takes longer than 1.5 s of simulated time. The vehicle must
arm and take off; the loop's first steps must not read the vehicle as lost. (Whether the old rule failed
depends on which thread gets the interpreter first after the collection: the sim clock's tick
callback before the mocap and MAVLink receivers. Pinned to one core as here, the old rule failed
this test in 3 of 11 runs (in none of 10 unpinned); the soak is the measurement, this test the guard.)"""

from __future__ import annotations

import gc
import time

import pytest

from slungload_core.config import load_config, profile_path, trajectory_path
from tests.sitl._harness import fly_against_bridge

pytestmark = [pytest.mark.sitl, pytest.mark.slow]
SPEED = 10.0
PAUSE_SIM_S = 1.5  # [s sim] the collection's length to reach, > vehicle_lost_s (1 s)
FLY_SIM_S = 6.0  # [s sim] after the loop's start: arming and the take-off's first metres


def _collect_s() -> float:
    t0 = time.perf_counter()
    gc.collect()
    return time.perf_counter() - t0


@pytest.mark.timeout(120)
def test_a_long_collection_at_the_loop_start_does_not_read_as_vehicle_lost(tmp_path):
    heap: list = []
    while _collect_s() * SPEED < PAUSE_SIM_S and len(heap) < 16:  # ~1M tracked objects, ~75 MB a block
        heap.append([(i, [i]) for i in range(500_000)])
    pause_sim = _collect_s() * SPEED
    assert pause_sim >= PAUSE_SIM_S, f"a full collection takes only {pause_sim:.2f} s sim here"
    cfg_paths = (trajectory_path("circle"),)
    cfg = load_config([profile_path("paper-lab"), *cfg_paths], {})
    started: list[float] = []

    def on_phase(t: float, phase) -> None:
        if not started:
            started.append(t)

    def abort(clock) -> str | None:
        return "test: flown long enough" if started and clock() - started[0] > FLY_SIM_S else None

    try:
        app = fly_against_bridge(tmp_path, cfg, cfg_paths, speed=SPEED, on_phase=on_phase, abort=abort,
                                 split_cores=True)
    finally:
        del heap
    assert "vehicle lost" not in app.exit, f"collection {pause_sim:.2f} s sim: {app.exit}"
    res = app.result
    assert res is not None, app.exit
    kinds = [e[1] for e in res.events]
    print(f"collection {pause_sim:.2f} s sim; exit {app.exit!r}; {res.counters['steps']} steps; "
          f"phases {[e[2] for e in res.events if e[1] == 'phase'][:6]}")  # pytest -rP
    assert "vehicle lost" not in app.exit and "vehicle_lost" not in kinds, (app.exit, res.events[:8])
    assert app.exit.startswith("test: flown long enough"), app.exit
    assert res.counters["steps"] >= 100, res.counters  # it flew (the pace at 10x beside the big heap varies)
    assert any(e[1] == "phase" and "takeoff" in e[2] for e in res.events), res.events[:12]
