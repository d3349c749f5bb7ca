"""Rotation helpers: hand-derived cases, round trips and agreement with MuJoCo (w, x, y, z)."""

import mujoco
import numpy as np
import pytest

from interscene_core import rotations as rot

Z = np.array([0.0, 0.0, 1.0])
RNG = np.random.default_rng(7)


def random_quats(n):
    return rot.normalise(RNG.normal(size=(n, 4)))


def test_quarter_turn_about_z_maps_x_to_y():
    q = rot.quat_from_axis_angle(Z, np.pi / 2)
    np.testing.assert_allclose(q, [np.sqrt(0.5), 0, 0, np.sqrt(0.5)], atol=1e-12)
    np.testing.assert_allclose(rot.quat_rotate(q, [1.0, 0, 0]), [0, 1, 0], atol=1e-12)


def test_quarter_turn_about_x_matrix():
    q = rot.quat_from_axis_angle([2.0, 0, 0], np.pi / 2)  # axis length does not matter
    expected = np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]], dtype=float)
    np.testing.assert_allclose(rot.quat_to_matrix(q), expected, atol=1e-12)


def test_product_applies_right_factor_first():
    about_z = rot.quat_from_axis_angle(Z, np.pi / 2)
    about_x = rot.quat_from_axis_angle([1.0, 0, 0], np.pi / 2)
    # y --x--> z --z--> z ;  y --z--> -x --x--> -x
    np.testing.assert_allclose(rot.quat_rotate(rot.quat_mul(about_z, about_x), [0, 1.0, 0]), [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(rot.quat_rotate(rot.quat_mul(about_x, about_z), [0, 1.0, 0]), [-1, 0, 0], atol=1e-12)


def test_matches_mujoco_on_random_quaternions():
    a, b = random_quats(20), random_quats(20)
    v = RNG.normal(size=(20, 3))
    for i in range(20):
        expected_product = np.zeros(4)
        mujoco.mju_mulQuat(expected_product, a[i], b[i])
        np.testing.assert_allclose(rot.quat_mul(a[i], b[i]), expected_product, atol=1e-12)
        expected_vec = np.zeros(3)
        mujoco.mju_rotVecQuat(expected_vec, v[i], a[i])
        np.testing.assert_allclose(rot.quat_rotate(a[i], v[i]), expected_vec, atol=1e-12)
        expected_mat = np.zeros(9)
        mujoco.mju_quat2Mat(expected_mat, a[i])
        np.testing.assert_allclose(rot.quat_to_matrix(a[i]).ravel(), expected_mat, atol=1e-12)


def test_conjugate_inverts():
    q = random_quats(10)
    np.testing.assert_allclose(rot.quat_mul(q, rot.quat_conj(q)), np.tile([1.0, 0, 0, 0], (10, 1)), atol=1e-12)


@pytest.mark.parametrize("angle", [0.0, 1e-8, 0.3, np.pi / 2, np.pi - 1e-6, np.pi])
@pytest.mark.parametrize("axis", [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, -2, 0.5)])
def test_matrix_round_trip_covers_every_branch(angle, axis):
    q = rot.quat_from_axis_angle(np.asarray(axis, float), angle)
    back = rot.quat_from_matrix(rot.quat_to_matrix(q))
    # q and -q are the same rotation; quat_from_matrix returns w >= 0.
    assert np.isclose(abs(np.dot(back, q)), 1.0, atol=1e-9)
    assert back[0] >= 0


def test_matrix_round_trip_vectorised():
    q = random_quats(24).reshape(2, 3, 4, 4)
    back = rot.quat_from_matrix(rot.quat_to_matrix(q))
    assert back.shape == (2, 3, 4, 4)
    np.testing.assert_allclose(np.abs(np.sum(back * q, axis=-1)), 1.0, atol=1e-12)


def test_exp_map_hand_values():
    np.testing.assert_allclose(rot.exp_map_to_quat([0, 0, np.pi]), [0, 0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(rot.exp_map_to_quat(np.zeros(3)), [1, 0, 0, 0])
    np.testing.assert_allclose(rot.quat_to_exp_map([1.0, 0, 0, 0]), np.zeros(3))
    np.testing.assert_allclose(rot.quat_to_exp_map(rot.quat_from_axis_angle([0, 1.0, 0], 0.5)), [0, 0.5, 0], atol=1e-12)


def test_exp_map_round_trip_and_small_angles():
    for scale in (1e-12, 1e-8, 1e-5, 1.0, 3.0):
        v = rot.normalise(RNG.normal(size=(50, 3))) * scale
        q = rot.exp_map_to_quat(v)
        np.testing.assert_allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-12)
        np.testing.assert_allclose(rot.quat_to_exp_map(q), v, rtol=1e-9, atol=1e-15)
        np.testing.assert_allclose(rot.quat_to_exp_map(-q), v, rtol=1e-9, atol=1e-15)


def test_tan_norm_is_rotated_x_then_z():
    np.testing.assert_allclose(rot.quat_to_tan_norm([1.0, 0, 0, 0]), [1, 0, 0, 0, 0, 1])
    pitch = rot.quat_from_axis_angle([0, 1.0, 0], np.pi / 2)  # x -> -z, z -> x
    np.testing.assert_allclose(rot.quat_to_tan_norm(pitch), [0, 0, -1, 1, 0, 0], atol=1e-12)
    assert rot.quat_to_tan_norm(random_quats(6).reshape(2, 3, 4)).shape == (2, 3, 6)


def test_heading_ignores_pitch_and_roll():
    yaw = np.deg2rad(30.0)
    q = rot.quat_mul(rot.quat_from_axis_angle(Z, yaw),
                     rot.quat_mul(rot.quat_from_axis_angle([0, 1.0, 0], 0.35),
                                  rot.quat_from_axis_angle([1.0, 0, 0], -0.2)))
    assert np.isclose(rot.heading_angle(q), yaw)
    np.testing.assert_allclose(rot.quat_rotate(rot.heading_quat(q), [1.0, 0, 0]),
                               [np.cos(yaw), np.sin(yaw), 0], atol=1e-12)
    local = rot.quat_mul(rot.heading_quat_inv(q), q)
    assert np.isclose(rot.heading_angle(local), 0.0, atol=1e-12)


def test_heading_vectorised():
    yaws = np.linspace(-3.0, 3.0, 7)
    q = rot.quat_from_axis_angle(np.broadcast_to(Z, (7, 3)), yaws)
    np.testing.assert_allclose(rot.heading_angle(q), yaws, atol=1e-12)
    np.testing.assert_allclose(rot.quat_mul(rot.heading_quat_inv(q), rot.heading_quat(q)),
                               np.tile([1.0, 0, 0, 0], (7, 1)), atol=1e-12)


def test_normalise_leaves_zero_vector_alone():
    np.testing.assert_allclose(rot.normalise([3.0, 0, 4.0]), [0.6, 0, 0.8])
    np.testing.assert_array_equal(rot.normalise(np.zeros(4)), np.zeros(4))


def test_wrap_angle_into_half_open_interval():
    angles = np.array([0.0, 0.5, np.pi / 2 + 2 * np.pi, -np.pi / 2 - 4 * np.pi, 3.5, -3.5, np.pi, -np.pi])
    expected = np.array([0.0, 0.5, np.pi / 2, -np.pi / 2, 3.5 - 2 * np.pi, 2 * np.pi - 3.5, -np.pi, -np.pi])
    np.testing.assert_allclose(rot.wrap_angle(angles), expected, atol=1e-12)
    assert rot.wrap_angle(2.0).shape == ()
    assert rot.wrap_angle(np.zeros((2, 3))).shape == (2, 3)
