"""Observation features: sizes, hand-derived values, agreement with MuJoCo, world-frame invariance."""

import mujoco
import numpy as np
import pytest

from interscene_core import features as F
from interscene_core import humanoid as h
from interscene_core.rotations import normalise, quat_conj, quat_mul, quat_rotate, quat_to_tan_norm
from interscene_core.state import character_state_from_mjdata

RNG = np.random.default_rng(3)


def yaw_quat(yaw):
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def random_character(model, seed, yaw=0.0):
    """A random moving humanoid state (MuJoCo data after mj_forward)."""
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    data.qpos[:3] = (rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(0.5, 1.2))
    data.qpos[3:7] = quat_mul(yaw_quat(yaw), normalise(rng.normal(size=4) * [3, 0.3, 0.3, 1]))
    data.qpos[7:] = rng.uniform(h.DOF_RANGE_LOW, h.DOF_RANGE_HIGH)
    data.qvel[:] = rng.normal(scale=1.5, size=model.nv)
    mujoco.mj_forward(model, data)
    return data


def all_features(state, corners, facing, target, obj_pos, obj_quat):
    s = state
    keys = F.key_body_positions(s.body_pos)
    return {
        "policy": F.policy_features_from_state(s),
        "sit_goal": F.sit_goal_features(s.root_pos, s.root_quat, corners, facing, target),
        "disc": F.discriminator_frame(s.root_pos, s.root_quat, s.root_lin_vel, s.root_ang_vel,
                                      s.dof_pos, s.dof_vel, keys),
        "object": F.object_state_features(s.root_pos, s.root_quat, obj_pos, obj_quat, corners, facing),
    }


def test_layout_sizes_match_the_reference():
    assert F.POLICY_CHARACTER_SIZE == 223
    assert F.SIT_GOAL_SIZE == 29
    assert F.DISCRIMINATOR_FRAME_SIZE == 125
    assert F.OBJECT_STATE_SIZE == 35
    assert F.layout_size(F.observation_layout("sit")) == 252
    slices = F.layout_slices(F.POLICY_CHARACTER_LAYOUT)
    assert slices["body_rot"] == slice(43, 133)


def test_standing_character_has_the_hand_derived_features():
    model = h.build_humanoid_model()
    data = mujoco.MjData(model)
    data.qpos[3:7] = yaw_quat(0.7)  # any heading: features are in the heading frame
    mujoco.mj_forward(model, data)
    state = character_state_from_mjdata(model, data, 0)
    policy = F.policy_features_from_state(state)
    parts = F.layout_slices(F.POLICY_CHARACTER_LAYOUT)
    assert policy[parts["root_height"]] == pytest.approx([h.SPAWN_HEIGHT])
    np.testing.assert_allclose(policy[parts["body_pos"]][:3], [0, 0, 0.236151], atol=1e-12)  # torso
    np.testing.assert_allclose(policy[parts["body_rot"]].reshape(15, 6), np.tile([1, 0, 0, 0, 0, 1], (15, 1)),
                               atol=1e-12)
    np.testing.assert_allclose(policy[parts["body_lin_vel"]], 0.0, atol=1e-12)
    disc = F.discriminator_frame(state.root_pos, state.root_quat, state.root_lin_vel, state.root_ang_vel,
                                 state.dof_pos, state.dof_vel, F.key_body_positions(state.body_pos))
    d = F.layout_slices(F.DISCRIMINATOR_FRAME_LAYOUT)
    np.testing.assert_allclose(disc[d["joint_rot"]].reshape(12, 6), np.tile([1, 0, 0, 0, 0, 1], (12, 1)),
                               atol=1e-12)
    right_hand = disc[d["key_body_pos"]][:3]  # hand hangs below the right shoulder, on -y
    assert right_hand[1] == pytest.approx(-0.18311) and right_hand[2] < 0.0


def test_sit_goal_is_in_the_heading_frame():
    # Facing world +y; the target 1 m along world +y and 0.4 m below the root is straight ahead.
    root, quat = np.array([1.0, 2.0, 0.9]), yaw_quat(np.pi / 2)
    target = root + [0.0, 1.0, -0.4]
    corners = np.tile(root + [0.0, 2.0, 0.0], (8, 1))
    goal = F.sit_goal_features(root, quat, corners, np.array([0.0, -1.0]), target)
    parts = F.layout_slices(F.SIT_GOAL_LAYOUT)
    np.testing.assert_allclose(goal[parts["sit_target"]], [1.0, 0.0, -0.4], atol=1e-12)
    np.testing.assert_allclose(goal[parts["object_facing"]], [-1.0, 0.0], atol=1e-12)  # faces us
    np.testing.assert_allclose(goal[parts["object_bbox"]].reshape(8, 3), np.tile([2.0, 0, 0], (8, 1)),
                               atol=1e-12)


def test_joint_rotations_are_the_rotations_mujoco_builds():
    model = h.build_humanoid_model()
    data = random_character(model, seed=1)
    parent = {b.name: b.parent for b in h.BODIES}
    expected = [quat_to_tan_norm(quat_mul(quat_conj(data.xquat[model.body(parent[n]).id]),
                                          data.xquat[model.body(n).id])) for n in h.JOINT_BODY_NAMES]
    np.testing.assert_allclose(F.joint_rotations_6d(data.qpos[7:]), expected, atol=1e-12)


def test_six_d_matches_the_reference_rotation_helper():
    q = normalise(RNG.normal(size=(50, 4)))
    np.testing.assert_allclose(F.quat_axes_6d(q), quat_to_tan_norm(q), atol=1e-12)


@pytest.mark.parametrize("turn", [0.3, -2.0, np.pi])
def test_turning_and_shifting_the_world_about_z_changes_no_feature(turn):
    model = h.build_humanoid_model()
    data = random_character(model, seed=2)
    state = character_state_from_mjdata(model, data, 0)
    corners = RNG.uniform(-1, 1, (8, 3)) + [1.5, 0.5, 0.4]
    facing = normalise(RNG.normal(size=2))
    target, obj_pos, obj_quat = np.array([1.5, 0.5, 0.55]), np.array([1.4, 0.6, 0.0]), yaw_quat(0.4)
    before = all_features(state, corners, facing, target, obj_pos, obj_quat)

    spin, shift = yaw_quat(turn), np.array([3.0, -1.0, 0.0])
    move = lambda p: quat_rotate(spin, p) + shift  # noqa: E731 (points)
    turned = data
    turned.qpos[:3] = move(data.qpos[:3])
    turned.qpos[3:7] = quat_mul(spin, data.qpos[3:7])
    turned.qvel[:3] = quat_rotate(spin, data.qvel[:3])  # local angular velocity is unchanged
    mujoco.mj_forward(model, turned)
    state2 = character_state_from_mjdata(model, turned, 0)
    after = all_features(state2, move(corners), quat_rotate(spin, np.append(facing, 0.0))[:2],
                         move(target), move(obj_pos), quat_mul(spin, obj_quat))
    for name in before:
        np.testing.assert_allclose(after[name], before[name], atol=1e-9, err_msg=name)


def test_features_are_vectorised_over_batches():
    model = h.build_humanoid_model()
    states = [character_state_from_mjdata(model, random_character(model, seed=s), 0) for s in range(4)]
    stack = lambda name: np.stack([getattr(s, name) for s in states])  # noqa: E731
    batch = F.policy_character_features(stack("root_pos"), stack("root_quat"), stack("body_pos"),
                                        stack("body_quat"), stack("body_lin_vel"), stack("body_ang_vel"))
    assert batch.shape == (4, 223)
    for i, s in enumerate(states):
        np.testing.assert_allclose(batch[i], F.policy_features_from_state(s), atol=1e-12)


def test_unknown_skill_layout_names_the_known_ones():
    with pytest.raises(ValueError, match="sit"):
        F.observation_layout("juggle")
