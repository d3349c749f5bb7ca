"""A set of clips to sample reference frames from (AMP demonstrations, reference-state init).

All clips are concatenated into flat arrays so that sampling and interpolation are vectorised over
the batch. A frame at time t of clip c is interpolated between frames floor(t·fps) and the next:
positions, velocities and DoF angles are interpolated linearly, quaternions by slerp. Times past
the end of a looping clip wrap around (root x, y are *not* offset by the cycle's displacement, so
compare root positions only within one cycle); for other clips they are clamped to [0, duration].
Frames use the clip conventions (world frame, w, x, y, z, DOF_NAMES / BODY_NAMES order).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..rotations import normalise
from .clip import ARRAY_SHAPES, MotionClip
from .clip_io import clip_paths, load_clip

_QUAT_FIELDS = ("root_quat", "body_quat")


def quat_slerp(q0: np.ndarray, q1: np.ndarray, alpha: np.ndarray) -> np.ndarray:
    """Spherical interpolation (..., 4) along the shorter arc; `alpha` broadcasts as (..., 1)."""
    q0 = normalise(q0)
    q1 = normalise(q1)
    cos = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(cos < 0, -q1, q1)
    cos = np.abs(cos)
    angle = np.arccos(np.clip(cos, -1.0, 1.0))
    sin = np.sin(angle)
    near = sin < 1e-6  # nearly parallel: lerp is exact to first order
    safe_sin = np.where(near, 1.0, sin)
    w0 = np.where(near, 1.0 - alpha, np.sin((1.0 - alpha) * angle) / safe_sin)
    w1 = np.where(near, alpha, np.sin(alpha * angle) / safe_sin)
    return normalise(w0 * q0 + w1 * q1)


@dataclass
class MotionFrames:
    """A batch of n interpolated frames (the clip arrays with a leading batch axis)."""

    clip_index: np.ndarray  # (n,) into MotionLibrary.clips
    time: np.ndarray  # (n,) s, after wrapping/clamping
    root_pos: np.ndarray  # (n, 3)
    root_quat: np.ndarray  # (n, 4)
    dof_pos: np.ndarray  # (n, 28)
    dof_vel: np.ndarray  # (n, 28)
    root_lin_vel: np.ndarray  # (n, 3)
    root_ang_vel: np.ndarray  # (n, 3) world
    body_pos: np.ndarray  # (n, 15, 3)
    body_quat: np.ndarray  # (n, 15, 4)


class MotionLibrary:
    """Clips plus per-clip sampling weights (normalised; default: every clip equally likely)."""

    def __init__(self, clips: list[MotionClip], weights=None):
        if not clips:
            raise ValueError("a MotionLibrary needs at least one clip")
        self.clips = list(clips)
        weights = np.ones(len(clips)) if weights is None else np.asarray(weights, dtype=np.float64)
        if weights.shape != (len(clips),) or np.any(weights < 0) or not weights.sum() > 0:
            raise ValueError(f"weights must be {len(clips)} non-negative numbers, not all zero")
        self.weights = weights / weights.sum()
        counts = np.array([c.num_frames for c in clips])
        self._start = np.concatenate(([0], np.cumsum(counts)[:-1]))
        self._num_frames = counts
        self._fps = np.array([c.fps for c in clips], dtype=np.float64)
        self.durations = (counts - 1) / self._fps
        self._loop = np.array([c.loop for c in clips])
        self._arrays = {k: np.concatenate([getattr(c, k) for c in clips]) for k in ARRAY_SHAPES}

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.clips]

    @classmethod
    def from_directory(cls, directory: str | Path, kinds=None) -> "MotionLibrary":
        """Every `*.npz` clip in `directory` (sorted by name), optionally only the given kinds."""
        clips = [load_clip(p) for p in sorted(Path(directory).glob("*.npz"))]
        clips = [c for c in clips if kinds is None or c.kind in kinds]
        return cls(clips)

    @classmethod
    def from_manifest(cls, manifest_path: str | Path, kinds=None, weights=None) -> "MotionLibrary":
        """Clips listed in a manifest (see docs/motion-clips.md), paths relative to the manifest.

        `weights` maps clip name → weight (clips not named get weight 0); default: equal weights.
        """
        manifest_path = Path(manifest_path)
        entries = json.loads(manifest_path.read_text())["clips"]
        entries = [e for e in entries if kinds is None or e["kind"] in kinds]
        clips = [load_clip(clip_paths(manifest_path.parent / e["file"])[0]) for e in entries]
        clip_weights = None if weights is None else [weights.get(c.name, 0.0) for c in clips]
        return cls(clips, clip_weights)

    def sample_clips(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n,) clip indices drawn with the library's weights."""
        return rng.choice(len(self.clips), size=n, p=self.weights)

    def sample_times(self, clip_index: np.ndarray, rng: np.random.Generator,
                     truncate_end: float = 0.0) -> np.ndarray:
        """Times uniform in [0, duration - truncate_end] (clamped at 0) of the given clips, s."""
        upper = np.maximum(self.durations[clip_index] - truncate_end, 0.0)
        return rng.random(len(clip_index)) * upper

    def sample_frames(self, n: int, rng: np.random.Generator) -> MotionFrames:
        """n frames: clip by weight, then time uniform within the clip."""
        clip_index = self.sample_clips(n, rng)
        return self.frames_at(clip_index, self.sample_times(clip_index, rng))

    def frames_at(self, clip_index, time) -> MotionFrames:
        """Frames of clips `clip_index` (n,) at times `time` (n,) s, interpolated (see module doc)."""
        clip_index = np.asarray(clip_index, dtype=np.int64).reshape(-1)
        time = np.broadcast_to(np.asarray(time, dtype=np.float64), clip_index.shape)
        duration = self.durations[clip_index]
        looping = self._loop[clip_index] & (duration > 0)
        wrapped = np.mod(time, np.where(duration > 0, duration, 1.0))
        time = np.where(looping, wrapped, np.clip(time, 0.0, duration))
        position = time * self._fps[clip_index]
        frame0 = np.minimum(np.floor(position).astype(np.int64), self._num_frames[clip_index] - 1)
        frame1 = np.minimum(frame0 + 1, self._num_frames[clip_index] - 1)
        alpha = position - frame0
        row0 = self._start[clip_index] + frame0
        row1 = self._start[clip_index] + frame1
        out = {}
        for key, array in self._arrays.items():
            a = alpha.reshape((-1,) + (1,) * (array.ndim - 1))
            if key in _QUAT_FIELDS:
                out[key] = quat_slerp(array[row0], array[row1], a)
            else:
                out[key] = (1.0 - a) * array[row0] + a * array[row1]
        return MotionFrames(clip_index=clip_index, time=time, **out)
