"""Import DeepMimic motion files (the `humanoid3d_*.txt` / `walker/*.txt` of pybullet_data).

File format: JSON {"Loop": "wrap" | "none", "Frames": [[...], ...]}, 44 numbers per frame:
frame duration (s; the last frame's is 0), root position (3, m), root rotation (4, w, x, y, z),
then the joints in DEEPMIMIC_JOINTS order: a quaternion (w, x, y, z) for each spherical joint,
one angle (rad) for each revolute joint. A joint rotation is the child link relative to its parent
link. The DeepMimic world and links are Y-up with +x forward and +z to the character's right
(pybullet_data/humanoid/humanoid.urdf: right hip at +z); knees (limit -3.14…0) and elbows
(0…3.14) turn about the link's +z.

Our frames (+z up, +x forward, +y left) are the same axes rotated +90° about x: v_ours =
Rx(90°)·v_dm. Every rotation converts by conjugation, q_ours = r ⊗ q_dm ⊗ r*, r = Rx(90°); a
revolute angle θ about DeepMimic +z is a rotation of -θ about our +y, so our knee = -θ_knee ≥ 0 and
our elbow = -θ_elbow ≤ 0, as our joint ranges expect. The URDF's link offsets, scaled by its 0.25
loading scale, equal our humanoid's offsets (measured: pelvis→chest 0.944604·0.25 = 0.236151 m),
so positions need no rescaling.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..humanoid import JOINT_NAMES
from ..rotations import normalise, quat_conj, quat_from_axis_angle, quat_mul, quat_rotate
from .clip import MotionClip
from .conversion import DEFAULT_DOF_CONVENTION, PoseTrack, track_to_clip

# (DeepMimic joint, our joint, number of values); file order after the root.
DEEPMIMIC_JOINTS: tuple[tuple[str, str, int], ...] = (
    ("chest", "abdomen", 4), ("neck", "neck", 4),
    ("right_hip", "right_hip", 4), ("right_knee", "right_knee", 1),
    ("right_ankle", "right_ankle", 4), ("right_shoulder", "right_shoulder", 4),
    ("right_elbow", "right_elbow", 1),
    ("left_hip", "left_hip", 4), ("left_knee", "left_knee", 1),
    ("left_ankle", "left_ankle", 4), ("left_shoulder", "left_shoulder", 4),
    ("left_elbow", "left_elbow", 1),
)
FRAME_WIDTH = 1 + 3 + 4 + sum(width for _, _, width in DEEPMIMIC_JOINTS)  # 44
_Y_UP_TO_Z_UP = quat_from_axis_angle(np.array([1.0, 0.0, 0.0]), np.pi / 2)
_OUR_HINGE_AXIS = np.array([0.0, 1.0, 0.0])

DEEPMIMIC_CREDIT = ("DeepMimic reference motions (Peng, Abbeel, Levine, van de Panne, SIGGRAPH 2018),"
                    " from CMU and SFU motion capture, as shipped in pybullet_data (PyPI pybullet"
                    " 3.2.7)")
DEEPMIMIC_LICENCE = "zlib (pybullet / Bullet Physics); mocap origin CMU Graphics Lab and SFU Motion Capture"


def y_up_to_z_up_vectors(v: np.ndarray) -> np.ndarray:
    """DeepMimic (x fwd, y up, z right) vectors → ours (x fwd, y left, z up)."""
    return quat_rotate(_Y_UP_TO_Z_UP, v)


def y_up_to_z_up_quats(q: np.ndarray) -> np.ndarray:
    """DeepMimic rotations (w, x, y, z) → the same rotations expressed in our axes."""
    return quat_mul(quat_mul(_Y_UP_TO_Z_UP, normalise(q)), quat_conj(_Y_UP_TO_Z_UP))


def read_deepmimic(path: str | Path) -> tuple[np.ndarray, bool]:
    """(frames (T, 44), loops) from a DeepMimic motion file; checks the frame width."""
    path = Path(path)
    raw = json.loads(path.read_text())
    frames = np.asarray(raw["Frames"], dtype=np.float64)
    if frames.ndim != 2 or frames.shape[1] != FRAME_WIDTH:
        raise ValueError(f"{path}: frames must have {FRAME_WIDTH} values, got shape {frames.shape}")
    if not np.all(np.isfinite(frames)):
        raise ValueError(f"{path}: frames contain non-finite values")
    return frames, raw.get("Loop", "none") == "wrap"


def frame_times(durations: np.ndarray) -> tuple[np.ndarray, float]:
    """Sample times (s) from per-frame durations, and the source rate (Hz).

    The files store durations rounded (e.g. 0.033332 s); when all durations are within 0.1 % of
    1/n for an integer rate n, the exact times i/n are used so that resampling keeps every frame.
    """
    steps = durations[:-1]
    rate = float(np.round(1.0 / np.median(steps)))
    if np.all(np.abs(steps * rate - 1.0) < 1e-3):
        return np.arange(len(durations)) / rate, rate
    return np.concatenate(([0.0], np.cumsum(steps))), 1.0 / float(np.median(steps))


def deepmimic_track(frames: np.ndarray) -> tuple[PoseTrack, float]:
    """Our-frame PoseTrack from DeepMimic frames (T, 44), and the source rate (Hz)."""
    times, rate = frame_times(frames[:, 0])
    local = {}
    column = 8
    for _, ours, width in DEEPMIMIC_JOINTS:
        values = frames[:, column:column + width]
        if width == 4:
            local[ours] = y_up_to_z_up_quats(values)
        else:
            local[ours] = quat_from_axis_angle(_OUR_HINGE_AXIS, -values[:, 0])
        column += width
    track = PoseTrack(times=times, root_pos=y_up_to_z_up_vectors(frames[:, 1:4]),
                      root_quat=y_up_to_z_up_quats(frames[:, 4:8]),
                      joint_quat=np.stack([local[name] for name in JOINT_NAMES], axis=1))
    return track, rate


def _source_name(path: Path) -> str:
    """The file's path from `pybullet_data/` on (or its name), for the clip's `source` field."""
    parts = path.parts
    return "/".join(parts[parts.index("pybullet_data"):]) if "pybullet_data" in parts else path.name


def import_deepmimic(path: str | Path, name: str, kind: str, fps: float = 30.0,
                     convention: str = DEFAULT_DOF_CONVENTION, loop: bool | None = None) -> MotionClip:
    """Convert one DeepMimic file to a clip at `fps` (pipeline: `conversion.track_to_clip`).

    `loop` overrides the file's Loop flag ("wrap" → True).
    """
    frames, file_loops = read_deepmimic(path)
    track, rate = deepmimic_track(frames)
    return track_to_clip(
        name, track, fps=fps, convention=convention, kind=kind,
        loop=file_loops if loop is None else loop, source=_source_name(Path(path)),
        licence=DEEPMIMIC_LICENCE, credit=DEEPMIMIC_CREDIT,
        import_info={"source_fps": rate, "source_frames": int(len(frames))},
    )
