"""Demo samples and sit reference states from (synthetic) motion clips."""

import numpy as np
import pytest

from interscene_core import features as F
from interscene_core.humanoid import DOF_NAMES, SPAWN_HEIGHT
from interscene_core.motion import InteractionObject, MotionLibrary, clip_from_qpos
from interscene_training.config import TrainConfig
from interscene_training.demos import DemoBank, SitReference, clip_object
from interscene_training.env import TaskEnv
from interscene_training.tasks.backplay import FRONTIER
from interscene_training.tasks.sit import SitTask

DT = 1 / 30
SHOULDER = 7 + DOF_NAMES.index("right_shoulder_x")


def raising_arm_clip(object_x=1.2, seconds=2.0, fps=60.0):
    """Standing at (0.5, -0.3) facing +y while the right shoulder turns at 0.3 rad/s; a chair
    `object_x` m ahead in the start frame, facing the character."""
    t = np.arange(int(seconds * fps)) / fps
    qpos = np.zeros((len(t), 35))
    qpos[:, :3] = (0.5, -0.3, SPAWN_HEIGHT)
    qpos[:, 3:7] = (np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4))
    qpos[:, SHOULDER] = -0.3 * t
    chair = InteractionObject("chair", {"seat_height": 0.45}, object_x, 0.0, np.pi)
    return clip_from_qpos("raise_arm_sit", qpos, fps, kind="sit", interaction=chair)


def shoulder_angle(frame):
    """Hinge angle a of right_shoulder_x from a frame's joint 6D (b = c = 0: z axis (0, -sin a, cos a))."""
    joint = frame[F.layout_slices(F.DISCRIMINATOR_FRAME_LAYOUT)["joint_rot"]].reshape(12, 6)[3]
    return np.arctan2(-joint[4], joint[5])


def test_demo_samples_stack_frames_one_control_period_apart():
    library = MotionLibrary([raising_arm_clip()])
    bank = DemoBank(library, [0], frames=4, dt=DT, oversample=4, with_object=True)
    samples = bank.sample(64, np.random.default_rng(0))
    assert samples.shape == (64, 4 * 125 + 35) and samples.dtype == np.float32
    for sample in samples[:10]:
        frames = sample[:500].reshape(4, 125)
        newest = shoulder_angle(frames[0]) / -0.3  # the sample's time, s
        for k in range(1, 4):
            expected = max(newest - k * DT, 0.0)  # clamped at the clip start
            assert shoulder_angle(frames[k]) / -0.3 == pytest.approx(expected, abs=1e-4)


def test_demo_object_state_is_the_clip_object_seen_from_the_root():
    library = MotionLibrary([raising_arm_clip(object_x=1.2)])
    bank = DemoBank(library, [0], frames=2, dt=DT)
    context = bank.sample(8, np.random.default_rng(1))[:, 250:]
    parts = F.layout_slices(F.OBJECT_STATE_LAYOUT)
    expected = np.tile([1.2, 0, -SPAWN_HEIGHT], (8, 1))  # the object origin is on the floor
    np.testing.assert_allclose(context[:, parts["object_pos"]], expected, atol=1e-5)
    np.testing.assert_allclose(context[:, parts["object_facing"]], np.tile([-1, 0], (8, 1)), atol=1e-5)


def test_sit_reference_moves_the_object_to_the_origin_and_keeps_the_relative_pose():
    library = MotionLibrary([raising_arm_clip(object_x=1.2)])
    bank = DemoBank(library, [0], frames=3, dt=DT)
    reference = SitReference(bank, [0])
    states = reference.sample(16, np.random.default_rng(2))
    np.testing.assert_allclose(states.object_pos, 0.0)
    np.testing.assert_allclose(np.linalg.norm(states.qpos[:, :2], axis=1), 1.2, atol=1e-9)
    # The character still faces the object: its heading points from the root to the origin.
    heading = F.HeadingFrame(states.qpos[:, 3:7])
    to_object = -states.qpos[:, :2] / 1.2
    np.testing.assert_allclose(np.column_stack((heading.cos, heading.sin)), to_object, atol=1e-9)
    assert states.disc_history.shape == (16, 3, 125)
    assert reference.objects[0].category == "chair" and reference.objects[0].dimensions["seat_height"] == 0.45


def test_reference_state_init_through_the_sit_task():
    library = MotionLibrary([raising_arm_clip()])
    reference = SitReference(DemoBank(library, [0], frames=10, dt=DT), [0])
    config = TrainConfig()
    config.sit.num_objects, config.sit.rsi_probability = 4, 1.0
    config.env.num_envs, config.env.num_threads = 4, 1
    env = TaskEnv(SitTask(config.sit, 4, "train", reference), config.env, seed=0)
    env.reset()
    assert (env.task.object_index >= 4).all()  # the clip's own chair, after the 4 procedural ones
    np.testing.assert_allclose(np.linalg.norm(env.batch.root_pos[:, :2], axis=1), 1.2, atol=1e-9)
    assert np.abs(env.history[:, 0] - env.history[:, 9]).max() > 0.0  # a real history, not repeats
    env.close()


def test_frames_inside_the_object_are_not_used_for_rsi():
    library = MotionLibrary([raising_arm_clip(object_x=0.0)])  # the chair stands where the character is
    with pytest.raises(ValueError, match="penetration"):
        SitReference(DemoBank(library, [0], frames=2, dt=DT), [0])


def test_clip_object_uses_known_dimensions_and_defaults():
    obj = clip_object(raising_arm_clip())
    assert obj.geometry.seat_height == 0.45 and obj.dimensions["seat_width"] == 0.48


def annotated_clip():
    """raising_arm_clip (120 frames at 60 fps: the shoulder angle tells the frame) with phases."""
    clip = raising_arm_clip()
    clip.annotations = {"walk": (0, 40), "turn": (40, 80), "seated": (80, 120)}
    return clip


def test_rsi_phase_weights_sample_phases_in_proportion():
    reference = SitReference(DemoBank(MotionLibrary([annotated_clip()]), [0], frames=2, dt=DT), [0])
    # bank rows every 1/120 s, frame = round(t * 60): frames 0..39 walk, 40..79 turn, 80.. seated
    assert set(reference.entry_phases) == {"walk", "turn", "seated"}
    weighted = reference.with_phase_weights({"turn": 1.0, "seated": 3.0})
    assert reference.probabilities is None  # the original keeps sampling uniformly
    states = weighted.sample(4000, np.random.default_rng(3))
    frame = np.round(states.qpos[:, SHOULDER] / -0.3 * 60.0)
    assert frame.min() >= 40  # no walk frame
    np.testing.assert_array_equal(weighted.entry_phases[states.entry], np.where(frame >= 80, "seated", "turn"))
    assert np.mean(frame >= 80) == pytest.approx(0.75, abs=0.03)
    uniform = reference.sample(4000, np.random.default_rng(3))
    assert np.mean(np.round(uniform.qpos[:, SHOULDER] / -0.3 * 60.0) < 40) == pytest.approx(1 / 3, abs=0.03)
    with pytest.raises(ValueError, match="phases of the sit clips are seated, turn, walk"):
        reference.with_phase_weights({"lying": 1.0})
    with pytest.raises(ValueError, match="no frame left"):
        reference.with_phase_weights({"turn": 0.0})


def test_rsi_phase_weights_parse_and_reach_the_sit_task():
    from interscene_training.tasks.sit import parse_phase_weights

    assert parse_phase_weights(" turn:1, sit_down:2.5 ,") == {"turn": 1.0, "sit_down": 2.5}
    for bad in ("turn", "turn:x", ":2"):
        with pytest.raises(ValueError, match="PHASE:WEIGHT"):
            parse_phase_weights(bad)
    reference = SitReference(DemoBank(MotionLibrary([annotated_clip()]), [0], frames=10, dt=DT), [0])
    config = TrainConfig()
    config.sit.num_objects, config.sit.rsi_phase_weights = 2, "seated:1"
    task = SitTask(config.sit, 2, "train", reference)
    assert set(task.reference.entry_phases[task.reference.probabilities > 0]) == {"seated"}


def test_sit_task_draws_rsi_frames_inside_the_window_and_labels_the_frontier():
    # annotated_clip: 60 fps, walk frames 0-39, turn 40-79, seated 80-119
    reference = SitReference(DemoBank(MotionLibrary([annotated_clip()]), [0], frames=2, dt=DT), [0])
    config = TrainConfig()
    config.sit.num_objects = 2
    config.sit.backplay_window, config.sit.backplay_step, config.sit.backplay_phase = 0.25, 0.25, "seated"
    task = SitTask(config.sit, 2000, "train", reference)
    assert reference.probabilities is None  # the task's copy carries the curriculum
    ids = np.arange(2000)
    task._reference_starts(ids, np.random.default_rng(1))
    frame = np.round(task.reference.sample(2000, np.random.default_rng(1)).qpos[:, SHOULDER] / -0.3 * 60.0)
    assert frame.min() >= 80 - 15 - 1  # lead <= 0.25 s (bank rows every 1/120 s)
    labels = task.start_kind
    assert set(labels) == {FRONTIER, "rsi_seated"}
    assert np.mean(labels == FRONTIER) == pytest.approx(0.5 + 0.5 * 15 / 55, abs=0.05)
    for _ in range(4):  # every frontier episode succeeds: the window widens by 0.25 s each time
        task.observe_episodes({f"episode/by_start/{FRONTIER}/count": 200.0, f"episode/by_start/{FRONTIER}/success": 1.0})
    assert task.backplay.window == 1.25
    task.observe_episodes({f"episode/by_start/{FRONTIER}/count": 200.0, f"episode/by_start/{FRONTIER}/success": 1.0})
    assert task.backplay.complete and task.backplay.window == pytest.approx(80 / 60)  # frame 0's lead
    state = task.curriculum_state()
    fresh = SitTask(config.sit, 2, "train", reference)
    fresh.restore_curriculum_state(state)
    np.testing.assert_allclose(fresh.reference.probabilities, task.reference.probabilities)
    assert SitTask(TrainConfig().sit, 2, "train", reference).curriculum_state() == {}
