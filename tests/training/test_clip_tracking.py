"""Clip tracking for fall recovery (`tasks/clip_tracking.py`, `tasks/clip_stabiliser.py`): the
tracking term and the stabiliser's wrench by hand, which way up a body lies, and the getup_floor
task following its clip frame by frame, failing episodes that leave it, tracking fallen starts
with the clip lying the same way up, stabilising clip starts on their turned clip with a
weakening strength, and neither in eval."""

import numpy as np
import pytest

from interscene_core.actions import pd_target_to_action
from interscene_core.humanoid import DOF_NAMES, SPAWN_HEIGHT
from interscene_core.motion import clip_from_qpos, save_clip
from interscene_training import tasks
from interscene_training.config import TrainConfig
from interscene_training.demos import load_demos
from interscene_training.env import TaskEnv
from interscene_training.object_pool import empty_pool
from interscene_training.tasks.base import standing_starts
from interscene_training.tasks.clip_stabiliser import (ROT_DAMPING, ROT_GAIN, XY_DAMPING, XY_GAIN,
                                                        stabiliser_wrench)
from interscene_training.tasks.clip_tracking import NOT_TRACKED, facing_up, tracking_terms
from interscene_training.tasks.reach import FAR_AWAY
from interscene_training.vec_env import VecPhysics
from interscene_training.tasks.getup import getup_reward

STAND = pd_target_to_action(np.zeros(28))
LYING_ROOT = 0.115  # m: the default pose lying on its back or front rests on its torso sphere


def rising_qpos(t, face_up: bool):
    """qpos (T, 35): the default pose lying on its back (face_up) or front for 0.5 s, then rising
    to upright in 1.0 s, the right knee bending by up to 1 rad on the way."""
    u = np.clip((np.asarray(t) - 0.5) / 1.0, 0.0, 1.0)
    qpos = np.zeros((len(t), 35))
    qpos[:, 2] = LYING_ROOT + u * (SPAWN_HEIGHT - LYING_ROOT)
    angle = (-0.5 if face_up else 0.5) * np.pi * (1.0 - u)  # about +y
    qpos[:, 3], qpos[:, 5] = np.cos(angle / 2), np.sin(angle / 2)
    qpos[:, 7 + DOF_NAMES.index("right_knee")] = np.sin(np.pi * u)
    return qpos


@pytest.fixture(scope="module")
def floor_clips(tmp_path_factory):
    folder = tmp_path_factory.mktemp("floor_clips")
    fps = 30.0
    t = np.arange(int(2.0 * fps)) / fps
    for name, up in (("rise_face_up", True), ("rise_face_down", False)):
        save_clip(clip_from_qpos(name, rising_qpos(t, up), fps, kind="getup_floor"), folder)
    return load_demos(folder, ("getup_floor",), 10, 1 / 30, object_conditioning=False)


def floor_config(n: int, **fields) -> TrainConfig:
    c = TrainConfig()
    c.task, c.motions, c.seed, c.torch_threads = "getup_floor", "", 1, 1
    c.env.num_envs, c.env.num_threads, c.env.episode_seconds = n, 1, 2.0
    c.getup_floor.fallen_states = 8
    c.getup_floor.reward, c.getup_floor.root_height_only = "near", True
    for name, value in fields.items():
        setattr(c.getup_floor, name, value)
    return c


def floor_env(floor_clips, n: int, split: str = "train", eval_mode: bool = False, **fields):
    """(config, task, env) of a getup_floor task on the stand-in clips with `fields` set."""
    config = floor_config(n, **fields)
    task = tasks.make_task("getup_floor", config, n, split, floor_clips)
    return config, task, TaskEnv(task, config.env, seed=0, eval_mode=eval_mode)


def test_tracking_terms_by_hand():
    dof, heights = np.zeros((2, 28)), np.full((2, 15), 0.5)
    ref_dof, ref_heights = dof.copy(), heights.copy()
    ref_dof[1] += 0.2
    ref_heights[1] -= 0.1
    reward, rms = tracking_terms(dof, heights, ref_dof, ref_heights)
    np.testing.assert_allclose(reward, [1.0, 0.5 * np.exp(-0.5 * 28 * 0.04) + 0.5 * np.exp(-20 * 0.01)])
    np.testing.assert_allclose(rms, [0.0, 0.1], atol=1e-12)


def test_facing_up_by_hand():
    half = np.pi / 4  # quarter turns about +y, (w, x, y, z)
    quats = np.array([[1, 0, 0, 0], [np.cos(half), 0, -np.sin(half), 0], [np.cos(half), 0, np.sin(half), 0]])
    assert facing_up(quats).tolist() == [False, True, False]  # standing, on its back, on its front
    assert facing_up(rising_qpos([0.0], True)[:, 3:7]).tolist() == [True]


def test_clip_starts_track_their_clip_and_blend_the_reward(floor_clips):
    n = 16
    config, task, env = floor_env(floor_clips, n, clip_start_probability=1.0, clip_start_seconds=0.0,
                                  tracking_weight=0.6, tracking_fail_height=10.0)
    try:
        env.reset()
        clip, t0 = task._track_clip.copy(), task._track_time.copy()
        assert (clip != NOT_TRACKED).all() and set(clip) <= set(task.reference.clip_ids)
        lib = task.reference.library
        start = lib.frames_at(clip, t0)  # each start is its clip's frame (yawed about the origin)
        np.testing.assert_allclose(env.batch.root_pos[:, 2], start.root_pos[:, 2], atol=1e-6)
        np.testing.assert_allclose(env.batch.dof_pos, start.dof_pos, atol=1e-6)
        prev = env.batch.root_pos.copy()
        result = env.step(np.tile(STAND, (n, 1)))
        batch = env.batch
        np.testing.assert_allclose(task._track_time, t0 + env.dt)
        ref = lib.frames_at(clip, t0 + env.dt)
        track, rms = tracking_terms(batch.dof_pos, batch.body_pos[:, :, 2], ref.dof_pos, ref.body_pos[:, :, 2])
        plain = getup_reward("near", batch, task.target, True)
        np.testing.assert_allclose(task.reward(batch, prev, env.dt), 0.4 * plain + 0.6 * track)
        np.testing.assert_allclose(task._track_rms, rms)
        assert not result.fell.any()  # 10 m never fails
        config.getup_floor.tracking_fail_height = 1e-6  # the physics is never exactly on its clip frame
        assert task.failed(batch).all()
    finally:
        env.close()


def test_a_tracked_episode_that_leaves_its_clip_ends_like_a_fall(floor_clips):
    config, task, env = floor_env(floor_clips, 4, clip_start_probability=1.0, clip_start_seconds=0.2,
                                  tracking_weight=1.0, tracking_fail_height=0.25)
    try:
        env.reset()
        fell_at = np.full(4, -1)
        for step in range(45):  # the clips stand up from 0.5 s; a character holding the standing
            result = env.step(np.tile(STAND, (4, 1)))  # targets from the floor does not follow
            fell_at = np.where((fell_at < 0) & result.fell, step, fell_at)
        assert (fell_at > 0).all()
        assert (fell_at * env.dt > 0.5 - 0.2).all()  # not before its clip has begun to rise
    finally:
        env.close()


def test_fallen_starts_track_the_clip_lying_the_same_way_up(floor_clips):
    config, task, env = floor_env(floor_clips, 16, clip_start_probability=0.0, tracking_weight=0.5,
                                  tracking_fallen=True)
    try:
        env.reset()
        lib = task.reference.library
        up_clip = {bool(facing_up(lib.frames_at([c], [0.0]).root_quat)[0]): c for c in task.reference.clip_ids}
        assert set(up_clip) == {True, False}
        expected = [up_clip[bool(u)] for u in facing_up(env.batch.root_quat)]
        np.testing.assert_array_equal(task._track_clip, expected)
        np.testing.assert_allclose(task._track_time, 0.0)
    finally:
        env.close()
    config, task, env = floor_env(floor_clips, 16, clip_start_probability=0.0, tracking_weight=0.5)
    try:
        env.reset()
        assert (task._track_clip == NOT_TRACKED).all()
    finally:
        env.close()


def test_evaluation_never_tracks(floor_clips):
    config, task, env = floor_env(floor_clips, 4, "test", eval_mode=True, tracking_weight=1.0,
                                  tracking_fallen=True, tracking_fail_height=1e-6)
    try:
        env.reset()
        assert (task._track_clip == NOT_TRACKED).all()
        prev = env.batch.root_pos.copy()
        result = env.step(np.tile(STAND, (4, 1)))
        assert not result.fell.any()
        np.testing.assert_allclose(task.reward(env.batch, prev, env.dt),
                                   getup_reward("near", env.batch, task.target, True))
    finally:
        env.close()


def test_tracking_options_are_checked(floor_clips):
    with pytest.raises(ValueError, match="tracking_weight"):
        tasks.make_task("getup_floor", floor_config(2, tracking_weight=1.5), 2, "train", floor_clips)
    with pytest.raises(ValueError, match="tracking_fail_height"):
        tasks.make_task("getup_floor", floor_config(2, tracking_fail_height=-0.1), 2, "train", floor_clips)


def test_stabiliser_wrench_by_hand():
    half = 0.1  # a 0.2 rad turn about +x, (w, x, y, z)
    ref = np.array([[np.cos(half), np.sin(half), 0.0, 0.0]])
    torque, force = stabiliser_wrench(np.array([[1.0, 0, 0, 0]]), np.array([[0.0, 0.0, 1.0]]),
                                      np.array([[0.0, 0.0]]), np.array([[0.5, 0.0]]), ref,
                                      np.array([[1.0, 0.0]]), 0.5, 40.0)
    np.testing.assert_allclose(torque, [[0.5 * ROT_GAIN * 0.2, 0.0, -0.5 * ROT_DAMPING]], atol=1e-9)
    np.testing.assert_allclose(force, [[0.5 * 40.0 * (XY_GAIN * 1.0 - XY_DAMPING * 0.5), 0.0, 0.0]])


def test_the_stabiliser_holds_clip_starts_on_their_turned_clip(floor_clips):
    n = 16
    config, task, env = floor_env(floor_clips, n, clip_start_probability=0.5, clip_start_seconds=0.0,
                                  tracking_weight=0.5, tracking_stabilise=0.8)
    try:
        env.reset()
        clip_started = task._clip_started.copy()
        assert clip_started.any() and (~clip_started).any()
        batch = env.batch
        torque, force = task._stabiliser_wrench(batch)
        # at the start every stabilised pelvis is on its (turned, moved) clip frame: only damping acts
        on = clip_started
        np.testing.assert_allclose(torque[on], -0.8 * ROT_DAMPING * batch.root_ang_vel[on], atol=1e-6)
        np.testing.assert_allclose(force[on, :2], -0.8 * task._mass * XY_DAMPING * batch.root_lin_vel[on, :2],
                                   atol=1e-6)
        assert not torque[~on].any() and not force[~on].any() and not force[:, 2].any()
        expected = task._stabiliser_wrench(batch)[0]
        env.step(np.tile(STAND, (n, 1)))
        np.testing.assert_allclose(env.physics.root_torque, expected)  # what the physics was given
    finally:
        env.close()
    _, _, evaluation = floor_env(floor_clips, 4, "test", eval_mode=True, clip_start_probability=0.5,
                                 clip_start_seconds=0.0, tracking_weight=0.5, tracking_stabilise=0.8)
    try:
        evaluation.reset()
        evaluation.step(np.tile(STAND, (4, 1)))
        assert not evaluation.physics.root_torque.any() and not evaluation.physics.root_force.any()
    finally:
        evaluation.close()


def test_a_root_torque_turns_the_character():
    pool = empty_pool()
    physics = VecPhysics(pool.models, 2, 1)
    try:
        qpos, qvel = standing_starts(np.zeros((2, 2)), np.zeros(2))
        physics.reset(np.arange(2), np.zeros(2, dtype=np.int64), qpos, qvel, np.tile(FAR_AWAY, (2, 1)),
                      np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)))
        physics.root_torque[0] = (0.0, 0.0, 50.0)  # N m about the vertical
        physics.step(np.zeros((2, 28)))
        spin = physics.character_batch().root_ang_vel[:, 2]
        assert spin[0] > 0.05 and abs(spin[1]) < 1e-3
    finally:
        physics.close()


def test_the_stabiliser_weakens_as_its_episodes_hold(floor_clips):
    config = floor_config(8, clip_start_probability=1.0, clip_start_seconds=0.0, tracking_weight=0.5,
                          tracking_stabilise=1.0, assist_success=0.0, assist_episodes=1, assist_decay=0.5)
    config.env.episode_seconds = 0.2
    task = tasks.make_task("getup_floor", config, 8, "train", floor_clips)
    env = TaskEnv(task, config.env, seed=0)
    try:
        env.reset()
        for _ in range(8):
            env.step(np.tile(STAND, (8, 1)))
        scalars = task.observe_episodes({})
        assert scalars["curriculum/stabilise_scale"] == 0.5 and task.stabiliser.scale == 0.5
        assert task.curriculum_state()["stabiliser"]["scale"] == 0.5
    finally:
        env.close()
    with pytest.raises(ValueError, match="tracking_stabilise"):
        tasks.make_task("getup_floor", floor_config(2, tracking_weight=0.5, tracking_stabilise=-1.0), 2,
                        "train", floor_clips)


def test_open_loop_check_counts_standing_and_lying_apart(tmp_path):
    """A clip that only lies on the floor never stands under open-loop tracking; one that only
    stands (the default pose, which the PD targets hold for a second) always does."""
    from interscene_training.floor_clip_check import open_loop_clip_tracking

    t = np.arange(60) / 30.0
    lying = rising_qpos(t - 10.0, True)  # before the rise for the whole clip
    standing = rising_qpos(t + 10.0, True)  # after it
    for name, qpos, stood in (("lying", lying, 0), ("standing", standing, 4)):
        folder = tmp_path / name
        folder.mkdir()
        save_clip(clip_from_qpos(f"floor_{name}", qpos, 30.0, kind="getup_floor"), folder)
        result = open_loop_clip_tracking(0.0, envs=4, seconds=1.0, motions=str(folder))
        assert result == {"envs": 4, "stood": stood, "diverged": 0}, name
