"""The trajectory-following task: goal features, path generators, reward, far-off end, train/deploy
parity of the goal, a short training run and the evaluation."""

import argparse
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from interscene_core import features as F
from interscene_core.actions import pd_target_to_action
from interscene_core.controllers import Goal, make_controller
from interscene_core.humanoid import SPAWN_HEIGHT
from interscene_core.learned_controllers import follow_goal
from interscene_core.motion import MotionLibrary, clip_from_qpos, save_clip
from interscene_core.planning.trajectory import TimedTrajectory, future_targets, time_path
from interscene_core.rotations import quat_mul
from interscene_core.state import CharacterState
from interscene_training import tasks
from interscene_training.checkpointing import export_policy
from interscene_training.config import FollowTaskConfig, TrainConfig
from interscene_training.demos import DemoBank, Demos, standing_clip
from interscene_training.env import TaskEnv
from interscene_training.evaluate_follow import evaluate_follow, follow_eval_command
from interscene_training.networks import ActorCritic
from interscene_training.object_pool import yaw_to_quat
from interscene_training.tasks.follow import (FollowTask, LocomotionReference, polyline_trajectories,
                                              random_trajectories, sample_paths)
from interscene_training.train import Trainer, main

DT = 0.1
STAND = pd_target_to_action(np.zeros(28))


def follow_config(**follow) -> TrainConfig:
    c = TrainConfig()
    c.task, c.motions, c.seed, c.torch_threads = "follow", "", 1, 1
    c.env.num_envs, c.env.num_threads, c.env.episode_seconds = 8, 1, 2.0
    c.net.actor = c.net.critic = c.net.discriminator = "32,32"
    c.ppo.horizon, c.ppo.minibatch, c.amp.minibatch = 8, 32, 32
    for k, v in follow.items():
        setattr(c.follow, k, v)
    return c


def walking_clip(speed=1.0, seconds=1.5, fps=30.0):
    """The default pose sliding along +x at `speed` (a stand-in for a walk clip)."""
    t = np.arange(int(seconds * fps)) / fps
    qpos = np.zeros((len(t), 35))
    qpos[:, 0], qpos[:, 2], qpos[:, 3] = speed * t, SPAWN_HEIGHT, 1.0
    return clip_from_qpos(f"slide_{speed:g}", qpos, fps, kind="locomotion")


def headings(paths):
    d = np.diff(paths, axis=1)
    return np.arctan2(d[..., 1], d[..., 0]), np.linalg.norm(d, axis=-1) / DT


def wrap(a):
    return (a + np.pi) % (2 * np.pi) - np.pi


# -- goal features ------------------------------------------------------------------------------

def test_goal_features_are_the_targets_in_the_heading_frame():
    root = np.array([1.0, 2.0, 0.9])
    facing_y = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])  # yaw 90 deg: facing +y
    future = np.array([[1.0, 2.0], [1.0, 3.0], [0.0, 2.0], [2.0, 1.5]] + [[1.0, 2.5]] * 6)
    got = F.follow_goal_features(root, facing_y, future)
    # ahead = world +y, left = world -x
    expected = np.array([[0, 0], [1, 0], [0, 1], [-0.5, -1]] + [[0.5, 0]] * 6).ravel()
    np.testing.assert_allclose(got, expected, atol=1e-12)
    assert F.layout_size(F.observation_layout("follow")) == 223 + 20 == 243
    assert F.FOLLOW_GOAL_SIZE == 20


@pytest.mark.parametrize("turn", [0.7, -2.9])
def test_goal_features_do_not_change_when_the_world_turns_and_shifts(turn):
    rng = np.random.default_rng(3)
    root = rng.normal(size=(5, 3))
    quat = rng.normal(size=(5, 4))
    quat /= np.linalg.norm(quat, axis=-1, keepdims=True)
    future = rng.normal(size=(5, 10, 2)) * 2
    c, s = np.cos(turn), np.sin(turn)
    shift = np.array([3.0, -1.5])

    def move(xy):
        return np.stack((c * xy[..., 0] - s * xy[..., 1], s * xy[..., 0] + c * xy[..., 1]), axis=-1) + shift

    moved_root = np.concatenate((move(root[:, :2]), root[:, 2:]), axis=-1)
    moved_quat = quat_mul(np.tile(yaw_to_quat(np.array(turn)), (5, 1)), quat)
    np.testing.assert_allclose(F.follow_goal_features(moved_root, moved_quat, move(future)),
                               F.follow_goal_features(root, quat, future), atol=1e-12)


# -- path generators ----------------------------------------------------------------------------

def test_random_paths_keep_speed_and_turn_rate_bounds_and_start_at_the_start():
    c = FollowTaskConfig(sharp_turn_probability=0.0)
    start = np.array([[1.0, -2.0], [0.0, 0.0], [5.0, 5.0]] * 20)
    heading = np.linspace(-3, 3, 60)
    paths = random_trajectories(start, heading, np.full(60, 1.0), 150, np.random.default_rng(0), c)
    assert paths.shape == (60, 151, 2)
    np.testing.assert_array_equal(paths[:, 0], start)
    h, v = headings(paths)
    assert v.max() <= c.max_speed + 1e-9 and v.min() >= 0.0
    assert v.max() > 1.3 and np.mean(v > c.min_speed - 1e-9) > 0.7  # mostly walking in the speed range
    np.testing.assert_allclose(h[:, 0], heading, atol=1e-9)  # leaves along the given heading
    moving = (v[:, 1:] > 1e-6) & (v[:, :-1] > 1e-6)
    assert np.abs(wrap(np.diff(h, axis=1)))[moving].max() <= c.max_turn_rate * DT + 1e-9
    # speed changes are ramps, never jumps of more than the acceleration allows over half a piece
    assert np.abs(np.diff(v, axis=1)).max() <= 2 * c.max_speed / (c.min_segment / DT) + 1e-9


def test_sharp_turns_exceed_the_turn_rate_only_at_piece_starts():
    c = FollowTaskConfig(sharp_turn_probability=1.0, stop_probability=0.0, min_speed=1.0)
    paths = random_trajectories(np.zeros((20, 2)), np.zeros(20), np.ones(20), 100, np.random.default_rng(1), c)
    h, _ = headings(paths)
    jumps = np.abs(wrap(np.diff(h, axis=1)))
    sharp = jumps > c.max_turn_rate * DT + 1e-9
    assert sharp.any(axis=1).all()
    assert jumps[sharp].min() >= c.min_sharp_turn - c.max_turn_rate * DT - 1e-9
    # pieces last >= min_segment: two sharp turns are at least that far apart
    gaps = [np.diff(np.flatnonzero(row)) for row in sharp]
    assert min(g.min() for g in gaps if len(g)) >= round(c.min_segment / DT)


def test_stops_stand_still_for_a_while():
    c = FollowTaskConfig(stop_probability=0.5)
    paths = random_trajectories(np.zeros((20, 2)), np.zeros(20), np.zeros(20), 100, np.random.default_rng(2), c)
    _, v = headings(paths)
    still = v < 1e-9
    runs = [np.diff(np.flatnonzero(np.diff(np.concatenate(([0], row.astype(int), [0]))))) for row in still]
    longest = max(r[::2].max() if len(r) else 0 for r in runs)
    assert longest >= 5  # at least half a second at speed 0
    none = random_trajectories(np.zeros((20, 2)), np.zeros(20), np.ones(20), 100, np.random.default_rng(2),
                               FollowTaskConfig(stop_probability=0.0))
    assert (headings(none)[1] > 0.1).all()


def test_paths_are_deterministic_per_seed():
    c = FollowTaskConfig()
    args = (np.zeros((4, 2)), np.zeros(4), np.zeros(4), 50)
    a = random_trajectories(*args, np.random.default_rng(7), c)
    np.testing.assert_array_equal(a, random_trajectories(*args, np.random.default_rng(7), c))
    assert not np.allclose(a, random_trajectories(*args, np.random.default_rng(8), c))
    p = polyline_trajectories(np.zeros((3, 2)), np.zeros(3), 50, np.random.default_rng(7), c)
    np.testing.assert_array_equal(p, polyline_trajectories(np.zeros((3, 2)), np.zeros(3), 50,
                                                           np.random.default_rng(7), c))


def test_polylines_are_timed_like_the_planner_and_hold_their_end():
    c = FollowTaskConfig(polyline_max_corners=1, polyline_min_length=2.0, polyline_max_length=2.0,
                         polyline_max_corner=np.pi / 2)
    start = np.array([[1.0, 1.0]] * 6)
    paths = polyline_trajectories(start, np.full(6, 0.5), 120, np.random.default_rng(4), c)
    np.testing.assert_array_equal(paths[:, 0], start)
    h, v = headings(paths)
    assert v.max() <= c.max_speed + 1e-9
    np.testing.assert_allclose(h[:, 0], 0.5, atol=1e-9)
    np.testing.assert_array_equal(paths[:, -1], paths[:, -2])  # 4 m at >= 0.5 m/s end before 12 s
    cornered = 0
    for heading_, speed in zip(h, v):
        end = np.flatnonzero(speed > 1e-9).max()
        cruise = np.median(speed[: end + 1])
        assert speed[end] == pytest.approx(cruise, abs=1e-6)  # ends on a sample, after a full interval
        if np.abs(wrap(np.diff(heading_[: end + 1]))).max() > 0.3:  # a corner: slower there
            cornered += 1
            assert speed[: end + 1].min() < 0.95 * cruise
    assert cornered > 0


def test_sample_paths_matches_the_planners_future_targets():
    rng = np.random.default_rng(5)
    paths = rng.normal(size=(3, 30, 2)).cumsum(axis=1)
    times = np.array([[0.0], [1.234], [5.0]]) + DT * np.arange(10)  # the last runs past the end
    got = sample_paths(paths, times)
    for i in range(3):
        traj = TimedTrajectory(np.arange(30) * DT, paths[i], np.zeros(30), np.zeros(30), DT)
        np.testing.assert_allclose(got[i], future_targets(traj, times[i, 0]), atol=1e-12)


# -- the task in the environment ---------------------------------------------------------------

def make_env(config, n=4, split="train", demos=None, eval_mode=False, seconds=None):
    task = tasks.make_task("follow", config, n, split, demos)
    return task, TaskEnv(task, config.env, seed=config.seed, eval_mode=eval_mode, episode_seconds=seconds)


def test_reward_and_target_distance_use_the_paths_point_now():
    task = FollowTask(FollowTaskConfig(), 3)
    task.paths = np.zeros((3, 21, 2))
    task.paths[:, :, 0] = np.arange(21) * 0.1  # 1 m/s along +x
    task.time[:] = (0.0, 0.55, 2.0)
    batch = SimpleNamespace(root_pos=np.array([[0.0, 0.5, 0.9], [0.05, 0.0, 0.9], [3.0, 0.0, 0.9]]))
    np.testing.assert_allclose(task.target_distance(batch), [0.5, 0.5, 1.0], atol=1e-12)
    np.testing.assert_allclose(task.reward(batch, None, 1 / 30), np.exp(-2.0 * np.array([0.25, 0.25, 1.0])))
    batch.root_pos[2, 0] = 3.01  # just beyond max_distance (1 m)
    np.testing.assert_array_equal(task.failed(batch), [False, False, True])
    task.eval_mode = True
    assert not task.failed(batch).any()


def test_losing_the_path_ends_the_episode_like_a_fall():
    config = follow_config(min_speed=1.5, max_speed=1.5, stop_probability=0.0, polyline_probability=0.0,
                           acceleration=100.0, straight_probability=1.0)
    task, env = make_env(config, n=2)
    try:
        env.reset()
        np.testing.assert_allclose(task.paths[:, 0], env.batch.root_pos[:, :2])  # starts at the root
        for step in range(40):
            result = env.step(np.tile(STAND, (2, 1)))
            if result.done.any():
                break
        assert result.fell.all() and not result.timed_out.any()
        assert (result.target_distance > 1.0).all()
        assert 0.6 < (step + 1) / 30 < 1.0  # 1 m behind a point leaving at 1.5 m/s
        np.testing.assert_array_equal(task.time, 0.0)  # both restarted
    finally:
        env.close()


def test_starts_stand_or_come_from_locomotion_clips():
    bank = DemoBank(MotionLibrary([walking_clip(1.0), walking_clip(3.0), standing_clip()]), [0, 1, 2],
                    frames=10, dt=1 / 30, with_object=False)
    config = follow_config(rsi_probability=0.5)
    task, env = make_env(config, n=64, demos=Demos(bank, None))
    try:
        assert isinstance(task.reference, LocomotionReference)
        assert list(task.reference.slots) == [0]  # the 3 m/s clip is too fast, the idle one no walk
        env.reset()
        speed = np.linalg.norm(env.batch.root_lin_vel[:, :2], axis=1)
        moving = speed > 0.5
        assert 15 < moving.sum() < 49  # ~half from the walking clip
        np.testing.assert_allclose(speed[moving], 1.0, atol=0.05)
        np.testing.assert_allclose(task.paths[:, 0], env.batch.root_pos[:, :2], atol=1e-12)
        # a moving start's path leaves along the root's velocity at its speed
        h, v = headings(task.paths[moving][:, :3])
        vel = env.batch.root_lin_vel[moving]
        np.testing.assert_allclose(wrap(h[:, 0] - np.arctan2(vel[:, 1], vel[:, 0])), 0.0, atol=0.05)
        assert np.isfinite(env.history).all()
    finally:
        env.close()


def test_train_and_test_paths_come_from_different_streams():
    config = follow_config()
    paths = {}
    for split in ("train", "test"):
        task, env = make_env(config, n=4, split=split)
        env.reset()
        paths[split] = task.paths.copy() - task.paths[:, :1]
        env.close()
    assert not np.allclose(paths["train"], paths["test"])


def test_the_goal_builder_computes_what_training_computes(tmp_path):
    config = follow_config(polyline_probability=0.5)
    task, env = make_env(config, n=4)
    torch.manual_seed(0)
    net = ActorCritic(243, 28, (16,), (8,), log_std=-2.9)
    net.obs_norm.update(torch.randn(100, 243, dtype=torch.float64))
    controller = make_controller("follow", str(export_policy(tmp_path / "follow", "follow", net, {})))
    try:
        obs = env.reset()
        for _ in range(7):
            obs = env.step(np.tile(STAND, (4, 1))).obs
        t0 = 12.5  # the simulation time at which the path was due to start
        for i in range(4):
            b = env.batch.take(np.array([i]))
            state = CharacterState(time=t0 + task.time[i], step=7, **{k: v[0] for k, v in b.__dict__.items()})
            times = np.arange(task.paths.shape[1]) * DT
            goal = Goal(path_xy=task.paths[i], path_dt=DT, extra={"path_times": times, "path_start_time": t0})
            np.testing.assert_allclose(follow_goal(state, goal), task.goal_features(b, np.array([i]))[0],
                                       atol=1e-9)
            np.testing.assert_allclose(controller.observation(state, goal), obs[i], atol=1e-5)
            same = Goal(path_xy=task.paths[i], path_dt=DT, extra={"path_start_time": t0})  # times from path_dt
            np.testing.assert_allclose(follow_goal(state, same), follow_goal(state, goal), atol=1e-12)
    finally:
        env.close()
    with pytest.raises(ValueError, match="path_xy"):
        follow_goal(state, Goal())


def test_the_goal_builder_reads_the_planners_timed_path():
    path = time_path(np.array([[0.0, 0.0], [2.0, 0.0], [2.0, 1.5]]), speed=1.0)
    state = SimpleNamespace(time=101.3, root_pos=np.array([0.5, 0.0, 0.9]), root_quat=np.array([1.0, 0, 0, 0]))
    goal = Goal(path_xy=path.positions, path_dt=0.1, extra={"path_times": path.times, "path_start_time": 100.0})
    expected = future_targets(path, 1.3) - [0.5, 0.0]
    np.testing.assert_allclose(follow_goal(state, goal), expected.ravel(), atol=1e-12)


# -- training and evaluation --------------------------------------------------------------------

def test_two_training_iterations_with_amp_on_locomotion_clips(tmp_path):
    motions = tmp_path / "clips"
    motions.mkdir()
    save_clip(walking_clip(1.0), motions)
    sitting = walking_clip(0.0)
    sitting.kind = "sit"
    save_clip(sitting, motions)  # not a demo kind of the follow task
    config = follow_config()
    config.motions = str(motions)
    config.ppo.task_weight = config.ppo.style_weight = 0.5
    trainer = Trainer(config, None)
    try:
        assert not trainer.demos.with_object and trainer.env.context_size == 0
        kinds = sorted(trainer.demos.bank.library.clips[c].kind for c in trainer.demos.bank.clip_ids)
        assert kinds == ["idle", "locomotion"]  # the clip folder's walk + the standing clip
        assert trainer.env.task.reference is not None
        stats = [trainer.iterate() for _ in range(2)]
    finally:
        trainer.env.close()
    assert all(np.isfinite(v) for s in stats for v in s.values())
    assert trainer.env_steps == 2 * 8 * 8 and "amp/disc_demo_acc" in stats[-1]


def test_evaluation_of_a_standing_policy_on_paths_that_stop_at_once(tmp_path, capsys):
    config = follow_config()
    stand = lambda obs: np.tile(STAND, (len(obs), 1))  # noqa: E731
    # 1 s episodes: the paths hold their final point from the first sample on (settle 2 s)
    for paths in ("random", "polyline"):
        result = evaluate_follow(stand, config, trials=4, seed=0, paths=paths, episode_seconds=1.0)
        assert result.trials == 4 and result.fall_rate == 0.0 and result.lost_rate == 0.0
        assert result.arrived_rate == 1.0 and 0.0 <= result.mean_error_m <= result.p95_error_m < 0.2
    net = ActorCritic(243, 28, (16,), (8,), log_std=-2.9, initial_action=STAND)
    policy = tmp_path / "follow"
    export_policy(policy, "follow", net, {"env_steps": 1})
    main(["eval", "--policy", str(policy) + ".json", "--trials", "2", "--episode-seconds", "0.5",
          "--num-threads", "1", "--json", str(tmp_path / "eval.json")])
    report = json.loads((tmp_path / "eval.json").read_text())
    assert [s["paths"] for s in report["summary"]] == ["random", "polyline"]
    assert report["summary"][0]["trials"] == 2 and report["skill"] == "follow"
    from interscene_core.checkpoint import load_policy
    args = argparse.Namespace(policy=str(policy), trials=2, seeds="0,1", num_threads=1, episode_seconds=0.5,
                              split="test", json="", md=str(tmp_path / "eval.md"))
    follow_eval_command(load_policy(policy), args)
    table = (tmp_path / "eval.md").read_text()
    assert "| polyline | all | 4 |" in table and "mean error (m)" in table
    assert "arrived_rate" in capsys.readouterr().out


def test_follow_evaluation_renders_its_first_trials_per_path_set(tmp_path):
    import imageio_ffmpeg

    config = follow_config()
    stand = lambda obs: np.tile(STAND, (len(obs), 1))  # noqa: E731
    video = tmp_path / "follow.mp4"
    evaluate_follow(stand, config, trials=3, seed=0, paths="polyline", episode_seconds=0.5,
                    video_trials=2, video_path=video)
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
    assert frames == 2 * 15  # start state + 14 steps before the time-out, per trial
    net = ActorCritic(243, 28, (16,), (8,), log_std=-2.9, initial_action=STAND)
    export_policy(tmp_path / "follow", "follow", net, {"env_steps": 1})
    main(["eval", "--policy", str(tmp_path / "follow.json"), "--trials", "1", "--episode-seconds", "0.2",
          "--num-threads", "1", "--video", str(tmp_path / "sample.mp4"), "--video-trials", "1"])
    assert sorted(p.name for p in tmp_path.glob("sample_*.mp4")) == ["sample_polyline.mp4", "sample_random.mp4"]
