"""Per-frame motion tracks built from key poses, with legs solved by IK where a foot is supported.

Frames and units: the track's own world frame (+z up), metres, radians, seconds; quaternions
(w, x, y, z); DoFs in `humanoid.DOF_NAMES` order. A `FrameTrack` holds, per frame, the root pose,
all 28 DoFs and, per foot, an optional support (toe point, yaw, heel pitch; NaN = the leg follows
its DoF track). `FrameTrack.qpos()` overwrites the supported legs with `ik.solve_legs`, so a foot
that keeps the same toe point and yaw over frames does not move, whatever the pelvis does.

`transition` interpolates key poses with piecewise cubic Hermite curves whose inner slopes are
PCHIP's (no overshoot between keys) and whose end slopes are zero: every transition starts and
ends at rest, so consecutive segments join with continuous velocities. The root rotation is
interpolated as a rotation vector relative to the first key (keys less than 180° apart).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
from scipy.interpolate import CubicHermiteSpline, PchipInterpolator

from ...humanoid import DOF_RANGE_HIGH, DOF_RANGE_LOW
from ...rotations import exp_map_to_quat, normalise, quat_conj, quat_mul, quat_to_exp_map
from .ik import SIDES, FootPlacement, foot_targets, solve_legs


def rest_to_rest_spline(times: np.ndarray, values: np.ndarray) -> CubicHermiteSpline:
    """C1 cubic through (times, values (K, ...)) with PCHIP inner slopes and zero end slopes."""
    times = np.asarray(times, dtype=float)
    values = np.asarray(values, dtype=float)
    if len(times) == 2:
        slopes = np.zeros_like(values)
    else:
        slopes = PchipInterpolator(times, values, axis=0).derivative()(times)
        slopes[0] = 0.0
        slopes[-1] = 0.0
    return CubicHermiteSpline(times, values, slopes, axis=0)


@dataclass(frozen=True)
class KeyPose:
    """A whole-body pose: root position (3,), root quaternion (4,), DoFs (28,) and the supported
    feet (side → FootPlacement; a side absent = that leg hangs free on its DoFs)."""

    root_pos: np.ndarray
    root_quat: np.ndarray
    dof: np.ndarray
    feet: dict[str, FootPlacement] = field(default_factory=dict)


@dataclass
class FrameTrack:
    """Per-frame arrays of one motion (see module doc); `fps` frames per second."""

    fps: float
    root_pos: np.ndarray  # (T, 3)
    root_quat: np.ndarray  # (T, 4)
    dof: np.ndarray  # (T, 28)
    toe: dict[str, np.ndarray]  # side → (T, 3), NaN rows where unsupported
    foot_yaw: dict[str, np.ndarray]  # side → (T,)
    foot_pitch: dict[str, np.ndarray]  # side → (T,)

    @property
    def num_frames(self) -> int:
        return len(self.root_pos)

    def last_pose(self) -> KeyPose:
        """The final frame as a key pose (legs solved, supports kept)."""
        qpos = self.qpos()[-1]
        feet = {side: FootPlacement(tuple(self.toe[side][-1]), float(self.foot_yaw[side][-1]),
                                    float(self.foot_pitch[side][-1]))
                for side in SIDES if np.all(np.isfinite(self.toe[side][-1]))}
        return KeyPose(qpos[:3].copy(), qpos[3:7].copy(), qpos[7:].copy(), feet)

    def qpos(self, clip_to_limits: bool = True) -> np.ndarray:
        """(T, 35) qpos with supported legs solved by IK (then DoFs clipped to their ranges)."""
        dof = np.array(self.dof, dtype=float)
        for side in SIDES:
            rows = np.all(np.isfinite(self.toe[side]), axis=-1)
            if not rows.any():
                continue
            ankle, rot = foot_targets(self.toe[side][rows], self.foot_yaw[side][rows],
                                      self.foot_pitch[side][rows])
            solved, _ = solve_legs(self.root_pos[rows], self.root_quat[rows], dof[rows],
                                   {side: (ankle, rot)}, track_from_dof=True)
            dof[rows] = solved
        if clip_to_limits:
            dof = np.clip(dof, DOF_RANGE_LOW, DOF_RANGE_HIGH)
        return np.concatenate((self.root_pos, normalise(self.root_quat), dof), axis=-1)


def concatenate(tracks: list[FrameTrack]) -> FrameTrack:
    """Join tracks end to start; each track's first frame (a repeat of the previous last) is dropped."""
    first = tracks[0]
    parts = [first] + [replace(t, **_drop_first(t)) for t in tracks[1:]]
    return FrameTrack(
        fps=first.fps,
        root_pos=np.concatenate([t.root_pos for t in parts]),
        root_quat=np.concatenate([t.root_quat for t in parts]),
        dof=np.concatenate([t.dof for t in parts]),
        toe={s: np.concatenate([t.toe[s] for t in parts]) for s in SIDES},
        foot_yaw={s: np.concatenate([t.foot_yaw[s] for t in parts]) for s in SIDES},
        foot_pitch={s: np.concatenate([t.foot_pitch[s] for t in parts]) for s in SIDES},
    )


def _drop_first(track: FrameTrack) -> dict:
    return {"root_pos": track.root_pos[1:], "root_quat": track.root_quat[1:], "dof": track.dof[1:],
            "toe": {s: v[1:] for s, v in track.toe.items()},
            "foot_yaw": {s: v[1:] for s, v in track.foot_yaw.items()},
            "foot_pitch": {s: v[1:] for s, v in track.foot_pitch.items()}}


def sample_times(duration: float, fps: float) -> np.ndarray:
    """0, 1/fps, ... with the last sample exactly at `duration` (at least 2 samples)."""
    count = max(int(round(duration * fps)), 1) + 1
    return np.linspace(0.0, duration, count)


def _continuous_rotvecs(quats: np.ndarray) -> np.ndarray:
    relative = quat_mul(quats, quat_conj(quats[:1]))
    relative = np.where(relative[:, :1] < 0, -relative, relative)
    return quat_to_exp_map(relative)


def transition(keys: list[KeyPose], durations: list[float], fps: float) -> FrameTrack:
    """Interpolate `keys` (K ≥ 2), key k+1 reached `durations[k]` s after key k (module doc).

    A foot is supported throughout iff every key supports it at the same toe point and yaw (its
    heel pitch may change); otherwise that leg follows the interpolated DoFs.
    """
    if len(keys) != len(durations) + 1 or len(keys) < 2:
        raise ValueError("transition needs K >= 2 keys and K - 1 durations")
    knots = np.concatenate(([0.0], np.cumsum(durations)))
    t = sample_times(float(knots[-1]), fps)
    root_pos = rest_to_rest_spline(knots, [k.root_pos for k in keys])(t)
    key_quats = normalise(np.array([k.root_quat for k in keys], dtype=float))
    rotvec = rest_to_rest_spline(knots, _continuous_rotvecs(key_quats))(t)
    root_quat = quat_mul(exp_map_to_quat(rotvec), np.broadcast_to(key_quats[0], (len(t), 4)))
    dof = rest_to_rest_spline(knots, [k.dof for k in keys])(t)
    toe, yaw, pitch = {}, {}, {}
    for side in SIDES:
        placements = [k.feet.get(side) for k in keys]
        planted = all(p is not None for p in placements) and all(
            np.allclose(p.toe, placements[0].toe) and np.isclose(p.yaw, placements[0].yaw)
            for p in placements)
        if planted:
            toe[side] = np.tile(np.asarray(placements[0].toe, dtype=float), (len(t), 1))
            yaw[side] = np.full(len(t), placements[0].yaw)
            pitch[side] = rest_to_rest_spline(knots, [p.pitch for p in placements])(t)
        else:
            toe[side] = np.full((len(t), 3), np.nan)
            yaw[side] = np.zeros(len(t))
            pitch[side] = np.zeros(len(t))
    return FrameTrack(fps, root_pos, root_quat, dof, toe, yaw, pitch)


def hold(pose: KeyPose, duration: float, fps: float) -> FrameTrack:
    """`pose` held still for `duration` s."""
    return transition([pose, pose], [duration], fps)

