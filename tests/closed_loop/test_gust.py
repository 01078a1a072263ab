"""A gust on the vehicle in flight (in-process, paper-lab circle): the disturbance estimate (14)
learns it and, once it has gone, unlearns it, and the load comes back to the reference.

Found by the soak (issue #13): a 0.12 N gust for 1.8 s left Δ̄ at the gust's value for 8 s
after it (both anti-windup gates of (14) closed: on the circle the error a stale Δ̄ causes does
not settle, e_v ≠ 0), the load 25–48 cm off all that time, and the mission read `completed`.
`gains.delta_gate_hold_s` bounds how long a gate holds (companion.control.slungload)."""

from __future__ import annotations

import numpy as np

import slungload_tools.sim as S
from slungload_core.config import load_config, profile_path, trajectory_path

GUST_N = (0.054, -0.11, 0.0)   # [N, NED] on the vehicle's CoM (sim-bridge's gust fault)
T_ON, T_OFF = 30.0, 31.83      # [s]


def _fly(monkeypatch, hold_s: float | None = None):
    call = S.ControlStep.__call__
    on = [False]

    def with_gust(self, t, ps, plant):
        now = T_ON <= t < T_OFF
        if now != on[0]:
            plant.set_external_force(GUST_N if now else (0.0, 0.0, 0.0))
            on[0] = now
        return call(self, t, ps, plant)

    monkeypatch.setattr(S.ControlStep, "__call__", with_gust)
    over = None if hold_s is None else {"gains": {"delta_gate_hold_s": hold_s}}
    r = S.run_sim(load_config([profile_path("paper-lab"), trajectory_path("circle")], over))
    t = np.asarray(r.log["t"])
    err = np.linalg.norm(np.asarray(r.log["p_L"]) - np.asarray(r.log["p_L_ref"]), axis=1)
    d_err = np.linalg.norm((np.asarray(r.log["delta_est_frd"]) - np.asarray(r.log["delta_true_frd"]))[:, :2], axis=1)
    return r, t, err, d_err


def test_that_a_gust_is_learned_and_unlearned_and_the_load_comes_back(monkeypatch):
    r, t, err, d_err = _fly(monkeypatch)
    assert r.exit == "completed"
    during = (t >= T_ON) & (t < T_OFF)
    after = (t >= T_OFF + 3.0) & (t < T_OFF + 8.0)
    late = (t >= T_OFF + 5.0) & (t < T_OFF + 8.0)
    print(f"gust: |e| max {err[during].max() * 100:.1f} cm during, {err[(t >= T_OFF) & (t < T_OFF + 3)].max() * 100:.1f}"
          f" cm in the 3 s after, {err[after].max() * 100:.1f} cm 3-8 s after; |Δ̄ - Δ|_xy max 5-8 s after "
          f"{d_err[late].max():.3f} N")  # pytest -rP
    assert d_err[during].max() > 0.05          # the gust reached the estimate (it is a real disturbance)
    # measured with delta_gate_hold_s 0.5: 0.012 N and 3.9 cm; with the gates holding for ever
    # (0, the old law): 0.10 N until 7 s after the gust and the load 26-42 cm off
    assert d_err[late].max() < 0.03            # unlearned within 5 s of the gust's end [N]
    assert err[after].max() < 0.06             # the load back within 6 cm 3 s after it
    assert err[(t >= 25.0) & (t < T_ON)].max() < 0.015   # (the nominal flight before the gust)
