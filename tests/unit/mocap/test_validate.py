"""companion.mocap.validate: ENU/FLU and NED/FRD conversion against slungload_core.frames, every
rejection reason with exact counts, the relocation and clock-reset policies, a property test
of the jump filter; and MocapInputConfig's refusals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from companion.mocap.clocksync import ClockSync
from companion.mocap.input import MocapInputConfig
from companion.mocap.validate import REJECT_REASONS, SampleValidator, position_ned, quat_ned_frd
from companion.mocap.zenoh_source import PoseSample
from slungload_core import frames

IDENT = (0.0, 0.0, 0.0, 1.0)
LAT = 0.002                 # [s] arrival latency used by the helpers


def sample(body, stamp, p=(1.0, 2.0, 3.0), q=IDENT, *, latency=LAT, offset=100.0):
    """A PoseSample of ``body`` captured at mocap time ``stamp``, arriving ``latency`` later on
    a companion clock ``offset`` ahead."""
    return PoseSample(f"mocap/{body}/pose", body, stamp, "world", tuple(p), tuple(q),
                      stamp + offset + latency)


def validator(**kw) -> SampleValidator:
    return SampleValidator(MocapInputConfig(**kw), ClockSync(window_s=1.0))


def random_unit_quats(rng, n):
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# ----------------------------------------------------------------------------- conversion
def test_that_the_float_maps_equal_companion_frames(rng):
    p = rng.normal(size=(50, 3)) * 10
    q = rng.normal(size=(50, 4))
    for pi, qi in zip(p, q):
        np.testing.assert_allclose(position_ned(pi.tolist(), "enu"), frames.p_ned_from_enu(pi),
                                   rtol=0, atol=1e-12)
        np.testing.assert_allclose(
            quat_ned_frd(qi.tolist(), "enu"),
            frames.quat_ned_frd_from_enu_flu(frames.quat_wxyz_from_xyzw(qi)), rtol=0, atol=1e-12)
        np.testing.assert_allclose(position_ned(pi.tolist(), "ned"), pi, rtol=0, atol=0)
        np.testing.assert_allclose(quat_ned_frd(qi.tolist(), "ned"),
                                   frames.quat_wxyz_from_xyzw(qi), rtol=0, atol=0)


@pytest.mark.parametrize("frame", ["enu", "ned"])
def test_that_ned_truth_round_trips_through_the_wire_frame(rng, frame):
    """NED/FRD truth -> what a mocap in ``frame`` sends (via slungload_core.frames) -> validator ->
    the truth again, both quaternion signs."""
    va = validator(frame=frame)
    p_ned = rng.normal(size=(40, 3))
    q_ned = random_unit_quats(rng, 40) * rng.choice([-1.0, 1.0], size=(40, 1))
    for k, (p, q) in enumerate(zip(p_ned, q_ned)):
        if frame == "enu":
            wire_p = frames.p_enu_from_ned(p)
            wire_q = frames.quat_xyzw_from_wxyz(frames.quat_enu_flu_from_ned_frd(q))
        else:
            wire_p, wire_q = p, frames.quat_xyzw_from_wxyz(q)
        out = va.check(sample("quad", 1.0 * k, wire_p.tolist(), wire_q.tolist()))  # no jumps
        assert out is not None, va.rejected
        np.testing.assert_allclose(out.p_ned, p, rtol=0, atol=1e-12)
        np.testing.assert_allclose(out.quat_ned_frd, q, rtol=0, atol=1e-12)
        assert out.kind == "quad" and out.stamp_s == 1.0 * k


def test_that_a_rep103_heading_north_is_the_ned_identity():
    """Independent of frames.py: facing north in ENU is a +90 deg yaw about up; in NED/FRD
    facing north with the body level is the identity attitude. Up 1 m is d = -1."""
    c = math.cos(math.pi / 4)
    out = validator().check(sample("quad", 1.0, (3.0, 4.0, 1.0), (0.0, 0.0, c, c)))
    assert out.p_ned == pytest.approx((4.0, 3.0, -1.0), abs=1e-15)
    assert abs(out.quat_ned_frd[0]) == pytest.approx(1.0, abs=1e-12)


def test_that_a_small_norm_error_is_normalized_and_the_load_orientation_ignored():
    va = validator(quat_tol=0.01)
    out = va.check(sample("quad", 1.0, q=(0.0, 0.0, 0.0, 1.008)))
    assert out is not None and math.fsum(v * v for v in out.quat_ned_frd) == pytest.approx(1.0,
                                                                                          abs=1e-15)
    load = va.check(sample("load", 1.0, q=(0.0, 0.0, 0.0, 0.0)))
    assert load is not None and load.quat_ned_frd is None
    assert va.accepted == {"quad": 1, "load": 1}


# ----------------------------------------------------------------------------- rejections
def counts(va) -> dict:
    return {k: v for k, v in va.rejected.items() if v}


def test_that_unknown_bodies_are_counted_and_configured_names_used():
    va = validator(quad_body="quad2", load_body="load2")
    for body in ("quad", "load", "ghost"):
        assert va.check(sample(body, 1.0)) is None
    assert va.check(sample("quad2", 1.0)) is not None
    assert counts(va) == {"unknown_body": 3}
    assert va.received == {"quad": 1, "load": 0}


def test_that_non_finite_samples_are_rejected():
    va = validator()
    assert va.check(sample("quad", 1.0, p=(math.nan, 0.0, 0.0))) is None
    assert va.check(sample("quad", 1.01, q=(0.0, math.inf, 0.0, 1.0))) is None
    assert va.check(sample("load", math.nan)) is None
    assert counts(va) == {"non_finite": 3}


@pytest.mark.parametrize("q", [(0.0, 0.0, 0.0, 1.02), (0.0, 0.0, 0.0, 0.0), (1.0, 1.0, 0.0, 0.0)])
def test_that_a_non_unit_quaternion_is_rejected(q):
    va = validator(quat_tol=0.01)
    assert va.check(sample("quad", 1.0, q=q)) is None
    assert counts(va) == {"bad_quaternion": 1}


def test_that_non_monotonic_stamps_are_rejected_per_body():
    va = validator()
    assert va.check(sample("quad", 1.00)) is not None
    assert va.check(sample("load", 0.99)) is not None     # per body: the load's own first
    assert va.check(sample("quad", 1.00)) is None         # duplicate
    assert va.check(sample("quad", 0.50)) is None         # older
    assert va.check(sample("quad", 1.01)) is not None
    assert counts(va) == {"non_monotonic_stamp": 2}


def test_that_a_jump_is_rejected_and_the_track_kept():
    va = validator(max_speed_m_s=10.0, jump_margin_m=0.05)
    assert va.check(sample("quad", 1.00, (0.0, 0.0, 1.0))) is not None
    # 10 ms later the bound is 10 * 0.01 + 0.05 = 0.15 m
    assert va.check(sample("quad", 1.01, (0.14, 0.0, 1.0))) is not None
    assert va.check(sample("quad", 1.02, (0.14, 0.16, 1.0))) is None
    assert va.check(sample("quad", 1.03, (0.14, 0.0, 1.2))) is not None  # 0.2 <= 10*0.02+0.05
    assert counts(va) == {"jump": 1}


def test_that_consistent_jumps_relocate_after_relocate_n_and_scattered_ones_never():
    va = validator(relocate_n=4)
    va.check(sample("quad", 0.0, (0.0, 0.0, 1.0)))
    got = [va.check(sample("quad", 0.01 * k, (5.0, 0.0, 1.0))) is not None for k in range(1, 7)]
    assert got == [False, False, False, True, True, True]
    assert va.relocations == 1 and counts(va) == {"jump": 3}
    vb = validator(relocate_n=2)
    vb.check(sample("load", 0.0, (0.0, 0.0, 1.0)))
    for k in range(1, 21):                                 # alternating far-apart outliers
        assert vb.check(sample("load", 0.01 * k, (5.0 * (-1) ** k, 0.0, 1.0))) is None
    assert vb.relocations == 0 and counts(vb) == {"jump": 20}


def test_that_a_future_stamp_is_rejected_without_locking_the_body_out():
    va = validator()
    for k in range(10):
        assert va.check(sample("quad", 0.01 * k)) is not None
    off = va.clock_sync.offset
    # stamped 1 s ahead of the stream, arriving now
    bad = PoseSample("mocap/quad/pose", "quad", 1.09, "world", (1.0, 2.0, 3.0), IDENT,
                     0.095 + 100.0)
    assert va.check(bad) is None
    assert va.check(sample("quad", 0.10)) is not None
    assert counts(va) == {"future_stamp": 1} and va.clock_sync.offset == off


def test_that_a_late_sample_is_stale():
    va = validator(max_age_s=0.05)
    for k in range(10):
        assert va.check(sample("quad", 0.01 * k)) is not None
    assert va.check(sample("quad", 0.10, latency=LAT + 0.049)) is not None
    assert va.check(sample("quad", 0.11, latency=LAT + 0.051)) is None
    assert va.check(sample("load", 0.11, latency=LAT + 0.3)) is None
    assert counts(va) == {"stale": 2}


def test_that_a_backward_clock_reset_is_accepted_after_stamp_reset_n():
    va = validator(stamp_reset_n=3)
    for k in range(50):
        va.check(sample("quad", 1000.0 + 0.01 * k))
    # the mocap host's clock steps back to 0; arrivals continue on the companion clock
    t_arr0 = 1000.49 + 100.0 + LAT
    got = [va.check(PoseSample("mocap/quad/pose", "quad", 0.01 * k, "world", (1.0, 2.0, 3.0),
                               IDENT, t_arr0 + 0.01 * k)) is not None for k in range(1, 8)]
    assert got == [False, False, True, True, True, True, True]
    assert va.stamp_resets == 1 and va.clock_sync.resets == 1
    assert counts(va) == {"non_monotonic_stamp": 2}
    assert va.clock_sync.to_local(0.07) == pytest.approx(t_arr0 + 0.07 - LAT, abs=0.01)


def test_that_scattered_old_stamps_never_reset_the_clock():
    va = validator(stamp_reset_n=2)
    va.check(sample("quad", 10.0))
    for k in range(10):                       # old stamps, but not increasing among themselves
        assert va.check(sample("quad", 5.0 - k * 0.1)) is None
    assert va.stamp_resets == 0 and counts(va) == {"non_monotonic_stamp": 10}


def test_that_each_sample_counts_once_and_rejections_leave_accepted_consistent():
    va = validator()
    feed = [sample("quad", 0.0), sample("ghost", 0.0), sample("quad", 0.0),
            sample("quad", 0.01, (9.0, 9.0, 9.0)), sample("quad", 0.02, q=(0, 0, 0, 3.0)),
            sample("quad", 0.02)]
    for s in feed:
        va.check(s)
    assert sum(va.rejected.values()) + sum(va.accepted.values()) == len(feed)
    assert set(va.rejected) == set(REJECT_REASONS)


@given(steps=st.lists(st.tuples(st.floats(0.001, 0.05),
                                st.tuples(*[st.floats(-1.0, 1.0)] * 3)), min_size=2, max_size=60),
       outlier_at=st.integers(1, 59), extra=st.floats(0.01, 100.0))
def test_property_motion_within_the_speed_bound_passes_and_an_outlier_beyond_it_never(
        steps, outlier_at, extra):
    """A path whose every step is at most v_max * dt (+ margin) is accepted entirely; one
    sample displaced by more than the bound (from the last accepted) is rejected and the path
    goes on being accepted after it."""
    vmax, margin = 10.0, 0.05
    va = validator(max_speed_m_s=vmax, jump_margin_m=margin, max_age_s=1.0)
    t, p = 0.0, [0.0, 0.0, 0.0]
    assert va.check(sample("quad", t, p, latency=0.0)) is not None
    outlier_at = min(outlier_at, len(steps) - 1)
    for k, (dt, d) in enumerate(steps):
        t_new = t + dt
        n = math.sqrt(sum(v * v for v in d)) or 1.0
        step = [v / n * vmax * dt * 0.999 for v in d]
        if k == outlier_at:
            r = vmax * (t_new - t) + margin + extra
            bad = [p[0] + r, p[1], p[2]]
            assert va.check(sample("quad", t + dt / 2, bad, latency=0.0)) is None
        p = [a + b for a, b in zip(p, step)]
        t = t_new
        assert va.check(sample("quad", t, p, latency=0.0)) is not None
    assert va.rejected["jump"] == 1 and va.relocations == 0


# ----------------------------------------------------------------------------- config
@pytest.mark.parametrize("kw, match", [
    ({"frame": "flu"}, r"frame: expected one of \('enu', 'ned'\), got 'flu'"),
    ({"quad_body": "a/b"}, "quad_body: expected a body name"),
    ({"load_body": "quad"}, "load_body: expected a name other than quad_body"),
    ({"namespace": "mocap/*"}, "namespace: expected a zenoh key prefix"),
    ({"connect": ("tcp/10.0.0.2:7447",)}, "connect: .*loopback"),
    ({"connect": "tcp/127.0.0.1:7447"}, "connect: expected a sequence"),
    ({"max_age_s": 0.0}, "max_age_s: expected a finite number > 0"),
    ({"max_speed_m_s": math.inf}, "max_speed_m_s"),
    ({"jump_margin_m": -0.1}, "jump_margin_m: expected a finite number >= 0"),
    ({"quat_tol": 1.5}, r"quat_tol: expected a number in \(0, 1\)"),
    ({"relocate_n": 1}, "relocate_n: expected an int >= 2"),
    ({"stamp_reset_n": 2.0}, "stamp_reset_n: expected an int >= 2"),
    ({"clock_min_latency_s": 0.06}, "clock_min_latency_s: expected less than max_age_s"),
    ({"mode": "server"}, "mode: expected one of"),
])
def test_that_bad_config_values_are_refused_naming_the_field(kw, match):
    with pytest.raises(ValueError, match=match):
        MocapInputConfig(**kw)


def test_that_remote_endpoints_need_allow_remote_and_vehicle_names_follow_the_index():
    cfg = MocapInputConfig(connect=("tcp/10.0.0.2:7447",), allow_remote=True)
    assert cfg.connect == ("tcp/10.0.0.2:7447",)
    v2 = MocapInputConfig.for_vehicle(2, frame="ned")
    assert (v2.quad_body, v2.load_body, v2.frame) == ("quad2", "load2", "ned")
    assert MocapInputConfig.for_vehicle(0).quad_body == "quad"


def test_that_from_mapping_names_unknown_keys_and_bad_values():
    cfg = MocapInputConfig.from_mapping({"frame": "ned", "connect": ["tcp/127.0.0.1:7460"]})
    assert cfg.connect == ("tcp/127.0.0.1:7460",) and cfg.frame == "ned"
    with pytest.raises(ValueError, match=r"\[mocap\] max_age: unknown key"):
        MocapInputConfig.from_mapping({"max_age": 0.1})
    with pytest.raises(ValueError, match=r"\[mocap\] MocapInputConfig.quat_tol"):
        MocapInputConfig.from_mapping({"quat_tol": 0})
