"""A sample video of evaluation trials, rendered offscreen from the training models.

Trials are recorded as MuJoCo qpos rows (root position m, root quaternion w, x, y, z, 28 DoF rad)
at the control rate plus the object's pose, and rendered one after another into one H.264 MP4
with a camera aimed between the character and the object (or a per-frame focus point, e.g. where a
path says the character should be, drawn as a red marker; a track's path is drawn as a trail of
small floor discs) from a distance that keeps both in view
(a brightened headlight, no shadows, so a CPU renders a frame in tens of ms). Needs ``MUJOCO_GL=egl`` or
``osmesa`` on a machine without a display.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import copy

import imageio_ffmpeg
import mujoco
import numpy as np


@dataclass
class TrialTrack:
    """One trial: the pool model it ran in, the object pose and the character's qpos per step."""

    model: mujoco.MjModel
    object_pos: np.ndarray
    object_quat: np.ndarray
    qpos: list = field(default_factory=list)
    label: str = ""
    focus: list = field(default_factory=list)  # per qpos row, a world xy (m) to keep in view instead of the object
    path: np.ndarray | None = None  # (K, 2) world xy (m) drawn on the floor, e.g. the path to follow


MAX_PATH_MARKERS = 80
PATH_RGBA = np.array([0.15, 0.45, 0.95, 0.9], dtype=np.float32)
FOCUS_RGBA = np.array([0.95, 0.2, 0.15, 0.9], dtype=np.float32)


def add_marker(scene: mujoco.MjvScene, xy, radius: float, rgba: np.ndarray, height: float = 0.01) -> bool:
    """Append a flat cylinder (disc) of `radius` m, half-height `height` m, at world `xy` on the
    floor to `scene`'s geoms (mjv_initGeom takes a cylinder's size as its model geom's: radius, half-height);
    False (nothing added) when the scene's geom buffer is full."""
    if scene.ngeom >= scene.maxgeom:
        return False
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], int(mujoco.mjtGeom.mjGEOM_CYLINDER),
                        np.array([radius, height, 0.0]), np.array([xy[0], xy[1], height]),
                        np.eye(3).flatten(), rgba)
    scene.ngeom += 1
    return True


def path_markers(path: np.ndarray, limit: int = MAX_PATH_MARKERS) -> np.ndarray:
    """At most `limit` points of `path` (K, 2), evenly spaced by index, the last point always kept."""
    path = np.asarray(path)
    if len(path) <= limit:
        return path
    return path[np.unique(np.linspace(0, len(path) - 1, limit).round().astype(int))]


def render_trials(tracks: list[TrialTrack], out_mp4: str | Path, fps: float = 30.0,
                  width: int = 640, height: int = 360, distance: float = 3.2) -> int:
    """Render `tracks` in order into `out_mp4`; returns the number of frames."""
    frames = 0
    writer = imageio_ffmpeg.write_frames(str(out_mp4), (width, height), fps=fps, codec="libx264",
                                         macro_block_size=2, quality=6)
    writer.send(None)
    try:
        for track in tracks:
            model = copy.copy(track.model)  # the pool's model stays as it is
            model.geom_rgba[0] = (0.55, 0.57, 0.6, 1.0)  # the floor plane
            model.vis.headlight.ambient[:] = 0.45
            model.vis.headlight.diffuse[:] = 0.55
            model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
            model.vis.global_.offheight = max(model.vis.global_.offheight, height)
            data = mujoco.MjData(model)
            camera = mujoco.MjvCamera()
            camera.type = mujoco.mjtCamera.mjCAMERA_FREE
            camera.distance, camera.elevation, camera.azimuth = distance, -20.0, 135.0
            markers = path_markers(track.path) if track.path is not None else np.zeros((0, 2))
            with mujoco.Renderer(model, height=height, width=width) as renderer:
                for k, row in enumerate(track.qpos):
                    data.qpos[:] = row
                    data.mocap_pos[0], data.mocap_quat[0] = track.object_pos, track.object_quat
                    mujoco.mj_forward(model, data)
                    other = np.asarray(track.focus[k] if k < len(track.focus) else track.object_pos[:2])
                    middle = 0.5 * (np.asarray(row[:2]) + other)
                    separation = float(np.linalg.norm(np.asarray(row[:2]) - other))
                    camera.lookat[:] = (middle[0], middle[1], 0.6)
                    camera.distance = max(distance, 1.2 * separation + 1.5)
                    renderer.update_scene(data, camera=camera)
                    for point in markers:
                        add_marker(renderer.scene, point, 0.04, PATH_RGBA)
                    if k < len(track.focus):
                        add_marker(renderer.scene, other, 0.09, FOCUS_RGBA, height=0.012)
                    writer.send(np.ascontiguousarray(renderer.render()))
                    frames += 1
    finally:
        writer.close()
    return frames
