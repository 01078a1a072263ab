"""Short mocap outages in the flight director (companion.runtime.mission_outage, issue #9 item 4):
coast / coast_load / reacquire, the re-join from the load's state, the limits beyond which the
old failsafe takes over, and the outages it records (pure logic on synthetic states)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.runtime.mission import MissionConfig, SafetyConfig
from companion.trajectory.segment import Rejoin
from tests.unit.runtime.test_mission import DT, MODEL, OFF, ON, Run, hanging, state

G = np.array([0.0, 0.0, 9.81])


def circle_run(**kw) -> Run:
    r = Run(kind="circle", duration=20.0, **kw)
    r.to_track()
    for _ in range(100):  # 1 s into the circle, the load on its reference
        on_ref(r)
    return r


def on_ref(r: Run, age=0.005, pose_age=None, off=(0.0, 0.0, 0.0), load=None):
    """One step with the load at its reference (+ ``off``), the frame ``age`` old."""
    p_L = r.d.load_plan.traj.sample(r.t).p_ned_derivs[0] + np.asarray(off)
    est = state(r.t - age, p_L - np.array([0.0, 0.0, 0.5]), p_L)
    dem = r.d.step(r.t, est, ON, age, pose_age_s=pose_age, load_now=load)
    r.t = round(r.t + DT, 9)
    return dem


def lost(r: Run, t_last: float, pose_age=None):
    """One step without a new frame since ``t_last`` (the last frame's capture time)."""
    p_L = r.d.load_plan.traj.sample(t_last).p_ned_derivs[0]
    est = state(t_last, p_L - np.array([0.0, 0.0, 0.5]), p_L)
    age = r.t - t_last
    dem = r.d.step(r.t, est, ON, age, pose_age_s=pose_age if pose_age is not None else age)
    r.t = round(r.t + DT, 9)
    return dem


def kinds(r: Run) -> list[str]:
    return [k for _, k, _ in r.d.events]


def test_a_short_blackout_in_the_track_coasts_on_the_running_reference_then_rejoins():
    r = circle_run()
    base = r.d.load_plan.traj
    t_last = r.t - DT
    phases, refs = [], []
    while r.t - t_last < 0.5:  # a 0.5 s blackout
        dem = lost(r, t_last)
        phases.append(dem.phase)
        refs.append(dem.ref_load)
    k = phases.index("coast")
    assert set(phases[:k]) == {"track"} and set(phases[k:]) == {"coast"}
    assert 0.1 < (k + 1) * DT <= 0.1 + 2 * DT + 1e-9  # after mocap_timeout_s (stale on two steps)
    coast = [d for d, ph in zip(refs, phases) if ph == "coast"]
    assert all(x is base for x in coast)  # the same reference, running on: no step at the coast's start
    assert dem.mode == "slungload" and dem.mass_ff == pytest.approx(MODEL.m_T)
    # frames back: still the coasted law while the observer re-acquires (mission.reacquire_s)
    t_back = r.t
    load_state = []
    ref = base.sample(t_back + 0.08).p_ned_derivs
    p_act = ref[0] + [0.02, -0.01, 0.0]
    v_act = ref[1] + [0.05, 0.0, 0.0]
    u = ref[2] - G
    q_act = -u / np.linalg.norm(u) + [0.0, 0.0, 0.01]  # the cable ~0.5 deg off the reference's
    q_act /= np.linalg.norm(q_act)
    w_act = np.array([0.0, 0.1, 0.0])
    load = lambda: load_state.append(1) or (p_act, v_act, q_act, w_act)  # noqa: E731
    dem = on_ref(r, load=load)
    assert r.d.phase == "reacquire" and dem.mode == "slungload" and dem.ref_load is base and not load_state
    while r.d.phase == "reacquire":
        dem = on_ref(r, load=load)
    assert r.t - DT - t_back == pytest.approx(MissionConfig().reacquire_s, abs=DT + 1e-9)
    assert r.d.phase == "track" and dem.mode == "slungload" and len(load_state) == 1
    rj = dem.ref_load
    assert isinstance(rj, Rejoin) and rj.base is base and rj.T == MissionConfig().rejoin_s  # small offsets
    jet = rj.sample(r.t - DT).p_ned_derivs  # the re-join's start: the load's state
    np.testing.assert_allclose(jet[0], p_act, atol=1e-12)
    np.testing.assert_allclose(jet[1], v_act, atol=1e-12)
    u = jet[2] - G
    np.testing.assert_allclose(-u / np.linalg.norm(u), q_act, atol=1e-12)  # q^d at the cable
    assert r.d.load_plan.traj is rj and r.d.load_plan.t_end == pytest.approx(r.d.track_t0 + 20.0)
    assert [k for k in kinds(r) if k in ("coast", "mocap_back", "rejoin", "mocap_lost")] == ["coast", "mocap_back",
                                                                                            "rejoin"]
    (o,) = r.d.outages
    assert o[0] == pytest.approx(t_last) and o[1] == pytest.approx(t_back - 0.005)  # the frames' capture times
    for _ in range(300):  # the track goes on (and its exit rules judge the load against the re-join)
        dem = on_ref(r)
    assert r.d.phase == "track" and r.d.verdict is None


def test_a_load_occlusion_coasts_with_the_vehicle_pose_and_switches_with_it():
    r = circle_run()
    t_last = r.t - DT
    seen = []
    for k in range(150):  # the load unseen for 1.5 s; the vehicle too for 0.2 s of it (steps 50..69)
        pose_age = 0.005 + (k - 50) * DT if 50 <= k < 70 else 0.005
        dem = lost(r, t_last, pose_age=pose_age)
        seen.append(dem.phase)
    assert seen[12] == "coast_load" and seen[60:70] == ["coast"] * 10 and seen[70] == seen[-1] == "coast_load"
    assert all(ph in ("track", "coast", "coast_load") for ph in seen)
    assert dem.mode == "slungload"
    while r.d.phase != "track":
        on_ref(r)
    (o,) = r.d.outages  # one outage, from the last frame with the load to the first one back
    assert o[1] - o[0] == pytest.approx(1.5, abs=0.02)


def test_an_occlusion_longer_than_occlusion_coast_s_takes_the_failsafe():
    r = circle_run(safety=SafetyConfig(occlusion_coast_s=1.0))
    t_last = r.t - DT
    while r.d.phase in ("track", "coast_load"):
        lost(r, t_last, pose_age=0.005)
    assert r.d.phase == "mocap_lost" and r.t - DT - t_last == pytest.approx(1.0 + DT, abs=DT + 1e-9)
    assert any(k == "mocap_lost" and "occlusion_coast_s" in x for _, k, x in r.d.events)
    dem = lost(r, t_last, pose_age=0.005)
    assert dem.mode == "level"


def test_a_blackout_longer_than_blackout_coast_s_levels_then_brakes_vehicle_only():
    r = circle_run()
    t_last = r.t - DT
    while r.t - t_last < 0.8:  # 0.8 s > blackout_coast_s 0.6 s
        dem = lost(r, t_last)
    assert r.d.phase == "mocap_lost" and dem.mode == "level"
    assert any(k == "mocap_lost" and "blackout_coast_s" in x for _, k, x in r.d.events)
    while r.d.phase in ("mocap_lost", "recover"):
        dem = on_ref(r)
    assert r.d.phase == "brake" and dem.mode == "vehicle" and dem.seed == "vehicle"  # the path as before
    (o,) = r.d.outages
    assert o[1] - o[0] == pytest.approx(0.8, abs=0.02)


def test_an_outage_outside_the_carried_phases_takes_the_failsafe_at_once():
    r = Run()
    r.until("takeoff", lambda t: state(t, (0, 0, -0.05), (0, 0, 0.0)), view=OFF)
    est = hanging(r.t)
    for _ in range(2):
        dem = r.step(est, age=0.2)
    assert r.d.phase == "mocap_lost" and dem.mode == "level"
    assert len(r.d.outages) == 1 and r.d.outages[0][1] is None


def test_frames_lost_again_while_reacquiring_coast_on_as_the_same_outage():
    r = circle_run()
    t_last = r.t - DT
    while r.t - t_last < 0.3:
        lost(r, t_last)
    on_ref(r)  # one frame back
    assert r.d.phase == "reacquire" and r.d.outages[0][1] is not None
    t_last2 = r.t - DT
    while r.t - t_last2 < 0.15:
        lost(r, t_last2)
    assert r.d.phase == "coast" and r.d.outages[0][1] is None and len(r.d.outages) == 1
    while r.d.phase != "track":
        on_ref(r)
    assert len(r.d.outages) == 1 and r.d.outages[0][1] > t_last2


def test_a_land_request_while_coasting_lands_from_the_rejoin():
    r = circle_run()
    t_last = r.t - DT
    while r.d.phase != "coast":
        lost(r, t_last)
    r.d.request_land(r.t, "interrupted")
    assert r.d.phase == "coast"  # not the autopilot's LAND with the load swinging
    while r.d.phase in ("coast", "reacquire"):
        dem = on_ref(r)
    assert r.d.phase == "goto_land" and dem.mode == "slungload"


def test_without_the_observer_the_rejoin_starts_from_the_estimate_and_the_mission_end_closes_outages():
    r = circle_run()
    t_last = r.t - DT
    while r.t - t_last < 0.3:
        lost(r, t_last)
    while r.d.phase != "track":
        dem = on_ref(r, off=(0.03, 0.0, 0.0))  # the load 3 cm off where the reference ran
    np.testing.assert_allclose(dem.ref_load.sample(r.t - DT).p_ned_derivs[0],
                               dem.ref_load.base.sample(r.t - DT).p_ned_derivs[0] + [0.03, 0.0, 0.0], atol=1e-9)
    t2 = r.t - DT
    while r.d.phase != "coast":
        lost(r, t2)
    r.d.finish(r.t, "test")
    assert len(r.d.outages) == 2 and r.d.outages[1][1] == pytest.approx(r.t)

