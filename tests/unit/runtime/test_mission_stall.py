"""Issue #13 in the flight director (companion.runtime.mission_outage): an outage closes when
complete frames are back in any phase (a flight whose phase went to vehicle_failsafe meanwhile
kept it open to the mission's end: [[12.243, 26.261]] in a SITL stall run), and the runtime's
loop stall (`FlightDirector.loop_stall`) is recorded as an outage, a long one taking the
failsafe (pure logic on synthetic states)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.runtime.mission import SafetyConfig, VehicleView
from companion.trajectory.segment import Rejoin
from tests.unit.runtime.test_mission import DT, state
from tests.unit.runtime.test_mission_outage import circle_run, kinds, lost, on_ref

LEFT = VehicleView(link_alive=True, armed=True, offboard=False, mode="posctl")  # the vehicle took over


def test_an_outage_closes_when_frames_come_back_after_the_phase_went_to_vehicle_failsafe():
    r = circle_run()
    t_last = r.t - DT
    while r.d.phase != "coast":
        lost(r, t_last)
    assert r.d.outages == [[pytest.approx(t_last), None]]
    # the vehicle leaves offboard control during the blackout: its own failsafe flies it
    p_L = r.d.load_plan.traj.sample(t_last).p_ned_derivs[0]
    r.d.step(r.t, state(t_last, p_L - [0.0, 0.0, 0.5], p_L), LEFT, r.t - t_last, pose_age_s=r.t - t_last)
    r.t = round(r.t + DT, 9)
    assert r.d.phase == "vehicle_failsafe" and r.d.outages[-1][1] is None
    # complete frames again, still in vehicle_failsafe: the outage ends at the first one's capture time
    t_cap = r.t - 0.005
    p_L = r.d.load_plan.traj.sample(r.t).p_ned_derivs[0]
    r.d.step(r.t, state(t_cap, p_L - [0.0, 0.0, 0.5], p_L), LEFT, 0.005, pose_age_s=0.005)
    assert r.d.phase == "vehicle_failsafe"
    assert r.d.outages == [[pytest.approx(t_last), pytest.approx(t_cap)]]
    assert kinds(r).count("mocap_back") == 1


def test_a_short_loop_stall_in_the_track_is_an_outage_and_the_track_flies_on():
    r = circle_run()
    t0 = r.t - DT
    r.t = round(r.t + 0.3, 9)  # the loop made no step for 0.3 s; the frames are current again
    r.d.loop_stall(t0, r.t)
    base = r.d.load_plan.traj
    dem = on_ref(r)  # the next fresh frame: the reference re-joins from the load's state, as after a coast
    assert r.d.phase == "track" and dem.mode == "slungload"
    assert isinstance(dem.ref_load, Rejoin) and dem.ref_load is not base and kinds(r).count("rejoin") == 1
    assert r.d.outages == [[pytest.approx(t0), pytest.approx(t0 + 0.3 + DT)]]
    assert kinds(r).count("loop_stall") == 1 and "mocap_lost" not in kinds(r) and "coast" not in kinds(r)
    for _ in range(50):
        on_ref(r)
    assert r.d.phase == "track" and len(r.d.outages) == 1


def test_a_loop_stall_longer_than_blackout_coast_s_takes_the_failsafe_and_closes_on_frames():
    r = circle_run()
    t0 = r.t - DT
    held = SafetyConfig().blackout_coast_s + 0.2
    r.t = round(r.t + held, 9)
    r.d.loop_stall(t0, r.t)
    assert r.d.phase == "mocap_lost" and r.d.outages == [[pytest.approx(t0), None]]
    on_ref(r)  # frames back: closed at the first one's capture time, then recover → brake and land
    assert r.d.outages[-1][1] == pytest.approx(r.t - DT - 0.005)
    assert r.d.phase == "recover"
    for _ in range(200):
        on_ref(r)
        if r.d.phase != "recover":
            break
    assert r.d.phase == "brake", r.d.phase  # the vehicle-only brake and landing, not the slung-load law


def test_a_loop_stall_on_the_ground_or_inside_an_open_outage_adds_none():
    r = circle_run()
    t_last = r.t - DT
    while r.d.phase != "coast":
        lost(r, t_last)
    r.d.loop_stall(r.t - DT, r.t + 0.2)  # inside the blackout: part of that outage
    assert len(r.d.outages) == 1 and r.d.outages[0][1] is None
    from tests.unit.runtime.test_mission import Run

    g = Run(kind="circle", duration=20.0)
    g.d.loop_stall(0.0, 0.5)  # preflight
    assert g.d.outages == [] and "loop_stall" not in [k for _, k, _ in g.d.events]
    assert np.isfinite(r.d.outages[0][0])


def test_a_loop_stall_at_the_end_of_an_occlusion_sees_the_frames_back_before_the_coast_limit():
    r = circle_run()
    t_last = r.t - DT
    while r.t - t_last < 1.9:  # the load marker occluded, the vehicle's pose fresh
        lost(r, t_last, pose_age=0.005)
    assert r.d.phase == "coast_load"
    r.t = round(r.t + 0.3, 9)  # the loop held up 0.3 s: its first step back has the old frame only
    r.d.loop_stall(r.t - 0.3 - DT, r.t)
    lost(r, t_last, pose_age=0.3)  # 2.2 s > occlusion_coast_s 2.1 s on this one step
    assert r.d.phase in ("coast", "coast_load") and "mocap_lost" not in kinds(r)
    on_ref(r)  # the next step has the frames that came meanwhile
    assert r.d.phase == "reacquire" and "mocap_lost" not in kinds(r)
    assert r.d.outages[0][1] is not None
