"""Issue #13: a loop stall during the hand-over restarts the hand-over (pure director logic on
synthetic states).

Found by the soak (paper-lab SITL, 2x, a loaded machine): the companion made no step for 562 ms
0.78 s into the 1 s hand-over; on its first step back the hand-over's timer had run out during
the stall, so the director went straight to goto_start and the slung-load law flew alone, on the
observer's prediction 0.6 s past its last correction: Ψ = 1.03, ω_cmd = (−5.0, 3.3, −0.1) rad/s
against a feedforward ω_d = (0.13, −0.09, 0.05); the vehicle (which had moved ~50 ms in the
simulation meanwhile) spun at 5 rad/s to 141° tilt and hit the ground. A stall in the hand-over
now re-enters it: the blend starts again from the vehicle-only law (b = 0), with the slung-load
law re-seeded from the estimate (``seed = slungload``), and runs its full ``handover_s`` again.
"""

from __future__ import annotations

import numpy as np
import pytest

from companion.runtime.mission import MissionConfig
from tests.unit.runtime.test_mission import DT, OFF, Run, ground, hanging

STALL_S = 0.562  # [s] the soak's stall (below safety.blackout_coast_s: flown on, not the failsafe)


def to_handover(into_s: float) -> Run:
    r = Run()
    r.until("arming", ground, OFF)
    r.until("takeoff", ground, OFF)
    r.until("handover", lambda t: hanging(t))
    t_ho = r.d.t_phase
    while r.t - t_ho < into_s:
        r.step(hanging(r.t))
    return r


def stall(r: Run, held_s: float) -> float:
    t0 = r.t - DT  # the last step
    r.t = round(r.t + held_s, 9)
    r.d.loop_stall(t0, r.t)
    return t0


def test_a_loop_stall_late_in_the_handover_restarts_it_from_the_vehicle_only_law():
    r = to_handover(0.78)
    t0 = stall(r, STALL_S)
    t_back = r.t
    dem = r.step(hanging(r.t))
    # before: goto_start, the slung-load law alone (mode "slungload") on the first step back
    assert r.d.phase == "handover", r.d.phase
    assert dem.mode == "blend" and dem.blend == pytest.approx(0.0, abs=1e-12)
    assert dem.seed == "slungload"  # the observer and Δ̄ are seeded again from the estimate
    assert r.d.outages == [[pytest.approx(t0), pytest.approx(t_back)]]
    assert [k for _, k, _ in r.d.events].count("handover_restart") == 1
    blends = []
    while r.d.phase == "handover":
        dem = r.step(hanging(r.t))
        if dem.mode == "blend":
            blends.append(dem.blend)
    # the whole blend again, smooth and monotone, then the move
    assert r.d.phase == "goto_start" and dem.mode == "slungload"
    assert r.t - t_back >= MissionConfig().handover_s
    assert max(blends) > 0.99 and np.all(np.diff(blends) >= -1e-12)
    assert max(np.diff([0.0, *blends])) < 0.05  # no step in the blend (10 ms steps of a 1 s smoothstep)


def test_a_stall_early_in_the_handover_restarts_it_too_and_a_normal_handover_is_unchanged():
    r = to_handover(0.2)
    stall(r, 0.3)
    t_back = r.t
    dem = r.step(hanging(r.t))
    assert r.d.phase == "handover" and dem.blend == pytest.approx(0.0, abs=1e-12) and dem.seed == "slungload"
    r.until("goto_start", lambda t: hanging(t))
    assert r.t - t_back >= MissionConfig().handover_s
    # no stall: no restart, the hand-over ends handover_s after it began
    n = to_handover(0.0)
    t_ho = n.d.t_phase
    n.until("goto_start", lambda t: hanging(t))
    assert "handover_restart" not in [k for _, k, _ in n.d.events]
    assert n.t - t_ho == pytest.approx(MissionConfig().handover_s, abs=2 * DT)
