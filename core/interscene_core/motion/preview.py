"""Render a motion clip (with its furniture, if it has one) to an MP4 or GIF, offscreen.

    python -m interscene_core.motion.preview <clip.npz> [--out x.mp4|x.gif] [--size WxH]
                                             [--camera-distance M] [--stride N]

Frames: the clip's world frame (+z up, floor z = 0), metres; quaternions (w, x, y, z). The
furniture is rebuilt from the clip's `import_info["furniture"]` and placed at the clip's
`InteractionObject` pose. The camera follows the character's root (smoothed) from a fixed
azimuth (default: a three-quarter front view of the furniture) and elevation.
Set MUJOCO_GL=egl (or osmesa) on a machine without a display.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from .clip import MotionClip
from .clip_io import load_clip

DEFAULT_SIZE = (640, 480)


def build_preview_model(clip: MotionClip, geometry=None):
    """MuJoCo model: checker floor, lights, our humanoid and the clip's furniture (if any)."""
    import mujoco

    from ..humanoid import add_humanoid, configure_physics

    spec = mujoco.MjSpec()
    spec.modelname = f"preview_{clip.name}"
    configure_physics(spec)
    spec.visual.global_.offwidth, spec.visual.global_.offheight = 1920, 1080
    spec.add_texture(name="checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=256, height=256,
                     rgb1=(0.42, 0.45, 0.50), rgb2=(0.32, 0.34, 0.38))
    material = spec.add_material(name="floor", texrepeat=(1.0, 1.0), texuniform=True)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "checker"
    spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(30.0, 30.0, 0.1),
                            material="floor")
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL, pos=(0, 0, 6),
                             dir=(0.3, 0.2, -1.0), diffuse=(0.7, 0.7, 0.7), ambient=(0.3, 0.3, 0.3),
                             castshadow=True)
    add_humanoid(spec)
    if clip.interaction is not None:
        from .interaction import clip_geometry, object_world_pose

        geometry = clip_geometry(clip) if geometry is None else geometry
        x, y, yaw = object_world_pose(clip)
        body = spec.worldbody.add_body(name="furniture", pos=(x, y, 0.0),
                                       quat=(math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)))
        for part in geometry.parts:
            rgba = (0.9, 0.9, 0.86, 1.0) if part.name == "mattress" else (0.55, 0.4, 0.28, 1.0)
            body.add_geom(name=f"furniture/{part.name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                          pos=part.center, size=part.half_size, rgba=rgba)
    return spec.compile()


def smoothed_lookat(root_pos: np.ndarray, fps: float, time_constant: float = 0.5) -> np.ndarray:
    """Camera target (T, 3): the root low-pass filtered forwards and backwards (no lag), z ≥ 0.5."""
    alpha = 1.0 - math.exp(-1.0 / (fps * time_constant))
    out = np.array(root_pos, dtype=float)
    for order in (range(1, len(out)), range(len(out) - 2, -1, -1)):
        for i in order:
            prev = i - 1 if order.step == 1 else i + 1
            out[i] = out[prev] + alpha * (out[i] - out[prev])
    out[:, 2] = 0.55 * out[:, 2] + 0.3
    return out


def default_azimuth(clip: MotionClip) -> float:
    """Degrees: a three-quarter front view of the furniture (40° to its left), else of the start."""
    yaw = 0.0
    if clip.interaction is not None:
        from .interaction import object_world_pose

        yaw = object_world_pose(clip)[2]
    return math.degrees(yaw) + 40.0 + 180.0


def render_clip(clip: MotionClip, out_path: str | Path, size: tuple[int, int] = DEFAULT_SIZE,
                camera_distance: float = 3.2, azimuth: float | None = None, elevation: float = -15.0,
                stride: int = 1) -> int:
    """Write every `stride`-th frame of `clip` to `out_path` (.mp4 or .gif); returns frames written."""
    import imageio.v2 as imageio
    import mujoco

    out_path = Path(out_path)
    if out_path.suffix.lower() not in (".mp4", ".gif"):
        raise ValueError(f"{out_path}: the output must end in .mp4 or .gif")
    model = build_preview_model(clip)
    data = mujoco.MjData(model)
    camera = mujoco.MjvCamera()
    camera.distance, camera.elevation = camera_distance, elevation
    camera.azimuth = default_azimuth(clip) if azimuth is None else azimuth
    lookat = smoothed_lookat(clip.root_pos, clip.fps)
    frames = range(0, clip.num_frames, max(int(stride), 1))
    fps = clip.fps / max(int(stride), 1)
    out_path.parent.mkdir(parents=True, exist_ok=True)
    if out_path.suffix.lower() == ".gif":
        writer = imageio.get_writer(out_path, mode="I", duration=1000.0 / fps, loop=0)
    else:
        writer = imageio.get_writer(out_path, fps=fps, codec="libx264", pixelformat="yuv420p",
                                    macro_block_size=8)
    qpos = clip.qpos
    with mujoco.Renderer(model, height=size[1], width=size[0]) as renderer, writer:
        for t in frames:
            data.qpos[:] = qpos[t]
            mujoco.mj_forward(model, data)
            camera.lookat[:] = lookat[t]
            renderer.update_scene(data, camera)
            writer.append_data(renderer.render())
    return len(frames)


def _size(text: str) -> tuple[int, int]:
    width, _, height = text.lower().partition("x")
    try:
        size = (int(width), int(height))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WxH, e.g. 640x480, got {text!r}") from None
    if min(size) < 16 or size[0] > 1920 or size[1] > 1080:
        raise argparse.ArgumentTypeError(f"size {text!r} must lie within 16x16 .. 1920x1080")
    return size


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m interscene_core.motion.preview",
                                     description="Render a motion clip to MP4 or GIF.")
    parser.add_argument("clip", type=Path, help="clip .npz (its .json must lie beside it)")
    parser.add_argument("--out", type=Path, help="output .mp4 or .gif (default: <clip>.mp4)")
    parser.add_argument("--size", type=_size, default=DEFAULT_SIZE, help="WxH pixels (default 640x480)")
    parser.add_argument("--camera-distance", type=float, default=3.2, help="metres (default 3.2)")
    parser.add_argument("--stride", type=int, default=1, help="render every N-th frame (default 1)")
    args = parser.parse_args(argv)
    clip = load_clip(args.clip)
    out = args.out or args.clip.with_suffix(".mp4")
    count = render_clip(clip, out, args.size, args.camera_distance, stride=args.stride)
    print(f"{out}: {count} frames, {args.size[0]}x{args.size[1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
