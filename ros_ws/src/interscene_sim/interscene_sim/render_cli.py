"""`ros2 run interscene_sim render BAG`: a recorded episode → MP4 video + top-down PNG map.

The scene is the one the bag's /interscene/scene SceneDescription names (its source_file, or its
bundled name when that file is not on this machine) unless --scene is given; the character moves
as its /interscene/character_state messages say (header stamps, resets played back to back).
Writes ``<out-dir>/<bag name>_<camera>.mp4`` and ``<out-dir>/<bag name>_topdown.png``; the default
out-dir is the folder that holds the bag. Exit status 1 with a message on bad input.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np
from rosbags.highlevel import AnyReaderError

from interscene_core.bagio import BagIncompleteError, read_character_states, read_scene_description
from interscene_core.humanoid import humanoid_fingerprint
from interscene_core.render import render_topdown_png, render_video
from interscene_core.scene import SceneError, bundled_scene_names, compile_scene, load_scene, scene_path

POSE_TOLERANCE = 1e-6  # m / rad: recorded object poses vs the scene file


class RenderInputError(Exception):
    """Bad command-line input or a bag that cannot be rendered; the message says why."""


def parse_size(text: str) -> tuple[int, int]:
    match = re.fullmatch(r"(\d+)x(\d+)", text)
    if not match:
        raise argparse.ArgumentTypeError(f"size must look like 854x480, got {text!r}")
    return int(match[1]), int(match[2])


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="ros2 run interscene_sim render",
                                     description="Render a recorded episode to an MP4 video and a top-down PNG map.")
    parser.add_argument("bag", type=Path, help="rosbag2 directory written by the recorder")
    parser.add_argument("--scene", help="bundled scene name or scene YAML file (default: the bag's scene)")
    parser.add_argument("--out-dir", type=Path, help="where to write (default: the folder holding the bag)")
    parser.add_argument("--camera", default="follow",
                        help="camera of the scene model: follow, overview or top (default: follow)")
    parser.add_argument("--size", type=parse_size, default="854x480",
                        help="video WIDTHxHEIGHT in pixels, even numbers (default: 854x480)")
    parser.add_argument("--fps", type=float, default=30.0, help="video frames per second (default: 30)")
    parser.add_argument("--shadows", action=argparse.BooleanOptionalAction, default=True,
                        help="render shadows, about half the rendering time on a CPU (default: on)")
    return parser


def scene_file_for(description, override: str | None) -> Path:
    """The scene file to render: --scene, else the recorded source_file or bundled name."""
    if override is not None:
        candidates = [override]
    elif description is None:
        raise RenderInputError("the bag has no /interscene/scene message; pass --scene NAME_OR_FILE")
    else:
        candidates = [description.source_file, description.name]
    for candidate in candidates:
        if candidate and Path(candidate).is_file():
            return Path(candidate)
        if candidate in bundled_scene_names():
            return scene_path(candidate)
    raise RenderInputError(f"scene {' / '.join(map(repr, filter(None, candidates)))} is neither a file nor a "
                           f"bundled scene ({', '.join(bundled_scene_names())}); pass --scene")


def warn_if_scene_differs(description, compiled) -> None:
    """Warn when the recorded object poses are not those of the scene being rendered."""
    if description is None:
        return
    recorded = {o.name: (o.pose.x, o.pose.y, o.pose.theta) for o in description.objects}
    current = {name: (*info.position[:2], info.yaw_rad) for name, info in compiled.objects.items()}
    if recorded.keys() != current.keys() or any(
            not np.allclose(recorded[name], current[name], atol=POSE_TOLERANCE) for name in recorded):
        print(f"warning: the recorded objects differ from scene {compiled.scene.name!r} "
              "as loaded now; the video shows the scene file's layout", file=sys.stderr)


def render_bag(args: argparse.Namespace) -> None:
    bag = args.bag
    if not (bag / "metadata.yaml").is_file() and not any(bag.glob("*.mcap")):
        raise RenderInputError(f"{bag} is not a bag directory")
    description = read_scene_description(bag)
    try:
        compiled = compile_scene(load_scene(scene_file_for(description, args.scene)))
    except SceneError as error:
        raise RenderInputError(f"cannot load the scene: {error}") from error
    warn_if_scene_differs(description, compiled)
    track = read_character_states(bag)
    if len(track) == 0:
        raise RenderInputError(f"{bag} has no /interscene/character_state messages")
    if set(track.humanoid_fingerprints) != {humanoid_fingerprint()}:
        print("warning: the recorded humanoid fingerprint differs from this humanoid definition",
              file=sys.stderr)
    out_dir = args.out_dir or bag.resolve().parent
    out_dir.mkdir(parents=True, exist_ok=True)
    name = bag.resolve().name
    video = out_dir / f"{name}_{args.camera}.mp4"
    topdown = out_dir / f"{name}_topdown.png"
    width, height = args.size
    try:
        stats = render_video(compiled, track.playback_time(), track.qpos, video, fps=args.fps,
                             camera=args.camera, width=width, height=height, shadows=args.shadows)
    except ValueError as error:
        raise RenderInputError(str(error)) from error
    render_topdown_png(compiled, track.root_pos[:, :2], topdown)
    print(f"wrote {video} ({stats.frames} frames, {stats.duration_s:.1f} s, "
          f"{stats.render_ms_per_frame:.0f} ms/frame rendering) and {topdown}")


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        render_bag(args)
    except (RenderInputError, BagIncompleteError, AnyReaderError, OSError) as error:
        print(f"error: {error}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
