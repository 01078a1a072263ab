"""The model observer through mocap outages (issue #9 item 4): coasting on the setpoints,
vehicle-only corrections while the load marker is occluded, and the re-acquisition after a gap
(companion.estimation.observer; sim_bridge's plant is the truth)."""

from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from companion.estimation.observer import ModelObserver, ObserverParams
from tests.unit.estimation.test_observer import ELL, M_L, M_Q, G, plant

FRAME = 0.01  # [s] mocap period


def params(**kw) -> ObserverParams:
    return ObserverParams(M_Q, M_L, ELL, tau_f=0.0, tau_omega=0.0, substep=0.001, predict_substep=0.001, **kw)


def run(pl, obs, seconds, *, frames="both", thrust_scale=1.0, t_swing=0.0):
    """Torque-path flight with a swinging excitation (as test_observer.fly); ``frames``: "both"
    (complete frames), "vehicle" (the load occluded: vehicle poses only) or "none" (a blackout:
    the observer only `advance`s). The observer is told the thrust; the plant applies
    ``thrust_scale`` times it (a model error). Returns [(t, truth, prediction)] per frame."""
    out = []
    dt = 1e-3
    every = int(round(FRAME / dt))
    for i in range(int(round(seconds / dt))):
        t = pl.t
        f = (M_Q + M_L) * G * (1.0 + 0.05 * math.sin(3.0 * (t + t_swing)))
        if i % every == 0:
            pq, quat, plo = pl.pose()
            if frames == "both":
                obs.correct(t, pq, quat, plo)
            elif frames == "vehicle":
                obs.correct_vehicle(t, pq, quat)
            else:
                obs.advance(t - 0.005)
            out.append((t, pl.state(), obs.predict(t)))
            obs.command(t, f, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
        pl.step_torque(dt, thrust_scale * f, (2e-4 * math.sin(2.0 * (t + t_swing)), 0.0, 0.0))
    return out


def err_p(row) -> float:
    _, s, p = row
    return float(np.linalg.norm(np.subtract(p.p_L_ned, s.p_L_ned)))


def err_v(row) -> float:
    _, s, p = row
    return float(np.linalg.norm(np.subtract(p.v_L_ned, s.v_L_ned)))


def test_that_a_blackout_coasts_on_the_setpoints_and_advance_is_the_same_model():
    pl = plant()
    obs = ModelObserver(params(reacquire_after_s=0.1))
    run(pl, obs, 2.0)
    twin = copy.deepcopy(obs)  # never advanced: predicts over the whole gap from the last frame
    rows = run(pl, obs, 0.5, frames="none")
    t, s, p = rows[-1]
    assert obs.t_state == pytest.approx(t - 0.005)
    twin._cmds = copy.copy(obs._cmds)  # the setpoints sent meanwhile
    q = twin.predict(t)
    assert np.linalg.norm(np.subtract(p.p_L_ned, q.p_L_ned)) < 1e-4  # the same model, stepped differently
    # the load moves at ~8 m/s here and the model does not know the plant's torque excitation
    # (it is told zero rates), yet 0.5 s on the model stay within centimetres
    _, s0, _ = rows[0]
    assert err_p(rows[-1]) < 0.05 and err_v(rows[-1]) < 0.3
    assert np.linalg.norm(np.subtract(s.p_L_ned, s0.p_L_ned)) > 3.0
    assert obs.frames == 200 and obs.reacquired == 0


def test_that_vehicle_poses_keep_the_load_estimate_through_an_occlusion_with_a_model_error():
    # The plant makes 5 % more thrust than the observer is told: coasting drifts (the model
    # accelerates the load up less than it goes); the vehicle's pose pulls the whole system back.
    final = {}
    for mode in ("vehicle", "none"):
        pl = plant()
        obs = ModelObserver(params(reacquire_after_s=0.1))
        run(pl, obs, 3.0, thrust_scale=1.05)
        rows = run(pl, obs, 2.0, frames=mode, thrust_scale=1.05)
        final[mode] = (max(err_p(r) for r in rows), err_v(rows[-1]), obs)
    e_v, ev_v, obs = final["vehicle"]
    e_n, ev_n, _ = final["none"]
    assert e_n > 0.1  # 2 s of coasting on a 5 % thrust error: decimetres
    assert e_v < 0.015 and e_v < 0.1 * e_n, (e_v, e_n)
    assert ev_v < 0.05 < ev_n
    assert obs.vehicle_frames == 200


def test_that_a_model_error_appearing_during_an_occlusion_does_not_bias_the_velocity():
    """The acceleration bias adapts to the vehicle's innovation too: without it (γ = 0) a
    thrust error that appears when the load marker is lost leaves the load velocity biased by
    (error)·T/β; the law would fly that bias."""
    late = {}
    for gamma in (0.0, 0.005):
        pl = plant()
        obs = ModelObserver(params(reacquire_after_s=0.1, gamma=gamma))
        run(pl, obs, 3.0)
        rows = run(pl, obs, 2.0, frames="vehicle", thrust_scale=1.05)
        late[gamma] = float(np.mean([err_v(r) for r in rows[-50:]]))
    assert late[0.0] > 0.03 and late[0.005] < 0.5 * late[0.0], late


def test_that_reacquisition_snaps_the_state_and_converges_faster_than_the_fixed_gains():
    res = {}
    for name, after in (("reacquire", 0.1), ("fixed", math.inf)):
        pl = plant()
        obs = ModelObserver(params(reacquire_after_s=after))
        run(pl, obs, 3.0)
        run(pl, obs, 0.5, frames="none", thrust_scale=1.05)  # coast on a new model error: it drifts off
        b0 = obs.predict(pl.t).accel_bias_ned
        rows = run(pl, obs, 0.3, thrust_scale=1.05)
        res[name] = (rows, obs, b0)
    rows, obs, b0 = res["reacquire"]
    fixed = res["fixed"][0]
    assert err_p(fixed[0]) > 0.01  # the first frame back: the fixed gains move 30 % of the way
    assert err_p(rows[0]) < 1e-4  # α = 1: the position is the frame's
    assert obs.reacquired == 1 and obs.last_reacquire[1] > 0.01 and obs.last_reacquire[3] is not None
    assert err_v(rows[0]) == pytest.approx(err_v(fixed[0]), abs=0.02)  # no velocity kick from the gap
    assert err_v(rows[8]) < 0.03 and err_v(rows[8]) < 0.5 * err_v(fixed[8]), (err_v(rows[8]), err_v(fixed[8]))
    assert max(err_p(r) for r in rows[1:]) < 0.5 * max(err_p(r) for r in fixed[1:])
    # the biases held while the growing-memory gains ran (the innovations were the coast's drift)
    np.testing.assert_array_equal(rows[5][2].accel_bias_ned, b0)
    assert not np.array_equal(rows[-1][2].accel_bias_ned, b0)  # ... and adapt again afterwards


def test_that_the_reacquisition_gains_fall_from_one_to_the_fixed_ones():
    obs = ModelObserver(params(alpha=0.3, beta=0.05))
    g = [obs._gains(k) for k in range(1, 16)]
    assert g[0] == (1.0, 0.0, False) and g[1] == (1.0, 1.0, False)
    a = [x[0] for x in g]
    assert all(x >= y for x, y in zip(a, a[1:])) and g[-1] == (0.3, 0.05, True)
    k_end = next(i for i, x in enumerate(g) if x[2]) + 1
    assert 10 <= k_end <= 12
    assert obs._gains(0) == (0.3, 0.05, True)


def test_that_a_load_occlusion_reacquires_only_the_load_and_vehicle_poses_are_ignored_before_a_frame():
    pl = plant()
    obs = ModelObserver(params(reacquire_after_s=0.1))
    obs.correct_vehicle(0.0, (0.0, 0.0, -1.5), (1.0, 0.0, 0.0, 0.0))
    assert not obs.initialised and obs.vehicle_frames == 0
    run(pl, obs, 2.0, thrust_scale=1.05)
    run(pl, obs, 1.0, frames="vehicle", thrust_scale=1.05)
    assert obs.reacquired == 0  # the vehicle's pose never stopped
    rows = run(pl, obs, 0.05, thrust_scale=1.05)
    assert obs.reacquired == 1
    t, e_L, e_q, e_R = obs.last_reacquire
    assert e_L is not None and e_q is not None and e_R is None  # the load and cable, not the attitude
    assert err_p(rows[0]) < 1e-4
