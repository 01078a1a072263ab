"""Fault specifications (CLI and zenoh forms) and their combined effect over time."""

from __future__ import annotations

import math

import pytest

from sim_bridge.faults import FaultSchedule, FaultSpecError, fault_from_message, parse_fault


def test_that_fault_specs_parse_kind_value_start_and_duration():
    f = parse_fault("thrust_loss=0.3@12.5:2")
    assert (f.kind, f.value, f.start, f.duration) == ("thrust_loss", (0.3,), 12.5, 2.0)
    g = parse_fault("gust=1,0,-0.5@3")
    assert g.value == (1.0, 0.0, -0.5) and g.duration == math.inf
    assert parse_fault("mocap_blackout@10:0.3").active(10.1)
    assert not parse_fault("mocap_blackout@10:0.3").active(10.31)


@pytest.mark.parametrize("spec,match", [
    ("blackout@1", "expected one of"), ("mocap_blackout", "KIND"), ("thrust_loss@1", "fraction"),
    ("thrust_loss=1.5@1", "fraction"), ("gust=1,2@1", "FX,FY,FZ"), ("link_loss=3@1", "no value"),
    ("link_loss@x", "numbers"), ("link_loss@-1", ">= 0"), ("link_loss@1:0", "> 0"),
])
def test_that_bad_fault_specs_say_what_was_expected(spec, match):
    with pytest.raises(FaultSpecError, match=match):
        parse_fault(spec)


def test_that_the_zenoh_form_defaults_to_now_and_forever():
    f = fault_from_message({"kind": "load_occlusion"}, now=7.0)
    assert f.start == 7.0 and f.duration == math.inf
    f = fault_from_message({"kind": "thrust_loss", "value": 0.5, "duration": 1}, now=2.0)
    assert f.value == (0.5,) and f.active(2.5) and not f.active(3.5)
    with pytest.raises(FaultSpecError):
        fault_from_message(["not", "a", "dict"], now=0.0)


def test_that_overlapping_faults_combine():
    s = FaultSchedule([parse_fault("thrust_loss=0.5@1:2"), parse_fault("thrust_loss=0.5@2:2"),
                       parse_fault("gust=1,0,0@0:10"), parse_fault("gust=0,2,0@0:10"), parse_fault("link_loss@5:1")])
    a = s.at(2.5)
    assert a.thrust_scale == pytest.approx(0.25) and a.gust_ned == (1.0, 2.0, 0.0) and not a.link_lost
    assert s.at(5.5).link_lost and s.at(0.5).thrust_scale == 1.0


def test_that_ended_faults_are_dropped_and_the_effect_is_unchanged():
    """A long-lived bridge (the soak) gets a fault every mission: the schedule keeps only what
    can still act, and at(t) combines exactly what it did with the whole list."""
    from sim_bridge.faults import Fault

    faults = [Fault("thrust_loss", 10.0 * k, 2.0, (0.1,)) for k in range(500)]
    faults.append(Fault("mocap_blackout", 3.0, math.inf))
    keep = FaultSchedule(list(faults))
    ts = [0.5 * i for i in range(0, 10_000)]
    ref = []
    for t in ts:  # the effect by the definition: every fault of the full list that is active at t
        scale = 1.0
        for f in faults:
            if f.active(t) and f.kind == "thrust_loss":
                scale *= 0.9
        ref.append((scale, any(f.active(t) for f in faults if f.kind == "mocap_blackout")))
    got = [(s.thrust_scale, s.mocap_blackout) for s in (keep.at(t) for t in ts)]
    assert got == ref
    assert len(keep.faults) == 1 + sum(1 for f in faults[:-1] if f.start + f.duration > ts[-1])


def test_that_a_fault_on_frame_edges_covers_exactly_its_duration_of_frames():
    """The bridge's t is steps x 1 ms and 100 Hz mocap frames fall on every 10th step; a window
    starting on a frame (a stamp + 1.0, or the loop's own "now") must withhold duration / 10 ms
    frames, never one more or one less (a 0.5 s blackout withheld 51 frames in a CI run)."""
    off = []
    for k in range(1, 400):
        for start in (k * 0.01 + 1.0, (10 * k) * 1e-3, round(k * 0.0137, 9)):
            for duration in (0.3, 0.5, 0.01):
                f = fault_from_message({"kind": "mocap_blackout", "start": start, "duration": duration}, 0.0)
                sched = FaultSchedule([f])
                steps = range(int(start * 1000) - 20, int((start + duration) * 1000) + 20)
                frames = sum(sched.at(i * 1e-3).mocap_blackout for i in steps if i % 10 == 0)
                on_grid = abs(start * 100 - round(start * 100)) < 1e-6
                want = round(duration * 100) if on_grid else None
                if want is not None and frames != want:
                    off.append((start, duration, frames))
    assert not off, off[:10]
