"""StateEstimator end to end: accuracy on the Lissajous stream, cable-state consistency, taut
flag, bad samples, variable dt, reset."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.benchmark import lissajous_stream, run_estimator, score
from companion.estimation.estimator import StateEstimator
from companion.estimation.types import BadSampleError, MocapFrame
from slungload_core.maths import quat_to_R9

L = 1.0


@pytest.fixture(scope="module")
def stream():
    # 30 s of the seed's Lissajous load + swinging cable, 100 Hz, sigma_pos 0.5 mm,
    # sigma_att 0.2 deg, 0.5 % drops, seed 1.
    return lissajous_stream(duration_s=30.0, seed=1, cable_length=L)


@pytest.fixture(scope="module")
def traces(stream):
    frames, _ = stream
    return {vf: run_estimator(StateEstimator(cable_length=L, vel_filter=vf), frames)
            for vf in ("lowpass", "kalman")}


@pytest.fixture(scope="module")
def scores(stream, traces):
    _, truth_at = stream
    return {vf: score(vf, tr, truth_at) for vf, tr in traces.items()}


def test_that_the_stream_has_dropped_frames(stream):
    frames, _ = stream
    dts = np.diff([f.t_capture for f in frames])
    assert 5 <= np.sum(dts > 0.015) <= 30 and np.all(dts > 0.0)


def test_that_kalman_beats_lowpass_20hz_on_velocity_rms_error(scores):
    # Measured (t >= 2 s): lowpass 20 Hz v_L 0.0777, v_Q 0.0785 m/s, lag 9 ms;
    #                      kalman (accel_sigma 5) v_L 0.0306, v_Q 0.0304 m/s, lag 0 ms.
    lp, kf = scores["lowpass"], scores["kalman"]
    assert 0.070 < lp.v_L_rms < 0.085 and 0.070 < lp.v_Q_rms < 0.086
    assert 0.027 < kf.v_L_rms < 0.034 and 0.027 < kf.v_Q_rms < 0.034
    assert kf.v_L_rms < 0.45 * lp.v_L_rms and kf.v_Q_rms < 0.45 * lp.v_Q_rms
    assert 0.008 <= lp.v_lag_s <= 0.010  # dt/2 + discrete low-pass delay = 8.98 ms
    assert kf.v_lag_s <= 0.001


def test_that_accelerations_body_rates_and_attitude_are_within_measured_bounds(scores):
    # Measured: a_L 7.80 / 0.73 m/s^2, omega 0.532 / 0.177 rad/s, attitude 0.343 / 0.243 deg.
    lp, kf = scores["lowpass"], scores["kalman"]
    assert 7.0 < lp.a_L_rms < 8.6 and 0.6 < kf.a_L_rms < 0.85
    assert 0.48 < lp.omega_rms < 0.59 and 0.15 < kf.omega_rms < 0.20
    assert kf.omega_lag_s <= 0.006 and 0.008 <= lp.omega_lag_s <= 0.010
    assert 0.30 < lp.att_rms_deg < 0.39 and kf.att_rms_deg < 0.27
    assert kf.p_L_rms < 0.8 * lp.p_L_rms  # posterior positions beat the raw ones
    assert kf.q_dot_rms < 0.04 and lp.q_dot_rms < 0.1


@pytest.mark.parametrize("vf", ["lowpass", "kalman"])
def test_that_cable_state_is_exactly_consistent_with_the_output_positions(traces, vf):
    tr = traces[vf]
    d = tr.p_L_ned - tr.p_Q_ned
    np.testing.assert_allclose(tr.q, d / np.linalg.norm(d, axis=1, keepdims=True),
                               rtol=0, atol=1e-15)
    rel_v = tr.v_L_ned - tr.v_Q_ned
    proj = rel_v - tr.q * np.sum(tr.q * rel_v, axis=1, keepdims=True)
    np.testing.assert_allclose(tr.q_dot, proj / L, rtol=0, atol=1e-14)


@pytest.mark.parametrize("vf", ["lowpass", "kalman"])
def test_that_omega_L_is_perpendicular_to_q_and_reproduces_q_dot(stream, vf):
    frames, _ = stream
    est = StateEstimator(cable_length=L, vel_filter=vf)
    for f in frames[:500]:
        s = est.update(f)
        scale = max(1.0, float(np.linalg.norm(s.omega_L_ned)))
        assert abs(float(s.omega_L_ned @ s.q_ned)) < 1e-14 * scale
        assert abs(float(s.q_dot_ned @ s.q_ned)) < 1e-14 * scale
        np.testing.assert_allclose(np.cross(s.omega_L_ned, s.q_ned), s.q_dot_ned, atol=1e-14 * scale)
        assert s.cable_length_measured == pytest.approx(
            float(np.linalg.norm(s.p_L_ned - s.p_Q_ned)), rel=1e-15)


def make_frame(t, p_quad=(0.0, 0.0, -2.0), sep=(0.0, 0.0, L), quat=(1.0, 0.0, 0.0, 0.0)):
    p_quad = np.asarray(p_quad, dtype=float)
    return MocapFrame(t_capture=t, p_quad_ned=p_quad, quat_ned_frd=np.array(quat),
                      p_load_ned=p_quad + np.asarray(sep))


@pytest.mark.parametrize("vf", ["lowpass", "kalman"])
@pytest.mark.parametrize("dist,taut", [(L - 0.031, False), (L - 0.029, True), (L, True),
                                       (L + 0.029, True), (L + 0.031, False), (0.3, False)])
def test_that_taut_flag_requires_the_distance_within_tolerance_of_l(vf, dist, taut):
    est = StateEstimator(cable_length=L, vel_filter=vf, taut_tolerance=0.03)
    direction = np.array([0.2, -0.1, 0.97]) / np.linalg.norm([0.2, -0.1, 0.97])
    for k in range(50):
        s = est.update(make_frame(0.01 * k, sep=dist * direction))
    assert s.taut is taut
    assert s.cable_length_measured == pytest.approx(dist, abs=1e-9)
    np.testing.assert_allclose(s.q_ned, direction, atol=1e-9)


@pytest.mark.parametrize("vf", ["lowpass", "kalman"])
def test_that_noiseless_constant_velocity_with_variable_dt_gives_exact_velocity(vf):
    v_Q = np.array([0.8, -0.5, 0.1])
    v_rel = np.array([0.0, 0.3, 0.0])  # load moves relative to quad (swinging out)
    stamps = np.cumsum(np.random.default_rng(11).uniform(0.005, 0.03, 400))
    est = StateEstimator(cable_length=L, vel_filter=vf)
    for t in stamps:
        p_quad = np.array([1.0, 2.0, -2.0]) + v_Q * t
        s = est.update(make_frame(float(t), p_quad=p_quad, sep=np.array([0.0, -1.0, 0.5])
                                  + v_rel * (t - stamps[0])))
    np.testing.assert_allclose(s.v_Q_ned, v_Q, atol=1e-9)
    np.testing.assert_allclose(s.v_L_ned, v_Q + v_rel, atol=1e-9)
    np.testing.assert_allclose(s.a_Q_ned, 0.0, atol=1e-6)
    np.testing.assert_allclose(s.omega_frd, 0.0, atol=1e-12)


def test_that_first_frame_returns_measurement_and_zero_rates():
    est = StateEstimator(cable_length=L)
    s = est.update(make_frame(3.0, quat=(0.0, 0.0, 0.0, -1.0)))
    assert s.t == 3.0 and est.samples_seen == 1
    np.testing.assert_allclose(s.p_Q_ned, [0.0, 0.0, -2.0])
    for name in ("v_L_ned", "a_L_ned", "v_Q_ned", "a_Q_ned", "omega_frd", "q_dot_ned", "omega_L_ned"):
        assert getattr(s, name).tolist() == [0.0, 0.0, 0.0]
    np.testing.assert_allclose(s.R_ned_frd, np.diag([-1.0, -1.0, 1.0]), atol=1e-15)


def test_that_lowpass_passes_the_measured_attitude_through_for_either_sign(stream):
    frames, _ = stream
    est = StateEstimator(cable_length=L, vel_filter="lowpass")
    for f in frames[:20]:
        s = est.update(f)
        expected = np.array(quat_to_R9(tuple(f.quat_ned_frd.tolist()))).reshape(3, 3)
        np.testing.assert_allclose(s.R_ned_frd, expected, atol=1e-15)


def test_that_outputs_are_read_only(stream):
    s = StateEstimator(cable_length=L).update(stream[0][0])
    for name in ("p_L_ned", "v_Q_ned", "R_ned_frd", "q_ned"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(s, name)[0] = 1.0


def corrupt(frame: MocapFrame, name: str, value) -> MocapFrame:
    """A frame mutated after validation (as a buggy producer could)."""
    object.__setattr__(frame, name, np.asarray(value, dtype=float))
    return frame


# Each maker gets the stamp of the last accepted frame.
BAD = {
    "nan position": (lambda t: corrupt(make_frame(t + 0.005), "p_load_ned",
                                       [0.0, math.nan, -1.0]), "non-finite"),
    "inf quaternion": (lambda t: corrupt(make_frame(t + 0.005), "quat_ned_frd",
                                         [math.inf, 0, 0, 0]), "non-finite"),
    "non-unit quaternion": (lambda t: corrupt(make_frame(t + 0.005), "quat_ned_frd",
                                              [0.9, 0, 0, 0]), "expected unit norm"),
    "time backwards": (lambda t: make_frame(t - 0.01), "not after the previous"),
    "duplicate stamp": (lambda t: make_frame(t), "not after the previous"),
    "load on vehicle": (lambda t: make_frame(t + 0.005, sep=(0.0, 0.0, 1e-4)), "marker swap"),
}


@pytest.mark.parametrize("vf", ["lowpass", "kalman"])
@pytest.mark.parametrize("kind", list(BAD))
def test_that_bad_samples_raise_and_leave_the_state_untouched(stream, vf, kind):
    frames = stream[0][:60]
    make_bad, match = BAD[kind]
    clean = StateEstimator(cable_length=L, vel_filter=vf)
    dirty = StateEstimator(cable_length=L, vel_filter=vf)
    for k, f in enumerate(frames):
        expected = clean.update(f)
        got = dirty.update(f)
        if k == 30:
            with pytest.raises(BadSampleError, match=match):
                dirty.update(make_bad(f.t_capture))
    assert dirty.samples_seen == clean.samples_seen == len(frames)
    for name in ("p_L_ned", "v_L_ned", "a_Q_ned", "R_ned_frd", "omega_frd", "omega_L_ned"):
        np.testing.assert_array_equal(getattr(got, name), getattr(expected, name))


def test_that_reset_starts_afresh(stream):
    frames = stream[0]
    est = StateEstimator(cable_length=L)
    for f in frames[100:200]:
        est.update(f)
    est.reset()
    assert est.samples_seen == 0
    fresh = StateEstimator(cable_length=L)
    for f in frames[5:40]:  # earlier stamps than before the reset: accepted
        s_reset = est.update(f)
        s_fresh = fresh.update(f)
    for name in ("p_L_ned", "v_L_ned", "a_Q_ned", "R_ned_frd", "omega_frd"):
        np.testing.assert_array_equal(getattr(s_reset, name), getattr(s_fresh, name))


def test_that_update_rejects_non_frames():
    with pytest.raises(TypeError, match="expected MocapFrame"):
        StateEstimator(cable_length=L).update((0.0, np.zeros(3)))


@pytest.mark.parametrize("kw,match", [
    ({"cable_length": 0.0}, "cable_length must be"),
    ({"cable_length": math.nan}, "cable_length must be"),
    ({"cable_length": 1.0, "vel_filter": "ekf"}, "vel_filter must be one of"),
    ({"cable_length": 1.0, "rate_filter": "x"}, "rate_filter must be one of"),
    ({"cable_length": 1.0, "lowpass_cutoff_hz": -1.0}, "lowpass_cutoff_hz"),
    ({"cable_length": 1.0, "accel_sigma": 0.0}, "accel_sigma"),
    ({"cable_length": 1.0, "pos_sigma": math.inf}, "pos_sigma"),
    ({"cable_length": 1.0, "taut_tolerance": -0.1}, "taut_tolerance"),
    ({"cable_length": 1.0, "rate_filter": "kalman", "att_sigma_rad": 0.0}, "att_sigma_rad"),
])
def test_that_bad_configuration_raises_naming_the_argument(kw, match):
    with pytest.raises(ValueError, match=match):
        StateEstimator(**kw)


def test_that_rate_filter_can_differ_from_vel_filter(stream):
    frames, truth_at = stream
    mixed = score("mixed", run_estimator(StateEstimator(cable_length=L, vel_filter="lowpass",
                                                        rate_filter="kalman"), frames[:1000]),
                  truth_at)
    assert mixed.omega_rms < 0.2 and mixed.v_L_rms > 0.07
