"""The take-off lifts the load to its hand-over height and the hand-over holds it there (issue #13,
the soak's "take-off: the load did not lift off": 51 of 587 missions in the hour at 10x).

A real sim-bridge (paper-lab: the thrust 10 % weaker than modelled, landed start, PX4 params) and
`fly` in this process, from the arming to 1.5 s after the hand-over. Found in the soak's truth:
the vehicle hovered 6.5 cm under its take-off top, every mission, because the vehicle law's
integral saturated (``quad_only.i_max`` 0.5 m s: k_i i_max = 1 m/s^2, less than the 10 % deficit),
so the load hung 6-9 cm up and met the old rule (half of ``takeoff_lift_m``, 7.5 cm) by noise.
With the bound raised and the old rule, the hand-over came while the integral was still winding
up and dropped the load up to 8 cm (Δ̄ is seeded from the integral, not from the position error
that carried the rest of the deficit), onto the ground twice in 34 missions; the rule now waits
for 2/3 of the lift, when the integral has done its work. Here, at paper-lab's thrust and at 0.8
of it (vehicle and load 25 % heavier than their model, which the old bound could not lift at all):
the load at >= 2/3 of the lift when the hand-over starts (by the flight log's estimate and by the
plant's truth), and no more than 3 cm lower through it. Before the fix: the first case failed 1
of 2 runs (9.8 cm), the second every run (the vehicle never lifted the load)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.runtime.flightlog_read import read_log
from companion.runtime.mission import LIFT_FRACTION
from sim_bridge.truthlog import read_truth
from slungload_core.config import load_config, profile_path, trajectory_path
from tests.sitl._harness import fly_against_bridge

pytestmark = [pytest.mark.sitl, pytest.mark.slow]
SPEED = 4.0
AFTER_S = 1.5  # [s sim] flown after the hand-over's end (the move to the track's start begins)
DIP_M = 0.03  # [m] the most the load may sink below its hand-over height, through it and AFTER_S
WOBBLE_S = 1.5  # [s] the end of the take-off (the load hanging, the vehicle holding its top)
WOBBLE_MAX = 0.8  # [rad/s] rms of the roll/pitch rate commands there (1.4-1.9 flying the estimate unpredicted)


@pytest.mark.timeout(150)
@pytest.mark.parametrize("thrust_gain", [0.9, 0.8])  # paper-lab's; the vehicle and load 25 % heavier than modelled
def test_the_take_off_lifts_the_load_to_its_hand_over_height_and_the_hand_over_holds_it(tmp_path, thrust_gain):
    overlay = tmp_path / "plant.toml"
    overlay.write_text(f"[impairments]\nthrust_gain = {thrust_gain}\n")
    cfg_paths = (trajectory_path("circle"), overlay)
    cfg = load_config([profile_path("paper-lab"), *cfg_paths], {})
    lift = cfg.mission.takeoff_lift_m
    phases: list[tuple[float, str]] = []

    def on_phase(t: float, phase) -> None:
        phases.append((t, str(phase)))

    def abort(clock) -> str | None:
        after = [t for t, ph in phases if ph not in ("preflight", "arming", "takeoff", "handover")]
        return "test: past the hand-over" if after and clock() - after[0] > AFTER_S else None

    app = fly_against_bridge(tmp_path, cfg, cfg_paths, speed=SPEED, on_phase=on_phase, abort=abort)
    assert app.exit.startswith("test: past the hand-over"), (app.exit, phases)
    st = read_log(tmp_path / "flight.mcap")["/state"]
    t, ph, z_L = np.asarray(st["t"]), st["phase"], np.asarray(st["p_L_ned"])[:, 2]
    ground = float(np.median(z_L[[p == "preflight" for p in ph]]))
    i_ho = [i for i, p in enumerate(ph) if p == "handover"]
    assert i_ho, sorted(set(ph))
    h0 = ground - float(z_L[i_ho[0]])
    later = t >= t[i_ho[0]]
    h_min = ground - float(np.max(z_L[later]))
    print(f"the load {100 * h0:.1f} cm up at the hand-over ({100 * lift:.0f} cm planned), "
          f"lowest after it {100 * h_min:.1f} cm; phases {[p for _, p in phases]}")  # pytest -rP
    ctl = read_log(tmp_path / "flight.mcap")["/control"]
    c_ph, w = np.array(ctl["phase"]), np.asarray(ctl["omega_cmd_frd"])
    c_t = np.asarray(ctl["t"])
    top = (c_ph == "takeoff") & (c_t >= c_t[c_ph == "takeoff"][-1] - WOBBLE_S)
    wobble = float(np.sqrt(np.mean(np.sum(w[top, :2] ** 2, axis=1))))
    print(f"body-rate commands in the last {WOBBLE_S:g} s of the take-off: |w_xy| rms {wobble:.2f} rad/s")
    assert h0 >= LIFT_FRACTION * lift, (h0, lift)
    assert wobble <= WOBBLE_MAX, wobble
    assert h_min >= h0 - DIP_M, (h0, h_min)
    # the plant agrees: its load was as high at the hand-over (truth in the bridge's clock: its
    # own time axis, so the hand-over is found there as the load's height after the take-off's climb)
    _, tr = read_truth(tmp_path / "truth" / "truth0.csv")
    z_true = np.asarray(tr["p_L_d"])
    up = -z_true > 0.5 * lift
    assert np.any(up), "the plant's load never left the ground"
    first_up = int(np.argmax(up))
    assert -float(np.max(z_true[first_up:][-200:])) >= LIFT_FRACTION * lift - DIP_M, z_true[-200:].max()
