"""Get-up target, the seated-pose database (format, frames, refusals), contact checks, the get-up task."""

import json

import numpy as np
import pytest

from interscene_core.humanoid import SPAWN_HEIGHT
from interscene_core.scene import load_scene, resolve_scene_file
from interscene_core.scheduling import ExecStep, anchored_to_feet, standing_point
from interscene_core.standing_targets import (FEET_TARGET_MAX_OUT, FEET_TARGET_MIN_AHEAD, FEET_TARGET_MIN_OUT,
                                              GETUP_STEP_OUT, STANDING_ROOT_HEIGHT, UPRIGHT_HEAD_HEIGHT,
                                              feet_standing_points, standing_points)
from interscene_training.config import TrainConfig
from interscene_training.env import TaskEnv
from interscene_training.object_pool import build_pool, sample_primitive_objects
from interscene_training.seated_poses import (SeatContactProbe, SeatedPoseDatabase, object_from_record,
                                              object_record, to_object_frame)
from interscene_training.tasks.backplay import FRONTIER
from interscene_training.tasks.base import draw_rows
from interscene_training.tasks.getup import FEET, HEAD, GetupTask, getup_task_reward, standing_heights
from interscene_training.vec_env import VecPhysics


def box_corners(x0, x1, y0, y1, z1=0.9):
    return np.array([[x1 if k & 4 else x0, y1 if k & 2 else y0, z1 if k & 1 else 0.0] for k in range(8)])


def test_standing_point_by_hand():
    corners = box_corners(-0.25, 0.25, -0.3, 0.3)
    target = standing_points(corners[None], np.array([[1.0, 0.0]]), np.zeros((1, 3)), np.array([[0.0, 0.2]]))[0]
    np.testing.assert_allclose(target, [0.25 + GETUP_STEP_OUT, 0.2, STANDING_ROOT_HEIGHT])
    # the same object turned by 90 deg about +z and moved to (2, 1): facing +y
    turned = np.column_stack((-corners[:, 1] + 2.0, corners[:, 0] + 1.0, corners[:, 2]))
    target = standing_points(turned[None], np.array([[0.0, 1.0]]), np.array([[2.0, 1.0]]),
                             np.array([[1.8, 1.0]]))[0]
    np.testing.assert_allclose(target, [1.8, 1.0 + 0.25 + GETUP_STEP_OUT, STANDING_ROOT_HEIGHT], atol=1e-12)


def bodies(roots_xy, feet):
    """(n, 15, 3) body origins with the pelvis at roots_xy (n, 2) and the feet at feet (n, 2, 3);
    every other body far away, so that only these can matter."""
    body_pos = np.full((len(roots_xy), 15, 3), 99.0)
    body_pos[:, 0, :2], body_pos[:, 0, 2] = roots_xy, 0.6
    body_pos[:, FEET] = feet
    return body_pos


def test_feet_standing_point_by_hand():
    """Above the feet midpoint, moved along the facing to at least 0.25 m ahead of the root and 0.10 m
    in front of the front face, then to at most 0.55 m in front of it."""
    corners = box_corners(-0.25, 0.25, -0.3, 0.3)                    # front face at x = 0.25
    feet = np.array([[[0.5, 0.1, 0.06], [0.6, -0.1, 0.06]],     # midpoint x 0.55: kept
                     [[0.2, 0.1, 0.06], [0.2, 0.3, 0.06]],      # under the seat: to x 0.35
                     [[0.3, 0.0, 0.06], [0.3, 0.0, 0.06]],      # 0.1 m ahead of an edge root: to x 0.45
                     [[1.2, 0.0, 0.06], [1.0, 0.0, 0.06]]])     # 0.85 m out: to x 0.80
    roots = np.array([[0.0, 0.0], [0.0, 0.2], [0.2, 0.0], [0.0, 0.0]])
    n = len(feet)
    target = feet_standing_points(bodies(roots, feet), np.tile(corners, (n, 1, 1)), np.tile([1.0, 0.0], (n, 1)),
                                  np.zeros((n, 3)))
    assert (FEET_TARGET_MIN_AHEAD, FEET_TARGET_MIN_OUT, FEET_TARGET_MAX_OUT) == (0.25, 0.10, 0.55)
    z = STANDING_ROOT_HEIGHT
    np.testing.assert_allclose(target, [[0.55, 0.0, z], [0.35, 0.2, z], [0.45, 0.0, z], [0.80, 0.0, z]], atol=1e-12)
    # turned by 90 deg about +z and moved to (2, 1): facing +y, the front face at y = 1.25
    turned = np.column_stack((-corners[:, 1] + 2.0, corners[:, 0] + 1.0, corners[:, 2]))
    target = feet_standing_points(bodies(np.array([[2.0, 1.0]]), np.array([[[1.9, 1.3, 0.0], [2.1, 1.3, 0.0]]])),
                                  turned[None], np.array([[0.0, 1.0]]), np.array([[2.0, 1.0]]))[0]
    np.testing.assert_allclose(target, [2.0, 1.35, z], atol=1e-12)


def test_a_getup_from_sitting_is_anchored_to_the_feet_and_from_lying_not():
    scene = load_scene(resolve_scene_file("living_room"))
    info = next(i for i in scene.object_infos.values() if i.sit_target is not None)
    left = np.array([-info.facing[1], info.facing[0]])
    front = np.max((info.bbox_corners[:, :2] - info.position[:2]) @ info.facing)
    middle = info.position[:2] + info.facing * (front + 0.4) + left * 0.3  # in range: the target
    body_pos = np.zeros((15, 3))
    body_pos[0, :2] = info.sit_target[:2]  # the pelvis on the seat
    body_pos[FEET, :2] = middle + np.outer([1, -1], left * 0.1)
    sitting = ExecStep("getup", "getup", 0, object_name=info.name, target=standing_point(info, info.sit_target))
    moved = anchored_to_feet(sitting, info, body_pos)
    np.testing.assert_allclose(moved.target, [*middle, STANDING_ROOT_HEIGHT], atol=1e-9)
    lying = ExecStep("getup", "getup_lying", 0, object_name=info.name, target=sitting.target)
    assert anchored_to_feet(lying, info, body_pos) is lying
    sit = ExecStep("sit", "sit", 0, object_name=info.name, target=info.sit_target)
    assert anchored_to_feet(sit, info, body_pos) is sit


def test_the_scheduler_uses_the_same_standing_point():
    scene = load_scene(resolve_scene_file("living_room"))
    for info in scene.object_infos.values():
        if info.sit_target is not None:
            expected = standing_points(info.bbox_corners[None], info.facing[None], info.position[None],
                                       info.sit_target[None])[0]
            np.testing.assert_allclose(standing_point(info, info.sit_target), expected)


def small_database(n=6):
    objects = sample_primitive_objects(("chair", "stool"), 2, "train")
    rng = np.random.default_rng(0)
    qpos = np.zeros((n, 35))
    qpos[:, 0:2] = rng.uniform(-0.1, 0.1, (n, 2))
    qpos[:, 2] = SPAWN_HEIGHT
    qpos[:, 3] = 1.0
    qpos[:, 7:] = rng.uniform(-0.1, 0.1, (n, 28))
    return SeatedPoseDatabase(qpos, np.zeros((n, 34)), np.arange(n) % 2,
                              [object_record(o) for o in objects], {"source": "test"}), objects


def config_on_small_database(tmp_path, n=6):
    """A default TrainConfig whose get-up task trains and evaluates on `small_database(n)` saved
    under tmp_path; returns (config, database)."""
    database, _ = small_database(n)
    database.save(tmp_path / "db")
    config = TrainConfig()
    config.getup.database = config.getup.test_database = str(tmp_path / "db")
    return config, database


def test_database_round_trip_and_refusals(tmp_path):
    database, objects = small_database()
    database.save(tmp_path / "db")
    loaded = SeatedPoseDatabase.load(tmp_path / "db.json")
    np.testing.assert_array_equal(loaded.qpos, database.qpos)
    assert loaded.counts() == [3, 3] and loaded.report["source"] == "test"
    rebuilt = object_from_record(loaded.objects[1])
    np.testing.assert_allclose(rebuilt.geometry.bbox_corners(), objects[1].geometry.bbox_corners())
    assert rebuilt.geometry.sit_target == pytest.approx(objects[1].geometry.sit_target)
    header = json.loads((tmp_path / "db.json").read_text())
    (tmp_path / "db.json").write_text(json.dumps(header | {"humanoid_fingerprint": "0" * 64}))
    with pytest.raises(ValueError, match="another humanoid"):
        SeatedPoseDatabase.load(tmp_path / "db")
    with pytest.raises(ValueError, match="missing"):
        SeatedPoseDatabase.load(tmp_path / "nothing")


def test_object_frame_of_a_world_state():
    qpos = np.zeros((1, 35))
    qpos[0, :3] = (2.0, 1.0, 0.5)
    qpos[0, 3:7] = (np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4))  # facing +y
    qvel = np.zeros((1, 34))
    qvel[0, :3] = (0.0, 1.0, 0.0)
    local, local_vel = to_object_frame(qpos, qvel, np.array([[2.0, 0.0, 0.0]]), np.array([np.pi / 2]))
    np.testing.assert_allclose(local[0, :3], [1.0, 0.0, 0.5], atol=1e-12)  # 1 m in front of the object
    np.testing.assert_allclose(local[0, 3:7], [1, 0, 0, 0], atol=1e-12)  # facing the object's +x
    np.testing.assert_allclose(local_vel[0, :3], [1.0, 0.0, 0.0], atol=1e-12)


def test_seat_contact_probe():
    pool = build_pool(sample_primitive_objects(("stool",), 1, "test"))
    seat = pool.objects[0].geometry.seat_height
    physics = VecPhysics(pool.models, 2)
    qpos = np.zeros((2, 35))
    qpos[:, 3] = 1.0
    qpos[0, 7:] = 0.0
    qpos[0, 2] = seat + 0.05  # the pelvis (capsule radius ~0.09) rests on the seat, legs through it
    qpos[1, :3] = (3.0, 0.0, SPAWN_HEIGHT)
    physics.reset(np.arange(2), np.zeros(2, dtype=int), qpos, np.zeros((2, 34)), np.zeros((2, 3)),
                  np.tile([1.0, 0, 0, 0], (2, 1)))
    probe = SeatContactProbe(pool.models[0])
    depth, on_seat = probe(physics.datas[0])
    assert on_seat and depth > 0.01  # touching, and the legs overlap the seat board
    assert probe(physics.datas[1]) == (0.0, False)
    physics.close()


def test_getup_task_starts_targets_rewards_and_iet(tmp_path):
    config, database = config_on_small_database(tmp_path)
    config.getup.iet_steps = 2
    config.env.num_envs = 4
    task = GetupTask(config.getup, 4, "train")
    env = TaskEnv(task, config.env, seed=0)
    obs = env.reset()
    assert obs.shape == (4, 223 + 29)
    # the start is a database state turned with the object about +z: distances to the object stay
    for i in range(4):
        k = np.flatnonzero(np.isclose(np.linalg.norm(database.qpos[:, :2], axis=1),
                                      np.linalg.norm(env.batch.root_pos[i, :2])))
        assert len(k) >= 1
    expected = feet_standing_points(env.batch.body_pos, task.bbox, task.facing, task.object_pos)
    np.testing.assert_allclose(task.target, expected, atol=1e-9)  # the start state's feet
    front = GetupTask(config.getup.__class__(**{**vars(config.getup), "target": "front"}), 4, "train")
    front_env = TaskEnv(front, config.env, seed=0)
    front_env.reset()
    np.testing.assert_allclose(front.target, standing_points(front.bbox, front.facing, front.object_pos,
                                                             front_env.batch.root_pos), atol=1e-9)
    front_env.close()
    assert getup_task_reward(task.target, task.target) == pytest.approx(np.ones(4))
    assert getup_task_reward(task.target + [0.3, 0, 0], task.target)[0] == pytest.approx(np.exp(-0.9))
    batch = env.batch
    batch.root_pos[:] = task.target
    assert not task.finished(batch).any() and task.finished(batch).all()  # 2 steps within the radius
    # holding = upright within the radius: at the target with the head lowered below 1.2 m, not
    batch.body_pos[:, HEAD, 2] = [1.3, 1.1, 1.3, 1.3]
    batch.root_pos[3] += [0.25, 0.0, 0.0]
    np.testing.assert_array_equal(task.holding(batch), [True, False, True, False])
    result = env.step(np.zeros((4, 28)))
    assert result.held is not None and result.held.shape == (4,) and not result.held.any()  # 1 step < 30
    env.close()
    with pytest.raises(ValueError, match="sample-seated"):
        config.getup.test_database = str(tmp_path / "missing")
        GetupTask(config.getup, 2, "test")


def sample_clip_seated_states(tmp_path, per_object: int = 3):
    """A synthesised sit clip's seated frames moved onto two procedural train chairs and settled
    (`seated_sampling.sample_from_clips`); returns (collector, objects, stats, criteria)."""
    from interscene_core.motion import save_clip
    from interscene_core.motion.synthesis.interaction_clips import InteractionSpec, build_clip
    from interscene_training.demos import load_demos
    from interscene_training.seated_poses import SeatedCriteria
    from interscene_training.seated_sampling import sample_from_clips

    chair = {"seat_height": 0.45, "seat_width": 0.48, "seat_depth": 0.46, "backrest_height": 0.45}
    clip = build_clip("test_sit", InteractionSpec("sit", "chair", chair, walk_distance=1.2, seated_time=1.0))
    save_clip(clip, tmp_path / "clips")
    demos = load_demos(tmp_path / "clips", ("sit",), 10, 1 / 30, object_conditioning=True)
    config = TrainConfig()
    config.env.num_envs, config.env.num_threads = 16, 1
    config.sit.categories, config.sit.num_objects = "chair", 2
    criteria = SeatedCriteria()
    collector, objects, stats = sample_from_clips(config, demos, per_object=per_object, split="train", seed=0,
                                                  criteria=criteria, max_minutes=1.0, settle_seconds=1.0,
                                                  pose_noise=0.05)
    return collector, objects, stats, criteria


def test_clip_source_samples_settled_seated_states_on_other_furniture(tmp_path):
    """A synthesised sit clip's seated frames moved onto two procedural train objects, settled
    and checked: every kept state sits on its object, near its target, still and clean."""
    collector, objects, stats, criteria = sample_clip_seated_states(tmp_path)
    assert len(objects) == 2 and collector.full(), f"counts {collector.counts} after {stats['episodes']} episodes"
    database = SeatedPoseDatabase(np.array(collector.qpos), np.array(collector.qvel), np.array(collector.index),
                                  objects, stats)
    for k in range(len(database)):
        target = np.array(objects[database.object_index[k]]["sit_target"])
        assert np.linalg.norm(database.qpos[k, :3] - target) < criteria.max_target_distance
        assert np.linalg.norm(database.qvel[k, :3]) < criteria.max_root_speed


def test_evaluation_starts_cover_the_database_evenly():
    """Training draws rows with replacement; evaluation walks permutations of the whole database:
    6 rows and 6 trials use every row once, 9 trials use every row once or twice."""
    rng = np.random.default_rng(3)
    assert sorted(draw_rows(6, 6, rng, eval_mode=True)) == list(range(6))
    counts = np.bincount(draw_rows(6, 9, rng, eval_mode=True), minlength=6)
    assert counts.sum() == 9 and counts.min() >= 1 and counts.max() <= 2
    draws = np.concatenate([draw_rows(6, 6, rng, eval_mode=False) for _ in range(20)])
    assert any(len(set(draws[k:k + 6])) < 6 for k in range(0, 120, 6))  # with replacement: repeats


def test_getup_rewards_and_iet_judge_the_posture(tmp_path):
    """At the target with the standing head and feet heights, r^G = 1; with the head at 0.95 m
    (arched against a backrest) 0.5 + 0.3 + 0.2 exp(-10 * 0.4^2) = 0.8404, while the paper's near
    reward cannot tell the two apart. IET counts only upright steps unless iet_upright is off."""
    config, _ = config_on_small_database(tmp_path)
    config.getup.iet_steps = 1
    config.env.num_envs = 2
    task = GetupTask(config.getup, 2, "train")
    env = TaskEnv(task, config.env, seed=0)
    env.reset()
    batch = env.batch
    head, foot = standing_heights()
    assert head == pytest.approx(1.35, abs=0.01) and UPRIGHT_HEAD_HEIGHT == pytest.approx(head - 0.15, abs=0.01)
    batch.root_pos[:] = task.target
    batch.body_pos[:, HEAD, 2] = [head, head - 0.4]
    batch.body_pos[:, FEET, 2] = foot
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), [1.0, 0.8 + 0.2 * np.exp(-1.6)], atol=1e-4)
    task.config.reward = "near"
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), [1.0, 1.0])
    # near_upright: the arch keeps exp(-40 * 0.25^2) = exp(-2.5) of it; 0.3 m off, upright: exp(-0.9)
    task.config.reward = "near_upright"
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), [1.0, np.exp(-2.5)], atol=1e-4)
    batch.root_pos[:] = task.target + [0.3, 0.0, 0.0]
    batch.body_pos[:, HEAD, 2] = head
    np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), [np.exp(-0.9)] * 2)
    batch.root_pos[:] = task.target
    batch.body_pos[:, HEAD, 2] = [head, head - 0.4]
    assert task.finished(batch).tolist() == [True, False]
    task.config.iet_upright = False
    assert task.iet_inside(batch).tolist() == [True, True]
    env.close()


def test_posture_templates_come_from_the_most_centred_states(tmp_path):
    """export-postures keeps, per object, the state whose root is nearest the sit target in xy,
    stored with the root relative to the target; the file loads as templates of this humanoid."""
    from interscene_core.posture_starts import load_templates
    from interscene_training.posture_export import export_postures

    database, objects = small_database()
    database.save(tmp_path / "db")
    document = export_postures([str(tmp_path / "db")], 1, tmp_path / "templates.json")
    assert document["sources"][0]["states"] == 6 and len(document["templates"]) == 2
    templates = load_templates(tmp_path / "templates.json")
    for index, (obj, kept) in enumerate(zip(objects, templates)):
        target = np.asarray(obj.geometry.sit_target)
        rows = np.flatnonzero(database.object_index == index)
        best = rows[np.argmin(np.linalg.norm(database.qpos[rows, :2] - target[:2], axis=1))]
        np.testing.assert_allclose(kept.qpos[0:3], database.qpos[best, 0:3] - target, atol=1e-6)
        np.testing.assert_allclose(kept.qpos[7:], database.qpos[best, 7:], atol=1e-6)
        assert kept.posture == "sit" and kept.category == obj.category


def test_upright_gate_by_hand():
    """exp(-40 max(0, 1.20 - head)^2): 1 at or above 1.20 m; a 0.25 m deficit keeps exp(-2.5)."""
    from interscene_training.tasks.getup import upright_gate

    np.testing.assert_allclose(upright_gate([1.35, UPRIGHT_HEAD_HEIGHT, UPRIGHT_HEAD_HEIGHT - 0.25]),
                               [1.0, 1.0, np.exp(-2.5)])


def test_saved_get_up_configs_from_before_the_reward_option_keep_their_reward():
    """A run saved without getup.reward trained on r_near with IET on every step in the radius (a
    lying run on r^G), one without getup.target on the fixed standing point: resuming it must not
    switch to the new defaults."""
    from interscene_training.config import config_from_dict, config_to_dict, upgrade_saved_config

    saved = config_to_dict(TrainConfig())
    for section in ("getup", "getup_lying"):
        del saved[section]["reward"], saved[section]["iet_upright"], saved[section]["target"]
    config = config_from_dict(TrainConfig, upgrade_saved_config(saved))
    assert (config.getup.reward, config.getup.iet_upright) == ("near", False)
    assert (config.getup_lying.reward, config.getup_lying.iet_upright) == ("stand_up", False)
    assert (config.getup.target, config.getup_lying.target) == ("front", "front")
    assert "reward" not in saved["getup"]  # the input is left alone
    current = config_from_dict(TrainConfig, upgrade_saved_config(config_to_dict(TrainConfig())))
    assert (current.getup.reward, current.getup.iet_upright, current.getup.target) == ("stand_up", True, "feet")


def test_policy_sampling_starts_where_asked(tmp_path, monkeypatch):
    """sample-seated --starts approach runs the sit policy from the approach points (the task's
    approach_share 1), ring from the paper's ring; a run that keeps nothing writes nothing."""
    from interscene_training import seated_sampling
    from interscene_training.checkpointing import export_policy
    from interscene_training.networks import ActorCritic
    from interscene_training.tasks import make_task
    from interscene_core.actions import pd_target_to_action

    config = TrainConfig()
    config.sit.num_objects = 2
    env = TaskEnv(make_task("sit", config, 1), config.env, seed=0)
    size = env.obs_size
    env.close()
    net = ActorCritic(size, 28, (8,), (8,), log_std=-2.9, initial_action=pd_target_to_action(np.zeros(28)))
    policy = export_policy(tmp_path / "sit", "sit", net, {"env_steps": 1})
    seen = []

    def fake_sampling(act, config, per_object, split, seed, criteria, max_minutes, posture="sit",
                      handover_seconds=0.0):
        seen.append((config.sit.approach_share, handover_seconds))
        return seated_sampling._Collector(2, per_object), [], {"episodes": 3, "control_steps": 30}

    monkeypatch.setattr(seated_sampling, "sample_from_policy", fake_sampling)
    for starts, handover in (("approach", "1.0"), ("ring", "0")):
        with pytest.raises(SystemExit, match="no sit state passed"):
            seated_sampling.sample_seated_command(["--out", str(tmp_path / "db"), "--policy", str(policy),
                                                   "--starts", starts, "--num-objects", "2",
                                                   "--handover-seconds", handover])
    assert seen == [(1.0, 1.0), (0.0, 0.0)] and not (tmp_path / "db.npz").exists()


def test_policy_sampling_moves_environments_off_full_objects():
    """Objects 0 and 2 have their quota: their environments (0, 2, 3) restart on objects 1 and 3,
    round robin; the others keep running; nothing moves once every object is full."""
    from types import SimpleNamespace

    from interscene_training.seated_sampling import _Collector, _move_off_full_objects

    restarted = []
    env = SimpleNamespace(task=SimpleNamespace(object_for_env=np.array([0, 1, 2, 0, 3])),
                          restart=lambda ids: restarted.append(list(ids)))
    collector = _Collector(4, per_object=2)
    collector.counts[:] = [2, 1, 2, 0]
    assert _move_off_full_objects(env, collector).tolist() == [0, 2, 3]
    assert restarted == [[0, 2, 3]] and env.task.object_for_env.tolist() == [1, 1, 3, 1, 3]
    collector.counts[:] = 2
    assert len(_move_off_full_objects(env, collector)) == 0
    assert len(restarted) == 1


def test_clip_starts_follow_the_backplay_window_and_stand_at_the_seated_root(tmp_path):
    """Get-up clip starts: frames of the stand-up's last 0.5 s only (no walk, no seated frames),
    the standing point taken sideways from the clip's seated root; database starts stay in the
    mix and evaluation uses the database alone."""
    from interscene_core.motion import save_clip
    from interscene_core.motion.synthesis.interaction_clips import InteractionSpec, build_clip
    from interscene_training.demos import load_demos
    from interscene_core.motion.interaction import object_world_pose
    from interscene_training.object_pool import object_to_world

    chair = {"seat_height": 0.45, "seat_width": 0.48, "seat_depth": 0.46, "backrest_height": 0.45}
    spec = InteractionSpec("getup", "chair", chair, walk_distance=1.0, seated_time=1.0)
    built = build_clip("test_getup", spec)
    save_clip(built, tmp_path / "clips")
    demos = load_demos(tmp_path / "clips", ("getup",), 10, 1 / 30, object_conditioning=True)
    config, _ = config_on_small_database(tmp_path)
    config.getup.rsi_probability, config.getup.backplay_window = 0.75, 0.5
    config.getup.rsi_phase_weights = "stand_up:1"  # this clip's seated frames overlap the seat by > 1 cm
    config.getup.target = "front"
    task = GetupTask(config.getup, 64, "train", demos.getup_reference)
    env = TaskEnv(task, config.env, seed=0)
    env.reset()
    kinds = set(task.start_kind)
    assert kinds <= {"database", "rsi_stand_up", FRONTIER} and "database" in kinds and FRONTIER in kinds
    x, y, yaw = object_world_pose(built)
    dx, dy = built.root_pos[0, 0] - x, built.root_pos[0, 1] - y
    seated_root = task.reference.first_roots[0]
    np.testing.assert_allclose(seated_root, [np.cos(yaw) * dx + np.sin(yaw) * dy,
                                             -np.sin(yaw) * dx + np.cos(yaw) * dy, built.root_pos[0, 2]])
    clip_envs = np.flatnonzero(task.start_kind != "database")
    seat = object_to_world(np.tile(seated_root, (len(clip_envs), 1)), task.object_pos[clip_envs],
                           task.object_yaw[clip_envs])
    expected = standing_points(task.bbox[clip_envs], task.facing[clip_envs], task.object_pos[clip_envs], seat)
    np.testing.assert_allclose(task.target[clip_envs], expected)
    # the last half second of standing up: head up already, the root near the standing point
    assert env.batch.body_pos[clip_envs, HEAD, 2].min() > 1.0
    assert np.linalg.norm(task.target[clip_envs] - env.batch.root_pos[clip_envs], axis=1).max() < 0.5
    env.close()
    task.eval_mode = True
    task.sample_starts(np.arange(64), np.random.default_rng(1))
    assert set(task.start_kind) == {"database"}
    config.getup.rsi_probability = 0.0
    assert GetupTask(config.getup, 4, "train", demos.getup_reference).reference is None


def test_database_object_curriculum_draws_the_objects_not_held_more(tmp_path):
    """Even rows sit on object 0, odd rows on object 1 (small_database). With share 1 and decay 1,
    two held episodes on object 0 and two not held on object 1 give rates (2.5/3, 0.5/3), weights
    1 - rate + 0.05 = (0.2167, 0.8833), so object 1 is drawn with p = 0.8833 / 1.1 = 0.803."""
    config, database = config_on_small_database(tmp_path)
    config.getup.object_curriculum, config.getup.object_curriculum_decay = 1.0, 1.0
    task = GetupTask(config.getup, 4, "train")
    envs = np.arange(4)
    task._count_database_episodes(envs, np.array([0, 2, 1, 3]))
    holding = np.array([True, True, False, True])
    task.holding = lambda batch: holding
    for step in range(task.hold_steps):
        if step == task.hold_steps - 1:  # env 3's streak breaks on the last step: not held
            holding = np.array([True, True, False, False])
        task._track_database_hold(None)
    task._end_database_episodes(envs)
    curriculum = task.database_curriculum
    np.testing.assert_allclose(curriculum.successes, [2.0, 0.0])
    np.testing.assert_allclose(curriculum.counts, [2.0, 2.0])
    np.testing.assert_allclose(curriculum.probabilities(), [0.2166667 / 1.1, 0.8833333 / 1.1], atol=1e-6)
    rows = task._database_rows(4000, np.random.default_rng(0))
    assert set(rows.tolist()) == set(range(6))
    assert np.mean(database.object_index[rows] == 1) == pytest.approx(0.803, abs=0.03)
    task._end_database_episodes(envs)  # nothing counted since: nothing recorded again
    np.testing.assert_allclose(curriculum.counts, [2.0, 2.0])
    assert task.observe_episodes({})["curriculum/object_success_mean"] == pytest.approx(0.5)
    # the state carries over; a state saved for another database's objects starts afresh
    fresh = GetupTask(config.getup, 4, "train")
    fresh.restore_curriculum_state(task.curriculum_state())
    np.testing.assert_allclose(fresh.database_curriculum.counts, [2.0, 2.0])
    other = {"database_objects": {"successes": [1.0, 2.0, 3.0], "counts": [3.0, 3.0, 3.0]}}
    fresh.restore_curriculum_state(task.curriculum_state() | other)
    np.testing.assert_allclose(fresh.database_curriculum.counts, [2.0, 2.0])
    # evaluation draws the rows evenly and counts nothing
    task.eval_mode = True
    np.testing.assert_array_equal(np.sort(task._database_rows(6, np.random.default_rng(1))), np.arange(6))
    task._count_database_episodes(envs, np.array([0, 2, 1, 3]))
    assert not task._database_counted.any()
    # without the option the task has no curriculum and draws rows as before
    config.getup.object_curriculum = 0.0
    assert GetupTask(config.getup, 4, "train").database_curriculum is None


def test_perturbed_starts_by_hand_and_only_in_training(tmp_path):
    from interscene_core.humanoid import DOF_NAMES, DOF_RANGE_HIGH, DOF_RANGE_LOW
    from interscene_training.tasks.start_noise import perturbed_starts

    qpos = np.zeros((40, 35))
    qpos[:, 2], qpos[:, 3], qpos[:, 7:] = 0.5, 1.0, (DOF_RANGE_LOW + DOF_RANGE_HIGH) / 2
    knee = DOF_NAMES.index("right_knee")
    qpos[:, 7 + knee] = DOF_RANGE_HIGH[knee]  # at its limit: noise must not push it past
    original = qpos.copy()
    np.testing.assert_array_equal(perturbed_starts(qpos, np.random.default_rng(0), 0.0, 0.0), qpos)
    lifted = perturbed_starts(qpos, np.random.default_rng(0), 0.0, 0.02)
    assert (lifted[:, 2] > 0.5).all() and (lifted[:, 2] <= 0.52).all()
    np.testing.assert_array_equal(np.delete(lifted, 2, axis=1), np.delete(qpos, 2, axis=1))
    noisy = perturbed_starts(qpos, np.random.default_rng(1), 0.05, 0.0)
    np.testing.assert_array_equal(noisy[:, :7], qpos[:, :7])  # the root is left alone
    change = np.delete(noisy[:, 7:] - qpos[:, 7:], knee, axis=1)
    assert 0.045 < change.std() < 0.055 and abs(change.mean()) < 0.005  # 1080 draws of N(0, 0.05^2)
    assert (noisy[:, 7 + knee] <= DOF_RANGE_HIGH[knee]).all() and (noisy[:, 7 + knee] < DOF_RANGE_HIGH[knee]).any()
    np.testing.assert_array_equal(qpos, original)
    with pytest.raises(ValueError, match="negative"):
        perturbed_starts(qpos, np.random.default_rng(0), -0.01, 0.0)

    config, database = config_on_small_database(tmp_path)
    config.getup.start_dof_noise, config.getup.start_lift = 0.05, 0.01
    task = GetupTask(config.getup, 6, "train")
    stored = database.qpos[:, 7:]

    def matches_a_row(hinges):
        return np.isclose(np.abs(stored - hinges).max(axis=1), 0.0, atol=1e-12).any()

    starts = task.sample_starts(np.arange(6), np.random.default_rng(2))
    assert not any(matches_a_row(h) for h in starts.qpos[:, 7:])
    task.eval_mode = True
    starts = task.sample_starts(np.arange(6), np.random.default_rng(2))
    assert all(matches_a_row(h) for h in starts.qpos[:, 7:])
    task.perturb_in_eval = True  # the evaluation diagnostic (eval --start-dof-noise / --start-lift)
    starts = task.sample_starts(np.arange(6), np.random.default_rng(2))
    assert not any(matches_a_row(h) for h in starts.qpos[:, 7:])
    config.getup.start_dof_noise = -0.01  # refused when a start is drawn, not ignored
    with pytest.raises(ValueError, match="negative"):
        GetupTask(config.getup, 6, "train").sample_starts(np.arange(6), np.random.default_rng(2))


def test_evaluation_perturbs_database_starts_only_when_asked_and_says_so(tmp_path):
    from interscene_training.checkpointing import export_policy
    from interscene_training.evaluate import eval_command
    from interscene_training.networks import ActorCritic

    config, _ = config_on_small_database(tmp_path)
    policy = export_policy(tmp_path / "getup", "getup", ActorCritic(252, 28, (16,), (8,), log_std=-2.9),
                           {"env_steps": 1})
    common = ["--policy", str(policy), "--trials", "6", "--episode-seconds", "0.1", "--num-threads", "1",
              "--database", config.getup.database]
    out, md, plain = tmp_path / "eval.json", tmp_path / "eval.md", tmp_path / "plain.json"
    eval_command(common + ["--start-dof-noise", "0.05", "--start-lift", "0.01", "--json", str(out), "--md", str(md)])
    report = json.loads(out.read_text())
    assert report["perturbed_starts"]["dof_noise_rad"] == 0.05 and report["perturbed_starts"]["lift_m"] == 0.01
    assert md.read_text().lstrip("# ").startswith("PERTURBED STARTS (diagnostic")
    eval_command(common + ["--json", str(plain)])
    assert "perturbed_starts" not in json.loads(plain.read_text())
    with pytest.raises(SystemExit, match="below 0"):
        eval_command(common + ["--start-lift", "-0.01"])
