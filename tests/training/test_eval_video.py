"""Evaluation videos: path markers drawn on the floor (hand-picked points, rendered pixels)."""

import imageio_ffmpeg
import mujoco
import numpy as np

from interscene_training.eval_video import (FOCUS_RGBA, PATH_RGBA, TrialTrack, add_marker, path_markers,
                                            render_trials)


def test_path_markers_thin_long_paths_and_keep_the_end():
    path = np.column_stack((np.arange(10.0), np.zeros(10)))
    np.testing.assert_array_equal(path_markers(path, limit=20), path)  # short: every point
    thinned = path_markers(path, limit=4)
    np.testing.assert_array_equal(thinned[:, 0], [0.0, 3.0, 6.0, 9.0])  # round(linspace(0, 9, 4))


def test_add_marker_appends_a_floor_disc_until_the_scene_is_full():
    model = mujoco.MjModel.from_xml_string("<mujoco><worldbody/></mujoco>")
    scene = mujoco.MjvScene(model, maxgeom=2)
    assert add_marker(scene, (1.0, -2.0), 0.05, PATH_RGBA) and scene.ngeom == 1
    geom = scene.geoms[0]
    assert geom.type == mujoco.mjtGeom.mjGEOM_CYLINDER
    np.testing.assert_allclose(geom.pos, [1.0, -2.0, 0.01])
    np.testing.assert_allclose(geom.size, [0.05, 0.05, 0.01])
    assert add_marker(scene, (0.0, 0.0), 0.05, FOCUS_RGBA) and not add_marker(scene, (0.0, 0.0), 0.05, FOCUS_RGBA)
    assert scene.ngeom == 2


def blue_share(frame: np.ndarray) -> float:
    r, g, b = (frame[..., k].astype(int) for k in range(3))
    return float(np.mean((b > 150) & (b > r + 60) & (b > g + 30)))


def test_a_tracks_path_shows_up_in_its_frames(tmp_path):
    xml = """<mujoco><worldbody><geom type="plane" size="5 5 0.1"/>
             <body mocap="true"><geom type="box" size="0.1 0.1 0.1" pos="0 0 0.1"/></body>
             <body><freejoint/><geom type="sphere" size="0.1"/></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    qpos = np.array([0.0, 0.0, 0.5, 1.0, 0.0, 0.0, 0.0])
    path = np.column_stack((np.linspace(-1.0, 1.0, 200), np.linspace(0.5, -0.5, 200)))
    shares = {}
    for name, track_path in (("plain", None), ("path", path)):
        track = TrialTrack(model, np.zeros(3), np.array([1.0, 0, 0, 0]), [qpos, qpos],
                           focus=[np.zeros(2)] * 2, path=track_path)
        out = tmp_path / f"{name}.mp4"
        assert render_trials([track], out, width=160, height=96) == 2
        reader = imageio_ffmpeg.read_frames(str(out))
        meta = next(reader)
        frame = np.frombuffer(next(reader), dtype=np.uint8).reshape(meta["size"][1], meta["size"][0], 3)
        shares[name] = blue_share(frame)
    assert shares["plain"] < 0.0005 and shares["path"] > 0.0015  # the trail covers ~0.3 % of the frame
