"""One reference motion clip of our humanoid: arrays + metadata, and how they are derived.

Frames and units: world frame, +z up, metres, radians, seconds; quaternions (w, x, y, z);
DoFs in `humanoid.DOF_NAMES` order (the model's qpos[7:35]); bodies in `humanoid.BODY_NAMES` order.
Frame i is at time i / fps. Velocities are finite differences of the stored positions (central
differences inside the clip, one-sided at its two ends); `root_ang_vel` is world-frame (not MuJoCo's
local free-joint convention). `body_pos`/`body_quat` are body frame origins/orientations from MuJoCo
forward kinematics of our humanoid at each frame's qpos, so they match what the simulator shows.

On disk a clip is `<name>.npz` (the arrays) + `<name>.json` (the metadata); see
docs/motion-clips.md. `load_clip` validates both and names the file and the problem on failure.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numpy as np

from ..humanoid import NUM_BODIES, NUM_DOF
from ..rotations import normalise, quat_conj, quat_mul, quat_rotate, quat_to_exp_map

CLIP_KINDS = ("locomotion", "idle", "sit", "getup", "lie", "getup_lying", "getup_floor", "other")
"""Allowed `MotionClip.kind` values: sit = stand → seated, getup = seated → standing, lie = stand →
lying on furniture, getup_lying = lying on furniture → standing, getup_floor = lying on the floor →
standing."""

ARRAY_SHAPES: dict[str, tuple[int, ...]] = {  # per-frame shape of every array field
    "root_pos": (3,), "root_quat": (4,), "dof_pos": (NUM_DOF,), "dof_vel": (NUM_DOF,),
    "root_lin_vel": (3,), "root_ang_vel": (3,), "body_pos": (NUM_BODIES, 3),
    "body_quat": (NUM_BODIES, 4),
}


@dataclass(frozen=True)
class InteractionObject:
    """The object a clip interacts with, placed in the character's start frame.

    The start frame has its origin on the floor below the root at frame 0 and its +x axis along
    the root's heading at frame 0 (+z up). (x, y) in m and yaw in rad give the object's own frame
    (its front faces its +x) in that start frame. `dimensions` are in metres, e.g. width, depth,
    height, seat_height.
    """

    category: str
    dimensions: dict[str, float]
    x: float
    y: float
    yaw: float


@dataclass
class MotionClip:
    """A clip: per-frame arrays (leading axis = frame, T frames) plus metadata.

    `annotations` maps a label (e.g. "seated") to a half-open frame range (start, stop).
    `import_info` is free-form provenance (clamp counts, grounding shift, source frame rate).
    """

    name: str
    fps: float
    root_pos: np.ndarray  # (T, 3) m, world
    root_quat: np.ndarray  # (T, 4) w, x, y, z, world
    dof_pos: np.ndarray  # (T, 28) rad
    dof_vel: np.ndarray  # (T, 28) rad/s
    root_lin_vel: np.ndarray  # (T, 3) m/s, world
    root_ang_vel: np.ndarray  # (T, 3) rad/s, world
    body_pos: np.ndarray  # (T, 15, 3) m, world
    body_quat: np.ndarray  # (T, 15, 4) w, x, y, z, world
    kind: str = "locomotion"
    loop: bool = False
    source: str = ""
    licence: str = ""
    credit: str = ""
    interaction: InteractionObject | None = None
    annotations: dict[str, tuple[int, int]] = field(default_factory=dict)
    import_info: dict = field(default_factory=dict)

    @property
    def num_frames(self) -> int:
        return int(self.root_pos.shape[0])

    @property
    def duration(self) -> float:
        """Time of the last frame, s (a 1-frame clip lasts 0 s)."""
        return (self.num_frames - 1) / self.fps

    @property
    def qpos(self) -> np.ndarray:
        """(T, 35) MuJoCo layout: root position, root quaternion (w, x, y, z), 28 DoFs."""
        return np.concatenate((self.root_pos, self.root_quat, self.dof_pos), axis=-1)

    @property
    def qvel(self) -> np.ndarray:
        """(T, 34) MuJoCo layout; the root angular velocity is rotated into the pelvis frame."""
        local_ang_vel = quat_rotate(quat_conj(self.root_quat), self.root_ang_vel)
        return np.concatenate((self.root_lin_vel, local_ang_vel, self.dof_vel), axis=-1)


def finite_difference(values: np.ndarray, fps: float) -> np.ndarray:
    """d/dt of per-frame `values` (T, ...): central inside, one-sided at both ends, 0 if T == 1."""
    values = np.asarray(values, dtype=np.float64)
    out = np.zeros_like(values)
    if len(values) < 2:
        return out
    out[1:-1] = (values[2:] - values[:-2]) * (0.5 * fps)
    out[0] = (values[1] - values[0]) * fps
    out[-1] = (values[-1] - values[-2]) * fps
    return out


def angular_velocity_world(quats: np.ndarray, fps: float) -> np.ndarray:
    """World-frame angular velocity (T, 3) rad/s of orientations (T, 4) w, x, y, z.

    Uses q(t+h) = exp(ω h) ⊗ q(t): ω = log(q_next ⊗ q_prev*) / Δt with the same stencil as
    `finite_difference`, so a constant rotation rate is recovered exactly.
    """
    quats = normalise(np.asarray(quats, dtype=np.float64))
    out = np.zeros(quats.shape[:-1] + (3,))
    if len(quats) < 2:
        return out
    out[1:-1] = quat_to_exp_map(quat_mul(quats[2:], quat_conj(quats[:-2]))) * (0.5 * fps)
    out[0] = quat_to_exp_map(quat_mul(quats[1], quat_conj(quats[0]))) * fps
    out[-1] = quat_to_exp_map(quat_mul(quats[-1], quat_conj(quats[-2]))) * fps
    return out


@functools.lru_cache(maxsize=1)
def _fk_model():
    import mujoco

    from ..humanoid import BODY_NAMES, build_humanoid_model

    model = build_humanoid_model(floor=False)
    body_ids = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, n) for n in BODY_NAMES])
    return model, body_ids


def forward_kinematics(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Body origins (T, 15, 3) m and orientations (T, 15, 4) w, x, y, z for qpos (T, 35).

    MuJoCo's own kinematics of our humanoid (`mj_kinematics`), bodies in BODY_NAMES order.
    """
    import mujoco

    model, body_ids = _fk_model()
    data = mujoco.MjData(model)
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    if qpos.shape[1] != model.nq:
        raise ValueError(f"qpos has {qpos.shape[1]} columns, the humanoid has nq = {model.nq}")
    body_pos = np.empty((len(qpos), len(body_ids), 3))
    body_quat = np.empty((len(qpos), len(body_ids), 4))
    for t, frame in enumerate(qpos):
        data.qpos[:] = frame
        mujoco.mj_kinematics(model, data)
        body_pos[t] = data.xpos[body_ids]
        body_quat[t] = data.xquat[body_ids]
    return body_pos, body_quat


def clip_from_qpos(name: str, qpos: np.ndarray, fps: float, **meta) -> MotionClip:
    """Build a clip from generalised coordinates qpos (T, 35) (MuJoCo layout) sampled at `fps`.

    Root quaternions are normalised and made sign-continuous (q and -q are the same rotation);
    velocities and forward kinematics are computed here. `meta` are the remaining `MotionClip`
    fields (kind, loop, source, licence, credit, interaction, annotations, import_info).
    """
    qpos = np.atleast_2d(np.asarray(qpos, dtype=np.float64))
    if qpos.ndim != 2 or qpos.shape[1] != 7 + NUM_DOF:
        raise ValueError(f"clip {name!r}: qpos must be (T, {7 + NUM_DOF}), got {qpos.shape}")
    if not fps > 0:
        raise ValueError(f"clip {name!r}: fps must be > 0, got {fps}")
    root_quat = normalise(qpos[:, 3:7])
    # Flip signs so consecutive quaternions lie in the same hemisphere (slerp takes the short way).
    flips = np.cumsum(np.sum(root_quat[1:] * root_quat[:-1], axis=-1) < 0) % 2
    root_quat[1:] *= np.where(flips == 1, -1.0, 1.0)[:, None]
    qpos = np.concatenate((qpos[:, :3], root_quat, qpos[:, 7:]), axis=-1)
    body_pos, body_quat = forward_kinematics(qpos)
    return MotionClip(
        name=name, fps=float(fps),
        root_pos=qpos[:, :3].copy(), root_quat=root_quat, dof_pos=qpos[:, 7:].copy(),
        dof_vel=finite_difference(qpos[:, 7:], fps),
        root_lin_vel=finite_difference(qpos[:, :3], fps),
        root_ang_vel=angular_velocity_world(root_quat, fps),
        body_pos=body_pos, body_quat=body_quat, **meta,
    )
