"""The lie, getup_lying and getup_floor tasks: rewards by hand, the lie pool's targets, the lying
database (posture, criteria, clip transplant), fallen-state generation, no fall check for fall
recovery, train/deploy parity of the goals, two training iterations of each task."""

import dataclasses
import json
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from interscene_core import features as F
from interscene_core.actions import pd_target_to_action
from interscene_core.controllers import Goal, make_controller
from interscene_core.humanoid import BODY_NAMES, SPAWN_HEIGHT
from interscene_core.learned_controllers import sit_goal, target_goal
from interscene_core.lie_step_target import LIE_STEP_SOFA_FORWARD
from interscene_core.motion import clip_from_qpos, load_clip, save_clip
from interscene_core.rotations import quat_mul, quat_rotate
from interscene_core.scene.furniture import PRIMITIVE_BUILDERS, place_furniture
from interscene_core.scheduling import standing_point
from interscene_core.scheduling.expansion import recover_step
from interscene_core.standing_targets import LYING_HEAD_CLEARANCE, STANDING_ROOT_HEIGHT, UPRIGHT_HEAD_HEIGHT
from interscene_core.state import CharacterState
from interscene_training import tasks
from interscene_training.checkpointing import export_policy
from interscene_training.config import TrainConfig
from interscene_training.demos import load_demos
from interscene_training.env import TaskEnv
from interscene_training.evaluate import evaluate
from interscene_training.networks import ActorCritic
from interscene_training.object_pool import (lie_head_directions, object_to_world, sample_primitive_objects,
                                             yaw_to_quat)
from interscene_training.seated_poses import (LYING_BODIES, SeatContactProbe, SeatedPoseDatabase, object_from_record,
                                              object_record,
                                              posture_criteria, seated_checks)
from interscene_training.seated_sampling import SeatedFrameTransplant, sample_from_clips
from interscene_training.tasks.getup import FEET, GetupTask, getup_reward, stand_up_reward, standing_heights
from interscene_training.tasks.getup_floor import FloorClipReference, generate_fallen_states
from interscene_training.tasks.interaction_rewards import far_reward, lie_task_reward, lying_head_error, sit_task_reward
from interscene_training.tasks.lie import LieTask
from interscene_training.train import Trainer
from interscene_training.vec_env import VecPhysics

STAND = pd_target_to_action(np.zeros(28))
HEAD = BODY_NAMES.index("head")
SOFA = {"seat_height": 0.45, "width": 2.4, "depth": 0.9, "backrest_height": 0.4, "armrest_height": 0.2}


def tiny_config(task: str, n: int = 8) -> TrainConfig:
    c = TrainConfig()
    c.task, c.motions, c.seed, c.torch_threads = task, "", 1, 1
    c.env.num_envs, c.env.num_threads, c.env.episode_seconds = n, 1, 2.0
    c.net.actor = c.net.critic = c.net.discriminator = "32,32"
    c.ppo.horizon, c.ppo.minibatch, c.amp.minibatch = 8, 32, 32
    c.lie.num_objects = 2
    c.getup_floor.fallen_states = 8
    return c


@pytest.fixture(scope="module")
def clips(tmp_path_factory):
    """A folder with one synthesised lie clip and one getup_lying clip (sofas), and a getup_floor
    stand-in (the default pose lying face up, rising)."""
    from interscene_core.motion.synthesis.interaction_clips import InteractionSpec, build_clip

    folder = tmp_path_factory.mktemp("clips")
    save_clip(build_clip("test_lie", InteractionSpec("lie", "sofa", SOFA, walk_distance=1.0, seated_time=0.5)),
              folder)
    save_clip(build_clip("test_getup_lying", InteractionSpec("getup_lying", "sofa", SOFA, walk_distance=1.0)),
              folder)
    save_clip(floor_clip(), folder)
    return folder


LYING_ROOT = 0.115  # m: the default pose lying on its back rests on its torso sphere (r 0.11)


def floor_clip_qpos(t):
    """qpos (T, 35) at times t (s) of the default pose lying on its back for 0.8 s, then turning
    upright in 0.7 s (root height and pitch linear in time, so the clip's interpolation gives these
    values between its frames too)."""
    u = np.clip((np.asarray(t) - 0.8) / 0.7, 0.0, 1.0)
    qpos = np.zeros((len(t), 35))
    qpos[:, 2] = LYING_ROOT + u * (SPAWN_HEIGHT - LYING_ROOT)
    angle = -0.5 * np.pi * (1.0 - u)  # about +y: the pelvis' local z (the spine) along -x
    qpos[:, 3], qpos[:, 5] = np.cos(angle / 2), np.sin(angle / 2)
    return qpos


def floor_clip(fps=30.0):
    """A getup_floor stand-in clip of `floor_clip_qpos`."""
    return clip_from_qpos("test_getup_floor", floor_clip_qpos(np.arange(int(1.5 * fps)) / fps), fps,
                          kind="getup_floor")


@pytest.fixture(scope="module")
def lying_database(tmp_path_factory, clips):
    """A small lying database from the clip source on two procedural sofas (the real sampler)."""
    demos = load_demos(clips, ("lie",), 10, 1 / 30, object_conditioning=True)
    config = tiny_config("lie", n=16)
    config.lie.categories = "sofa"
    criteria = posture_criteria("lie")
    collector, objects, stats = sample_from_clips(config, demos, per_object=2, split="train", seed=0,
                                                  criteria=criteria, max_minutes=1.0, settle_seconds=1.0,
                                                  pose_noise=0.05, posture="lie")
    assert collector.full(), f"counts {collector.counts} after {stats['episodes']} settled starts"
    database = SeatedPoseDatabase(np.array(collector.qpos), np.array(collector.qvel), np.array(collector.index),
                                  objects, stats | {"posture": "lie"})
    stem = tmp_path_factory.mktemp("lying") / "db"
    database.save(stem)
    return stem, database, demos


# -- rewards ------------------------------------------------------------------------------------

def test_lie_reward_by_hand():
    target = np.array([[0.1, 0.0, 0.55]])
    root = target.copy()
    quat = np.array([[1.0, 0, 0, 0]])
    near_object = np.zeros((1, 2))  # d^2 < 0.5: the far term is 1
    assert lie_task_reward(root, root, quat, [0.55], target, near_object, 1 / 30)[0] == pytest.approx(1.0)
    # the head 0.3 m above the target height: near = exp(-10 * 0.09)
    assert lie_task_reward(root, root, quat, [0.85], target, near_object, 1 / 30)[0] == pytest.approx(
        0.7 * np.exp(-0.9) + 0.3)
    # root 0.1 m off in x and the head 0.2 m up: exp(-10 (0.01 + 0.04))
    off = root + [0.1, 0.0, 0.0]
    assert lie_task_reward(off, off, quat, [0.75], target, near_object, 1 / 30)[0] == pytest.approx(
        0.7 * np.exp(-0.5) + 0.3)
    # far away the far term is the sit task's (a head at the target height: lie = sit)
    far = np.array([[3.0, 0.0, 0.9]])
    prev = far + [0.05, 0.0, 0.0]
    expected = sit_task_reward(far, prev, quat, target, near_object, 1 / 30)
    assert lie_task_reward(far, prev, quat, [0.55], target, near_object, 1 / 30) == pytest.approx(expected)
    assert far_reward(far, prev, quat, near_object, 1 / 30)[0] == pytest.approx(
        0.5 * np.exp(-4.5) + 0.4 * np.exp(-2.0 * 0.0 ** 2) + 0.0)  # 1.5 m/s towards it, facing away


def test_head_goal_along_the_lying_axis_by_hand():
    """The 'along' head goal: the head LYING_HEAD_REACH (0.456 m) from the pelvis along the
    nearer lying direction; reclining towards the backrest (-x on a sofa) is far from both."""
    root_xy = np.zeros((3, 2))
    sofa = np.array([[[0.0, 1.0], [0.0, -1.0]]] * 3)
    head_xy = np.array([[0.0, 0.456], [0.0, -0.456], [-0.3, 0.0]])
    np.testing.assert_allclose(lying_head_error(root_xy, head_xy, sofa), [0.0, 0.0, 0.09 + 0.456 ** 2])
    bed = np.array([[[-1.0, 0.0], [-1.0, 0.0]]])
    assert lying_head_error(np.array([[1.0, 2.0]]), np.array([[1.0, 2.4]]), bed)[0] == pytest.approx(
        0.456 ** 2 + 0.4 ** 2)
    target = np.array([[0.1, 0.0, 0.55]])
    quat, near_object = np.array([[1.0, 0, 0, 0]]), np.zeros((1, 2))
    assert lie_task_reward(target, target, quat, [0.55], target, near_object, 1 / 30, head_xy_error=[0.2])[0] == \
        pytest.approx(0.7 * np.exp(-2.0) + 0.3)


def test_lie_head_directions_match_the_lie_clips_and_the_objects(clips):
    """The synthesised lie clip lies with its head where the head goal puts it (within 3 cm); a
    sofa lies along +-y, a bed along -x, a chair not at all."""
    clip = load_clip(clips / "test_lie")
    start, end = clip.annotations["lying"]
    obj = clip.interaction
    local = lie_head_directions(PRIMITIVE_BUILDERS["sofa"](**SOFA))
    np.testing.assert_allclose(local, [[0.0, 1.0], [0.0, -1.0]])
    c, s = np.cos(obj.yaw), np.sin(obj.yaw)
    world = np.stack((c * local[:, 0] - s * local[:, 1], s * local[:, 0] + c * local[:, 1]), axis=-1)
    body = clip.body_pos[start:end]
    error = lying_head_error(body[:, 0, :2], body[:, HEAD, :2], np.repeat(world[None], len(body), axis=0))
    assert np.sqrt(error).max() < 0.03
    beds = [o for o in sample_primitive_objects(("bed", "chair"), 2, "train")]
    np.testing.assert_allclose(lie_head_directions(beds[0].geometry), [[-1.0, 0.0], [-1.0, 0.0]])
    assert np.isnan(lie_head_directions(beds[1].geometry)).all()
    # a mesh item has no box parts: its footprint decides (2.0 m along y, 0.9 m deep: a sofa's axis)
    mesh_sofa = SimpleNamespace(parts=(), seat_height=0.45, lie_target=(0.1, 0.0, 0.55),
                                footprint=lambda: np.array([[-0.45, -1.0], [0.45, -1.0], [0.45, 1.0], [-0.45, 1.0]]))
    np.testing.assert_allclose(lie_head_directions(mesh_sofa), [[0.0, 1.0], [0.0, -1.0]])


def test_stand_up_reward_by_hand():
    head, foot = standing_heights()
    assert head == pytest.approx(SPAWN_HEIGHT + 0.236151 + 0.223894)  # pelvis -> torso -> head
    assert foot == pytest.approx(SPAWN_HEIGHT - 0.421546 - 0.40987)  # pelvis -> shin -> foot
    target = np.array([[1.0, 2.0, STANDING_ROOT_HEIGHT]])
    feet = np.array([[foot, foot]])
    assert stand_up_reward(target, [head], feet, target, head, foot)[0] == pytest.approx(1.0)
    one_up = np.array([[foot + 0.3, foot]])  # each foot on its own: half the feet term drops
    assert stand_up_reward(target, [head], one_up, target, head, foot)[0] == pytest.approx(
        0.5 + 0.3 * (np.exp(-0.9) + 1.0) / 2 + 0.2)
    lying = np.array([[1.3, 2.0, 0.15]])  # 0.3 m aside, 0.74 m low, head 1.2 m low
    root_error = 0.09 + 0.74 ** 2
    expected = 0.5 * np.exp(-10 * root_error) + 0.3 + 0.2 * np.exp(-10 * 1.2 ** 2)
    assert stand_up_reward(lying, [head - 1.2], feet, target, head, foot)[0] == pytest.approx(expected)
    bodies = np.zeros((1, len(BODY_NAMES), 3))
    bodies[0, HEAD, 2], bodies[0, FEET, 2] = head - 1.2, foot
    batch = SimpleNamespace(root_pos=lying, body_pos=bodies)
    assert getup_reward("stand_up", batch, target)[0] == pytest.approx(expected)
    height_only = 0.5 * np.exp(-10 * 0.74 ** 2) + 0.3 + 0.2 * np.exp(-10 * 1.2 ** 2)
    assert getup_reward("stand_up", batch, target, root_height_only=True)[0] == pytest.approx(height_only)
    gate = np.exp(-40 * (UPRIGHT_HEAD_HEIGHT - (head - 1.2)) ** 2)  # the head 1.2 m low
    assert getup_reward("near_upright", batch, target, root_height_only=True)[0] == \
        pytest.approx(gate * np.exp(-10 * 0.74 ** 2))
    assert getup_reward("near", batch, target)[0] == pytest.approx(np.exp(-10 * root_error))
    with pytest.raises(ValueError, match="unknown get-up reward 'sit'"):
        getup_reward("sit", batch, target)


# -- lie task -----------------------------------------------------------------------------------

def test_the_lie_task_can_aim_where_the_scheduler_does_and_eval_does_so():
    from interscene_training.evaluate import evaluation_config

    config = tiny_config("lie")
    config.lie.num_objects = 4
    plain = LieTask(config.lie, 8, "train")
    config.lie.target = "step"
    step = LieTask(config.lie, 8, "train")
    for k, obj in enumerate(step.pool.objects):
        geometry = obj.geometry
        expected = (geometry.sit_target if obj.category == "bed"  # object frame: the sofa faces +x
                    else np.add(geometry.lie_target, (LIE_STEP_SOFA_FORWARD, 0.0, 0.0)))
        np.testing.assert_allclose(step.pool.lie_target[k], expected)
        np.testing.assert_allclose(plain.pool.lie_target[k], geometry.lie_target)
    beds = [k for k, o in enumerate(step.pool.objects) if o.category == "bed"]
    assert beds and all(np.linalg.norm(plain.pool.lie_target[k] - step.pool.lie_target[k]) > 0.5 for k in beds)
    assert evaluation_config("lie", "seated")[0].lie.target == "step"
    assert TrainConfig().lie.target == "object"  # training keeps the clips' target unless asked


def test_the_lie_pool_has_lie_targets_and_the_task_aims_at_them():
    config = tiny_config("lie")
    config.lie.num_objects = 4
    task = LieTask(config.lie, 8, "train")
    categories = [o.category for o in task.pool.objects]
    assert categories == ["sofa", "bed", "sofa", "bed"]
    for k, obj in enumerate(task.pool.objects):
        np.testing.assert_allclose(task.pool.lie_target[k], obj.geometry.lie_target)
    env = TaskEnv(task, config.env, seed=0)
    try:
        obs = env.reset()
        assert obs.shape == (8, 252)
        expected = object_to_world(task.pool.lie_target[task.object_index], task.object_pos, task.object_yaw)
        np.testing.assert_allclose(task.target, expected)
        np.testing.assert_allclose(task.target_distance(env.batch), np.linalg.norm(expected - env.batch.root_pos, axis=1))
        local = task.pool.lie_head_dirs[task.object_index]  # the head goal's directions, turned with the object
        c, s = np.cos(task.object_yaw)[:, None], np.sin(task.object_yaw)[:, None]
        np.testing.assert_allclose(task.head_dirs[..., 0], c * local[..., 0] - s * local[..., 1])
        np.testing.assert_allclose(task.head_dirs[..., 1], s * local[..., 0] + c * local[..., 1])
        batch, prev = env.batch, env.batch.root_pos - [0.02, 0.0, 0.0]
        paper = task.reward(batch, prev, 1 / 30)
        task.config = dataclasses.replace(task.config, head_goal="along")
        error = lying_head_error(batch.root_pos[:, :2], batch.body_pos[:, HEAD, :2], task.head_dirs)
        np.testing.assert_allclose(task.reward(batch, prev, 1 / 30), lie_task_reward(
            batch.root_pos, prev, batch.root_quat, batch.body_pos[:, HEAD, 2], task.target,
            task.object_pos[:, :2], 1 / 30, head_xy_error=error))
        assert (task.reward(batch, prev, 1 / 30) <= paper + 1e-12).all()
    finally:
        env.close()
    chairs = tiny_config("lie")
    chairs.lie.categories = "chair"
    with pytest.raises(ValueError, match="without a lie target"):
        LieTask(chairs.lie, 2, "train")


def clip_start_env(kind: str, demos, n: int, **task_fields):
    """(config, task, env) of task `kind` with every training reset from a clip frame."""
    config = tiny_config(kind, n)
    for name, value in {**task_fields, "rsi_probability": 1.0}.items():
        setattr(getattr(config, kind), name, value)
    task = tasks.make_task(kind, config, n, "train", demos)
    return config, task, TaskEnv(task, config.env, seed=0)


def test_lie_rsi_comes_from_lie_clips(clips):
    demos = load_demos(clips, ("lie",), 10, 1 / 30, object_conditioning=True)
    assert demos.sit_reference is None and demos.lie_reference is not None
    assert demos.reference("lie").kind == "lie"
    _, task, env = clip_start_env("lie", demos, 4)
    try:
        env.reset()
        assert (task.object_index >= task._reference_offset).all()  # the clip's fitted sofa
        np.testing.assert_allclose(task.target, object_to_world(task.pool.lie_target[task.object_index],
                                                                task.object_pos, task.object_yaw))
    finally:
        env.close()


def test_lie_iet_and_evaluation_need_the_head_down():
    """At the lie target, sitting (head 0.7 m above it) is not lying: IET counts only the head
    within LYING_HEAD_CLEARANCE of the target height; evaluation reports lying success apart."""
    config = tiny_config("lie", 2)
    task = LieTask(config.lie, 2, "train")
    env = TaskEnv(task, config.env, seed=0)
    try:
        env.reset()
        batch = env.batch
        batch.root_pos[:] = task.target
        batch.body_pos[:, HEAD, 2] = task.target[:, 2] + np.array([0.05, 0.7])
        np.testing.assert_allclose(task.lying_head_limit(), task.target[:, 2] + LYING_HEAD_CLEARANCE)
        assert list(task.iet_inside(batch)) == [True, False]
        config.lie.iet_lying = False
        assert list(task.iet_inside(batch)) == [True, True]
    finally:
        env.close()
    stand = lambda obs: np.tile(STAND, (len(obs), 1))  # noqa: E731
    result = evaluate(stand, tiny_config("lie"), trials=2, seed=0, episode_seconds=0.3)
    assert result.lying_success_rate == 0.0 and result.upright_success_rate is None
    assert result.held_success_rate == 0.0  # standing beside the sofa is not lying on it
    assert evaluate(stand, tiny_config("getup_floor"), trials=2, seed=0, episode_seconds=0.3).lying_success_rate is None


def test_lie_from_seated_states_on_sofas_only(tmp_path):
    """--lie.seated-database: standing starts give way to the database's states on objects with a
    lie target (a chair's are left out), turned with their object; the target is the object's lie
    target; a database with no such state is refused by name."""
    objects = sample_primitive_objects(("chair", "sofa"), 2, "train")  # [chair, sofa]
    qpos = np.zeros((4, 35))
    qpos[:, 0] = [0.0, 0.1, 0.2, 0.3]  # object frame; rows 1 and 3 on the sofa
    qpos[:, 2], qpos[:, 3] = 0.6, 1.0
    SeatedPoseDatabase(qpos, np.zeros((4, 34)), np.array([0, 1, 0, 1]), [object_record(o) for o in objects],
                       {"source": "test"}).save(tmp_path / "db")
    config = tiny_config("lie", 16)
    config.lie.seated_database, config.lie.rsi_probability = str(tmp_path / "db"), 0.0
    task = LieTask(config.lie, 16, "train")
    starts = task.sample_starts(np.arange(16), np.random.default_rng(0))
    assert set(task.start_kind) == {"seated"}
    sofa = task._num_procedural  # the database's objects follow
    assert task.pool.objects[sofa].category == "sofa" and (starts.model_index == sofa).all()
    local = quat_rotate(yaw_to_quat(-task.object_yaw), starts.qpos[:, :3])  # back in the object frame
    assert set(np.round(local[:, 0], 6)) <= {0.1, 0.3} and np.allclose(local[:, 2], 0.6)
    np.testing.assert_allclose(task.target, object_to_world(task.pool.lie_target[starts.model_index],
                                                            task.object_pos, task.object_yaw))
    SeatedPoseDatabase(qpos, np.zeros((4, 34)), np.zeros(4, dtype=np.int64), [object_record(objects[0])],
                       {"source": "test"}).save(tmp_path / "chairs")
    config.lie.seated_database = str(tmp_path / "chairs")
    with pytest.raises(ValueError, match="chairs has no state on an object with a lie target"):
        LieTask(config.lie, 4, "train")


# -- lying database -----------------------------------------------------------------------------

def lying_qpos(target, lift=0.108):
    """The default pose lying on its back along the object's x axis (head towards -x) with the
    root `lift` m above the surface under the target (object frame): at 0.108 m the torso sphere
    (r 0.11) rests 2 mm deep in the mattress, the pelvis sphere (r 0.09) 1.8 cm above it."""
    qpos = np.zeros(35)
    qpos[0:3] = (target[0], target[1], target[2] - 0.1 + lift)
    qpos[3:7] = (np.cos(-np.pi / 4), 0.0, np.sin(-np.pi / 4), 0.0)  # local z -> -x, local x -> up
    return qpos


def test_lying_criteria_on_hand_made_states():
    config = tiny_config("lie")
    config.lie.categories, config.lie.num_objects = "bed", 1
    task = LieTask(config.lie, 4, "train")
    task.object_for_env = np.zeros(4, dtype=np.int64)
    env = TaskEnv(task, config.env, seed=0, eval_mode=True)
    try:
        env.reset()
        target = task.pool.lie_target[0]
        local = np.stack([lying_qpos(target), lying_qpos(target, lift=0.16), lying_qpos(target, lift=0.07),
                          lying_qpos(target)])
        turn = yaw_to_quat(task.object_yaw)
        qpos = local.copy()
        qpos[:, :3] = quat_rotate(turn, local[:, :3])
        qpos[:, 3:7] = quat_mul(turn, local[:, 3:7])
        env.physics.reset(np.arange(4), task.object_index, qpos, np.zeros((4, 34)), task.object_pos,
                          yaw_to_quat(task.object_yaw))
        env.batch = env.physics.character_batch()
        criteria = posture_criteria("lie")
        assert criteria.contact_bodies == LYING_BODIES == ("pelvis", "torso")
        probe = SeatContactProbe(env.physics.models[0], criteria.contact_bodies)
        good = seated_checks(env, probe, criteria)
        # lying on the torso sphere; 5 cm above the mattress (no contact); 4 cm into it (penetration)
        assert list(good[:3]) == [True, False, False]
        head = env.batch.body_pos[0, HEAD, 2] - task.target[0, 2]
        assert abs(head) < 0.05
        stricter = dataclasses.replace(criteria, max_head_height=head - 0.01)
        assert not seated_checks(env, probe, stricter)[3]  # the head criterion is checked
        env.physics._qvel[3, 0] = 0.5  # moving
        env.batch = env.physics.character_batch()
        assert not seated_checks(env, probe, criteria)[3]
    finally:
        env.close()


def test_transplanted_lying_frames_lie_at_the_new_lie_target(clips):
    demos = load_demos(clips, ("lie",), 10, 1 / 30, object_conditioning=True)
    config = tiny_config("lie")
    config.lie.num_objects = 2  # a sofa and a bed of other sizes than the clip's sofa
    task = LieTask(config.lie, 8, "train")
    transplant = SeatedFrameTransplant(demos.lie_reference, task.pool, posture="lie", bank_size=500)
    assert len(transplant.qpos) > 0
    assert (np.linalg.norm(transplant.qpos[:, :3], axis=1) < 0.2).all()  # offsets from the lie target
    rng = np.random.default_rng(0)
    index, yaw = np.array([0, 1, 0, 1]), rng.uniform(-np.pi, np.pi, 4)
    qpos, qvel = transplant(index, yaw, rng)
    target = object_to_world(task.pool.lie_target[index], np.zeros((4, 3)), yaw)
    assert (np.linalg.norm(qpos[:, :3] - target, axis=1) < 0.2).all()
    physics = VecPhysics(task.pool.models, 4)
    try:  # the head lies low: at most 0.2 m above the target's height
        physics.reset(np.arange(4), index, qpos, qvel, np.zeros((4, 3)), yaw_to_quat(yaw))
        head = physics.character_batch().body_pos[:, HEAD, 2]
        assert (head - target[:, 2] <= 0.2 + 1e-9).all()
    finally:
        physics.close()


def test_lying_database_round_trip_posture_and_the_sampled_states(lying_database, tmp_path):
    stem, database, _ = lying_database
    loaded = SeatedPoseDatabase.load(stem, posture="lie")
    assert loaded.posture == "lie" and len(loaded) == 4 and loaded.counts() == [2, 2]
    np.testing.assert_array_equal(loaded.qpos, database.qpos)
    header = json.loads(stem.with_suffix(".json").read_text())
    assert header["posture"] == "lie"
    for k, record in enumerate(loaded.objects):
        rebuilt = object_from_record(record)
        assert rebuilt.geometry.lie_target == pytest.approx(tuple(record["lie_target"]))
    with pytest.raises(ValueError, match="lie states, not sit"):
        SeatedPoseDatabase.load(stem, posture="sit")
    config = tiny_config("getup")
    config.getup.database = str(stem)
    with pytest.raises(ValueError, match="posture sit"):
        GetupTask(config.getup, 2, "train")
    criteria = posture_criteria("lie")
    for k in range(len(loaded)):  # every kept state lies near its lie target, still
        target = np.array(loaded.objects[loaded.object_index[k]]["lie_target"])
        assert np.linalg.norm(loaded.qpos[k, :3] - target) < criteria.max_target_distance
        assert np.linalg.norm(loaded.qvel[k, :3]) < criteria.max_root_speed
    # an older database without a posture is a seated one
    del header["posture"]
    (tmp_path / "old.json").write_text(json.dumps(header))
    (tmp_path / "old.npz").write_bytes(stem.with_suffix(".npz").read_bytes())
    assert SeatedPoseDatabase.load(tmp_path / "old").posture == "sit"


# -- getup_lying ----------------------------------------------------------------------------------

def getup_lying_env(stem, n=4, eval_mode=False):
    config = tiny_config("getup_lying", n)
    config.getup_lying.database = config.getup_lying.test_database = str(stem)
    task = tasks.make_task("getup_lying", config, n, "train", None)
    return config, task, TaskEnv(task, config.env, seed=0, eval_mode=eval_mode)


def test_getup_lying_starts_target_reward_and_the_schedulers_standing_point(lying_database):
    stem, database, _ = lying_database
    config, task, env = getup_lying_env(stem)
    try:
        obs = env.reset()
        assert obs.shape == (4, 252) and env.task.checks_falls
        for i in range(4):  # the scheduler's getup target from lying on the same object
            obj = task.pool.objects[task.object_index[i]]
            info = place_furniture("sofa", obj.category, "primitive", obj.geometry, *task.object_pos[i, :2],
                                   task.object_yaw[i])
            np.testing.assert_allclose(task.target[i], standing_point(info, info.lie_target), atol=1e-9)
        head, foot = standing_heights()
        batch = env.batch
        expected = stand_up_reward(batch.root_pos, batch.body_pos[:, HEAD, 2],
                                   batch.body_pos[:, FEET, 2], task.target, head, foot)
        np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), expected)
        result = env.step(np.tile(STAND, (4, 1)))
        assert not result.fell.any()
    finally:
        env.close()


def test_getup_lying_rsi_comes_from_getup_lying_clips_with_the_schedulers_standing_point(clips, lying_database):
    stem, _, lie_demos = lying_database
    demos = load_demos(clips, ("getup_lying",), 10, 1 / 30, object_conditioning=True)
    assert demos.reference("getup_lying").kind == "getup_lying" and demos.getup_reference is None
    config, task, env = clip_start_env("getup_lying", demos, 6, database=str(stem))
    try:
        env.reset()
        assert (task.object_index >= task._reference_offset).all()  # the clip's fitted sofa
        assert set(task.start_kind) <= {"rsi_lying", "rsi_sit_up", "rsi_stand_up"}  # no walk away
        for i in range(6):
            obj = task.pool.objects[task.object_index[i]]
            info = place_furniture("sofa", obj.category, "primitive", obj.geometry, *task.object_pos[i, :2],
                                   task.object_yaw[i])
            np.testing.assert_allclose(task.target[i], standing_point(info, info.lie_target), atol=1e-9)
    finally:
        env.close()
    with pytest.raises(ValueError, match="needs getup_lying clips"):  # lie clips only: asked-for RSI is refused
        tasks.make_task("getup_lying", config, 6, "train", lie_demos)


# -- getup_floor ----------------------------------------------------------------------------------

def test_fallen_states_lie_low_still_and_are_seeded():
    c = tiny_config("getup_floor").getup_floor
    states = generate_fallen_states(6, c, seed=[3, 0])
    assert len(states) == 6 and states.report["acceptance"] > 0.3
    np.testing.assert_array_equal(states.qpos[:, :2], 0.0)
    again = generate_fallen_states(6, c, seed=[3, 0])
    np.testing.assert_array_equal(states.qpos, again.qpos)
    other = generate_fallen_states(6, c, seed=[3, 1])
    assert not np.allclose(other.qpos, states.qpos)
    config = tiny_config("getup_floor")
    task = tasks.make_task("getup_floor", config, 6, "train", None)
    physics = VecPhysics(task.pool.models, 6)
    try:
        physics.reset(np.arange(6), np.zeros(6, dtype=int), states.qpos, states.qvel, np.tile([0, 0, -10.0], (6, 1)),
                      np.tile([1.0, 0, 0, 0], (6, 1)))
        batch = physics.character_batch()
        non_foot = [i for i, name in enumerate(BODY_NAMES) if not name.endswith("_foot")]
        assert (batch.body_pos[:, non_foot, 2].min(axis=1) < 0.3).all()  # some body on the floor
        assert (np.linalg.norm(batch.root_lin_vel, axis=1) < 0.1).all()
        assert (np.abs(batch.dof_vel).max(axis=1) < 1.0).all()
        physics.step(batch.dof_pos)  # and they stay where they are
        assert (np.linalg.norm(physics.character_batch().root_pos - batch.root_pos, axis=1) < 0.02).all()
    finally:
        physics.close()


def test_getup_floor_has_no_fall_check_and_the_schedulers_target(clips):
    config = tiny_config("getup_floor", 6)
    config.getup_floor.iet_steps = 2
    demos = load_demos(clips, ("getup_floor",), 10, 1 / 30, object_conditioning=False)
    task = tasks.make_task("getup_floor", config, 6, "train", demos)
    assert isinstance(task.reference, FloorClipReference) and not task.checks_falls
    env = TaskEnv(task, config.env, seed=0)
    try:
        obs = env.reset()
        assert obs.shape == (6, 226)
        lowest = env.batch.body_pos[..., 2].min(axis=1)
        assert (lowest < 0.2).all()  # every start lies on the floor
        for i in range(6):
            np.testing.assert_allclose(task.target[i], recover_step(env.batch.root_pos[i, :2]).target)
        np.testing.assert_allclose(task.target_distance(env.batch), np.abs(env.batch.root_pos[:, 2] - 0.89))
        for _ in range(10):
            result = env.step(np.tile(STAND, (6, 1)))
            assert not result.fell.any() and not result.done.any()
        batch = env.batch
        batch.root_pos[:, 2] = STANDING_ROOT_HEIGHT - 0.15  # within 0.2 m of the standing height
        assert not task.finished(batch).any() and task.finished(batch).all()  # IET after 2 steps
    finally:
        env.close()
    config.getup_floor.clip_start_probability = 1.0
    task = tasks.make_task("getup_floor", config, 6, "train", demos)
    env = TaskEnv(task, config.env, seed=0)
    try:  # clip starts: the clip's first 0.5 s over the origin, its history from the clip
        env.reset()
        np.testing.assert_allclose(env.batch.root_pos[:, :2], 0.0, atol=1e-12)
        np.testing.assert_allclose(env.batch.root_pos[:, 2], LYING_ROOT, atol=1e-6)
        assert np.isfinite(env.history).all()
    finally:
        env.close()


def test_getup_floor_reward_choice_and_rise_shaping():
    """The floor task pays the chosen get-up reward ("near", which pays from the floor where the
    head-gated kinds pay ~0) on the height error only, plus the rise shaping's change of
    potential (0 on an episode's first step)."""
    config = tiny_config("getup_floor", 4)
    config.getup_floor.reward, config.getup_floor.rise_shaping = "near", 2.0
    config.getup_floor.root_height_only = True
    task = tasks.make_task("getup_floor", config, 4, "train", None)
    env = TaskEnv(task, config.env, seed=0)
    try:
        env.reset()
        batch = env.batch
        shortfall = task.target[:, 2] - batch.root_pos[:, 2]
        np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), np.exp(-10 * shortfall ** 2))
        batch.body_pos[:, :, 2] += 0.1  # everything 0.1 m up, still far under 0.89 m: +0.2 shaping
        batch.root_pos[:, 2] += 0.1
        up = np.exp(-10 * (shortfall - 0.1) ** 2)
        np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), up + 0.2, atol=1e-12)
        batch.root_pos[:, :2] += [0.4, 0.0]  # the root alone moved aside: no height change, no shaping
        np.testing.assert_allclose(task.reward(batch, batch.root_pos, 1 / 30), up, atol=1e-12)
        assert (getup_reward("near", batch, task.target) < 0.5 * up).all()  # what the 3D distance would pay
    finally:
        env.close()


def test_getup_floor_clip_phases_and_backplay(clips):
    """The floor clips' frames by phase (standing from the first frame within 0.2 m of the standing
    root height), lead times to standing, and the backplay window over them."""
    demos = load_demos(clips, ("getup_floor",), 10, 1 / 30, object_conditioning=False)
    times = demos.bank.times[0]
    heights = LYING_ROOT + np.clip((times - 0.8) / 0.7, 0, 1) * (SPAWN_HEIGHT - LYING_ROOT)  # floor_clip by hand
    t_stand = times[np.argmax(heights >= STANDING_ROOT_HEIGHT - 0.2)]
    reference = FloorClipReference(demos.bank, 0.0, 0.2)
    np.testing.assert_allclose(reference.entry_times(), times)  # the whole clip
    assert list(reference.entry_phases) == ["standing" if t >= t_stand else "getup" for t in times]
    np.testing.assert_allclose(reference.phase_start_times("standing"), t_stand)
    assert len(FloorClipReference(demos.bank, 0.5, 0.2).entries) == np.searchsorted(times, 0.5, "right")
    with pytest.raises(ValueError, match="phases of the getup_floor clips are getup, standing"):
        reference.with_phase_weights({"seated": 1.0})
    weighted = reference.with_phase_weights({"standing": 1.0})
    assert weighted.probabilities[reference.entry_phases == "getup"].sum() == 0

    config = tiny_config("getup_floor", 64)
    c = config.getup_floor
    c.clip_start_seconds, c.clip_start_probability, c.backplay_window, c.backplay_episodes = 0.0, 1.0, 0.25, 10
    task = tasks.make_task("getup_floor", config, 64, "train", demos)
    lead = np.maximum(t_stand - times, 0.0)
    assert (task.reference.probabilities[lead > 0.25 + 1e-9] == 0).all()
    assert task.reference.probabilities[lead <= 0.25].min() > 0
    starts = task.sample_starts(np.arange(64), np.random.default_rng(0))
    low = LYING_ROOT + np.clip((t_stand - 0.25 - 1e-9 - 0.8) / 0.7, 0, 1) * (SPAWN_HEIGHT - LYING_ROOT)
    assert (starts.qpos[:, 2] >= low - 1e-6).all()  # no frame earlier than the window
    assert set(task.start_kind) <= {"rsi_standing", "rsi_frontier"} and "rsi_frontier" in set(task.start_kind)
    np.testing.assert_allclose(task.target[:, 2], STANDING_ROOT_HEIGHT)
    task.observe_episodes({"episode/by_start/rsi_frontier/count": 10.0,
                           "episode/by_start/rsi_frontier/finished": 0.9})
    assert task.backplay.window == pytest.approx(0.5)
    assert task.reference.probabilities[(lead > 0.25) & (lead <= 0.5)].min() > 0

    c.clip_start_probability = 0.5
    task = tasks.make_task("getup_floor", config, 64, "train", demos)
    task.sample_starts(np.arange(64), np.random.default_rng(1))
    assert "fallen" in set(task.start_kind) and "rsi_frontier" in set(task.start_kind)
    task.eval_mode = True
    task.sample_starts(np.arange(64), np.random.default_rng(1))
    assert set(task.start_kind) == {"fallen"}  # evaluation: generated fallen states only


def test_getup_floor_standing_phase_can_need_the_head_upright(clips):
    """With `standing_phase_upright` the clips' standing phase starts where the root is near the
    standing height and the head is at least 1.2 m up, by MuJoCo forward kinematics of the clip's
    qpos: later than by the root alone, while the torso still leans back."""
    import mujoco
    from interscene_core.humanoid import build_humanoid_model

    demos = load_demos(clips, ("getup_floor",), 10, 1 / 30, object_conditioning=False)
    times = demos.bank.times[0]
    qpos = floor_clip_qpos(times)
    model = build_humanoid_model(floor=False)
    data = mujoco.MjData(model)
    head = model.body("head").id
    head_z = []
    for row in qpos:
        data.qpos[:] = row
        mujoco.mj_kinematics(model, data)
        head_z.append(data.xpos[head, 2])
    root_z = qpos[:, 2]
    t_root = times[np.argmax(root_z >= STANDING_ROOT_HEIGHT - 0.2)]
    t_up = times[np.argmax((root_z >= STANDING_ROOT_HEIGHT - 0.2) & (np.array(head_z) >= UPRIGHT_HEAD_HEIGHT))]
    assert t_up >= t_root + 0.05, (t_root, t_up)

    upright = FloorClipReference(demos.bank, 0.0, 0.2, UPRIGHT_HEAD_HEIGHT)
    np.testing.assert_allclose(upright.phase_start_times("standing"), t_up, atol=1e-9)
    assert list(upright.entry_phases) == ["standing" if t >= t_up - 1e-9 else "getup" for t in times]
    np.testing.assert_allclose(FloorClipReference(demos.bank, 0.0, 0.2).phase_start_times("standing"), t_root)

    config = tiny_config("getup_floor", 8)
    config.getup_floor.clip_start_probability = 1.0
    config.getup_floor.standing_phase_upright = True
    task = tasks.make_task("getup_floor", config, 8, "train", demos)
    np.testing.assert_allclose(task.reference.phase_start_times("standing"), t_up, atol=1e-9)


def test_getup_floor_evaluation_of_a_standing_policy():
    config = tiny_config("getup_floor")
    stand = lambda obs: np.tile(STAND, (len(obs), 1))  # noqa: E731
    result = evaluate(stand, config, trials=4, seed=0, episode_seconds=0.5)
    assert result.trials == 4 and result.fall_rate == 0.0 and result.success_rate == 0.0
    assert result.held_success_rate == 0.0  # the recover rule: never within 0.2 m of standing height


def test_eval_command_starts_getup_lying_trials_from_a_given_database(lying_database, tmp_path, capsys):
    from interscene_training.evaluate import eval_command

    net = ActorCritic(252, 28, (16,), (8,), log_std=-2.9, initial_action=STAND)
    policy = export_policy(tmp_path / "getup_lying", "getup_lying", net, {"env_steps": 1})
    out = tmp_path / "eval.json"
    eval_command(["--policy", str(policy), "--trials", "2", "--episode-seconds", "0.3", "--num-threads", "1",
                  "--database", str(lying_database[0]), "--json", str(out)])
    report = json.loads(out.read_text())
    assert report["skill"] == "getup_lying" and report["summary"]["trials"] == 2
    assert report["starts"] == "database" and report["database"] == str(lying_database[0])
    assert report["summary"]["fall_rate"] == 0.0


# -- goal parity ----------------------------------------------------------------------------------

def check_parity(tmp_path, skill, env, task, goal_of):
    torch.manual_seed(0)
    size = env.obs_size
    net = ActorCritic(size, 28, (16,), (8,), log_std=-2.9)
    net.obs_norm.update(torch.randn(100, size, dtype=torch.float64))
    controller = make_controller(skill, str(export_policy(tmp_path / skill, skill, net, {})))
    obs = env.reset()
    for _ in range(3):
        obs = env.step(np.tile(STAND, (env.num_envs, 1))).obs
    for i in range(env.num_envs):
        b = env.batch.take(np.array([i]))
        state = CharacterState(time=1.0, step=3, **{k: v[0] for k, v in b.__dict__.items()})
        goal = goal_of(i)
        np.testing.assert_allclose(controller.observation(state, goal), obs[i], atol=1e-5)
    return state


def test_the_goal_builders_compute_what_training_computes(tmp_path, lying_database):
    config = tiny_config("lie", 4)
    task = tasks.make_task("lie", config, 4, "train", None)
    env = TaskEnv(task, config.env, seed=0)
    try:
        state = check_parity(tmp_path, "lie", env, task, lambda i: Goal(
            target=task.target[i], extra={"bbox_corners": task.bbox[i], "facing": task.facing[i]}))
    finally:
        env.close()
    assert F.layout_size(F.observation_layout("lie")) == F.layout_size(F.observation_layout("getup_lying")) == 252
    _, task, env = getup_lying_env(lying_database[0])
    try:
        check_parity(tmp_path, "getup_lying", env, task, lambda i: Goal(
            target=task.target[i], extra={"bbox_corners": task.bbox[i], "facing": task.facing[i]}))
    finally:
        env.close()
    config = tiny_config("getup_floor", 4)
    task = tasks.make_task("getup_floor", config, 4, "train", None)
    env = TaskEnv(task, config.env, seed=0)
    try:
        state = check_parity(tmp_path, "getup_floor", env, task, lambda i: Goal(target=task.target[i]))
    finally:
        env.close()
    assert F.layout_size(F.observation_layout("getup_floor")) == 226
    with pytest.raises(ValueError, match="target"):
        target_goal(state, Goal())
    with pytest.raises(ValueError, match="target"):
        sit_goal(state, Goal())


# -- training -------------------------------------------------------------------------------------

@pytest.mark.parametrize("task", ["lie", "getup_lying", "getup_floor"])
def test_two_training_iterations(task, clips, lying_database):
    config = tiny_config(task)
    config.motions = str(clips)
    config.ppo.task_weight = config.ppo.style_weight = 0.5
    config.getup_lying.database = str(lying_database[0])
    trainer = Trainer(config, None)
    try:
        kinds = {trainer.demos.bank.library.clips[c].kind for c in trainer.demos.bank.clip_ids}
        expected = {"lie": {"lie"}, "getup_lying": {"getup_lying"}, "getup_floor": {"getup_floor", "idle"}}[task]
        assert kinds == expected
        assert trainer.demos.with_object == (task != "getup_floor")
        stats = [trainer.iterate() for _ in range(2)]
    finally:
        trainer.env.close()
    assert all(np.isfinite(v) for s in stats for v in s.values())
    assert trainer.env_steps == 2 * 8 * 8 and "amp/disc_demo_acc" in stats[-1]


def test_the_lying_hand_over_needs_the_root_near_and_the_head_down():
    """handover_inside: the root within 0.2 m of the target and, for the lying criteria, the head
    at most LYING_HEAD_CLEARANCE above the target's height; the sit criteria ignore the head."""
    from interscene_training.seated_poses import handover_inside, posture_criteria

    target = np.array([[0.0, 0.0, 0.5]] * 3)
    root = target + [[0.1, 0.0, 0.0], [0.1, 0.0, 0.0], [0.25, 0.0, 0.0]]
    body_pos = np.zeros((3, len(BODY_NAMES), 3))
    body_pos[:, HEAD, 2] = [0.5 + LYING_HEAD_CLEARANCE - 0.01, 0.5 + LYING_HEAD_CLEARANCE + 0.01, 0.5]
    env = SimpleNamespace(batch=SimpleNamespace(root_pos=root, body_pos=body_pos),
                          task=SimpleNamespace(target=target,
                                               target_distance=lambda b: np.linalg.norm(b.root_pos - target, axis=1)))
    assert handover_inside(env, posture_criteria("lie")).tolist() == [True, False, False]
    assert handover_inside(env, posture_criteria("sit")).tolist() == [True, True, False]


def test_lying_states_sampled_from_seated_starts_keep_the_databases_objects(tmp_path):
    """sample-seated --posture lie --starts seated: the lie policy starts from a seated database's
    states on its sofas, and the kept states, quotas and written objects are that database's
    sofas (a chair of the database left out), not procedural ones."""
    from interscene_training.seated_poses import SeatedCriteria
    from interscene_training.seated_sampling import sample_from_policy

    objects = sample_primitive_objects(("chair", "sofa"), 2, "train")  # [chair, sofa]
    sofa = objects[1]
    qpos = np.zeros((4, 35))
    qpos[:, :3] = np.asarray(sofa.geometry.lie_target) + [0.0, 0.0, 0.05]
    qpos[:, 3] = 1.0
    SeatedPoseDatabase(qpos, np.zeros((4, 34)), np.array([0, 1, 0, 1]), [object_record(o) for o in objects],
                       {"source": "test"}).save(tmp_path / "db")
    config = tiny_config("lie", 4)
    config.lie.seated_database = config.lie.seated_test_database = str(tmp_path / "db")
    config.lie.num_objects, config.lie.rsi_probability = 1, 0.0
    anywhere = SeatedCriteria(max_target_distance=10.0, max_head_height=10.0)  # every state passes
    collector, records, stats = sample_from_policy(lambda obs: np.tile(STAND, (len(obs), 1)), config, 3, "test", 0,
                                                   anywhere, 0.5, "lie", handover_seconds=2 / 30)
    assert [r["category"] for r in records] == ["sofa"]
    assert collector.counts.tolist() == [3] and set(collector.index) == {0}
    assert stats["episodes"] >= 3


def test_seated_starts_are_refused_without_the_lie_posture_or_a_database(tmp_path):
    from interscene_training.seated_sampling import sample_seated_command

    base = ["--out", str(tmp_path / "db"), "--policy", str(tmp_path / "p.json")]
    for extra in (["--starts", "seated", "--seated-database", "x"],
                  ["--posture", "lie", "--starts", "seated"],
                  ["--posture", "lie", "--seated-database", "x"]):
        with pytest.raises(SystemExit, match="--starts seated|--seated-database needs"):
            sample_seated_command(base + extra)
    assert not (tmp_path / "db.npz").exists()
