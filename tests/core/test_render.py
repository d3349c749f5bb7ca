"""Offscreen rendering: qpos resampling, a small MP4 (frame count, length), the top-down PNG."""

from __future__ import annotations

import math

import imageio.v3 as iio
import imageio_ffmpeg
import numpy as np
import pytest

from interscene_core.render import frame_times, render_topdown_png, render_video, resample_qpos
from interscene_core.scene import compile_scene, load_scene, scene_path

TRACK_RED = np.array([214, 39, 40])  # matplotlib "tab:red", the root track's colour


@pytest.fixture(scope="module")
def living_room():
    return compile_scene(load_scene(scene_path("living_room")))


def yaw_quat(yaw: float) -> np.ndarray:
    return np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])


def test_frame_times_cover_the_states_at_the_video_rate():
    np.testing.assert_allclose(frame_times(np.array([2.0, 3.0]), 30), 2.0 + np.arange(31) / 30)
    np.testing.assert_allclose(frame_times(np.array([0.0, 0.05]), 30), [0.0, 1 / 30])
    np.testing.assert_allclose(frame_times(np.array([1.0]), 30), [1.0])


def test_resample_interpolates_positions_and_the_root_rotation():
    qpos = np.zeros((2, 9))
    qpos[:, 3:7] = [yaw_quat(0.0), yaw_quat(math.pi / 2)]
    qpos[:, 0] = [0.0, 1.0]
    qpos[:, 7] = [0.2, 0.4]
    out = resample_qpos(np.array([0.0, 1.0]), qpos, np.array([-1.0, 0.5, 2.0]))
    np.testing.assert_allclose(out[:, 0], [0.0, 0.5, 1.0])
    np.testing.assert_allclose(out[:, 7], [0.2, 0.3, 0.4])
    np.testing.assert_allclose(out[1, 3:7], yaw_quat(math.pi / 4), atol=1e-12)  # nlerp midpoint = slerp
    qpos[1, 3:7] *= -1  # the same rotation from the other hemisphere
    np.testing.assert_allclose(resample_qpos(np.array([0.0, 1.0]), qpos, np.array([0.5]))[0, 3:7],
                               yaw_quat(math.pi / 4), atol=1e-12)


def test_resample_holds_repeated_time_stamps():
    qpos = np.zeros((3, 7))
    qpos[:, 3] = 1.0
    qpos[:, 0] = [0.0, 1.0, 2.0]
    out = resample_qpos(np.array([0.0, 1.0, 1.0]), qpos, np.array([1.0, 1.5]))
    assert np.all(np.isfinite(out))
    np.testing.assert_allclose(out[:, 0], [2.0, 2.0])


def walking_track(compiled, count: int) -> tuple[np.ndarray, np.ndarray]:
    times = np.arange(count) / 30.0
    qpos = np.tile(compiled.start_qpos, (count, 1))
    qpos[:, 0] += np.linspace(0.0, 0.6, count)
    return times, qpos


def test_video_has_one_frame_per_video_period(tmp_path, living_room):
    times, qpos = walking_track(living_room, 16)  # 0.5 s of states
    out = tmp_path / "clip.mp4"
    stats = render_video(living_room, times, qpos, out, fps=20, camera="overview", width=160, height=96)
    assert stats.frames == 11  # 0, 1/20, ..., 0.5 s
    frames, seconds = imageio_ffmpeg.count_frames_and_secs(str(out))
    assert frames == 11
    assert seconds == pytest.approx(11 / 20, abs=0.06)
    first, last = _first_and_last_frames(out)
    assert first.shape == (96, 160, 3) and first.std() > 5
    assert np.abs(first.astype(int) - last.astype(int)).mean() > 0.1  # the character moved


def _first_and_last_frames(path) -> tuple[np.ndarray, np.ndarray]:
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    width, height = meta["size"]
    frames = [np.frombuffer(raw, dtype=np.uint8).reshape(height, width, 3) for raw in reader]
    return frames[0], frames[-1]


@pytest.mark.parametrize(("kwargs", "message"), [
    ({"camera": "nowhere"}, "no camera"),
    ({"width": 161}, "even"),
])
def test_video_refuses_bad_settings(tmp_path, living_room, kwargs, message):
    times, qpos = walking_track(living_room, 2)
    with pytest.raises(ValueError, match=message):
        render_video(living_room, times, qpos, tmp_path / "bad.mp4", **kwargs)


def test_video_refuses_a_track_that_does_not_fit_the_model(tmp_path, living_room):
    times, qpos = walking_track(living_room, 3)
    with pytest.raises(ValueError, match="shape"):
        render_video(living_room, times, qpos[:, :30], tmp_path / "bad.mp4")
    with pytest.raises(ValueError, match="non-decreasing"):
        render_video(living_room, times[::-1], qpos, tmp_path / "bad.mp4")


def count_track_pixels(png) -> int:
    image = iio.imread(png)[..., :3].astype(int)
    return int(np.sum(np.abs(image - TRACK_RED).sum(axis=-1) < 30))


def test_topdown_png_shows_the_room_and_the_track(tmp_path, living_room):
    with_track, without_track = tmp_path / "track.png", tmp_path / "empty.png"
    xy = np.column_stack([np.linspace(-2.0, 2.0, 40), np.full(40, -1.5)])
    render_topdown_png(living_room, xy, with_track)
    render_topdown_png(living_room, np.zeros((0, 2)), without_track)
    image = iio.imread(with_track)
    assert image.ndim == 3 and image[..., :3].std() > 10
    assert count_track_pixels(with_track) > 200
    assert count_track_pixels(without_track) == 0
