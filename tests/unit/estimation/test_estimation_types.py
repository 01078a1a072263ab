"""MocapFrame / EstimatedState validation: shapes, finiteness, unit norms, expected-vs-got."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.estimation.types import QUAT_NORM_TOL, BadSampleError, EstimatedState, MocapFrame


def frame(**overrides) -> MocapFrame:
    kw = dict(t_capture=1.0, p_quad_ned=np.array([0.0, 0.0, -2.0]),
              quat_ned_frd=np.array([1.0, 0.0, 0.0, 0.0]), p_load_ned=np.array([0.0, 0.0, -1.0]))
    kw.update(overrides)
    return MocapFrame(**kw)


def state_kwargs() -> dict:
    z = np.zeros(3)
    return dict(t=1.0, p_L_ned=z, v_L_ned=z, a_L_ned=z, p_Q_ned=z, v_Q_ned=z, a_Q_ned=z,
                R_ned_frd=np.eye(3), omega_frd=z, q_ned=np.array([0.0, 0.0, 1.0]), q_dot_ned=z,
                omega_L_ned=z, cable_length_measured=1.0, taut=True)


def test_that_bad_sample_error_is_a_value_error():
    assert issubclass(BadSampleError, ValueError)


def test_that_frame_copies_to_read_only_float64():
    src = np.array([1, 2, 3])
    f = frame(p_quad_ned=src, p_load_ned=[1.0, 2.0, 4.0])
    src[0] = 99
    assert f.p_quad_ned.dtype == np.float64 and f.p_quad_ned.tolist() == [1.0, 2.0, 3.0]
    assert isinstance(f.p_load_ned, np.ndarray)
    with pytest.raises(ValueError):
        f.p_quad_ned[0] = 5.0


@pytest.mark.parametrize("name", ["p_quad_ned", "p_load_ned"])
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_that_frame_rejects_non_finite_positions(name, bad):
    with pytest.raises(BadSampleError, match=f"{name}: expected finite"):
        frame(**{name: np.array([0.0, bad, -1.0])})


def test_that_frame_rejects_non_finite_stamp_and_quaternion():
    with pytest.raises(BadSampleError, match="t_capture"):
        frame(t_capture=math.nan)
    with pytest.raises(BadSampleError, match="quat_ned_frd: expected finite"):
        frame(quat_ned_frd=np.array([math.nan, 0.0, 0.0, 0.0]))


def test_that_frame_rejects_wrong_shapes_saying_expected_and_got():
    with pytest.raises(BadSampleError, match=r"expected shape \(3,\), got \(4,\)"):
        frame(p_quad_ned=np.zeros(4))
    with pytest.raises(BadSampleError, match=r"expected shape \(4,\), got \(3,\)"):
        frame(quat_ned_frd=np.array([1.0, 0.0, 0.0]))


def test_that_frame_rejects_non_unit_quaternion_beyond_tolerance_only():
    frame(quat_ned_frd=np.array([1.0 + 0.5 * QUAT_NORM_TOL, 0.0, 0.0, 0.0]))
    with pytest.raises(BadSampleError, match="expected unit norm.*got norm 1.00001"):
        frame(quat_ned_frd=np.array([1.00001, 0.0, 0.0, 0.0]))
    with pytest.raises(BadSampleError, match="got norm 0"):
        frame(quat_ned_frd=np.zeros(4))


def test_that_frame_rejects_non_numeric_stamp():
    with pytest.raises(BadSampleError, match="t_capture"):
        frame(t_capture="1.0")
    with pytest.raises(BadSampleError, match="t_capture"):
        frame(t_capture=True)


def test_that_frame_accepts_huge_but_finite_values():
    f = frame(p_quad_ned=np.array([1e308, 1e308, 0.0]))  # the float sum overflows; values don't
    assert f.p_quad_ned[0] == 1e308


def test_that_state_accepts_a_valid_state():
    s = EstimatedState(**state_kwargs())
    assert s.taut is True and s.q_ned.tolist() == [0.0, 0.0, 1.0]


@pytest.mark.parametrize("name,value,match", [
    ("v_L_ned", np.zeros(2), r"EstimatedState.v_L_ned: expected shape \(3,\), got \(2,\)"),
    ("R_ned_frd", np.eye(4), r"EstimatedState.R_ned_frd: expected shape \(3, 3\), got \(4, 4\)"),
    ("omega_frd", np.array([0.0, math.nan, 0.0]), "omega_frd: expected finite"),
    ("a_Q_ned", [0.0, 0.0, 0.0], "a_Q_ned: expected numpy array"),
    ("q_ned", np.array([0.0, 0.0, 1.1]), "q_ned: expected unit vector"),
    ("t", math.inf, "t: expected finite"),
    ("cable_length_measured", -1.0, "cable_length_measured"),
    ("taut", 1, "taut: expected bool"),
])
def test_that_state_rejects_bad_fields(name, value, match):
    kw = state_kwargs()
    kw[name] = value
    with pytest.raises(ValueError, match=match):
        EstimatedState(**kw)


FLOATS = [float(i) for i in range(30)] + [0.0, 0.6, 0.8] + [0.5] * 6  # q = (0, 0.6, 0.8) at 30:33


def test_that_from_floats_lays_the_fields_out_in_the_estimators_order():
    s = EstimatedState.from_floats(2.0, FLOATS, 1.0, True)
    assert s.p_L_ned.tolist() == [0.0, 1.0, 2.0] and s.p_Q_ned.tolist() == [3.0, 4.0, 5.0]
    assert s.v_L_ned.tolist() == [6.0, 7.0, 8.0] and s.a_Q_ned.tolist() == [15.0, 16.0, 17.0]
    assert s.R_ned_frd.tolist() == [[18.0, 19.0, 20.0], [21.0, 22.0, 23.0], [24.0, 25.0, 26.0]]
    assert s.omega_frd.tolist() == [27.0, 28.0, 29.0] and s.q_ned.tolist() == [0.0, 0.6, 0.8]
    assert s.t == 2.0 and s.taut is True and s.cable_length_measured == 1.0
    with pytest.raises(ValueError):
        s.q_ned[0] = 1.0  # read-only, as from the constructor's estimator path


@pytest.mark.parametrize("index,value,match", [
    (27, math.nan, "omega_frd: expected finite"),
    (4, math.inf, "p_Q_ned: expected finite"),
    (32, 0.9, "q_ned: expected unit vector"),
])
def test_that_from_floats_rejects_what_the_constructor_rejects(index, value, match):
    values = list(FLOATS)
    values[index] = value
    with pytest.raises(ValueError, match=match):
        EstimatedState.from_floats(2.0, values, 1.0, True)
    with pytest.raises(ValueError, match="t: expected finite"):
        EstimatedState.from_floats(math.nan, FLOATS, 1.0, True)
    with pytest.raises(ValueError, match="taut: expected bool"):
        EstimatedState.from_floats(2.0, FLOATS, 1.0, 1)
