"""MocapInput's vehicle-only poses (an occluded load marker) through wait_frame(vehicle_only=True),
without zenoh (issue #9 item 4: the observer keeps correcting with the vehicle's pose)."""

from __future__ import annotations

import threading

import pytest

from companion.estimation.types import MocapFrame
from companion.mocap.assembler import VehiclePose
from companion.mocap.input import MocapInput, MocapInputConfig
from tests.unit.mocap.test_assembler import StepClock, feed_frames, pose


def feed_vehicle_only(mi, clock, n, k0):
    """Captures k0.. with the vehicle only (the load occluded)."""
    for k in range(k0, k0 + n):
        s = 0.01 * k
        clock.t = 500.0 + s + 0.001
        mi.feed(pose("quad", s, (0.01 * k, 0.0, 2.0), clock.t))


def test_that_an_occluded_load_hands_over_the_newest_vehicle_pose_one_capture_late():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig(), clock=clock, subscribe=False)
    feed_frames(mi, clock, 3)
    frame, _ = mi.wait_frame(0.0, vehicle_only=True)
    assert isinstance(frame, MocapFrame) and frame.t_capture == pytest.approx(500.021)
    feed_vehicle_only(mi, clock, 4, k0=3)  # captures 3..6: 3..5 are known to be alone
    got, t_arr = mi.wait_frame(0.0, vehicle_only=True)
    assert isinstance(got, VehiclePose)
    assert got.t_capture == pytest.approx(500.051)  # the newest given up (5), not 6 (its load may come)
    assert got.p_quad_ned == pytest.approx((0.0, 0.05, -2.0))  # ENU (x east) → NED (y east)
    assert len(got.quat_ned_frd) == 4 and t_arr == pytest.approx(clock.t)
    assert mi.wait_frame(0.0, vehicle_only=True) is None  # taken
    assert mi.wait_frame(0.0) is None  # no complete frame meanwhile
    assert mi.stats()["vehicle_only"] == 3


def test_that_a_plain_wait_frame_never_returns_a_vehicle_pose_and_a_complete_frame_wins():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig(), clock=clock, subscribe=False)
    mi.wait_frame(0.0, vehicle_only=True)  # a reader of poses from now on
    feed_frames(mi, clock, 2)
    mi.wait_frame(0.0, vehicle_only=True)
    feed_vehicle_only(mi, clock, 2, k0=2)  # capture 2 given up
    assert mi.wait_frame(0.0) is None  # the plain reader: complete frames only
    feed_frames(mi, clock, 1, k0=4)  # capture 3 given up, then 4 complete
    frame, _ = mi.wait_frame(0.0, vehicle_only=True)
    assert isinstance(frame, MocapFrame) and frame.t_capture == pytest.approx(500.041)
    assert mi.wait_frame(0.0, vehicle_only=True) is None  # the older pose went with it


def test_that_poses_are_not_kept_for_a_reader_that_never_asked_for_them():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig(), clock=clock, subscribe=False)
    feed_frames(mi, clock, 1)
    feed_vehicle_only(mi, clock, 3, k0=1)
    assert mi.wait_frame(0.0)[0].t_capture == pytest.approx(500.001)
    assert mi.wait_frame(0.0, vehicle_only=True) is None


def test_that_wait_frame_wakes_on_a_vehicle_pose_from_another_thread():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig(), clock=clock, subscribe=False)
    feed_frames(mi, clock, 1)
    mi.wait_frame(0.0, vehicle_only=True)
    th = threading.Timer(0.05, feed_vehicle_only, args=(mi, clock, 2, 1))
    th.start()
    got = mi.wait_frame(5.0, vehicle_only=True)
    th.join()
    assert got is not None and isinstance(got[0], VehiclePose) and got[0].t_capture == pytest.approx(500.011)
