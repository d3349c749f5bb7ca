"""The character's kinematic state as plain numpy arrays (no MuJoCo objects inside).

Everything is in the world frame, SI units (m, rad, s), quaternions (w, x, y, z), bodies in
BODY_NAMES order and DoFs in DOF_NAMES order. Unlike MuJoCo's free-joint qvel, `root_ang_vel`
is in the world frame. Body linear velocities are those of each body frame origin (not its COM).

`character_state_from_mjdata` reads a MuJoCo model/data duck-typed (attribute access only), so this
module does not import `mujoco`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from .humanoid import BODY_NAMES, DOF_NAMES, NUM_BODIES, NUM_DOF
from .rotations import cross, quat_conj, quat_rotate


@dataclass
class CharacterState:
    time: float  # simulated time, s
    step: int  # control steps since the last reset
    root_pos: np.ndarray  # (3,) pelvis frame origin, m
    root_quat: np.ndarray  # (4,) pelvis orientation, w, x, y, z
    root_lin_vel: np.ndarray  # (3,) m/s, world
    root_ang_vel: np.ndarray  # (3,) rad/s, world
    dof_pos: np.ndarray  # (28,) rad
    dof_vel: np.ndarray  # (28,) rad/s
    body_pos: np.ndarray  # (15, 3) body frame origins, m
    body_quat: np.ndarray  # (15, 4) w, x, y, z
    body_lin_vel: np.ndarray  # (15, 3) m/s at each body frame origin, world
    body_ang_vel: np.ndarray  # (15, 3) rad/s, world


STATE_ARRAY_SHAPES: dict[str, tuple[int, ...]] = {
    "root_pos": (3,), "root_quat": (4,), "root_lin_vel": (3,), "root_ang_vel": (3,),
    "dof_pos": (NUM_DOF,), "dof_vel": (NUM_DOF,),
    "body_pos": (NUM_BODIES, 3), "body_quat": (NUM_BODIES, 4),
    "body_lin_vel": (NUM_BODIES, 3), "body_ang_vel": (NUM_BODIES, 3),
}


def validate_character_state(state: CharacterState) -> tuple[bool, str]:
    """(ok, reason): every array has its documented shape, all values finite, quaternions unit."""
    problems = []
    for field in fields(state):
        value = getattr(state, field.name)
        if field.name in STATE_ARRAY_SHAPES:
            value = np.asarray(value)
            expected = STATE_ARRAY_SHAPES[field.name]
            if value.shape != expected:
                problems.append(f"{field.name} has shape {value.shape}, expected {expected}")
                continue
        if not np.all(np.isfinite(value)):
            problems.append(f"{field.name} is not finite")
    if not problems:
        norms = np.linalg.norm(np.vstack((state.root_quat, state.body_quat)), axis=-1)
        if np.any(np.abs(norms - 1.0) > 1e-6):
            problems.append("a quaternion is not unit length")
    return (not problems, "; ".join(problems))


@dataclass(frozen=True)
class CharacterIndex:
    """Where the character lives inside a compiled model (body ids, qpos/qvel/ctrl addresses)."""

    body_ids: np.ndarray  # (15,) in BODY_NAMES order
    root_qpos_adr: int
    root_dof_adr: int
    dof_qpos_adr: np.ndarray  # (28,)
    dof_vel_adr: np.ndarray  # (28,)
    actuator_ids: np.ndarray  # (28,)

    @classmethod
    def from_model(cls, model) -> "CharacterIndex":
        """Look the character up by name; raises KeyError if a body, joint or actuator is missing."""
        body_ids = np.array([model.body(name).id for name in BODY_NAMES])
        root = model.joint("root")
        dof_joints = [model.joint(name) for name in DOF_NAMES]
        actuators = np.array([model.actuator(name).id for name in DOF_NAMES])
        return cls(
            body_ids=body_ids,
            root_qpos_adr=int(root.qposadr[0]),
            root_dof_adr=int(root.dofadr[0]),
            dof_qpos_adr=np.array([int(j.qposadr[0]) for j in dof_joints]),
            dof_vel_adr=np.array([int(j.dofadr[0]) for j in dof_joints]),
            actuator_ids=actuators,
        )


def character_state_from_mjdata(model, data, step: int, index: CharacterIndex | None = None) -> CharacterState:
    """Read the character from MuJoCo `data` (vectorised over bodies).

    Requires xpos, xquat, cvel and subtree_com consistent with qpos/qvel, i.e. after mj_forward
    (or mj_kinematics + mj_comPos + mj_comVel). Note that after mj_step they lag one step behind.
    Pass a cached `index` to skip the name look-ups.
    """
    if index is None:
        index = CharacterIndex.from_model(model)
    ids = index.body_ids
    # cvel = [angular, linear] at the subtree COM of each body's kinematic-tree root, world axes.
    ang_vel = data.cvel[ids, :3]
    com_lin_vel = data.cvel[ids, 3:]
    body_pos = data.xpos[ids]  # fancy indexing copies
    offset = body_pos - data.subtree_com[model.body_rootid[ids]]
    lin_vel = com_lin_vel + cross(ang_vel, offset)
    q = index.root_qpos_adr
    v = index.root_dof_adr
    root_quat = data.qpos[q + 3:q + 7].copy()
    return CharacterState(
        time=float(data.time),
        step=int(step),
        root_pos=data.qpos[q:q + 3].copy(),
        root_quat=root_quat,
        root_lin_vel=data.qvel[v:v + 3].copy(),
        root_ang_vel=ang_vel[0].copy(),  # = R(root_quat) · qvel[3:6] (local → world)
        dof_pos=data.qpos[index.dof_qpos_adr],
        dof_vel=data.qvel[index.dof_vel_adr],
        body_pos=body_pos,
        body_quat=data.xquat[ids],
        body_lin_vel=lin_vel,
        body_ang_vel=ang_vel,
    )


def character_qpos_qvel(state: CharacterState) -> tuple[np.ndarray, np.ndarray]:
    """The character's generalised coordinates: qpos (35,) and qvel (34,), MuJoCo layout.

    qvel[3:6] is the root angular velocity in the pelvis' local frame, as MuJoCo's free joint wants.
    """
    qpos = np.concatenate((state.root_pos, state.root_quat, state.dof_pos))
    local_ang_vel = quat_rotate(quat_conj(state.root_quat), state.root_ang_vel)
    qvel = np.concatenate((state.root_lin_vel, local_ang_vel, state.dof_vel))
    return qpos, qvel
