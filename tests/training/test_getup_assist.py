"""Assisted rising (tasks/assist.py): the spring force by hand, its curriculum, the physics hook, and
the get-up task's use of it (training only)."""

import numpy as np
import pytest

from interscene_core.humanoid import SPAWN_HEIGHT
from interscene_training import tasks
from interscene_training.config import TrainConfig
from interscene_training.env import TaskEnv
from interscene_training.object_pool import build_pool, sample_primitive_objects
from interscene_training.tasks.assist import AssistCurriculum, character_weight, spring_force
from interscene_training.tasks.getup import GetupTask
from interscene_training.vec_env import VecPhysics
from test_getup_task import config_on_small_database


def test_spring_force_by_hand():
    root = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5], [1.0, 1.0, 0.89]])
    target = np.array([[0.0, 0.4, 0.8], [0.0, 0.12, 0.59], [1.0, 1.0, 0.89]])
    force = spring_force(root, target, scale=0.5, weight=600.0, saturation=0.3)
    full = 0.5 * 600.0  # N
    np.testing.assert_allclose(force[0], full * np.array([0.0, 0.8, 0.6]))  # 0.5 m away: full, along (0.4, 0.3)/0.5
    np.testing.assert_allclose(force[1], full * np.array([0.0, 0.12, 0.09]) / 0.3)  # 0.15 m: half
    np.testing.assert_allclose(force[2], 0.0)  # at the target


def test_curriculum_counts_held_episodes_and_weakens_the_assist():
    curriculum = AssistCurriculum(3, scale=0.4, decay=0.5, success=0.5, episodes=3, hold_steps=2, floor=0.15)
    curriculum.episode_ended(np.arange(3))  # the first reset: no episode ended yet
    assert curriculum.observe() == {"curriculum/assist_scale": 0.4}
    curriculum.track(np.array([True, True, False]))
    curriculum.track(np.array([True, False, True]))  # env 0 held 2 steps; env 1 broke its run
    curriculum.episode_ended(np.array([0, 1]))
    assert curriculum.observe()["curriculum/assist_scale"] == 0.4  # 2 of the 3 episodes needed
    curriculum.track(np.array([False, True, True]))  # env 2: 2 in a row over its one episode
    curriculum.episode_ended(np.array([2]))
    out = curriculum.observe()
    assert out["curriculum/assist_held_share"] == pytest.approx(2 / 3)
    assert out["curriculum/assist_scale"] == pytest.approx(0.2)
    for _ in range(2):  # the counters restarted; env 0's new episode has not held yet
        curriculum.track(np.ones(3, dtype=bool))
    state = curriculum.state()
    curriculum.episode_ended(np.arange(3))
    assert curriculum.observe()["curriculum/assist_scale"] == 0.0  # 0.1 < floor: off
    assert not curriculum.active
    restored = AssistCurriculum(3, scale=0.4, decay=0.5, success=0.5, episodes=3, hold_steps=2, floor=0.06)
    assert restored.restore(state)
    assert restored.scale == pytest.approx(0.2)
    other_start = AssistCurriculum(3, scale=0.3, decay=0.5, success=0.5, episodes=3, hold_steps=2, floor=0.06)
    assert not other_start.restore(state) and other_start.scale == 0.3  # a run given another start begins there
    assert not other_start.restore({"scale": 0.1, "ended": 0, "held_ended": 0})  # saved before the version
    uncounted = AssistCurriculum(2, scale=0.4, decay=0.5, success=0.5, episodes=1, hold_steps=1, floor=0.0)
    uncounted.episode_ended(np.arange(2), np.array([False, True]))  # env 0's episode does not count
    uncounted.track(np.array([True, False]))
    uncounted.episode_ended(np.arange(2))
    assert uncounted.observe()["curriculum/assist_held_share"] == 0.0  # env 0 held, but did not count
    with pytest.raises(ValueError, match="decay"):
        AssistCurriculum(3, scale=0.4, decay=1.5, success=0.5, episodes=3, hold_steps=2, floor=0.0)


def test_root_force_moves_the_pelvis_and_resets_clear_it():
    pool = build_pool(sample_primitive_objects(("stool",), 1, "test"))
    physics = VecPhysics(pool.models, 2)
    qpos = np.zeros((2, 35))
    qpos[:, 3] = 1.0
    qpos[:, 2] = SPAWN_HEIGHT
    qpos[:, 0] = (3.0, -3.0)

    def reset():
        physics.reset(np.arange(2), np.zeros(2, dtype=int), qpos, np.zeros((2, 34)), np.zeros((2, 3)),
                      np.tile([1.0, 0, 0, 0], (2, 1)))

    reset()
    physics.root_force[0] = (0.0, 0.0, 2.0 * character_weight(pool.models[0]))  # twice the weight, upwards
    for _ in range(5):
        physics.step(qpos[:, 7:])
    lifted, resting = physics.character_batch().root_pos[:, 2]
    assert lifted > SPAWN_HEIGHT + 0.02 and resting < SPAWN_HEIGHT + 0.005
    assert np.linalg.norm(physics.datas[1].xfrc_applied) == 0.0
    physics.root_force[:] = 0.0
    reset()
    physics.step(qpos[:, 7:])
    assert np.linalg.norm(physics.datas[0].xfrc_applied) == 0.0
    physics.close()


def test_getup_task_assists_in_training_only(tmp_path):
    config, _ = config_on_small_database(tmp_path)
    config.getup.assist = 0.5
    config.env.num_envs = 4
    task = GetupTask(config.getup, 4, "train")
    env = TaskEnv(task, config.env, seed=0)
    env.reset()
    forces = task.root_forces(env.batch)
    np.testing.assert_allclose(forces, spring_force(env.batch.root_pos, task.target, 0.5, task._character_weight,
                                                    config.getup.assist_saturation))
    assert 40.0 * 9.81 < task._character_weight < 100.0 * 9.81  # N: a human's weight
    offset = task.target - env.batch.root_pos
    assert (np.sum(forces * offset, axis=1) > 0).all()  # towards the target
    env.step(np.zeros((4, 28)))
    np.testing.assert_allclose(env.physics.root_force, forces)
    assert "curriculum/assist_scale" in task.observe_episodes({})
    assert task.curriculum_state()["assist"]["scale"] == 0.5
    env.close()
    evaluation = TaskEnv(GetupTask(config.getup, 4, "test"), config.env, seed=0, eval_mode=True)
    evaluation.reset()
    assert evaluation.task.root_forces(evaluation.batch) is None
    evaluation.step(np.zeros((4, 28)))
    assert not evaluation.physics.root_force.any()
    evaluation.close()
    config.getup.assist_seconds = 0.5  # helped for the first 0.5 s of an episode only
    timed = TaskEnv(GetupTask(config.getup, 4, "train"), config.env, seed=0)
    timed.reset()
    assert np.abs(timed.task.root_forces(timed.batch)).sum(axis=1).min() > 0
    for _ in range(20):  # 0.67 s at 30 Hz
        timed.step(np.zeros((4, 28)))
    late = timed.episode_step >= 16  # episodes that did not end and restart meanwhile
    assert late.any()
    np.testing.assert_array_equal(timed.task.root_forces(timed.batch)[late], 0.0)
    timed.close()
    config.getup.assist_seconds, config.getup.assist_probability = 0.0, 0.0  # no episode helped
    unhelped = TaskEnv(GetupTask(config.getup, 4, "train"), config.env, seed=0)
    unhelped.reset()
    np.testing.assert_array_equal(unhelped.task.root_forces(unhelped.batch), 0.0)
    unhelped.close()
    config.getup.assist_probability, config.getup.assist_below_height = 1.0, 0.5  # the starts are at 0.89 m
    high = TaskEnv(GetupTask(config.getup, 4, "train"), config.env, seed=0)
    high.reset()
    np.testing.assert_array_equal(high.task.root_forces(high.batch), 0.0)
    high.close()
    config.getup.assist = 0.0
    assert GetupTask(config.getup, 4, "train").root_forces(env.batch) is None


def test_fall_recovery_is_lifted_towards_the_standing_height():
    config = TrainConfig()
    config.task, config.env.num_threads = "getup_floor", 1
    config.getup_floor.fallen_states = 4
    config.getup_floor.clip_start_probability = 0.0
    config.getup_floor.assist = 0.5
    task = tasks.make_task("getup_floor", config, 4, "train", None)
    env = TaskEnv(task, config.env, seed=0)
    env.reset()
    forces = task.root_forces(env.batch)
    assert (forces[:, 2] > 0.3 * 0.5 * task._character_weight).all()  # mostly up from the floor
    env.step(np.zeros((4, 28)))
    assert "curriculum/assist_scale" in task.observe_episodes({})
    env.close()
