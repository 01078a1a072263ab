"""The compiled paths (slungload_core.jit: sim_bridge/plant/kernels.py, the observer's
kernel, the drag fit's, the Lissajous reference's (slungload_tools/traj_kernel.py), the
generated control law (slungload_tools/law_jit.py, ``SLUNGLOAD_JIT_LAW=compile``), run_sim's
batched quiet steps) give exactly the Python reference's results.

Each side runs in its own process (``SLUNGLOAD_NO_JIT`` is read at import): the whole 60 s
paper-lab Lissajous (the in-process sim starts airborne, taut, so the kernels carry almost
every step; a 10 s flight missed a 1-ulp difference that first showed at 45 s) and a plant program that leaves the fast path mid-flight — drag and wind, an
external force, a throttle cut (the cable goes slack), full throttle (taut again), a thrust
loss and a fall onto the ground — stepped by ``step_rates_n`` in uneven batches. Every
metric except the timings, every log column, every state and every event must be equal
(np.array_equal), and the compiled side must have made both kernel and Python steps.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("numba")

ROOT = Path(__file__).resolve().parents[2]

SCRIPT = r'''
import dataclasses, json, sys
import numpy as np
from slungload_core import jit
import slungload_tools.sim as S
from sim_bridge.from_config import plant_params
from sim_bridge.plant.plant import Plant
from slungload_core.config import load_config, profile_path, trajectory_path

count = {"kernel": 0, "python": 0, "traj": 0}
from slungload_tools import traj_kernel
_sample = traj_kernel.CompiledLissajous.sample
def sample(self, t):
    count["traj"] += 1
    return _sample(self, t)
traj_kernel.CompiledLissajous.sample = sample
_init = S.ControlStep.__init__
steps = []
def init(self, *a, **k):
    _init(self, *a, **k)
    steps.append(self)
S.ControlStep.__init__ = init
_compiled, _python = Plant._compiled_steps, Plant._step_rates
def compiled(self, *a):
    r = _compiled(self, *a)
    count["kernel"] += r[0]
    return r
def python(self, *a):
    count["python"] += 1
    return _python(self, *a)
Plant._compiled_steps, Plant._step_rates = compiled, python

out = sys.argv[1]
cfg = load_config([profile_path("paper-lab"), trajectory_path("lissajous")])
r = S.run_sim(cfg)
flight = dict(count)
law = steps[0].ctrl.law_fn
flight.update(law_jit=steps[0].law_jit, law_calls=getattr(law, "calls", 0), law_fallbacks=getattr(law, "fallbacks", 0))
arrays = {"log_" + k: v for k, v in r.log.items() if k != "window_start"}

count["kernel"] = count["python"] = 0
p = dataclasses.replace(plant_params(cfg), drag_quad=0.01, drag_load=0.003, wind_ned=np.array([1.0, 0.5, 0.0]))
plant = Plant(p, Plant.hover_state(p, np.array([0.0, 0.0, -6.0])), integrator="rk2")
u_h = p.throttle_for(p.m_T * p.g)
rows, sat = [], []
def fly(steps, w, u, batch=7):
    while steps > 0:
        k = min(batch, steps)
        if k == 1:
            plant.step_rates(1e-3, w, u)
            sat.append(int(plant.saturated))
        else:
            sat.append(plant.step_rates_n(1e-3, k, w, u))
        steps -= k
        ps = plant.state()
        rows.append(np.concatenate([[ps.t, ps.tension_n, plant.thrust_applied_n], ps.p_Q_ned, ps.v_Q_ned,
                                    ps.R_ned_frd.ravel(), ps.omega_frd, ps.p_L_ned, ps.v_L_ned, ps.motor_thrust_n,
                                    plant.rate_integrator]))
fly(200, (0.2, -0.1, 0.05), u_h)
plant.fresh_pack()                                # the battery sag counts from t = 0.2 s on
plant.set_external_force((0.5, -0.3, 0.2))
fly(100, (0.0, 0.1, 0.0), u_h, batch=1)
plant.set_external_force((0.0, 0.0, 8.0))         # pushed down, throttle cut: the cable goes slack
fly(150, (0.0, 0.0, 0.0), 0.0, batch=13)
plant.set_external_force((0.0, 0.0, 0.0))
fly(400, (0.1, 0.0, 0.0), 1.0, batch=5)           # full throttle: taut again (jerk)
plant.set_thrust_loss(0.3)
fly(200, (0.0, 0.0, 0.3), u_h)
fly(1500, (0.0, 0.0, 0.0), 0.0, batch=50)         # fall onto the ground
fly(300, (0.0, 0.0, 0.0), u_h, batch=9)
arrays["plant_rows"] = np.array(rows)
arrays["plant_sat"] = np.array(sat)
arrays["plant_cable_events"] = np.array([(e.t, e.energy_before, e.energy_after, e.impulse) for e in plant.cable_events])
arrays["plant_ground_events"] = np.array([(e.t, e.energy_before, e.energy_after, e.impulse) for e in plant.ground_events])
np.savez(out + ".npz", **arrays)
json.dump({"jit": jit.ENABLED, "metrics": r.metrics, "flight": flight, "program": count,
           "cable_kinds": [e.kind for e in plant.cable_events],
           "ground_kinds": [e.body + " " + e.kind for e in plant.ground_events]},
          open(out + ".json", "w"), default=str)
'''


def _run(tmp_path: Path, no_jit: bool) -> tuple[dict, dict]:
    env = {k: v for k, v in os.environ.items() if k != "SLUNGLOAD_NO_JIT"}
    env["SLUNGLOAD_JIT_LAW"] = "compile"  # the law too, compiled into this test's own cache
    env["SLUNGLOAD_JIT_CACHE"] = str(tmp_path / "jit-cache")  # (never the user's ~/.cache)
    if no_jit:
        env["SLUNGLOAD_NO_JIT"] = "1"
    out = str(tmp_path / ("nojit" if no_jit else "jit"))
    subprocess.run([sys.executable, "-c", SCRIPT, out], cwd=ROOT, env=env, check=True, timeout=300)
    with np.load(out + ".npz") as z:
        arrays = {k: z[k] for k in z.files}
    return json.loads(Path(out + ".json").read_text()), arrays


@pytest.mark.slow
def test_that_the_compiled_paths_give_the_python_results_exactly(tmp_path):
    ref, ref_arrays = _run(tmp_path, no_jit=True)
    new, new_arrays = _run(tmp_path, no_jit=False)
    assert ref["jit"] is False and new["jit"] is True
    # the kernels did run: the flight almost entirely, the program on both paths
    assert ref["flight"]["kernel"] == 0 and ref["program"]["kernel"] == 0
    assert new["flight"]["kernel"] > 0.95 * 60_000, new["flight"]
    # the reference sampled by slungload_tools.traj_kernel: the preflight's and two per control step
    assert ref["flight"]["traj"] == 0 and new["flight"]["traj"] > 6000 + 2 * 5900, new["flight"]
    # the generated law compiled (slungload_tools.law_jit) at every control step, never the fallback
    assert ref["flight"]["law_jit"] == "off" and ref["flight"]["law_calls"] == 0
    assert new["flight"]["law_jit"] in ("compiled", "cached"), new["flight"]
    assert new["flight"]["law_calls"] == new["metrics"]["counters"]["control_steps"] > 5900
    assert new["flight"]["law_fallbacks"] == 0
    assert new["program"]["kernel"] > 1000 and new["program"]["python"] > 50, new["program"]
    assert "slack" in new["cable_kinds"] and "taut" in new["cable_kinds"], new["cable_kinds"]
    assert any(k.endswith("touchdown") for k in new["ground_kinds"]), new["ground_kinds"]
    assert new["cable_kinds"] == ref["cable_kinds"] and new["ground_kinds"] == ref["ground_kinds"]
    timing = {"wall_s", "realtime_factor", "cpu_s"}
    differ = [k for k in ref["metrics"] if k not in timing and ref["metrics"][k] != new["metrics"].get(k)]
    assert differ == [], differ
    assert ref["metrics"]["exit"] == "completed"
    assert sorted(ref_arrays) == sorted(new_arrays)
    differ = [k for k in ref_arrays if not np.array_equal(ref_arrays[k], new_arrays[k])]
    assert differ == [], differ
    assert len(ref_arrays["log_t"]) > 5900 and len(ref_arrays["plant_rows"]) > 300
