"""Rise shaping of the get-up reward (tasks/rise_shaping.py): the potential by hand, the batched
CoM against MuJoCo's, and the task's use of it (telescoping, episode starts, off by default)."""

import mujoco
import numpy as np
import pytest

from interscene_core.humanoid import BODY_NAMES, build_humanoid_model
from interscene_core.motion.balance import com_and_feet, com_and_feet_of_bodies
from interscene_training.env import TaskEnv
from interscene_training.tasks.getup import GetupTask
from interscene_training.tasks.rise_shaping import RiseShaping, rise_potential

from test_getup_task import config_on_small_database


def test_rise_potential_by_hand():
    com = np.array([[0.3, 0.0, 0.5], [1.0, 2.0, 0.9], [0.0, 0.0, 0.8]])
    feet = np.array([[0.0, 0.4], [1.0, 2.0], [0.0, 0.0]])
    root = np.array([0.5, 0.95, 0.89])
    # 0.5 m off balance (3-4-5) and 0.39 m short; balanced and above the height; balanced at it
    np.testing.assert_allclose(rise_potential(com, feet, root, 0.89), [-0.89, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(rise_potential(com, feet, root, np.array([0.89, 1.0, 0.9])),
                               [-0.89, -0.05, -0.01], atol=1e-12)


def test_batched_com_and_feet_match_mujoco_on_random_poses():
    model = build_humanoid_model()
    data = mujoco.MjData(model)
    ids = [model.body(n).id for n in BODY_NAMES]
    rng = np.random.default_rng(3)
    qpos = np.tile(model.qpos0, (5, 1))
    qpos[:, :3] = rng.normal(size=(5, 3))
    quat = rng.normal(size=(5, 4))
    qpos[:, 3:7] = quat / np.linalg.norm(quat, axis=1, keepdims=True)
    qpos[:, 7:] = rng.uniform(-0.6, 0.6, (5, model.nq - 7))
    body_pos, body_quat = [], []
    for q in qpos:
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        body_pos.append(data.xpos[ids].copy())
        body_quat.append(data.xquat[ids].copy())
    com, feet = com_and_feet_of_bodies(np.array(body_pos), np.array(body_quat))
    expected_com, expected_feet = com_and_feet(qpos)
    np.testing.assert_allclose(com, expected_com, atol=1e-12)
    np.testing.assert_allclose(feet, expected_feet, atol=1e-12)


def shaped_task(tmp_path, weight):
    config, _ = config_on_small_database(tmp_path)
    config.getup.rise_shaping = weight
    config.getup.reward = "near_upright"
    config.env.num_envs = 3
    task = GetupTask(config.getup, 3, "train")
    return task, TaskEnv(task, config.env, seed=0)


def test_the_shaping_pays_the_change_of_potential_and_nothing_for_holding_still(tmp_path):
    task, env = shaped_task(tmp_path, 2.0)
    env.reset()
    batch = env.batch
    batch.root_pos[:, 2] = 0.5  # seated height: 0.39 m short of the target's 0.89 m
    assert np.allclose(task.target[:, 2], 0.89)
    base = task._base_reward(batch)
    # the first step of an episode has no previous potential: no shaping
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), base)
    # the same state again: no change, no shaping
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), base)
    # every body 0.1 m up (the seated root stays under 0.89 m): the shortfall falls by 0.1 m, the
    # balance is unchanged; moved sideways as a whole, nothing changes
    batch.body_pos[:, :, 2] += 0.1
    batch.root_pos[:, 2] += 0.1
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30) - task._base_reward(batch), 0.2,
                               atol=1e-12)
    batch.body_pos[:, :, :2] += [0.3, -0.2]
    batch.root_pos[:, :2] += [0.3, -0.2]
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), task._base_reward(batch), atol=1e-12)
    # back down for env 0 after its episode restarted: env 0 unshaped, the others pay -0.2
    task._start_shaped_episodes(np.array([0]))
    batch.body_pos[:, :, 2] -= 0.1
    batch.root_pos[:, 2] -= 0.1
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30) - task._base_reward(batch),
                               [0.0, -0.2, -0.2], atol=1e-12)
    env.close()


def test_off_by_default_and_refuses_a_negative_weight(tmp_path):
    task, env = shaped_task(tmp_path, 0.0)
    env.reset()
    env.batch.body_pos[:, :, 2] += 0.1
    np.testing.assert_array_equal(task.reward(env.batch, env.batch.root_pos, 1 / 30), task._base_reward(env.batch))
    env.close()
    with pytest.raises(ValueError, match="rise shaping"):
        RiseShaping()._init_shaping(2, -1.0)
