"""slungload_core.frames: ENU/FLU (REP-103, ROS order) <-> NED/FRD (Hamilton w-first)."""

import math

import numpy as np
import pytest
from hypothesis import given

from slungload_core import frames
from slungload_core.geometry import so3
from tests.unit.geometry.strategies import unit_quat, vec3

T = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
D = np.diag([1.0, -1.0, -1.0])


def yaw_pitch_roll_ned(R_ned_frd: np.ndarray) -> tuple[float, float, float]:
    """ZYX Euler angles [rad] of R_ned_frd (aerospace yaw, pitch, roll)."""
    yaw = math.atan2(R_ned_frd[1, 0], R_ned_frd[0, 0])
    pitch = -math.asin(max(-1.0, min(1.0, R_ned_frd[2, 0])))
    roll = math.atan2(R_ned_frd[2, 1], R_ned_frd[2, 2])
    return yaw, pitch, roll


def Rz(a: float) -> np.ndarray:
    return so3.exp_map([0.0, 0.0, a])


def Ry(a: float) -> np.ndarray:
    return so3.exp_map([0.0, a, 0.0])


def test_positions_swap_east_north_and_flip_up():
    np.testing.assert_array_equal(frames.p_ned_from_enu([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    np.testing.assert_array_equal(frames.p_enu_from_ned([2.0, 1.0, -3.0]), [1.0, 2.0, 3.0])


def test_gravity_points_down_in_ned():
    g_enu = np.array([0.0, 0.0, -9.81])
    np.testing.assert_array_equal(frames.p_ned_from_enu(g_enu), [0.0, 0.0, 9.81])


@given(vec3)
def test_vector_round_trips(p):
    np.testing.assert_array_equal(frames.p_enu_from_ned(frames.p_ned_from_enu(p)), p)
    np.testing.assert_array_equal(frames.v_flu_from_frd(frames.v_frd_from_flu(p)), p)
    np.testing.assert_array_equal(frames.p_ned_from_enu(p), T @ p)
    np.testing.assert_array_equal(frames.v_frd_from_flu(p), D @ p)


def test_body_vectors_flip_left_and_up():
    np.testing.assert_array_equal(frames.v_frd_from_flu([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])


def test_batches_of_vectors_and_quaternions():
    P = np.arange(6.0).reshape(2, 3)
    np.testing.assert_array_equal(frames.p_ned_from_enu(P)[1], frames.p_ned_from_enu(P[1]))
    Q = np.array([[1.0, 0, 0, 0], [0.5, 0.5, 0.5, 0.5]])
    np.testing.assert_array_equal(frames.quat_ned_frd_from_enu_flu(Q)[1],
                                  frames.quat_ned_frd_from_enu_flu(Q[1]))
    R = np.stack([np.eye(3), Rz(0.3)])
    np.testing.assert_allclose(frames.R_ned_frd_from_R_enu_flu(R)[1],
                               frames.R_ned_frd_from_R_enu_flu(R[1]), atol=0)


@given(unit_quat(), vec3)
def test_rotation_conversion_maps_body_vectors_consistently(q, v_flu):
    R_enu_flu = so3.quat_to_R(q)
    R_ned_frd = frames.R_ned_frd_from_R_enu_flu(R_enu_flu)
    assert so3.is_rotation(R_ned_frd, tol=1e-12)
    v_ned = R_ned_frd @ frames.v_frd_from_flu(v_flu)
    np.testing.assert_allclose(v_ned, frames.p_ned_from_enu(R_enu_flu @ v_flu), atol=1e-12)
    np.testing.assert_allclose(frames.R_enu_flu_from_R_ned_frd(R_ned_frd), R_enu_flu, atol=1e-15)


@given(unit_quat())
def test_quaternion_conversion_matches_matrix_conversion(q):
    q_ned = frames.quat_ned_frd_from_enu_flu(q)
    assert np.linalg.norm(q_ned) == pytest.approx(1.0, abs=1e-14)
    np.testing.assert_allclose(so3.quat_to_R(q_ned),
                               frames.R_ned_frd_from_R_enu_flu(so3.quat_to_R(q)), atol=1e-12)
    np.testing.assert_allclose(frames.quat_enu_flu_from_ned_frd(q_ned), q, atol=1e-15)


@given(unit_quat())
def test_both_quaternion_signs_give_the_same_ned_attitude(q):
    a = frames.quat_ned_frd_from_enu_flu(q)
    b = frames.quat_ned_frd_from_enu_flu(-q)
    np.testing.assert_array_equal(b, -a)
    np.testing.assert_allclose(so3.quat_to_R(a), so3.quat_to_R(b), atol=0)


def test_vehicle_pointing_north_has_yaw_90_in_enu_and_0_in_ned():
    c = math.sqrt(0.5)
    q_enu_flu = np.array([c, 0.0, 0.0, c])  # yaw +90 deg about ENU up: nose to north
    q_ned_frd = frames.quat_ned_frd_from_enu_flu(q_enu_flu)
    np.testing.assert_allclose(q_ned_frd, [1.0, 0.0, 0.0, 0.0], atol=1e-15)
    yaw, pitch, roll = yaw_pitch_roll_ned(frames.R_ned_frd_from_R_enu_flu(Rz(math.pi / 2)))
    assert (yaw, pitch, roll) == pytest.approx((0.0, 0.0, 0.0), abs=1e-15)


def test_vehicle_pointing_east_is_yaw_90_in_ned():
    yaw, _, _ = yaw_pitch_roll_ned(frames.R_ned_frd_from_R_enu_flu(np.eye(3)))
    assert yaw == pytest.approx(math.pi / 2, abs=1e-15)


@pytest.mark.parametrize("yaw_enu", [0.0, math.pi / 2, 2.0])
def test_nose_up_pitch_stays_nose_up(yaw_enu):
    # FLU y points left: a negative rotation about it lifts the nose.
    R_enu_flu = Rz(yaw_enu) @ Ry(-0.2)
    nose_enu = R_enu_flu @ [1.0, 0.0, 0.0]
    assert nose_enu[2] > 0.0  # up in ENU
    R_ned_frd = frames.R_ned_frd_from_R_enu_flu(R_enu_flu)
    nose_ned = R_ned_frd @ [1.0, 0.0, 0.0]
    assert nose_ned[2] == pytest.approx(-math.sin(0.2), abs=1e-15)  # negative down = up
    _, pitch, roll = yaw_pitch_roll_ned(R_ned_frd)
    assert pitch == pytest.approx(0.2, abs=1e-14)  # positive pitch in FRD is nose up
    assert roll == pytest.approx(0.0, abs=1e-14)
    yaw, _, _ = yaw_pitch_roll_ned(R_ned_frd)
    assert yaw == pytest.approx(math.remainder(math.pi / 2 - yaw_enu, 2 * math.pi), abs=1e-14)


def test_quaternion_order_conversions():
    np.testing.assert_array_equal(frames.quat_wxyz_from_xyzw([1.0, 2.0, 3.0, 4.0]),
                                  [4.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(frames.quat_xyzw_from_wxyz([4.0, 1.0, 2.0, 3.0]),
                                  [1.0, 2.0, 3.0, 4.0])


@given(unit_quat())
def test_quaternion_order_round_trip(q):
    np.testing.assert_array_equal(frames.quat_wxyz_from_xyzw(frames.quat_xyzw_from_wxyz(q)), q)


def test_bad_shapes_name_the_argument():
    with pytest.raises(ValueError, match=r"Expected `q_xyzw` to have shape \(\.\.\., 4\), got \(3,\)"):
        frames.quat_wxyz_from_xyzw([0.0, 0.0, 1.0])
    with pytest.raises(ValueError, match=r"Expected `p_enu` to have shape"):
        frames.p_ned_from_enu([1.0, 2.0])
    with pytest.raises(ValueError, match=r"Expected `R_enu_flu` to have shape"):
        frames.R_ned_frd_from_R_enu_flu(np.eye(4))
