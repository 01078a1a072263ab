"""The preflight plan check (companion.trajectory.plan_check, companion.runtime.plan): the
flatness map against the hover equilibrium and the controller's own feed-forward, and each
limit refused by a config that breaks it and passed by one that does not."""

from __future__ import annotations

import re
import time

import numpy as np
import pytest

from companion.control.slungload import SlungLoadController
from companion.control.types import ControlState
from companion.runtime.app import trajectory_of
from companion.runtime.controller_setup import slungload_gains, vehicle_model
from companion.runtime.goto import UNBOUNDED_HOLD_S, PointHold
from companion.runtime.plan import check, plan_limits, preflight
from companion.trajectory.plan_check import SLACK_TENSION_FRACTION, judge, nominal_flight, sample_times
from slungload_core.config import load_config, trajectory_path
from slungload_core.maths import G

E3 = np.array([0.0, 0.0, 1.0])


def cfg_of(kind: str, **over):
    return load_config([trajectory_path(kind)], over)


def nominal(cfg, dt=0.01):
    traj = trajectory_of(cfg)
    t = sample_times(traj.duration, dt)
    rows = np.array([traj.sample(float(ti)).p_ned_derivs[:5] for ti in t])
    return traj, nominal_flight(plan_limits(cfg), t, rows)


def test_that_a_hover_needs_exactly_the_total_weight_straight_down():
    cfg = cfg_of("hover")
    _, nom = nominal(cfg)
    m_T = cfg.vehicle.mass + cfg.load.mass
    assert np.max(np.abs(nom.thrust_n - m_T * G)) < 1e-12
    assert np.max(nom.tilt_deg) < 1e-9
    assert np.max(np.abs(nom.q - E3)) < 1e-15
    assert np.max(np.abs(nom.p_Q_ned - (nom.p_L_ned - cfg.cable.length * E3))) < 1e-15
    assert np.max(np.abs(nom.tension_n - cfg.load.mass * G)) < 1e-12
    assert check(cfg, trajectory_of(cfg)).ok


def test_that_the_flatness_thrust_is_the_controllers_feedforward_on_the_nominal_state_of_a_circle():
    """The slung-load law (13) evaluated on the nominal state (errors zero, Δ̄ = 0) commands the
    same force the flatness map predicts: in the blend and in cruise, where the force turns."""
    cfg = cfg_of("circle")
    traj, nom = nominal(cfg)
    ctrl = SlungLoadController(vehicle_model(cfg), slungload_gains(cfg))
    worst, checked, turning = 0.0, 0, 0.0
    for i in range(0, nom.t.size, 97):  # ~40 samples, blends included
        ref = traj.sample(float(nom.t[i]))
        q = nom.q[i]
        w_L = np.cross(q, nom.q_dot[i])  # ω_L = q × q̇
        b3 = -nom.F_ned[i] / np.linalg.norm(nom.F_ned[i])
        b1 = np.cross(np.cross(b3, [1.0, 0.0, 0.0]), b3)
        b1 /= np.linalg.norm(b1)
        R = np.column_stack([b1, np.cross(b3, b1), b3])
        v_Q = ref.p_ned_derivs[1] - cfg.cable.length * nom.q_dot[i]
        s = ControlState(float(nom.t[i]), ref.p_ned_derivs[0], ref.p_ned_derivs[1], q, w_L, R, np.zeros(3),
                         nom.p_Q_ned[i], v_Q)
        out = ctrl.update(s, ref, 0.01)
        ctrl.reset()
        worst = max(worst, float(np.max(np.abs(out.F_ned - nom.F_ned[i]))))
        assert out.thrust_n == pytest.approx(nom.thrust_n[i], abs=1e-6)
        turning = max(turning, float(np.linalg.norm(nom.F_ned[i] - nom.F_ned[0])))
        checked += 1
    assert checked >= 40
    assert turning > 0.4  # [N] the force does turn on the circle (the test is not a hover's)
    assert worst < 1e-6  # [N]


def test_that_the_shipped_presets_pass_with_their_margins():
    for kind in ("hover", "lissajous", "circle"):
        r = check(cfg_of(kind), trajectory_of(cfg_of(kind)))
        assert r.ok, r.reason()
        assert r.samples >= 100 * r.duration_s
        assert "fence margin" in r.summary() and "tilt <=" in r.summary()


@pytest.mark.parametrize("bad, good, words", [
    ({"safety": {"fence_max_ned": [0.7, 3.0, 0.5]}}, {"safety": {"fence_max_ned": [0.8, 3.0, 0.5]}},
     ("load at (0.75,", "leaves the fence: x = 0.75 > safety.fence_max_ned[0] = 0.7 m (by 0.05 m")),
    ({"trajectory": {"altitude": 2.5}, "safety": {"fence_min_ned": [-3.0, -3.0, -2.95]}},
     {"trajectory": {"altitude": 2.5}, "safety": {"fence_min_ned": [-3.0, -3.0, -3.05]}},
     ("vehicle at (", "z = -3.00 < safety.fence_min_ned[2] = -2.95 m")),
    ({"safety": {"max_tilt_deg": 10.0}}, {"safety": {"max_tilt_deg": 12.0}},
     ("nominal tilt 1", "> safety.max_tilt_deg 10°", "peak 11.0°")),
    ({"vehicle": {"max_thrust": 2.58}}, {"vehicle": {"max_thrust": 2.62}},
     ("nominal thrust 2.5", "> vehicle.max_thrust 2.58 N", "peak 2.60 N")),
    ({"safety": {"thrust_max_n": 2.58}}, {"safety": {"thrust_max_n": 2.62}},
     ("nominal thrust 2.5", "> safety.thrust_max_n 2.58 N",)),
    ({"safety": {"thrust_min_n": 2.56}}, {"safety": {"thrust_min_n": 2.5}},
     ("nominal thrust 2.55 N < safety.thrust_min_n 2.56 N",)),
])
def test_that_each_limit_refuses_a_circle_that_breaks_it_and_not_one_that_keeps_it(bad, good, words):
    cfg_bad, cfg_good = cfg_of("circle", **bad), cfg_of("circle", **good)
    line, refused = preflight(cfg_bad, trajectory_of(cfg_bad))
    assert refused is not None and refused.startswith("plan refused: t = "), line
    key = re.search(r"(safety|vehicle)\.\w+", " ".join(words)).group(0)
    assert all(key in part for part in refused.split("; t = ")), refused  # only the broken limit is named
    for w in words:
        assert w in refused, refused
    line, refused = preflight(cfg_good, trajectory_of(cfg_good))
    assert refused is None, refused
    assert line.startswith("plan ok over 40.0 s, 4001 samples: ")


def test_that_a_load_falling_faster_than_gravity_is_a_slack_cable():
    cfg = cfg_of("hover")
    lim = plan_limits(cfg)
    t = np.array([0.0, 0.5, 1.0])
    rows = np.zeros((3, 5, 3))
    rows[:, 0, 2] = -1.0
    rows[1, 2, 2] = 0.95 * G  # tension 0.05 m_L g < the floor
    rows[2, 2, 2] = 0.5 * G  # tension 0.5 m_L g: fine
    r = judge(nominal_flight(lim, t, rows), lim, 1.0)
    assert len(r.failures) == 1 and r.failures[0].startswith("t = 0.50 s: nominal cable tension 0.025 N < "), r.failures
    rows[1, 2, 2] = (1.0 - 1.1 * SLACK_TENSION_FRACTION) * G
    assert judge(nominal_flight(lim, t, rows), lim, 1.0).ok


def test_that_a_point_hold_of_unbounded_length_is_checked_at_its_point_only():
    cfg = cfg_of("hover")
    hold = PointHold(np.array([0.3, 0.2, -0.9]), 0.0, UNBOUNDED_HOLD_S)
    t0 = time.perf_counter()
    r = check(cfg, hold)
    assert time.perf_counter() - t0 < 0.5
    assert r.ok and r.samples == 2 and r.duration_s == UNBOUNDED_HOLD_S
    out = check(cfg, PointHold(np.array([0.3, 3.2, -0.9]), 0.0, UNBOUNDED_HOLD_S))
    assert "y = 3.20 > safety.fence_max_ned[1] = 3 m" in out.reason()


def test_that_a_60_s_lissajous_checks_well_under_a_second():
    cfg = cfg_of("lissajous", trajectory={"duration": 60.0})
    traj = trajectory_of(cfg)
    t0 = time.perf_counter()
    r = check(cfg, traj)
    wall = time.perf_counter() - t0
    assert r.ok and r.samples == 6001
    assert wall < 1.0  # generous: ~50 ms measured (the report's timing)
