"""Body rate from successive attitudes: exactness, quaternion signs, noise, dropped frames."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.benchmark import rms_norm
from companion.estimation.body_rate import AttitudeKalman, LogMapLowpassRate
from companion.estimation.synthetic import constant_rate_truth, quat_exp_np, sample_frames

ATT_SIGMA = math.radians(0.2)
OMEGA = (0.5, -0.3, 1.0)
Q0 = tuple(np.array([0.9, 0.1, -0.3, 0.2]) / np.linalg.norm([0.9, 0.1, -0.3, 0.2]))


def filters():
    return [LogMapLowpassRate(20.0), AttitudeKalman(20.0, ATT_SIGMA)]


def run(filt, frames):
    out = []
    for k, f in enumerate(frames):
        dt = 0.0 if k == 0 else f.t_capture - frames[k - 1].t_capture
        out.append(filt.update(dt, tuple(f.quat_ned_frd.tolist())))
    return [np.array(q) for q, _ in out], np.array([w for _, w in out])


def constant_rate_frames(n=600, **noise):
    truth = constant_rate_truth(0.01 * np.arange(n), omega_frd=OMEGA, quat0_ned_frd=Q0)
    kw = dict(pos_sigma=0.0, att_sigma_rad=0.0, drop_fraction=0.05, seed=7, flip_signs=True)
    kw.update(noise)
    frames, kept = sample_frames(truth, **kw)
    return truth, frames, kept


@pytest.mark.parametrize("filt", filters(), ids=["lowpass", "kalman"])
def test_that_noiseless_constant_rate_is_recovered_exactly_despite_drops_and_sign_flips(filt):
    truth, frames, kept = constant_rate_frames()
    assert len(frames) < 600 and np.any(np.diff(kept) > 1)  # there are drops
    _, omega = run(filt, frames)
    np.testing.assert_allclose(omega[-100:], np.broadcast_to(OMEGA, (100, 3)), atol=1e-9)


def test_that_kalman_tracks_constant_angular_acceleration_about_a_fixed_axis_exactly():
    axis = np.array([0.48, 0.6, -0.64])
    t = np.cumsum(np.random.default_rng(5).uniform(0.005, 0.03, 500))  # variable dt
    angle = 0.3 * t + 0.5 * 2.0 * t * t
    quats = quat_exp_np(angle[:, None] * axis)
    kf = AttitudeKalman(20.0, ATT_SIGMA)
    omega = None
    for k in range(len(t)):
        q, omega = kf.update(0.0 if k == 0 else t[k] - t[k - 1], tuple(quats[k].tolist()))
    np.testing.assert_allclose(omega, (0.3 + 2.0 * t[-1]) * axis, atol=1e-7)
    np.testing.assert_allclose(np.abs(np.dot(q, quats[-1])), 1.0, atol=1e-12)


@pytest.mark.parametrize("filt_pair", [(LogMapLowpassRate(20.0), LogMapLowpassRate(20.0)),
                                       (AttitudeKalman(20.0, ATT_SIGMA),
                                        AttitudeKalman(20.0, ATT_SIGMA))],
                         ids=["lowpass", "kalman"])
def test_that_the_quaternion_sign_does_not_change_the_rate(filt_pair):
    _, flipped, _ = constant_rate_frames(att_sigma_rad=ATT_SIGMA, flip_signs=True)
    _, plain, _ = constant_rate_frames(att_sigma_rad=ATT_SIGMA, flip_signs=False)
    _, w_flipped = run(filt_pair[0], flipped)
    _, w_plain = run(filt_pair[1], plain)
    np.testing.assert_allclose(w_flipped, w_plain, atol=1e-9)


def test_that_noisy_constant_rate_error_is_bounded_and_kalman_is_3x_better():
    # 10 s at 100 Hz, 0.2 deg per-axis attitude noise, 0.5 % drops, seed 3.
    # Measured: lowpass 20 Hz 0.539 rad/s, kalman (ang_accel_sigma 20) 0.161 rad/s RMS.
    truth, frames, kept = constant_rate_frames(n=1000, att_sigma_rad=ATT_SIGMA,
                                               drop_fraction=0.005, seed=3)
    t = truth.t[kept]
    m = t >= 1.0
    errs = {}
    for name, filt in zip(("lowpass", "kalman"), filters()):
        _, omega = run(filt, frames)
        err = omega[m] - np.asarray(OMEGA)
        errs[name] = rms_norm(err)
        assert np.all(np.abs(err.mean(axis=0)) < 0.02)  # no bias, just noise
    # white-noise theory for the backward difference alone: sqrt(3 * 2) sigma / dt = 0.855
    assert 0.45 < errs["lowpass"] < 0.62
    assert 0.13 < errs["kalman"] < 0.19
    assert errs["kalman"] < errs["lowpass"] / 3.0


def test_that_kalman_attitude_is_closer_to_truth_than_the_measurement():
    truth, frames, kept = constant_rate_frames(n=1000, att_sigma_rad=ATT_SIGMA,
                                               drop_fraction=0.005, seed=3)
    quats, _ = run(AttitudeKalman(20.0, ATT_SIGMA), frames)
    true_q = truth.quat_ned_frd[kept]

    def angle_rms(qs):
        dots = np.abs(np.sum(np.asarray(qs) * true_q, axis=1)).clip(max=1.0)
        return float(np.sqrt(np.mean((2 * np.arccos(dots[100:])) ** 2)))

    meas = [f.quat_ned_frd for f in frames]
    assert angle_rms(quats) < 0.75 * angle_rms(meas)
