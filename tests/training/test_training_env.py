"""Vectorised environment and sit task: fresh observations, resets, falls, IET, rewards, starts."""

import json

import mujoco
import numpy as np
import pytest

from interscene_core import features as F
from interscene_core.actions import pd_target_to_action
from interscene_core.humanoid import SPAWN_HEIGHT
from interscene_core.rotations import heading_angle
from interscene_core.scene.furniture import point_polygon_distance
from interscene_core.state import character_state_from_mjdata
from interscene_training.config import TrainConfig
from interscene_training.env import TaskEnv
from interscene_training.object_pool import object_to_world
from interscene_training.tasks import make_task
from interscene_training.tasks.interaction_rewards import sit_task_reward
from interscene_training.tasks.sit import approach_starts

STAND = pd_target_to_action(np.zeros(28))  # the actions holding all hinges at 0


def make_env(task="sit", num_envs=6, threads=2, **sit):
    config = TrainConfig()
    config.env.num_envs, config.env.num_threads = num_envs, threads
    config.sit.num_objects = 6
    for k, v in sit.items():
        setattr(config.sit, k, v)
    return TaskEnv(make_task(task, config, num_envs), config.env, seed=4)


def test_observations_describe_the_state_after_the_step():
    env = make_env()
    env.reset()
    for _ in range(3):
        result = env.step(np.tile(STAND, (env.num_envs, 1)))
    i = 1
    model = env.physics.models[env.physics.model_index[i]]
    data = mujoco.MjData(model)  # recompute everything from qpos/qvel alone
    data.qpos[:], data.qvel[:] = env.physics.datas[i].qpos, env.physics.datas[i].qvel
    data.mocap_pos[:], data.mocap_quat[:] = env.physics.datas[i].mocap_pos, env.physics.datas[i].mocap_quat
    mujoco.mj_forward(model, data)
    state = character_state_from_mjdata(model, data, 0)
    np.testing.assert_allclose(result.obs[i, :223], F.policy_features_from_state(state), atol=1e-5)
    assert result.obs.shape == (6, 252) and result.amp_obs.shape == (6, 10 * 125 + 35)
    env.close()


def test_threads_do_not_change_the_simulation():
    results = []
    for threads in (1, 3):
        env = make_env(threads=threads)
        env.reset()
        actions = np.random.default_rng(0).normal(0, 0.1, (20, env.num_envs, 28))
        results.append([env.step(a).obs for a in actions][-1])
        env.close()
    np.testing.assert_array_equal(results[0], results[1])


def test_a_fall_ends_the_episode_and_resets():
    env = make_env(num_envs=2)
    env.reset()
    fell = np.zeros(2, dtype=bool)
    for _ in range(60):  # the default-action crouch ends on the floor
        result = env.step(np.zeros((2, 28)))
        fell |= result.fell
        if result.fell.any():
            i = np.flatnonzero(result.fell)[0]
            assert result.final_obs[i, 0] < 0.6  # the ended episode's root height
            assert result.obs[i, 0] == pytest.approx(SPAWN_HEIGHT, abs=1e-6)  # the new one's
            assert env.episode_step[i] == 0
    assert fell.all()
    env.close()


def test_divergence_counts_as_a_fall_without_nans(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # MuJoCo logs the warning to MUJOCO_LOG.TXT in the working directory
    env = make_env(num_envs=2, threads=1)
    env.reset()
    env.physics.datas[0].qvel[:] = 1e12
    result = env.step(np.zeros((2, 28)))
    assert result.fell[0] and np.isfinite(result.obs).all() and np.isfinite(result.amp_obs).all()
    env.close()


def test_starts_are_in_the_ring_clear_of_the_object():
    env = make_env(num_envs=64, min_distance=1.0, max_distance=5.0, clearance=0.3)
    env.reset()
    task, root = env.task, env.batch.root_pos
    distance = np.linalg.norm(root[:, :2] - task.object_pos[:, :2], axis=1)
    assert distance.min() >= 1.0 - 1e-9 and distance.max() <= 5.0 + 1e-9
    for i in range(64):
        corners = np.column_stack((task.pool.footprint[task.object_index[i]], np.zeros(4)))[None]
        footprint = object_to_world(corners, task.object_pos[i:i + 1], task.object_yaw[i:i + 1])[0, :, :2]
        assert point_polygon_distance(root[i, :2], footprint) >= 0.3 - 1e-9
    targets = task.target - task.object_pos
    seat_heights = np.array([o.geometry.seat_height for o in task.pool.objects])[task.object_index]
    np.testing.assert_allclose(targets[:, 2], seat_heights + 0.10)  # 10 cm above the seat
    env.close()


def test_approach_start_points_hand_values():
    rng = np.random.default_rng(0)
    points = approach_starts(3, rng, np.array([0.25, 0.4, 1.0]), radius=0.0)
    np.testing.assert_allclose(points, [[0.85, 0.0], [1.0, 0.0], [1.6, 0.0]])  # front + 0.6 m, on +x
    points = approach_starts(2000, rng, np.zeros(2000), radius=0.3)
    offset = np.hypot(points[:, 0] - 0.6, points[:, 1])
    assert offset.max() <= 0.3 + 1e-12
    assert abs(np.mean(offset < 0.15) - 0.25) < 0.04  # uniform over the disc's area: 1/4 inside r/2


def test_approach_starts_face_the_target_in_front_of_the_object():
    env = make_env(num_envs=64, approach_share=1.0, approach_radius=0.3, approach_heading_deg=45.0)
    env.reset()
    task, root = env.task, env.batch.root_pos
    for i in range(64):
        index, yaw = task.object_index[i], task.object_yaw[i]
        front_x = task.pool.footprint[index][:, 0].max()
        approach = object_to_world(np.array([[[front_x + 0.6, 0.0, 0.0]]]), task.object_pos[i:i + 1],
                                   task.object_yaw[i:i + 1])[0, 0, :2]
        assert np.linalg.norm(root[i, :2] - approach) <= 0.3 + 1e-6
        to_target = task.target[i, :2] - root[i, :2]
        bearing = np.arctan2(to_target[1], to_target[0])
        turn = np.angle(np.exp(1j * (heading_angle(env.batch.root_quat[i:i + 1])[0] - bearing)))
        assert abs(turn) <= np.radians(45.0) + 1e-6
        facing = np.array([np.cos(yaw), np.sin(yaw)])
        assert np.dot(root[i, :2] - task.object_pos[i, :2], facing) > front_x  # in front of the face
    env.close()


def test_episode_statistics_break_down_by_start_kind():
    from types import SimpleNamespace

    from interscene_training.rollout import EpisodeStats

    kinds = np.array(["ring", "approach", "approach"], dtype=object)
    stats = EpisodeStats(3, success_radius=0.2, start_kind=kinds)

    def step(distance, done, fell):
        stats.record(SimpleNamespace(reward=np.ones(3), target_distance=np.array(distance),
                                     done=np.array(done), fell=np.array(fell), finished=np.zeros(3, bool),
                                     held=None))

    kinds[2] = "ring"  # env 2 falls and the environment resets it to a ring start, then records
    step([1.0, 0.1, 1.0], [False, False, True], [False, False, True])
    step([1.0, 1.0, 0.1], [True, True, True], [False, False, False])
    out = stats.summary()
    assert out["episode/count"] == 4 and out["episode/success"] == 0.5
    assert out["episode/by_start/approach/count"] == 2
    assert out["episode/by_start/approach/success"] == 0.5  # env 1 reached it, env 2 fell
    assert out["episode/by_start/approach/fall"] == 0.5
    assert out["episode/by_start/ring/count"] == 2
    assert out["episode/by_start/ring/success"] == 0.5  # env 2's second episode reached it
    assert out["episode/by_start/ring/fall"] == 0.0
    assert EpisodeStats(1, 0.2).summary() == {}
    assert "episode/held" not in out and "episode/by_start/ring/held" not in out  # no measure: not logged


def test_held_episodes_need_the_streak_without_a_break():
    from types import SimpleNamespace

    from interscene_training.dwell import DwellStreak
    from interscene_training.rollout import EpisodeStats

    stats = EpisodeStats(2, success_radius=0.2, start_kind=np.array(["a", "b"], dtype=object))
    streak = DwellStreak(2, 3)
    # env 0 holds 3 steps in a row (held at step 3); env 1 holds 2, breaks, holds 2 again (never held)
    for holding_now in ([True, True], [True, True], [True, False], [False, True], [False, True]):
        held = streak.update(np.array(holding_now))
        stats.record(SimpleNamespace(reward=np.zeros(2), target_distance=np.ones(2), done=np.zeros(2, bool),
                                     fell=np.zeros(2, bool), finished=np.zeros(2, bool), held=held))
    stats.record(SimpleNamespace(reward=np.zeros(2), target_distance=np.ones(2), done=np.ones(2, bool),
                                 fell=np.zeros(2, bool), finished=np.zeros(2, bool), held=np.zeros(2, bool)))
    out = stats.summary()
    assert out["episode/held"] == 0.5
    assert out["episode/by_start/a/held"] == 1.0 and out["episode/by_start/b/held"] == 0.0


def test_sit_starts_are_labelled_by_kind():
    env = make_env(num_envs=64, approach_share=0.5)
    env.reset()
    task, root = env.task, env.batch.root_pos
    labels = set(task.start_kind)
    assert labels == {"ring", "approach"}
    from_object = np.linalg.norm(root[:, :2] - task.object_pos[:, :2], axis=1)
    assert from_object[task.start_kind == "approach"].max() < 2.0  # front face + 0.6 m + 0.3 m
    assert np.median(from_object[task.start_kind == "ring"]) > 2.0  # area-uniform over 1-5 m
    env.close()


def test_interaction_early_termination_counts_steps_near_the_target():
    env = make_env(num_envs=2, iet_steps=3)
    env.reset()
    task = env.task
    task.target[:] = env.batch.root_pos  # pretend the target is where the character stands
    ends = []
    for _ in range(3):
        task.target[:] = env.physics.character_batch().root_pos
        ends.append(env.step(np.tile(STAND, (2, 1))).finished.copy())
    assert not ends[0].any() and not ends[1].any() and ends[2].all()
    task.eval_mode = True
    env.reset()
    task.target[:] = env.batch.root_pos
    assert not any(env.step(np.tile(STAND, (2, 1))).finished.any() for _ in range(4))
    env.close()


def test_sit_reward_hand_values():
    quat = np.array([[1.0, 0, 0, 0]])  # heading +x
    # On the target: near = 1; d^2 < 0.5 so far = 1.
    r = sit_task_reward(np.array([[0.0, 0, 0.55]]), np.array([[0.0, 0, 0.55]]), quat,
                        np.array([[0.0, 0, 0.55]]), np.array([[0.1, 0.0]]), 1 / 30)
    assert r[0] == pytest.approx(1.0)
    # 3 m before the object, walking at 1.5 m/s straight at it, facing it.
    root, prev = np.array([[-3.0, 0, 0.9]]), np.array([[-3.05, 0, 0.9]])
    target = np.array([[0.0, 0, 0.55]])
    r = sit_task_reward(root, prev, quat, target, np.array([[0.0, 0.0]]), 1 / 30)
    near = np.exp(-10 * (9 + 0.35**2))
    far = 0.5 * np.exp(-0.5 * 9) + 0.4 * 1.0 + 0.1 * 1.0
    assert r[0] == pytest.approx(0.7 * near + 0.3 * far)
    # Walking away: no velocity term; facing away: no facing term.
    away = np.array([[0.0, 0, 0, 1.0]])  # heading -x
    r = sit_task_reward(prev, root, away, target, np.array([[0.0, 0.0]]), 1 / 30)
    assert r[0] == pytest.approx(0.7 * np.exp(-10 * (3.05**2 + 0.35**2)) + 0.3 * 0.5 * np.exp(-0.5 * 3.05**2))


def test_eval_command_starts_sit_trials_at_the_approach_points(tmp_path):
    from interscene_training.checkpointing import export_policy
    from interscene_training.evaluate import eval_command
    from interscene_training.networks import ActorCritic

    env = make_env(num_envs=1, threads=1)
    size = env.obs_size
    env.close()
    net = ActorCritic(size, 28, (16,), (8,), log_std=-2.9, initial_action=STAND)
    policy = export_policy(tmp_path / "sit", "sit", net, {"env_steps": 1})
    closest = {}
    for starts in ("ring", "approach"):
        out = tmp_path / f"{starts}.json"
        eval_command(["--policy", str(policy), "--trials", "16", "--episode-seconds", "0.1",
                      "--num-threads", "1", "--starts", starts, "--json", str(out)])
        report = json.loads(out.read_text())
        assert report["starts"] == starts and report["summary"]["trials"] == 16
        closest[starts] = report["summary"]["mean_closest_m"]
    # approach points lie 0.6 m + the disc's 0.3 m in front of a face less than ~0.5 m from the seat
    # centre; ring starts are 1-5 m from the object (mean radius over the area ~3.4 m)
    assert closest["approach"] < 1.5 < closest["ring"]
