"""Assisted lying (tasks/lie_assist.py): the torso's lying place by hand, the reach constants against
the synthesised lying pose, the torso force in the physics, and the lie task's use of it (seated
starts in training only, the lying hold)."""

import json
from types import SimpleNamespace

import numpy as np
import pytest

from interscene_core.humanoid import HEAD_BODY_ID, SPAWN_HEIGHT, TORSO_BODY_ID
from interscene_core.motion.clip import forward_kinematics
from interscene_core.motion.synthesis.interaction_clips import InteractionSpec
from interscene_core.motion.synthesis.lying import LYING_HEAD_REACH, LYING_TORSO_REACH, lying_pose
from interscene_training.env import TaskEnv
from interscene_training.object_pool import build_pool, sample_primitive_objects
from interscene_training.seated_poses import SeatedPoseDatabase, object_record
from interscene_training.tasks.assist import spring_force
from interscene_training.tasks.lie import LieTask
from interscene_training.tasks.lie_assist import torso_lying_places
from interscene_training.vec_env import VecPhysics
from test_lie_tasks import SOFA, tiny_config

SOFA_DIRS = np.array([[0.0, 1.0], [0.0, -1.0]])
BED_DIRS = np.array([[-1.0, 0.0], [-1.0, 0.0]])


def test_torso_lying_place_by_hand():
    root = np.array([[0.0, 0.0, 0.55], [0.0, 0.0, 0.55], [1.0, 2.0, 0.6]])
    head = np.array([[0.0, 0.3], [0.1, -0.05], [1.0, 2.5]])  # leaning to +y, a little to -y; upright on a bed
    places = torso_lying_places(root, head, np.stack((SOFA_DIRS, SOFA_DIRS, BED_DIRS)), np.array([0.5, 0.5, 0.65]))
    np.testing.assert_allclose(places, [[0.0, LYING_TORSO_REACH, 0.5], [0.0, -LYING_TORSO_REACH, 0.5],
                                        [1.0 - LYING_TORSO_REACH, 2.0, 0.65]])


@pytest.mark.parametrize("side", [1, -1])
def test_reach_constants_are_those_of_the_lying_pose(side):
    """LYING_HEAD_REACH / LYING_TORSO_REACH: the horizontal pelvis-to-head and pelvis-to-torso
    distances of the synthesised lying pose on a sofa, towards the side it lies to."""
    spec = InteractionSpec("lie", "sofa", SOFA, lie_side=side)
    pose = lying_pose(spec, spec.geometry())
    qpos = np.concatenate((pose.root_pos, pose.root_quat, pose.dof))[None]
    body_pos = forward_kinematics(qpos)[0][0]
    offset = body_pos[:, :2] - body_pos[0, :2]
    assert offset[HEAD_BODY_ID] @ (0.0, side) == pytest.approx(LYING_HEAD_REACH, abs=0.005)
    assert offset[TORSO_BODY_ID] @ (0.0, side) == pytest.approx(LYING_TORSO_REACH, abs=0.005)


def test_torso_force_moves_the_torso_and_resets_clear_it():
    pool = build_pool(sample_primitive_objects(("stool",), 1, "test"))
    physics = VecPhysics(pool.models, 2)
    qpos = np.zeros((2, 35))
    qpos[:, 3], qpos[:, 2], qpos[:, 0] = 1.0, SPAWN_HEIGHT, (3.0, -3.0)
    physics.reset(np.arange(2), np.zeros(2, dtype=int), qpos, np.zeros((2, 34)), np.zeros((2, 3)),
                  np.tile([1.0, 0, 0, 0], (2, 1)))
    physics.torso_force[0] = (0.0, 300.0, 0.0)  # N sideways on the first character's chest
    for _ in range(3):
        physics.step(qpos[:, 7:])
    torso_y = physics.character_batch().body_pos[:, TORSO_BODY_ID, 1]
    assert torso_y[0] > 0.02 and abs(torso_y[1]) < 0.005
    assert not physics.datas[1].xfrc_applied.any() and not physics.datas[0].xfrc_applied[1].any()
    physics.close()


def seated_on_sofa_database(path):
    """Four states of the default pose at the lie target of a training sofa (object frame)."""
    sofa = sample_primitive_objects(("sofa",), 1, "train")[0]
    qpos = np.zeros((4, 35))
    qpos[:, :3] = np.asarray(sofa.geometry.lie_target) + (0.0, 0.0, 0.5)
    qpos[:, 3] = 1.0
    SeatedPoseDatabase(qpos, np.zeros((4, 34)), np.zeros(4, dtype=np.int64), [object_record(sofa)],
                       {"source": "test"}).save(path)
    return str(path)


def lie_config(tmp_path, n=4, **assist):
    config = tiny_config("lie", n)
    config.lie.seated_database = config.lie.seated_test_database = seated_on_sofa_database(tmp_path / "db")
    config.lie.rsi_probability = 0.0
    for name, value in assist.items():
        setattr(config.lie, name, value)
    return config


def test_lie_task_helps_seated_starts_in_training_only(tmp_path):
    config = lie_config(tmp_path, assist=0.4)
    task = LieTask(config.lie, 4, "train")
    env = TaskEnv(task, config.env, seed=0)
    env.reset()
    batch = env.batch
    forces = task.torso_forces(batch)
    places = torso_lying_places(batch.root_pos, batch.body_pos[:, HEAD_BODY_ID, :2], task.head_dirs, task.target[:, 2])
    np.testing.assert_allclose(forces, spring_force(batch.body_pos[:, TORSO_BODY_ID], places, 0.4,
                                                    task._character_weight, config.lie.assist_saturation))
    # upright 0.5 m above the lie target: pulled down and sideways along the seat, with the full strength
    assert (forces[:, 2] < 0).all()
    along = np.abs(np.einsum("nk,nk->n", forces[:, :2], task.head_dirs[:, 0]))
    assert (along > 0.2 * np.linalg.norm(forces, axis=1)).all()
    np.testing.assert_allclose(np.linalg.norm(forces, axis=1), 0.4 * task._character_weight)
    assert task.root_forces(batch) is None
    env.step(np.zeros((4, 28)))
    np.testing.assert_allclose(env.physics.torso_force, forces)
    assert not env.physics.root_force.any()
    assert task.curriculum_state()["assist"]["scale"] == 0.4
    env.close()
    evaluation = TaskEnv(LieTask(config.lie, 4, "test"), config.env, seed=0, eval_mode=True)
    evaluation.reset()
    assert evaluation.task.torso_forces(evaluation.batch) is None
    evaluation.close()
    config.lie.assist_probability = 0.0
    unhelped = TaskEnv(LieTask(config.lie, 4, "train"), config.env, seed=0)
    unhelped.reset()
    np.testing.assert_array_equal(unhelped.task.torso_forces(unhelped.batch), 0.0)
    unhelped.close()


def test_only_seated_starts_are_helped_and_counted(tmp_path):
    config = lie_config(tmp_path, assist=0.4)
    task = LieTask(config.lie, 4, "train")
    task.sample_starts(np.arange(4), np.random.default_rng(0))
    task.start_kind[2:] = "rsi_lying"  # as a clip start would be labelled
    task._start_assisted_lying(np.arange(4), np.random.default_rng(0))
    assert task._assisted.tolist() == [True, True, False, False]
    assert task.assist._counted.tolist() == [True, True, False, False]


def test_lying_hold_needs_the_root_at_the_target_and_the_head_down(tmp_path):
    config = lie_config(tmp_path, n=3)
    task = LieTask(config.lie, 3, "train")
    task.sample_starts(np.arange(3), np.random.default_rng(0))
    target = task.target
    root = target + [[0.05, 0.0, 0.0], [0.05, 0.0, 0.0], [0.3, 0.0, 0.0]]
    body_pos = np.zeros((3, 15, 3))
    body_pos[:, HEAD_BODY_ID] = root + [[0.0, 0.45, 0.1], [0.0, 0.0, 0.6], [0.0, 0.45, 0.1]]
    held = task.holding(SimpleNamespace(root_pos=root, body_pos=body_pos))
    assert held.tolist() == [True, False, False]  # lying; sitting up; lying beside the target


def test_lie_assist_refuses_the_height_option(tmp_path):
    config = lie_config(tmp_path, assist=0.4, assist_below_height=0.5)
    with pytest.raises(ValueError, match="assist-below-height"):
        LieTask(config.lie, 4, "train")


def test_seated_starts_can_be_limited_to_shallow_sofas_in_training(tmp_path):
    """--lie.seated-max-depth: training starts only on the database's sofas at most that deep;
    the test split keeps them all; a limit that leaves none is refused by name."""
    sofas = sample_primitive_objects(("sofa",), 6, "train")
    shallow, deep = sorted(sofas, key=lambda o: o.dimensions["depth"])[::5]
    qpos = np.zeros((4, 35))
    qpos[:, 2], qpos[:, 3] = 0.6, 1.0
    SeatedPoseDatabase(qpos, np.zeros((4, 34)), np.array([0, 1, 0, 1]), [object_record(shallow), object_record(deep)],
                       {"source": "test"}).save(tmp_path / "two_sofas")
    config = lie_config(tmp_path)
    config.lie.seated_database = config.lie.seated_test_database = str(tmp_path / "two_sofas")
    config.lie.seated_max_depth = (shallow.dimensions["depth"] + deep.dimensions["depth"]) / 2
    train = LieTask(config.lie, 4, "train")
    starts = train.sample_starts(np.arange(4), np.random.default_rng(0))
    assert len(train.seated[0]) == 2
    assert {train.pool.objects[k].dimensions["depth"] for k in starts.model_index} == {shallow.dimensions["depth"]}
    assert len(LieTask(config.lie, 4, "test").seated[0]) == 4
    config.lie.seated_max_depth = shallow.dimensions["depth"] - 0.01
    with pytest.raises(ValueError, match="no state on a sofa at most"):
        LieTask(config.lie, 4, "train")


def test_evaluation_assists_only_when_asked_and_says_so(tmp_path):
    """`eval --assist`: a diagnostic run with the training assist on in every trial; the report and
    the markdown title say so. Without it, eval mode never assists."""
    from interscene_training.checkpointing import export_policy
    from interscene_training.evaluate import eval_command
    from interscene_training.networks import ActorCritic
    from test_lie_tasks import STAND

    config = lie_config(tmp_path, assist=0.5)
    task = LieTask(config.lie, 4, "test")
    env = TaskEnv(task, config.env, seed=0, eval_mode=True)
    env.reset()
    assert task.torso_forces(env.batch) is None
    task.assist_in_eval = True
    assert np.abs(task.torso_forces(env.batch)).sum(axis=1).min() > 0
    env.close()
    net = ActorCritic(252, 28, (16,), (8,), log_std=-2.9, initial_action=STAND)
    policy = export_policy(tmp_path / "lie", "lie", net, {"env_steps": 1})
    out, md = tmp_path / "eval.json", tmp_path / "eval.md"
    eval_command(["--policy", str(policy), "--trials", "2", "--episode-seconds", "0.3", "--num-threads", "1",
                  "--starts", "seated", "--database", config.lie.seated_database, "--assist", "0.5",
                  "--assist-seconds", "2", "--json", str(out), "--md", str(md)])
    report = json.loads(out.read_text())
    assert report["assist"]["scale"] == 0.5 and report["assist"]["seconds"] == 2.0
    assert md.read_text().lstrip("# ").startswith("ASSISTED (diagnostic")
    plain = tmp_path / "plain.json"
    eval_command(["--policy", str(policy), "--trials", "2", "--episode-seconds", "0.3", "--num-threads", "1",
                  "--starts", "seated", "--database", config.lie.seated_database, "--json", str(plain)])
    assert "assist" not in json.loads(plain.read_text())
    for bad in (["--assist", "-0.1"], ["--assist-seconds", "2"]):  # a negative pull; seconds without a pull
        with pytest.raises(SystemExit, match="--assist"):
            eval_command(["--policy", str(policy), "--trials", "2", "--starts", "seated",
                          "--database", config.lie.seated_database, *bad])
