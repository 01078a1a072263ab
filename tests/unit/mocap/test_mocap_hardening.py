"""Issue #13, the mocap input under hostile input: absurd numbers are rejected by reason and
never raise (out of the validator, `MocapInput.feed` or zenoh's callback), a flood of
consistent fake poses (or of old stamps) cannot take over a track that is still being seen,
and a real relocation / clock reset still goes through once the old track has gone quiet."""

from __future__ import annotations

import math
import socket
import time

import pytest

from companion.mocap import validate as validate_mod
from companion.mocap.clocksync import ClockSync
from companion.mocap.input import MocapInput, MocapInputConfig
from companion.mocap.validate import SampleValidator
from companion.mocap.zenoh_source import PoseSample, open_mocap_session
from slungload_core.cdr import encode_pose_stamped

IDENT = (0.0, 0.0, 0.0, 1.0)
OFFSET, LAT = 100.0, 0.002          # [s] companion - mocap clock, delivery latency


def sample(body, stamp, p=(1.0, 2.0, 3.0), q=IDENT, *, t_arrival=None, frame_id="world"):
    t = stamp + OFFSET + LAT if t_arrival is None else t_arrival
    return PoseSample(f"mocap/{body}/pose", body, stamp, frame_id, tuple(p), tuple(q), t)


def validator(**kw) -> SampleValidator:
    return SampleValidator(MocapInputConfig(**kw), ClockSync(window_s=1.0))


def counts(va) -> dict:
    return {k: v for k, v in va.rejected.items() if v}


class Clock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


# ----------------------------------------------------------------------------- absurd numbers
@pytest.mark.parametrize("p", [(1e154, 0.0, 1.0), (0.0, -1e200, 1.0), (0.0, 0.0, 1.7e308),
                               (1e4 + 1.0, 0.0, 0.0)])
def test_that_an_absurd_position_is_rejected_by_reason_not_raised(p):
    va = validator()
    assert va.check(sample("quad", 1.00, (0.0, 0.0, 1.0))) is not None   # a track to jump from
    assert va.check(sample("quad", 1.01, p)) is None
    assert va.check(sample("load", 1.01, p)) is None
    assert counts(va) == {"implausible_position": 2}
    assert va.check(sample("quad", 1.02, (0.0, 0.0, 1.0))) is not None   # the track goes on


def test_that_a_position_inside_the_bound_is_accepted():
    va = validator()
    assert va.check(sample("quad", 1.0, (9999.0, -9999.0, 9999.0))) is not None
    assert va.accepted["quad"] == 1 and not counts(va)


HOSTILE = [  # (sample, the reason it is counted under)
    (sample("quad", 2.0, (1e300, 1e300, 1e300)), "implausible_position"),
    (sample("quad", 2.0, q=(1e300, 0.0, 0.0, 1.0)), "bad_quaternion"),
    (sample("quad", 2.0, q=(1e200, 1e200, 1e200, 1e200)), "bad_quaternion"),
    (sample("quad", 2.0, q=(0.0, 0.0, 0.0, 0.0)), "bad_quaternion"),
    (sample("quad", 2.0, q=(5e-324, 0.0, 0.0, 0.0)), "bad_quaternion"),
    (sample("quad", 2.0, q=(math.nan, 0.0, 0.0, 1.0)), "non_finite"),
    (sample("quad", math.nan), "non_finite"),
    (sample("quad", math.inf, t_arrival=10.0), "non_finite"),
    (sample("quad", 1e300, t_arrival=10.0), "bad_stamp"),
    (sample("quad", -1e300, t_arrival=10.0), "bad_stamp"),
    (sample("load", 2.0, t_arrival=math.nan), "non_finite"),
    (sample("load", 2.0, t_arrival=math.inf), "non_finite"),
    (sample("load", 2.0, t_arrival=1e300), "bad_stamp"),
    (sample("quad", 0.5), "non_monotonic_stamp"),
    (sample("quad", 2.0, frame_id="\udcff\x00" * 300), None),   # frame ids are not checked here
    (PoseSample("mocap/quad/pose", "quad", 2.0, "world", (1.0, 2.0), IDENT, 102.0), "malformed"),
    (PoseSample("mocap/quad/pose", "quad", 2.0, "world", None, IDENT, 102.0), "malformed"),  # type: ignore[arg-type]
    (PoseSample("mocap/quad/pose", "quad", "2", "world", (1.0, 2.0, 3.0), IDENT, 102.0), "malformed"),  # type: ignore[arg-type]
    (PoseSample("mocap/quad/pose", "quad", 2.0, "world", ("1", 2.0, 3.0), IDENT, 102.0), "malformed"),
    (PoseSample("mocap/quad/pose", "quad", 2.0, "world", (1.0, 2.0, 3.0), (1.0,), 102.0), "malformed"),
    (PoseSample("mocap/quad/pose", 7, 2.0, "world", (1.0, 2.0, 3.0), IDENT, 102.0), "unknown_body"),  # type: ignore[arg-type]
    (PoseSample("mocap/quad/pose", ["quad"], 2.0, "world", (1.0, 2.0, 3.0), IDENT, 102.0), "malformed"),  # type: ignore[arg-type]
]


@pytest.mark.parametrize("bad, reason", HOSTILE, ids=[f"{i}-{r}" for i, (_, r) in enumerate(HOSTILE)])
def test_that_feed_counts_a_hostile_sample_by_reason_and_frames_go_on(bad, reason):
    """A MocapInput with a running track: one hostile sample in the middle is counted once,
    under its reason, nothing is raised, and the capture after it still makes a frame."""
    clock = Clock()
    mi = MocapInput(MocapInputConfig(), clock=clock, subscribe=False)
    for k in range(3):
        st = 1.0 + 0.01 * k
        clock.t = st + OFFSET + LAT
        mi.feed(sample("quad", st, t_arrival=clock.t))
        mi.feed(sample("load", st, (1.0, 2.0, 2.0), t_arrival=clock.t))
    before = mi.stats()
    mi.feed(bad)
    mid = mi.stats()
    got = {r: mid["rejected"][r] - before["rejected"][r] for r in mid["rejected"]
           if mid["rejected"][r] != before["rejected"][r]}
    assert mi.stats()["internal_errors"] == 0
    if reason is None:
        assert got == {} and sum(mid["accepted"].values()) == sum(before["accepted"].values()) + 1
    else:
        assert got == {reason: 1}
    for k in range(3, 5):
        st = 3.0 + 0.01 * k
        clock.t = st + OFFSET + LAT
        mi.feed(sample("quad", st, t_arrival=clock.t))
        mi.feed(sample("load", st, (1.0, 2.0, 2.0), t_arrival=clock.t))
    assert mi.stats()["frames"] == before["frames"] + 2
    assert mi.stats()["callback_errors"] == 0


def test_that_the_stamp_bound_is_the_ros_int32_seconds_range():
    assert validate_mod.MAX_ABS_STAMP_S == 2.0 ** 31
    va = validator(max_age_s=1e10)
    assert va.check(sample("quad", 2.0 ** 31 - 1.0, t_arrival=2.0 ** 31 - 0.5)) is not None
    assert va.check(sample("load", -2.0 ** 31 - 1.0, t_arrival=50.0)) is None
    assert counts(va) == {"bad_stamp": 1}


# ----------------------------------------------------------------------------- rival tracks
def _real(k):
    """The real vehicle at capture k (100 Hz): hovering near (0, 0, 1) ENU, moving 1 mm/step."""
    return 0.01 * k, (0.001 * k, 0.0, 1.0)


def test_that_a_consistent_fake_flood_never_takes_over_a_live_track():
    """The real body at 100 Hz, a consistent fake 3 m away at 400 Hz (4 fakes between two real
    samples, each fake stamped between them) for 2 s: the track stays on the real body."""
    va = validator(relocate_n=4)
    accepted = []
    for k in range(200):
        st, p = _real(k)
        out = va.check(sample("quad", st, p))
        assert out is not None, (k, counts(va))
        accepted.append(out.p_ned)
        for j in range(1, 5):
            sf = st + 0.002 * j
            fake = va.check(sample("quad", sf, (3.0 + 0.001 * k, 0.0, 1.0)))
            if fake is not None:
                accepted.append(fake.p_ned)
    assert va.relocations == 0
    assert all(abs(p[0]) < 0.25 for p in accepted)          # NED north = ENU y: the real 0
    assert va.rejected["jump"] + va.rejected["rival_track"] == 800
    assert va.rejected["rival_track"] > 0


def test_that_a_flood_of_old_stamps_never_resets_the_clock_of_a_live_track():
    """Fakes stamped in the past (increasing among themselves), at another position, while the
    real body goes on at 100 Hz: no clock reset, the track stays on the real body."""
    va = validator(stamp_reset_n=3)
    for k in range(300):
        st, p = _real(k)
        assert va.check(sample("quad", st, p)) is not None, (k, counts(va))
        for j in range(1, 5):
            n = 4 * k + j
            va.check(sample("quad", 0.0001 * n, (-3.0, 0.0, 1.0), t_arrival=st + OFFSET + LAT
                            + 0.002 * j))
    assert va.stamp_resets == 0 and va.clock_sync.resets == 0 and va.accepted["quad"] == 300
    assert va.rejected["non_monotonic_stamp"] + va.rejected["rival_track"] \
        + va.rejected["jump"] == 1200
    assert va.rejected["rival_track"] > 0


def test_that_a_relocation_after_the_track_stops_is_accepted_after_the_window():
    """The real track stops (tracking lost, the body carried 2 m away); a consistent new track
    starts 0.2 s later: it is accepted from its relocate_n-th sample on (the old track has been
    silent for longer than the window by then), relocations counts 1. (7 m away: beyond
    the speed bound over the gap too.)"""
    va = validator(relocate_n=5)
    for k in range(50):
        st, p = _real(k)
        assert va.check(sample("quad", st, p)) is not None
    got = [va.check(sample("quad", 0.7 + 0.01 * k, (5.0, 5.0, 1.0))) is not None
           for k in range(10)]
    assert got == [False] * 4 + [True] * 6
    assert va.relocations == 1 and counts(va) == {"jump": 4}


def test_that_a_re_origin_while_tracking_relocates_once_the_old_track_is_silent_for_the_window():
    """A mocap re-origin: from one capture on every sample is 1 m off, no gap. The old track
    stops at once, so the relocation waits for the window (4 intervals of the track's rate at
    relocate_n = 5): the 5th sample after the re-origin is accepted."""
    va = validator(relocate_n=5)
    for k in range(50):
        st, p = _real(k)
        assert va.check(sample("quad", st, p)) is not None
    got = []
    for k in range(50, 60):
        st, p = _real(k)
        got.append(va.check(sample("quad", st, (p[0] + 1.0, p[1], p[2]))) is not None)
    assert got == [False] * 4 + [True] * 6
    assert va.relocations == 1


def test_that_the_window_follows_a_slow_mocap_rate():
    """At 25 Hz a flood of 4 consistent fakes between two real samples (40 ms apart) would
    relocate under a fixed 20 ms window; the window scales with the track's own interval."""
    va = validator(relocate_n=4)
    for k in range(100):
        st, p = 0.04 * k, (0.001 * k, 0.0, 1.0)
        assert va.check(sample("quad", st, p)) is not None, (k, counts(va))
        for j in range(1, 5 if k else 1):      # from the second sample on (an interval known)
            va.check(sample("quad", st + 0.008 * j, (3.0, 0.0, 1.0)))
    assert va.relocations == 0 and va.rejected["rival_track"] > 0


# ----------------------------------------------------------------------------- real zenoh
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_that_hostile_payloads_over_zenoh_are_counted_by_reason_not_as_callback_errors():
    """A real zenoh publisher on loopback sends good captures, a PoseStamped at 1e200 m, raw
    garbage and a quaternion of 1e300: no callback error, each counted under its reason, the
    good captures still make frames."""
    port = _free_port()
    pub_s = open_mocap_session(connect=(), listen=(f"tcp/127.0.0.1:{port}",))
    try:
        clock = time.monotonic
        cfg = MocapInputConfig(connect=(f"tcp/127.0.0.1:{port}",), max_age_s=1.0)
        with MocapInput(cfg, clock=clock) as mi:
            pq = pub_s.declare_publisher("mocap/quad/pose")
            pl = pub_s.declare_publisher("mocap/load/pose")
            deadline = time.monotonic() + 5.0
            k = 0
            while mi.stats()["frames"] < 3 and time.monotonic() < deadline:
                st = 1.0 + 0.01 * k
                pq.put(encode_pose_stamped(st, "world", (0.0, 0.0, 1.0), IDENT))
                pl.put(encode_pose_stamped(st, "world", (0.0, 0.0, 0.5), IDENT))
                k += 1
                time.sleep(0.01)
            assert mi.stats()["frames"] >= 3
            st = 1.0 + 0.01 * k
            pq.put(encode_pose_stamped(st, "world", (1e200, 0.0, 1.0), IDENT))
            pq.put(encode_pose_stamped(st + 0.001, "world", (0.0, 0.0, 1.0), (1e300, 0.0, 0.0, 1.0)))
            pl.put(b"\x00\x01\x00\x00" + b"\xff" * 40)
            while time.monotonic() < deadline:
                s = mi.stats()["rejected"]
                if s["implausible_position"] and s["bad_quaternion"] and s["malformed"]:
                    break
                time.sleep(0.01)
            s = mi.stats()
            assert s["callback_errors"] == 0 and s["internal_errors"] == 0
            assert (s["rejected"]["implausible_position"], s["rejected"]["bad_quaternion"],
                    s["rejected"]["malformed"]) == (1, 1, 1)
    finally:
        pub_s.close()


def test_that_a_second_zenoh_publisher_flooding_consistent_poses_does_not_take_over():
    """The issue's attack over real zenoh on loopback: a second session publishes a consistent
    fake vehicle 3 m away on the vehicle's key, 12 fakes per real capture, while the real
    publisher goes on at 100 Hz: no relocation, every frame at the real vehicle, the fakes
    counted as jump / rival_track."""
    ports = _free_port(), _free_port()
    real_s = open_mocap_session(connect=(), listen=(f"tcp/127.0.0.1:{ports[0]}",))
    fake_s = open_mocap_session(connect=(), listen=(f"tcp/127.0.0.1:{ports[1]}",))
    frames: list = []
    try:
        cfg = MocapInputConfig(connect=tuple(f"tcp/127.0.0.1:{p}" for p in ports), max_age_s=1.0)
        with MocapInput(cfg, clock=time.monotonic, on_frame=lambda f, t: frames.append(f)) as mi:
            pq, pl = real_s.declare_publisher("mocap/quad/pose"), real_s.declare_publisher("mocap/load/pose")
            fq = fake_s.declare_publisher("mocap/quad/pose")
            probe = encode_pose_stamped(1.0, "world", (0.0, 0.0, 0.0), IDENT)
            deadline = time.monotonic() + 5.0
            while mi.stats()["rejected"]["unknown_body"] < 2 and time.monotonic() < deadline:
                real_s.put("mocap/probe/pose", probe)
                fake_s.put("mocap/probe/pose", probe)
                time.sleep(0.02)
            assert mi.stats()["rejected"]["unknown_body"] >= 2, "links not up"
            t0 = time.monotonic()
            for k in range(60):
                time.sleep(max(0.0, t0 + 0.01 * k - time.monotonic()))
                st = 1.0 + 0.01 * k
                pq.put(encode_pose_stamped(st, "world", (0.001 * k, 0.0, 1.0), IDENT))
                pl.put(encode_pose_stamped(st, "world", (0.001 * k, 0.0, 0.5), IDENT))
                for j in range(1, 13):
                    fq.put(encode_pose_stamped(st + 0.0007 * j, "world",
                                               (3.0 + 0.001 * k, 0.0, 1.0), IDENT))
            while time.monotonic() < deadline and sum(mi.stats()["received"].values()) < 840:
                time.sleep(0.01)
            s = mi.stats()
    finally:
        real_s.close()
        fake_s.close()
    assert sum(s["received"].values()) == 840, s["received"]
    assert s["relocations"] == 0 and s["stamp_resets"] == 0
    assert s["rejected"]["rival_track"] > 0
    assert s["rejected"]["jump"] + s["rejected"]["rival_track"] == 720, s["rejected"]
    assert len(frames) == 60 and all(abs(f.p_quad_ned[1]) < 0.1 for f in frames)  # NED east
