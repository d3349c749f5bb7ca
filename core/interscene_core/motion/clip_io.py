"""Reading and writing clips: `<name>.npz` (arrays) + `<name>.json` (metadata).

The layout is documented in docs/motion-clips.md. `load_clip` validates everything it reads and
raises `ClipFormatError` with the file and the problem; `validate_clip` applies the same checks to
a clip in memory.
"""

from __future__ import annotations

import json
import math
import warnings
from pathlib import Path

import numpy as np

from ..humanoid import BODY_NAMES, DOF_NAMES, humanoid_fingerprint
from .clip import ARRAY_SHAPES, CLIP_KINDS, InteractionObject, MotionClip

CLIP_FORMAT = "interscene-motion-clip-1"
_UNIT_QUAT_TOLERANCE = 1e-5


class ClipFormatError(ValueError):
    """A clip file (or an in-memory clip) breaks the format; the message names file and problem."""


def clip_paths(path: str | Path) -> tuple[Path, Path]:
    """(npz, json) paths of a clip given either file or the common stem."""
    path = Path(path)
    stem = path.with_suffix("") if path.suffix in (".npz", ".json") else path
    return stem.with_name(stem.name + ".npz"), stem.with_name(stem.name + ".json")


def is_current(path: str | Path) -> bool:
    """Whether the clip's metadata (file or stem) was written for the current humanoid definition
    (its `humanoid_fingerprint`); False if the metadata cannot be read."""
    try:
        meta = json.loads(clip_paths(path)[1].read_text())
    except (OSError, json.JSONDecodeError):
        return False
    return isinstance(meta, dict) and meta.get("humanoid_fingerprint") == humanoid_fingerprint()


def _metadata(clip: MotionClip) -> dict:
    interaction = None
    if clip.interaction is not None:
        obj = clip.interaction
        interaction = {"category": obj.category, "dimensions": dict(obj.dimensions),
                       "pose_in_start_frame": {"x": obj.x, "y": obj.y, "yaw": obj.yaw}}
    return {
        "format": CLIP_FORMAT, "name": clip.name, "fps": clip.fps, "num_frames": clip.num_frames,
        "kind": clip.kind, "loop": bool(clip.loop), "source": clip.source,
        "licence": clip.licence, "credit": clip.credit, "interaction": interaction,
        "annotations": {k: [int(a), int(b)] for k, (a, b) in clip.annotations.items()},
        "dof_names": list(DOF_NAMES), "body_names": list(BODY_NAMES),
        "humanoid_fingerprint": humanoid_fingerprint(), "import_info": clip.import_info,
    }


def save_clip(clip: MotionClip, directory: str | Path) -> Path:
    """Validate and write `<directory>/<clip.name>.npz` and `.json`; returns the npz path."""
    validate_clip(clip, where=f"clip {clip.name!r}")
    npz_path, json_path = clip_paths(Path(directory) / clip.name)
    npz_path.parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(npz_path, **{k: np.asarray(getattr(clip, k), dtype=np.float64)
                                     for k in ARRAY_SHAPES})
    json_path.write_text(json.dumps(_metadata(clip), indent=2) + "\n")
    return npz_path


def validate_clip(clip: MotionClip, where: str) -> None:
    """Raise ClipFormatError (prefixed by `where`) unless shapes, values and metadata are valid."""
    def fail(problem: str):
        raise ClipFormatError(f"{where}: {problem}")

    if not (isinstance(clip.fps, (int, float)) and math.isfinite(clip.fps) and clip.fps > 0):
        fail(f"fps must be a finite number > 0, got {clip.fps!r}")
    num_frames = None
    for key, per_frame in ARRAY_SHAPES.items():
        value = np.asarray(getattr(clip, key))
        if value.ndim != len(per_frame) + 1 or value.shape[1:] != per_frame:
            what = "DoF" if key.startswith("dof") else "body" if key.startswith("body") else key
            fail(f"{key} has shape {value.shape}, expected (T, {', '.join(map(str, per_frame))})"
                 f" — {what} count does not match the humanoid")
        if num_frames is None:
            num_frames = value.shape[0]
        elif value.shape[0] != num_frames:
            fail(f"{key} has {value.shape[0]} frames, root_pos has {num_frames}")
        if not np.all(np.isfinite(value)):
            bad = np.argwhere(~np.isfinite(value))[0]
            fail(f"{key} is not finite (first at frame {bad[0]})")
    if num_frames == 0:
        fail("the clip has no frames")
    for key in ("root_quat", "body_quat"):
        norm_error = np.abs(np.linalg.norm(getattr(clip, key), axis=-1) - 1.0)
        if norm_error.max() > _UNIT_QUAT_TOLERANCE:
            frame = int(np.unravel_index(np.argmax(norm_error), norm_error.shape)[0])
            fail(f"{key} is not unit length (|‖q‖ - 1| = {norm_error.max():.2e} at frame {frame})")
    if clip.kind not in CLIP_KINDS:
        fail(f"kind {clip.kind!r} is not one of {CLIP_KINDS}")
    for label, (start, stop) in clip.annotations.items():
        if not 0 <= start < stop <= num_frames:
            fail(f"annotation {label!r} = [{start}, {stop}) is not a frame range inside"
                 f" [0, {num_frames})")


def _interaction_from_json(raw, fail) -> InteractionObject | None:
    if raw is None:
        return None
    try:
        pose = raw["pose_in_start_frame"]
        return InteractionObject(category=str(raw["category"]),
                                 dimensions={k: float(v) for k, v in raw["dimensions"].items()},
                                 x=float(pose["x"]), y=float(pose["y"]), yaw=float(pose["yaw"]))
    except (KeyError, TypeError, ValueError, AttributeError) as err:
        fail(f"interaction must be {{category, dimensions, pose_in_start_frame{{x, y, yaw}}}}: {err!r}")


def load_clip(path: str | Path) -> MotionClip:
    """Read and validate a clip (path of the .npz, the .json or their common stem)."""
    npz_path, json_path = clip_paths(path)

    def fail(problem: str, file: Path = json_path):
        raise ClipFormatError(f"{file}: {problem}")

    for file in (npz_path, json_path):
        if not file.is_file():
            fail("file not found", file)
    try:
        meta = json.loads(json_path.read_text())
    except json.JSONDecodeError as err:
        fail(f"not valid JSON ({err})")
    if meta.get("format") != CLIP_FORMAT:
        fail(f"format is {meta.get('format')!r}, expected {CLIP_FORMAT!r}")
    missing = [k for k in ("name", "fps", "kind", "loop", "dof_names", "body_names") if k not in meta]
    if missing:
        fail(f"missing metadata keys {missing}")
    if list(meta["dof_names"]) != list(DOF_NAMES):
        fail(f"dof_names ({len(meta['dof_names'])}) differ from the humanoid's {len(DOF_NAMES)}"
             " DOF_NAMES; re-import the clip")
    if list(meta["body_names"]) != list(BODY_NAMES):
        fail("body_names differ from the humanoid's BODY_NAMES; re-import the clip")
    if meta.get("humanoid_fingerprint") != humanoid_fingerprint():
        warnings.warn(f"{json_path}: written for another humanoid definition; body_pos/body_quat"
                      " may be stale (re-run the motion preparation)", stacklevel=2)
    try:
        with np.load(npz_path) as arrays:
            data = {k: arrays[k] for k in ARRAY_SHAPES}
    except KeyError as err:
        fail(f"array {err} missing", npz_path)
    except (OSError, ValueError) as err:
        fail(f"cannot read the arrays ({err})", npz_path)
    annotations = {k: (int(v[0]), int(v[1])) for k, v in meta.get("annotations", {}).items()}
    clip = MotionClip(
        name=str(meta["name"]), fps=meta["fps"], kind=meta["kind"], loop=bool(meta["loop"]),
        source=meta.get("source", ""), licence=meta.get("licence", ""),
        credit=meta.get("credit", ""),
        interaction=_interaction_from_json(meta.get("interaction"), fail),
        annotations=annotations, import_info=meta.get("import_info", {}), **data)
    validate_clip(clip, where=str(npz_path))
    if meta.get("num_frames", clip.num_frames) != clip.num_frames:
        fail(f"num_frames says {meta['num_frames']}, the arrays hold {clip.num_frames}")
    return clip
