"""From joint rotations of our skeleton to a clip: resampling, rotation → DoF, clamping, grounding.

Importers (DeepMimic, BVH) first express a motion as a `PoseTrack`: the root pose plus, for each
of the 12 joints (JOINT_NAMES order), the rotation of the joint's body relative to its parent body,
all in our frames (world +z up, the character faces +x at yaw 0, quaternions w, x, y, z). This
module turns a track into a clip at a fixed frame rate.

Rotation → DoF. A 3-DoF joint is three MuJoCo hinges about x, then y, then z, so the body rotation
MuJoCo builds is Rx(a)·Ry(b)·Rz(c) (intrinsic x-y-z Euler angles). Two conventions are offered:

* "euler_xyz" (default): the hinge angles are those Euler angles, so MuJoCo's forward kinematics
  reproduces the source pose exactly. Every rotation has two Euler solutions; per joint the
  sequence of choices that stays inside the joint ranges and moves least over the whole clip is
  taken (`_smoothest_path`). Poses outside the ranges are then fitted into them
  (`joint_limits.limit_dof`).
* "exp_map": the hinge angles are the rotation vector (axis · angle) of the joint rotation, the
  reading used by the original Isaac Gym code. MuJoCo then realises a slightly different pose
  (exact for rotations about one axis; the error grows with combined rotations).

1-DoF joints (knees, elbows) keep the twist of the rotation about their hinge axis (+y).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..humanoid import (DOF_NAMES, DOF_OFFSETS, DOF_RANGE_HIGH, DOF_RANGE_LOW, JOINT_NAMES,
                        JOINT_NUM_DOF, NUM_DOF)
from ..rotations import (cross, exp_map_to_quat, normalise, quat_from_axis_angle, quat_mul,
                         quat_to_exp_map, quat_to_matrix, wrap_angle)
from .clip import MotionClip, clip_from_qpos, forward_kinematics
from .library import quat_slerp

DOF_CONVENTIONS = ("euler_xyz", "exp_map")
DEFAULT_DOF_CONVENTION = "euler_xyz"
RANGE_WEIGHT = 10.0  # Euler solution choice: 1 rad outside the range costs as much as 10 rad of motion
DOF_JUMP_DEG = 60.0  # a DoF changing more than this between two frames is reported as a jump
_TWO_PI = 2.0 * np.pi
_X, _Y, _Z = np.eye(3)


@dataclass
class PoseTrack:
    """A motion as rotations of our skeleton (see module doc), sampled at increasing `times` (s)."""

    times: np.ndarray  # (T,) s
    root_pos: np.ndarray  # (T, 3) m, world
    root_quat: np.ndarray  # (T, 4) w, x, y, z, world
    joint_quat: np.ndarray  # (T, 12, 4) body relative to parent body, JOINT_NAMES order


def rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotations (..., 4) taking directions u to v (..., 3); half a turn if opposite."""
    u, v = np.broadcast_arrays(normalise(u), normalise(v))
    cosine = np.sum(u * v, axis=-1, keepdims=True)
    q = np.concatenate((1.0 + cosine, cross(u, v)), axis=-1)
    # Opposite directions: any axis perpendicular to u.
    helper = np.where(np.abs(u[..., :1]) < 0.9, _X, _Y)
    half_turn = np.concatenate((np.zeros_like(cosine), normalise(cross(u, helper))), axis=-1)
    return normalise(np.where(cosine < -0.999999, half_turn, q))


def resample_track(track: PoseTrack, fps: float) -> PoseTrack:
    """Track at times 0, 1/fps, ... ≤ the last source time (lerp positions, slerp rotations)."""
    times = track.times - track.times[0]
    new_times = np.arange(int(np.floor(times[-1] * fps + 1e-6)) + 1) / fps
    index = np.clip(np.searchsorted(times, new_times, side="right") - 1, 0, len(times) - 1)
    nxt = np.minimum(index + 1, len(times) - 1)
    span = np.where(nxt > index, times[nxt] - times[index], 1.0)
    alpha = np.clip((new_times - times[index]) / span, 0.0, 1.0)[:, None]
    return PoseTrack(
        times=new_times,
        root_pos=(1.0 - alpha) * track.root_pos[index] + alpha * track.root_pos[nxt],
        root_quat=quat_slerp(track.root_quat[index], track.root_quat[nxt], alpha),
        joint_quat=quat_slerp(track.joint_quat[index], track.joint_quat[nxt], alpha[:, None]),
    )


def _range_violation(angles: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    return np.sum(np.maximum(low - angles, 0.0) + np.maximum(angles - high, 0.0), axis=-1)


def quat_to_euler_xyz(q: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """Angles (T, 3) with Rx(a)·Ry(b)·Rz(c) = q (T, 4), the solution suiting [low, high] best."""
    m = quat_to_matrix(q)
    b = np.arctan2(m[:, 0, 2], np.hypot(m[:, 0, 0], m[:, 0, 1]))
    a = np.arctan2(-m[:, 1, 2], m[:, 2, 2])
    c = np.arctan2(-m[:, 0, 1], m[:, 0, 0])
    # At b = ±90° only a ± c is defined (gimbal lock): keep a = 0 and put the rest into c.
    locked = np.hypot(m[:, 0, 0], m[:, 0, 1]) < 1e-6
    a = np.where(locked, 0.0, a)
    c = np.where(locked, np.arctan2(m[:, 1, 0], m[:, 1, 1]), c)
    first = np.stack((a, b, c), axis=-1)
    second = wrap_angle(np.stack((a + np.pi, np.pi - b, c + np.pi), axis=-1))
    candidates = np.stack((first, second), axis=1)  # (T, 2, 3)
    return np.unwrap(_smoothest_path(candidates, _range_violation(candidates, low, high)), axis=0)


def _smoothest_path(candidates: np.ndarray, violation: np.ndarray) -> np.ndarray:
    """Pick one of the 2 candidates per frame (T, 2, 3) minimising, over the whole track,
    RANGE_WEIGHT · Σ range violation + Σ angle change between frames (Viterbi)."""
    total = RANGE_WEIGHT * violation[0]
    back = np.zeros(violation.shape, dtype=np.int64)
    for t in range(1, len(candidates)):
        change = np.linalg.norm(wrap_angle(candidates[t][:, None] - candidates[t - 1][None]), axis=-1)
        step = total[None, :] + change  # (current, previous)
        back[t] = np.argmin(step, axis=1)
        total = step[np.arange(2), back[t]] + RANGE_WEIGHT * violation[t]
    choice = np.empty(len(candidates), dtype=np.int64)
    choice[-1] = int(np.argmin(total))
    for t in range(len(candidates) - 1, 0, -1):
        choice[t - 1] = back[t, choice[t]]
    return candidates[np.arange(len(candidates)), choice]


def _continuous_exp_map(q: np.ndarray) -> np.ndarray:
    """Rotation vectors (T, 3), switching to v - 2π·v̂ where that stays closer to the last frame."""
    vectors = quat_to_exp_map(q)
    for t in range(1, len(vectors)):
        angle = np.linalg.norm(vectors[t])
        if angle > 1e-9:
            alternative = vectors[t] * (1.0 - _TWO_PI / angle)
            if np.linalg.norm(alternative - vectors[t - 1]) < np.linalg.norm(vectors[t] - vectors[t - 1]):
                vectors[t] = alternative
    return vectors


def joint_quats_to_dof(joint_quat: np.ndarray, convention: str = DEFAULT_DOF_CONVENTION) -> np.ndarray:
    """Hinge angles (T, 28) rad, DOF_NAMES order, from joint rotations (T, 12, 4)."""
    if convention not in DOF_CONVENTIONS:
        raise ValueError(f"unknown DoF convention {convention!r}; choose one of {DOF_CONVENTIONS}")
    joint_quat = normalise(joint_quat)
    dof = np.zeros((joint_quat.shape[0], NUM_DOF))
    for joint, (start, count) in enumerate(zip(DOF_OFFSETS, JOINT_NUM_DOF)):
        q = joint_quat[:, joint]
        if count == 1:
            q = np.where(q[:, :1] < 0, -q, q)  # w >= 0, so the twist lies in [-π, π]
            dof[:, start] = np.unwrap(2.0 * np.arctan2(q[:, 2], q[:, 0]))  # twist about +y
        elif convention == "exp_map":
            dof[:, start:start + 3] = _continuous_exp_map(q)
        else:
            span = slice(start, start + 3)
            dof[:, span] = quat_to_euler_xyz(q, DOF_RANGE_LOW[span], DOF_RANGE_HIGH[span])
    # Bring each unwrapped DoF track into its range by whole turns where that helps.
    turns = np.round((0.5 * (DOF_RANGE_LOW + DOF_RANGE_HIGH) - np.median(dof, axis=0)) / _TWO_PI)
    return dof + turns * _TWO_PI


def euler_xyz_to_quat(angles: np.ndarray) -> np.ndarray:
    """Rx(a)·Ry(b)·Rz(c) as quaternions (..., 4) from angles (..., 3) rad (MuJoCo's hinge chain)."""
    angles = np.asarray(angles, dtype=np.float64)
    qx, qy, qz = (quat_from_axis_angle(axis, angles[..., i]) for i, axis in enumerate((_X, _Y, _Z)))
    return quat_mul(quat_mul(qx, qy), qz)


def dof_to_joint_quats(dof: np.ndarray, convention: str = DEFAULT_DOF_CONVENTION) -> np.ndarray:
    """Inverse of `joint_quats_to_dof`: joint rotations (T, 12, 4) from hinge angles (T, 28)."""
    dof = np.atleast_2d(np.asarray(dof, dtype=np.float64))
    out = np.zeros((dof.shape[0], len(JOINT_NAMES), 4))
    for joint, (start, count) in enumerate(zip(DOF_OFFSETS, JOINT_NUM_DOF)):
        if count == 1:
            out[:, joint] = quat_from_axis_angle(_Y, dof[:, start])
        elif convention == "exp_map":
            out[:, joint] = exp_map_to_quat(dof[:, start:start + 3])
        else:
            out[:, joint] = euler_xyz_to_quat(dof[:, start:start + 3])
    return out


def track_to_clip(name: str, track: PoseTrack, fps: float = 30.0,
                  convention: str = DEFAULT_DOF_CONVENTION, ground: bool = True,
                  clean_contacts: bool = True, **meta) -> MotionClip:
    """Resample `track` to `fps`, convert rotations to DoFs, fit them into the joint ranges,
    re-ground (one root height shift for the clip), clean foot contacts and build the clip.

    Contact clean-up (`foot_contact`) needs the "euler_xyz" convention and is skipped otherwise.
    `meta` are further MotionClip fields; `import_info` gets the range-fit report, the grounding
    shift (m, added to the root height), the contact clean-up report, the DoF convention and how
    far (m) the bodies end up from the source pose (exact source pose, grounding shift included)
    and the DoF jumps (> DOF_JUMP_DEG between frames: a 3-DoF joint switching between its two
    Euler solutions where no continuous path inside the joint ranges follows the source).
    """
    from .foot_contact import clean_foot_contacts
    from .joint_limits import limit_dof
    from .kinematic_checks import grounding_shift

    resampled = resample_track(track, fps)
    dof, clamp_report = limit_dof(joint_quats_to_dof(resampled.joint_quat, convention),
                                  resampled.joint_quat, convention)
    qpos = np.concatenate((resampled.root_pos, normalise(resampled.root_quat), dof), axis=-1)
    shift = grounding_shift(qpos, fps) if ground else 0.0
    qpos[:, 2] += shift
    contact_report = None
    if clean_contacts and convention == "euler_xyz":
        qpos, contact_report = clean_foot_contacts(qpos, fps)
    reference = np.concatenate((resampled.root_pos, normalise(resampled.root_quat),
                                joint_quats_to_dof(resampled.joint_quat, "euler_xyz")), axis=-1)
    reference[:, 2] += shift
    deviation = np.linalg.norm(forward_kinematics(qpos)[0] - forward_kinematics(reference)[0], axis=-1)
    steps = np.abs(np.diff(qpos[:, 7:], axis=0))
    jumps = [{"frame": int(t + 1), "dof": DOF_NAMES[d], "step_deg": round(float(np.rad2deg(steps[t, d])), 1)}
             for t, d in zip(*np.nonzero(steps > np.deg2rad(DOF_JUMP_DEG)))]
    info = dict(meta.pop("import_info", {}))
    info.update({"dof_convention": convention, "joint_range_fit": clamp_report,
                 "grounding_shift_m": round(float(shift), 5), "contact_cleanup": contact_report,
                 "dof_jumps": jumps,
                 "body_deviation_from_source_m": {"mean": round(float(deviation.mean()), 5),
                                                  "max": round(float(deviation.max()), 5)}})
    return clip_from_qpos(name, qpos, fps, import_info=info, **meta)
