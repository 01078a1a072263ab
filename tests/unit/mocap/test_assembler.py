"""companion.mocap.assembler (pairing by stamp, emission on the second half in either order,
occlusion, late halves, increasing frame times, an order-independence property) and the
delivery side of companion.mocap.input.MocapInput without zenoh (wait_frame, superseded,
consumer errors, stats)."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.estimation.types import MocapFrame
from companion.mocap.assembler import FrameAssembler
from companion.mocap.input import MocapInput, MocapInputConfig
from companion.mocap.validate import ValidSample
from companion.mocap.zenoh_source import PoseSample

OFFSET = 50.0
Q = (1.0, 0.0, 0.0, 0.0)


def quad(stamp, p=(0.0, 0.0, -2.0), t_arr=None):
    return ValidSample("quad", stamp, p, Q, stamp + OFFSET + 0.001 if t_arr is None else t_arr)


def load(stamp, p=(0.0, 0.0, -1.0), t_arr=None):
    return ValidSample("load", stamp, p, None, stamp + OFFSET + 0.002 if t_arr is None else t_arr)


class Sink:
    def __init__(self, tol=0.002, offset=OFFSET, vehicle_only=True):
        self.frames, self.vehicle = [], []
        self.offset = offset
        self.asm = FrameAssembler(
            match_tol_s=tol, to_local=lambda s: s + self.offset,
            on_frame=lambda f, t: self.frames.append((f, t)),
            on_vehicle_only=(lambda t, p, q: self.vehicle.append((t, p, q))) if vehicle_only
            else None)

    def add(self, *samples):
        for s in samples:
            self.asm.add(s)


@pytest.mark.parametrize("first", ["quad", "load"])
def test_that_a_frame_is_emitted_by_whichever_half_arrives_second(first):
    k = Sink()
    a, b = (quad(1.0), load(1.0)) if first == "quad" else (load(1.0), quad(1.0))
    k.add(a)
    assert k.frames == []
    k.add(b)
    (frame, t_arr), = k.frames
    assert isinstance(frame, MocapFrame)
    assert frame.t_capture == 1.0 + OFFSET                 # companion clock
    assert t_arr == b.t_arrival                            # the completing sample's arrival
    np.testing.assert_array_equal(frame.p_quad_ned, [0.0, 0.0, -2.0])
    np.testing.assert_array_equal(frame.p_load_ned, [0.0, 0.0, -1.0])
    np.testing.assert_array_equal(frame.quat_ned_frd, Q)
    assert (k.asm.frames, k.asm.incomplete, k.vehicle) == (1, 0, [])


def test_that_stamps_match_within_the_tolerance_only():
    k = Sink(tol=0.002)
    k.add(quad(1.0), load(1.0015))
    assert len(k.frames) == 1
    k.add(quad(2.0), load(2.003))                          # quad given up, load kept
    assert len(k.frames) == 1 and k.asm.incomplete == 1
    k.add(quad(2.003))
    assert len(k.frames) == 2


def test_that_an_occluded_load_counts_incomplete_and_flies_the_vehicle_alone():
    k = Sink()
    k.add(quad(1.00), load(1.00), quad(1.01), quad(1.02), load(1.02))
    assert [f.t_capture for f, _ in k.frames] == [1.00 + OFFSET, 1.02 + OFFSET]
    assert k.asm.incomplete == 1 and k.asm.vehicle_only == 1
    (t, p, q), = k.vehicle
    assert t == pytest.approx(1.01 + OFFSET) and p == (0.0, 0.0, -2.0) and q == Q


def test_that_a_missing_vehicle_pose_counts_incomplete_without_a_vehicle_frame():
    k = Sink()
    k.add(load(1.00), load(1.01), quad(1.01))
    assert len(k.frames) == 1 and k.asm.incomplete == 1 and k.vehicle == []


def test_that_a_skipped_partner_is_detected_from_the_other_body():
    k = Sink()
    k.add(quad(1.00), load(1.01))                          # load 1.00 never came
    assert k.asm.incomplete == 1 and len(k.vehicle) == 1
    k.add(quad(1.01))
    assert len(k.frames) == 1


def test_that_a_late_half_is_dropped_not_paired_with_a_newer_one():
    k = Sink()
    k.add(quad(1.00), quad(1.01), load(1.00), load(1.01))
    assert [f.t_capture - OFFSET for f, _ in k.frames] == pytest.approx([1.01])
    assert k.asm.incomplete == 2                           # quad 1.00 and the late load 1.00


def test_that_frame_times_strictly_increase_even_if_the_clock_sync_steps_back():
    k = Sink()
    k.add(quad(1.00), load(1.00))
    k.offset = OFFSET - 0.05                               # offset estimate dropped by 50 ms
    k.add(quad(1.01), load(1.01))
    assert len(k.frames) == 1 and k.asm.late == 1
    k.add(quad(1.10), load(1.10))
    assert len(k.frames) == 2


def test_that_memory_stays_bounded_when_one_body_is_never_seen():
    k = Sink(vehicle_only=False)
    for i in range(10_000):
        k.add(quad(i * 0.01))
    assert k.asm.incomplete == 9_999 and k.frames == []
    assert (k.asm._quad is not None, k.asm._load) == (True, None)


@st.composite
def captures(draw):
    """Captures k = 0..n-1, each with quad and/or load present; halves of one capture in
    either order; captures in sequence (a body's samples arrive in stamp order)."""
    n = draw(st.integers(1, 40))
    seq, both, one, has = [], 0, 0, "both"
    for i in range(n):
        has = draw(st.sampled_from(["both", "quad", "load"]))
        s = 1.0 + 0.01 * i
        halves = [quad(s), load(s)] if has == "both" else [quad(s) if has == "quad" else load(s)]
        if draw(st.booleans()):
            halves.reverse()
        seq += halves
        both += has == "both"
        one += has != "both"
    return seq, both, one - (has != "both")   # the last lone half is still waiting


@given(captures())
def test_property_order_within_a_capture_does_not_matter(data):
    seq, both, one = data
    k = Sink()
    k.add(*seq)
    assert k.asm.frames == len(k.frames) == both
    assert k.asm.incomplete == one
    times = [f.t_capture for f, _ in k.frames]
    assert times == sorted(set(times))


# ----------------------------------------------------------------------------- MocapInput
def pose(body, stamp, p, t_arr):
    return PoseSample(f"mocap/{body}/pose", body, stamp, "world", p, (0.0, 0.0, 0.0, 1.0), t_arr)


class StepClock:
    def __init__(self, t=500.0):
        self.t = t

    def __call__(self):
        return self.t


def feed_frames(mi, clock, n, k0=0):
    for k in range(k0, k0 + n):
        s = 0.01 * k
        clock.t = 500.0 + s + 0.001
        mi.feed(pose("quad", s, (0.0, 0.0, 2.0), clock.t))
        mi.feed(pose("load", s, (0.0, 0.0, 1.0), clock.t))


def test_that_superseded_counts_only_once_someone_reads_with_wait_frame():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig(), clock=clock, on_frame=lambda f, t: None, subscribe=False)
    feed_frames(mi, clock, 5)
    assert mi.stats()["superseded"] == 0 and mi.stats()["frames"] == 5
    assert mi.wait_frame(0.0)[0].t_capture == pytest.approx(500.041)


def test_that_wait_frame_returns_only_the_newest_frame_and_counts_superseded():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig(), clock=clock, subscribe=False)
    assert mi.wait_frame(0.0) is None
    feed_frames(mi, clock, 5)
    frame, t_arr = mi.wait_frame(0.0)
    assert frame.t_capture == pytest.approx(500.041) and t_arr == pytest.approx(500.041)
    st_ = mi.stats()
    assert st_["superseded"] == 4                 # frames 0-3 replaced before being taken
    feed_frames(mi, clock, 3, k0=5)
    frame, _ = mi.wait_frame(1.0)
    assert frame.t_capture == pytest.approx(500.071)
    assert mi.stats()["superseded"] == 6 and mi.wait_frame(0.0) is None
    assert mi.stats()["frames"] == 8
    np.testing.assert_array_equal(frame.p_quad_ned, [0.0, 0.0, -2.0])   # ENU up -> NED down


def test_that_wait_frame_wakes_on_a_frame_from_another_thread_and_on_close():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig(), clock=clock, subscribe=False)
    th = threading.Timer(0.05, feed_frames, args=(mi, clock, 1))
    th.start()
    got = mi.wait_frame(5.0)
    th.join()
    assert got is not None and got[0].t_capture == pytest.approx(500.001)
    threading.Timer(0.05, mi.close).start()
    assert mi.wait_frame(5.0) is None


def test_that_consumer_exceptions_are_counted_and_processing_goes_on():
    clock = StepClock()
    seen = []

    def bad(frame, t):
        seen.append(frame)
        raise RuntimeError("consumer bug")

    mi = MocapInput(MocapInputConfig(), clock=clock, on_frame=bad,
                    on_vehicle_only=lambda t, p, q: 1 / 0, subscribe=False)
    feed_frames(mi, clock, 3)
    clock.t += 0.01
    mi.feed(pose("quad", 0.03, (0.0, 0.0, 2.0), clock.t))
    mi.feed(pose("quad", 0.04, (0.0, 0.0, 2.0), clock.t + 0.01))     # 0.03 had no load
    s = mi.stats()
    assert len(seen) == 3 and s["consumer_errors"] == 4 and s["vehicle_only"] == 1
    assert s["frames"] == 3 and s["incomplete"] == 1


def test_that_stats_report_counters_by_body_name_and_last_seen():
    clock = StepClock()
    mi = MocapInput(MocapInputConfig.for_vehicle(1), clock=clock, subscribe=False)
    assert mi.last_seen("quad1") is None
    for k in range(3):
        s = 0.01 * k
        clock.t = 500.0 + s + 0.001
        mi.feed(pose("quad1", s, (0.0, 0.0, 2.0), clock.t))
        mi.feed(pose("load1", s, (0.0, 0.0, 1.0), clock.t))
        mi.feed(pose("quad", s, (0.0, 0.0, 2.0), clock.t))
    clock.t += 0.005
    s = mi.stats()
    assert s["received"] == {"quad1": 3, "load1": 3} and s["accepted"] == s["received"]
    assert s["rejected"]["unknown_body"] == 3 and s["frames"] == 3
    assert s["offset_s"] == pytest.approx(500.001)
    assert s["last_frame_age_s"] == pytest.approx(0.005)      # latency 1 ms read as 0
    assert s["proc_s"]["n"] == 9 and 0.0 < s["proc_s"]["p50"] < 0.01
    assert s["latency_s"]["n"] == 3 and s["latency_s"]["max"] == pytest.approx(0.0)
    assert mi.last_seen("load1") == mi.last_seen("load") == pytest.approx(500.021)
    with pytest.raises(ValueError, match="body expected 'quad1' or 'load1', got 'ghost'"):
        mi.last_seen("ghost")
