"""Offscreen pictures of an episode: an MP4 from a camera of the compiled scene, a top-down PNG map.

Frames: world frame (origin at the room centre on the floor, +z up), m. qpos rows are MuJoCo's
character layout: root position (3), root quaternion (w, x, y, z), 28 DoF (rad). MuJoCo renders
on the CPU with ``MUJOCO_GL=egl`` (or ``osmesa``); set it before mujoco is first imported.
"""

from __future__ import annotations

import copy
import math
import os
import time
from dataclasses import dataclass

import imageio_ffmpeg
import mujoco
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrow, Polygon, Rectangle

from .rotations import normalise
from .scene import CompiledScene
from .scene.compiler import CATEGORY_RGBA, DEFAULT_RGBA

CHARACTER_BODY_ROOT = "pelvis"
SHADOW_MAP_SIZE = 1024  # pixels; in a room-sized scene as good as the model's 4096 and cheaper on a CPU


@dataclass(frozen=True)
class VideoStats:
    """What :func:`render_video` wrote: frame count, video length (s) and rendering cost."""

    frames: int
    duration_s: float
    render_ms_per_frame: float  # MuJoCo update + render + readback, without encoding
    total_ms_per_frame: float  # including kinematics and H.264 encoding


def frame_times(times: np.ndarray, fps: float) -> np.ndarray:
    """Video frame times (s): ``times[0] + k / fps`` up to the last state time."""
    count = int(math.floor((times[-1] - times[0]) * fps + 1e-9)) + 1
    return times[0] + np.arange(count) / fps


def resample_qpos(times: np.ndarray, qpos: np.ndarray, at: np.ndarray) -> np.ndarray:
    """qpos (N, 7 + D) sampled at ``times`` (non-decreasing, s) → (M, 7 + D) at times ``at``.

    Positions and DoF are interpolated linearly, the root quaternion by normalised lerp on the
    shorter arc; ``at`` outside [times[0], times[-1]] holds the end values, and of states that
    share a time stamp the last one counts.
    """
    at = np.asarray(at, dtype=float)
    upper = np.clip(np.searchsorted(times, at, side="right"), 1, len(times) - 1)
    lower = upper - 1
    span = times[upper] - times[lower]
    alpha = np.clip(np.divide(at - times[lower], span, out=np.ones_like(at), where=span > 0), 0, 1)[:, None]
    out = qpos[lower] * (1 - alpha) + qpos[upper] * alpha
    q0, q1 = qpos[lower, 3:7], qpos[upper, 3:7]
    q1 = np.where(np.sum(q0 * q1, axis=1, keepdims=True) < 0, -q1, q1)
    out[:, 3:7] = normalise(q0 * (1 - alpha) + q1 * alpha)
    return out


def _check_track(model: mujoco.MjModel, times, qpos_track) -> tuple[np.ndarray, np.ndarray]:
    times = np.asarray(times, dtype=float)
    qpos = np.asarray(qpos_track, dtype=float)
    if times.ndim != 1 or len(times) == 0:
        raise ValueError("times must be a non-empty 1-D array")
    if qpos.shape != (len(times), model.nq):
        raise ValueError(f"qpos_track has shape {qpos.shape}, expected ({len(times)}, {model.nq})")
    if np.any(np.diff(times) < 0) or not np.all(np.isfinite(times)) or not np.all(np.isfinite(qpos)):
        raise ValueError("times must be finite and non-decreasing and qpos finite")
    return times, qpos


def render_video(compiled_scene: CompiledScene, times, qpos_track, out_mp4: str | os.PathLike,
                 fps: float = 30, camera: str = "follow", width: int = 854, height: int = 480,
                 shadows: bool = True, reflections: bool = False,
                 shadow_map_size: int = SHADOW_MAP_SIZE) -> VideoStats:
    """Render the states ``qpos_track`` (N, nq) at ``times`` (N,) s to an H.264 MP4 (yuv420p).

    One frame per 1/fps s of state time from the first to the last state (a single state gives one
    frame). ``camera`` is a camera of the model ("follow", "overview", "top"); width and height
    must be even and within the model's offscreen buffer. On a CPU renderer shadows roughly double
    the cost of a frame (more with a larger ``shadow_map_size``, pixels) and floor reflections
    add about a fifth, hence reflections are off by default.
    """
    model = compiled_scene.model
    times, qpos = _check_track(model, times, qpos_track)
    if mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
        names = [model.camera(i).name for i in range(model.ncam)]
        raise ValueError(f"no camera {camera!r} in the model (cameras: {', '.join(names)})")
    if width % 2 or height % 2 or width <= 0 or height <= 0:
        raise ValueError(f"video size {width}x{height} must be positive and even (H.264 yuv420p)")
    frames_qpos = resample_qpos(times, qpos, frame_times(times, fps))
    model = copy.copy(model)  # the shadow map size is a model setting; keep the caller's model as is
    model.vis.quality.shadowsize = shadow_map_size
    data = mujoco.MjData(model)
    render_s = 0.0
    start = time.perf_counter()
    with mujoco.Renderer(model, height=height, width=width) as renderer:
        writer = imageio_ffmpeg.write_frames(str(out_mp4), (width, height), fps=fps, codec="libx264",
                                             macro_block_size=2, quality=6)
        writer.send(None)
        try:
            for row in frames_qpos:
                data.qpos[:] = row
                mujoco.mj_forward(model, data)
                tick = time.perf_counter()
                renderer.update_scene(data, camera=camera)
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = reflections
                pixels = renderer.render()
                render_s += time.perf_counter() - tick
                writer.send(np.ascontiguousarray(pixels))
        finally:
            writer.close()
    count = len(frames_qpos)
    total_s = time.perf_counter() - start
    return VideoStats(frames=count, duration_s=count / fps, render_ms_per_frame=1e3 * render_s / count,
                      total_ms_per_frame=1e3 * total_s / count)


def _geom_footprint(model: mujoco.MjModel, data: mujoco.MjData, geom: int) -> np.ndarray:
    """(4, 2) world xy corners of a box geom's horizontal extent (yaw-only furniture)."""
    half = model.geom_size[geom]
    corners = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]) * half
    rotation = data.geom_xmat[geom].reshape(3, 3)
    return (corners @ rotation.T + data.geom_xpos[geom])[:, :2]


def _static_boxes(compiled_scene: CompiledScene, data: mujoco.MjData):
    """(name, footprint) of every box geom that does not belong to the character."""
    model = compiled_scene.model
    character_root = model.body(CHARACTER_BODY_ROOT).id
    for geom in range(model.ngeom):
        body = model.geom_bodyid[geom]
        if model.geom_type[geom] != mujoco.mjtGeom.mjGEOM_BOX or model.body_rootid[body] == character_root:
            continue
        yield model.geom(geom).name, _geom_footprint(model, data, geom)


def render_topdown_png(compiled_scene: CompiledScene, root_xy_track, out_png: str | os.PathLike,
                       title: str | None = None, dpi: int = 120) -> None:
    """A to-scale top-down map (x right, y up, m): room, walls, furniture, start pose, root track.

    Furniture is drawn from the compiled model (every box geom's footprint, so backrests and legs
    show), filled per object in its category colour, labelled with its name; arrows from the front
    edge mark the facing of interactable objects, crosses their sit / lie targets. ``root_xy_track`` (N, 2) m is drawn
    as a line from a circle (first state) to a square (last state).
    """
    scene = compiled_scene.scene
    data = compiled_scene.make_data()
    track = np.asarray(root_xy_track, dtype=float).reshape(-1, 2)
    half_x, half_y = scene.room.size_x / 2, scene.room.size_y / 2
    margin = 0.3 + (scene.room.walls.thickness if scene.room.walls else 0.0)
    figure = Figure(figsize=(max(4.0, scene.room.size_x + 2 * margin) * 0.9,
                             max(3.0, scene.room.size_y + 2 * margin) * 0.9))
    FigureCanvasAgg(figure)
    axes = figure.add_subplot()
    axes.add_patch(Rectangle((-half_x, -half_y), 2 * half_x, 2 * half_y, facecolor="0.93", edgecolor="0.2", lw=1))
    for name, footprint in _static_boxes(compiled_scene, data):
        owner = name.split("/")[0]
        if owner == "walls":
            axes.add_patch(Polygon(footprint, closed=True, facecolor="0.55", edgecolor="none"))
            continue
        info = compiled_scene.objects.get(owner)
        rgba = CATEGORY_RGBA.get(info.category, DEFAULT_RGBA) if info else DEFAULT_RGBA
        axes.add_patch(Polygon(footprint, closed=True, facecolor=rgba[:3], alpha=0.55, edgecolor=rgba[:3], lw=0.6))
    for info in compiled_scene.objects.values():
        axes.add_patch(Polygon(info.footprint, closed=True, fill=False, edgecolor="0.25", lw=0.8))
        x, y = info.position[:2]
        axes.annotate(info.name, (x, y), ha="center", va="center", fontsize=7,
                      bbox=dict(boxstyle="round,pad=0.15", facecolor="white", alpha=0.7, lw=0))
        if info.affordances:
            front = info.position[:2] + info.facing * info.geometry.bbox_max[0]
            axes.add_patch(FancyArrow(*front, *(0.3 * info.facing), width=0.02, head_width=0.09,
                                      color="0.15", length_includes_head=True))
        for target in (info.sit_target, info.lie_target):
            if target is not None:
                axes.plot(target[0], target[1], marker="x", color="0.1", ms=4, lw=0)
    start = scene.character
    axes.add_patch(FancyArrow(start.x, start.y, 0.45 * math.cos(start.yaw_rad), 0.45 * math.sin(start.yaw_rad),
                              width=0.05, head_width=0.16, color="tab:green", length_includes_head=True,
                              label="start pose"))
    if len(track):
        axes.plot(track[:, 0], track[:, 1], color="tab:red", lw=1.6, label="root track")
        axes.plot(*track[0], marker="o", color="tab:red", ms=6, lw=0)
        axes.plot(*track[-1], marker="s", color="tab:red", ms=6, lw=0)
    axes.set_xlim(-half_x - margin, half_x + margin)
    axes.set_ylim(-half_y - margin, half_y + margin)
    axes.set_aspect("equal")
    axes.set_xlabel("x (m)")
    axes.set_ylabel("y (m)")
    axes.set_title(title or f"{scene.name}: top view, root track")
    axes.legend(loc="upper right", fontsize=7, framealpha=0.8)
    axes.grid(True, lw=0.3, alpha=0.5)
    figure.tight_layout()
    figure.savefig(str(out_png), dpi=dpi)
