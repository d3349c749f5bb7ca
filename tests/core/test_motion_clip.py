"""The clip format: derived velocities and kinematics, save/load and its validation, the library."""

import json

import numpy as np
import pytest

from interscene_core import humanoid as h
from interscene_core.motion import (ClipFormatError, InteractionObject, MotionLibrary, clip_from_qpos,
                                    load_clip, save_clip)
from interscene_core.motion.clip import finite_difference
from interscene_core.rotations import heading_angle, quat_from_axis_angle, quat_mul

FPS = 30.0


def yaw_quat(yaw):
    return quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), np.asarray(yaw, dtype=float))


def moving_clip(num_frames=12, velocity=(0.8, -0.3, 0.0), yaw_rate=0.5, name="synthetic", **meta):
    """Root moving at a constant velocity (m/s) and turning at a constant yaw rate (rad/s)."""
    t = np.arange(num_frames) / FPS
    qpos = np.zeros((num_frames, 35))
    qpos[:, :3] = np.array([0.1, 0.2, h.SPAWN_HEIGHT]) + t[:, None] * np.asarray(velocity)
    qpos[:, 3:7] = yaw_quat(0.3 + yaw_rate * t)
    qpos[:, 7 + h.DOF_NAMES.index("right_knee")] = 0.2 + 0.9 * t  # rad, rate 0.9 rad/s
    return clip_from_qpos(name, qpos, FPS, **meta)


def test_velocities_of_constant_rate_motion_are_exact():
    clip = moving_clip()
    np.testing.assert_allclose(clip.root_lin_vel, np.tile([0.8, -0.3, 0.0], (clip.num_frames, 1)), atol=1e-9)
    np.testing.assert_allclose(clip.root_ang_vel, np.tile([0.0, 0.0, 0.5], (clip.num_frames, 1)), atol=1e-9)
    expected_dof_vel = np.zeros(h.NUM_DOF)
    expected_dof_vel[h.DOF_NAMES.index("right_knee")] = 0.9
    np.testing.assert_allclose(clip.dof_vel, np.tile(expected_dof_vel, (clip.num_frames, 1)), atol=1e-9)
    np.testing.assert_allclose(heading_angle(clip.root_quat), 0.3 + 0.5 * np.arange(12) / FPS, atol=1e-12)


def test_angular_velocity_about_a_tilted_axis_is_world_frame():
    axis = np.array([0.6, 0.0, 0.8])
    t = np.arange(8) / FPS
    qpos = np.zeros((8, 35))
    qpos[:, 2] = 1.0
    qpos[:, 3:7] = quat_mul(quat_from_axis_angle(axis, 2.0 * t), yaw_quat(np.full(8, 1.0)))
    clip = clip_from_qpos("tilted", qpos, FPS)
    np.testing.assert_allclose(clip.root_ang_vel, np.tile(2.0 * axis, (8, 1)), atol=1e-9)


def test_central_differences_inside_one_sided_at_the_ends():
    t = np.arange(6) / FPS
    position = 1.5 * t**2  # velocity 3 t; central differences are exact for a parabola
    velocity = finite_difference(position, FPS)
    np.testing.assert_allclose(velocity[1:-1], 3.0 * t[1:-1], atol=1e-12)
    assert velocity[0] == pytest.approx((position[1] - position[0]) * FPS)
    assert velocity[-1] == pytest.approx((position[-1] - position[-2]) * FPS)


def test_forward_kinematics_of_the_zero_pose_gives_the_humanoid_offsets():
    qpos = np.zeros((1, 35))
    qpos[0, 2] = h.SPAWN_HEIGHT
    qpos[0, 3] = 1.0
    clip = clip_from_qpos("zero", qpos, FPS)
    expected = {}
    for body in h.BODIES:
        parent = np.zeros(3) if body.parent is None else expected[body.parent]
        expected[body.name] = parent + np.asarray(body.pos)
    np.testing.assert_allclose(clip.body_pos[0], [expected[n] for n in h.BODY_NAMES], atol=1e-12)
    np.testing.assert_allclose(clip.body_quat[0], np.tile([1.0, 0, 0, 0], (15, 1)), atol=1e-12)
    # Hand-checked figures: torso 0.236151 above the pelvis, right thigh at -y, feet 0.831416 below.
    assert clip.body_pos[0, h.BODY_NAMES.index("torso"), 2] == pytest.approx(0.89 + 0.236151)
    np.testing.assert_allclose(clip.body_pos[0, h.BODY_NAMES.index("right_thigh")], [0, -0.084887, 0.89])
    assert clip.body_pos[0, h.BODY_NAMES.index("left_foot"), 2] == pytest.approx(0.89 - 0.421546 - 0.40987)


def test_save_load_round_trip(tmp_path):
    seat = InteractionObject("chair", {"width": 0.5, "depth": 0.5, "seat_height": 0.45}, 0.6, -0.1, 3.0)
    clip = moving_clip(kind="sit", loop=False, source="synthetic", licence="CC0", credit="us",
                       interaction=seat, annotations={"seated": (4, 10)}, import_info={"note": 1})
    path = save_clip(clip, tmp_path)
    assert path.name == "synthetic.npz" and (tmp_path / "synthetic.json").is_file()
    loaded = load_clip(tmp_path / "synthetic")
    for key in ("root_pos", "root_quat", "dof_pos", "dof_vel", "root_lin_vel", "root_ang_vel",
                "body_pos", "body_quat"):
        np.testing.assert_array_equal(getattr(loaded, key), getattr(clip, key))
    assert (loaded.name, loaded.fps, loaded.kind, loaded.loop) == ("synthetic", FPS, "sit", False)
    assert (loaded.source, loaded.licence, loaded.credit) == ("synthetic", "CC0", "us")
    assert loaded.interaction == seat and loaded.annotations == {"seated": (4, 10)}
    assert loaded.import_info == {"note": 1}
    np.testing.assert_allclose(loaded.qpos[:, 7:], clip.dof_pos)
    assert loaded.qvel.shape == (12, 34)


def _rewrite_npz(tmp_path, **changes):
    arrays = dict(np.load(tmp_path / "synthetic.npz"))
    arrays.update(changes)
    np.savez(tmp_path / "synthetic.npz", **arrays)


def _rewrite_json(tmp_path, **changes):
    meta = json.loads((tmp_path / "synthetic.json").read_text())
    meta.update(changes)
    (tmp_path / "synthetic.json").write_text(json.dumps(meta))


@pytest.mark.parametrize("corrupt, message", [
    (lambda p, c: _rewrite_npz(p, dof_pos=c.dof_pos[:, :27]), "dof_pos has shape (12, 27)"),
    (lambda p, c: _rewrite_npz(p, body_pos=c.body_pos[:, :14]), "body count"),
    (lambda p, c: _rewrite_npz(p, root_pos=np.where(np.arange(12)[:, None] == 5, np.nan, c.root_pos)),
     "root_pos is not finite (first at frame 5)"),
    (lambda p, c: _rewrite_npz(p, root_quat=c.root_quat * 1.01), "root_quat is not unit length"),
    (lambda p, c: _rewrite_npz(p, dof_vel=c.dof_vel[:11]), "dof_vel has 11 frames"),
    (lambda p, c: _rewrite_json(p, fps=0), "fps must be a finite number > 0"),
    (lambda p, c: _rewrite_json(p, dof_names=list(h.DOF_NAMES[:27])), "dof_names (27) differ"),
    (lambda p, c: _rewrite_json(p, kind="dance"), "kind 'dance' is not one of"),
    (lambda p, c: _rewrite_json(p, annotations={"seated": [5, 40]}), "annotation 'seated'"),
    (lambda p, c: _rewrite_json(p, format="something-else"), "format is 'something-else'"),
    (lambda p, c: (p / "synthetic.npz").unlink(), "file not found"),
])
def test_load_names_the_file_and_the_problem(tmp_path, corrupt, message):
    clip = moving_clip()
    save_clip(clip, tmp_path)
    corrupt(tmp_path, clip)
    with pytest.raises(ClipFormatError) as err:
        load_clip(tmp_path / "synthetic.npz")
    assert "synthetic." in str(err.value) and message in str(err.value)


def test_save_refuses_an_invalid_clip(tmp_path):
    clip = moving_clip()
    clip.fps = -30.0
    with pytest.raises(ClipFormatError, match="fps"):
        save_clip(clip, tmp_path)


def two_clip_library(weights=None):
    a = moving_clip(num_frames=11, name="a", loop=False)  # 1/3 s
    b = moving_clip(num_frames=31, velocity=(0.0, 1.0, 0.0), yaw_rate=-1.0, name="b", loop=True)  # 1 s
    return MotionLibrary([a, b], weights)


def test_library_interpolates_between_frames():
    library = two_clip_library()
    a = library.clips[0]
    frames = library.frames_at([0, 0], [2.5 / FPS, 0.0])
    np.testing.assert_allclose(frames.root_pos[0], 0.5 * (a.root_pos[2] + a.root_pos[3]), atol=1e-12)
    np.testing.assert_allclose(frames.dof_pos[0], 0.5 * (a.dof_pos[2] + a.dof_pos[3]), atol=1e-12)
    # Slerp half-way between yaw 0.3 + 0.5·2/30 and 0.3 + 0.5·3/30.
    assert heading_angle(frames.root_quat[0]) == pytest.approx(0.3 + 0.5 * 2.5 / FPS, abs=1e-12)
    np.testing.assert_allclose(np.linalg.norm(frames.body_quat, axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(frames.root_pos[1], a.root_pos[0])


def test_library_wraps_looping_clips_and_clamps_the_others():
    library = two_clip_library()
    frames = library.frames_at([1, 0], [1.3, 5.0])  # clip b lasts 1 s and loops; a lasts 1/3 s
    assert frames.time == pytest.approx([0.3, 10 / FPS])
    np.testing.assert_allclose(frames.root_pos[0], library.clips[1].root_pos[9], atol=1e-9)
    np.testing.assert_allclose(frames.root_pos[1], library.clips[0].root_pos[-1])


def test_library_samples_by_weight_and_uniformly_in_time():
    rng = np.random.default_rng(7)
    library = two_clip_library(weights=[0.0, 1.0])
    frames = library.sample_frames(4000, rng)
    assert np.all(frames.clip_index == 1)
    assert frames.root_pos.shape == (4000, 3) and frames.body_quat.shape == (4000, 15, 4)
    assert frames.time.min() >= 0.0 and frames.time.max() <= 1.0
    assert np.histogram(frames.time, bins=4, range=(0, 1))[0] == pytest.approx([1000] * 4, rel=0.1)
    equal = two_clip_library().sample_clips(4000, rng)
    assert np.mean(equal == 0) == pytest.approx(0.5, abs=0.04)


def test_library_from_directory_and_manifest(tmp_path):
    for clip in two_clip_library().clips:
        save_clip(clip, tmp_path / "clips")
    manifest = {"format": "interscene-motion-manifest-2",  # files: stems or .npz paths
                "clips": [{"name": "a", "file": "clips/a", "origin": "imported", "kind": "locomotion"},
                          {"name": "b", "file": "clips/b.npz", "origin": "synthesised", "kind": "locomotion"}]}
    (tmp_path / "manifest.json").write_text(json.dumps(manifest))
    assert MotionLibrary.from_directory(tmp_path / "clips").names == ["a", "b"]
    weighted = MotionLibrary.from_manifest(tmp_path / "manifest.json", weights={"b": 2.0})
    np.testing.assert_allclose(weighted.weights, [0.0, 1.0])
    with pytest.raises(ValueError, match="at least one clip"):
        MotionLibrary.from_manifest(tmp_path / "manifest.json", kinds=("sit",))
