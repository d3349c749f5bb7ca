"""N MuJoCo simulations stepped in lockstep on worker threads (mj_step releases the GIL).

Each environment owns one `MjData`; all models of the pool share one size signature, so an
environment switches objects by switching which model it is stepped with. Models whose data
buffers differ anyway (mesh furniture: MjData's BVH arrays follow the meshes) get a fresh
`MjData` when an environment switches to them (~1 ms; box furniture never needs one). A control step holds
the PD targets for `physics.substeps` mj_step calls, then brings the derived quantities (xpos,
xquat, cvel, subtree_com) up to the new qpos/qvel, so observations are never one substep stale.

States come back as a `CharacterBatch`: world frame, SI units, quaternions (w, x, y, z), bodies
in BODY_NAMES order, DoFs in DOF_NAMES order; body linear velocities are those of the body frame
origins and angular velocities are world frame (as `state.CharacterState`).

Why threads and not `mujoco.rollout`: `bench` measures both in the same run; rollout returns
only qpos/qvel (the body poses and velocities the features need would cost an mj_forward-sized
pass per env in Python afterwards), and on this model it was not faster (docs/training.md).
"""

from __future__ import annotations

import logging
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import mujoco
import numpy as np

from interscene_core.humanoid import NUM_BODIES, NUM_DOF, TORSO_BODY_ID, PhysicsConfig
from interscene_core.rotations import cross

_log = logging.getLogger(__name__)
NQ = 7 + NUM_DOF  # character qpos: root pos (3), root quat (4), 28 hinges
NV = 6 + NUM_DOF  # character qvel: root lin vel (world), root ang vel (pelvis frame), 28 hinges
_BODIES = slice(1, 1 + NUM_BODIES)  # the humanoid is the first body tree after the world
_BAD_STATE_WARNINGS = tuple(int(w) for w in (mujoco.mjtWarning.mjWARN_BADQPOS,
                                             mujoco.mjtWarning.mjWARN_BADQVEL,
                                             mujoco.mjtWarning.mjWARN_BADQACC))
"""MuJoCo resets a simulation itself when its state blows up and counts it in these warnings."""


def route_mujoco_warnings_to_logging() -> None:
    """Send MuJoCo's warnings (e.g. a diverging simulation, which MuJoCo resets and `VecPhysics`
    reports as `diverged`) to Python logging instead of MUJOCO_LOG.TXT in the working directory.
    Process-wide; the entry points (train, eval, bench) call it."""
    mujoco.set_mju_user_warning(lambda message: _log.warning("MuJoCo: %s", message))


@dataclass
class CharacterBatch:
    """Batched character state (n envs); see the module docstring for frames and units."""

    root_pos: np.ndarray  # (n, 3)
    root_quat: np.ndarray  # (n, 4)
    root_lin_vel: np.ndarray  # (n, 3)
    root_ang_vel: np.ndarray  # (n, 3)
    dof_pos: np.ndarray  # (n, 28)
    dof_vel: np.ndarray  # (n, 28)
    body_pos: np.ndarray  # (n, 15, 3)
    body_quat: np.ndarray  # (n, 15, 4)
    body_lin_vel: np.ndarray  # (n, 15, 3)
    body_ang_vel: np.ndarray  # (n, 15, 3)

    def take(self, ids: np.ndarray) -> "CharacterBatch":
        return CharacterBatch(**{k: v[ids] for k, v in self.__dict__.items()})

    def put(self, ids: np.ndarray, other: "CharacterBatch") -> None:
        for k, v in self.__dict__.items():
            v[ids] = getattr(other, k)


class VecPhysics:
    """The simulations. Not thread-safe itself: call it from one thread."""

    def __init__(self, models: tuple[mujoco.MjModel, ...], num_envs: int, num_threads: int = 1,
                 physics: PhysicsConfig = PhysicsConfig()):
        if not models:
            raise ValueError("need at least one model")
        signature = _size_signature(models[0])
        for i, m in enumerate(models):
            if _size_signature(m) != signature:
                raise ValueError(f"model {i} differs in size from model 0; pools must share one")
            if m.nq != NQ or m.nv != NV or m.nu != NUM_DOF:
                raise ValueError(f"model {i}: expected only the character's joints (nq={NQ})")
        self.models = models
        self.physics = physics
        self.num_envs = num_envs
        self.datas = [mujoco.MjData(models[0]) for _ in range(num_envs)]
        self._data_signatures = [_data_signature(m) for m in models]
        self._env_data_signature = [self._data_signatures[0]] * num_envs
        self._views = [_DataViews(d) for d in self.datas]
        self.model_index = np.zeros(num_envs, dtype=np.int64)
        self.ctrl = np.zeros((num_envs, NUM_DOF))
        self.root_force = np.zeros((num_envs, 3))  # N, world frame, on the pelvis's centre of mass
        self.torso_force = np.zeros((num_envs, 3))  # N, world frame, on the torso's centre of mass
        self.root_torque = np.zeros((num_envs, 3))  # N m, world frame, on the pelvis
        self.diverged = np.zeros(num_envs, dtype=bool)
        self._qpos = np.zeros((num_envs, NQ))
        self._qvel = np.zeros((num_envs, NV))
        self._xpos = np.zeros((num_envs, NUM_BODIES, 3))
        self._xquat = np.zeros((num_envs, NUM_BODIES, 4))
        self._cvel = np.zeros((num_envs, NUM_BODIES, 6))
        self._com = np.zeros((num_envs, 3))
        self.num_threads = max(1, min(num_threads, num_envs))
        bounds = np.linspace(0, num_envs, self.num_threads + 1).astype(int)
        self._chunks = [range(a, b) for a, b in zip(bounds[:-1], bounds[1:])]
        self._pool = ThreadPoolExecutor(self.num_threads) if self.num_threads > 1 else None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown()
            self._pool = None

    # -- stepping -------------------------------------------------------------------------------

    def _step_chunk(self, envs: range) -> None:
        # mj_step releases the GIL (the threads run in parallel); mj_step1/mj_step2 and the
        # kinematics functions do not, so each control step is `substeps` full mj_step calls and
        # then the cheap position/velocity pass (~2 % of the step) that brings xpos, xquat, cvel
        # and subtree_com up to the new qpos/qvel.
        substeps = self.physics.substeps
        models, model_index, datas, views = self.models, self.model_index, self.datas, self._views
        for i in envs:
            model, data = models[model_index[i]], datas[i]
            view = views[i]
            view.ctrl[:] = self.ctrl[i]
            view.root_force[:] = self.root_force[i]
            view.torso_force[:] = self.torso_force[i]
            view.root_torque[:] = self.root_torque[i]
            for _ in range(substeps):
                mujoco.mj_step(model, data)
            mujoco.mj_kinematics(model, data)
            mujoco.mj_comPos(model, data)
            mujoco.mj_comVel(model, data)
            self._read(i, view)
            bad_qpos, bad_qvel, bad_qacc = view.bad_state
            if bad_qpos.number or bad_qvel.number or bad_qacc.number:
                self.diverged[i] = True

    def _read(self, i: int, view: "_DataViews") -> None:
        self._qpos[i] = view.qpos
        self._qvel[i] = view.qvel
        self._xpos[i] = view.xpos
        self._xquat[i] = view.xquat
        self._cvel[i] = view.cvel
        self._com[i] = view.com

    def step(self, pd_targets: np.ndarray) -> None:
        """One control step of every env with PD targets (num_envs, 28) in rad and the forces in
        `root_force` and `torso_force` (num_envs, 3 each; N, world frame, zero unless set) on the
        pelvis's and the torso's centres of mass, and `root_torque` (num_envs, 3; N m, world frame)
        on the pelvis."""
        np.copyto(self.ctrl, pd_targets)
        if self._pool is None:
            self._step_chunk(self._chunks[0])
        else:
            for future in [self._pool.submit(self._step_chunk, c) for c in self._chunks]:
                future.result()
        bad = ~np.isfinite(self._qpos).all(axis=1) | ~np.isfinite(self._qvel).all(axis=1)
        self.diverged |= bad

    # -- resets ---------------------------------------------------------------------------------

    def reset(self, env_ids: np.ndarray, model_index: np.ndarray, qpos: np.ndarray, qvel: np.ndarray,
              object_pos: np.ndarray, object_quat: np.ndarray) -> None:
        """Reset envs to character qpos (n, 35) / qvel (n, 34) (MuJoCo layout: root angular
        velocity in the pelvis frame) with the object of pool `model_index` (n,) at object_pos
        (n, 3), object_quat (n, 4); PD targets start at the reset joint angles."""
        for k, i in enumerate(np.asarray(env_ids)):
            self.model_index[i] = model_index[k]
            model = self.models[model_index[k]]
            signature = self._data_signatures[model_index[k]]
            if signature != self._env_data_signature[i]:
                self.datas[i] = mujoco.MjData(model)
                self._views[i] = _DataViews(self.datas[i])
                self._env_data_signature[i] = signature
            data = self.datas[i]
            mujoco.mj_resetData(model, data)
            data.qpos[:] = qpos[k]
            data.qvel[:] = qvel[k]
            data.mocap_pos[0] = object_pos[k]
            data.mocap_quat[0] = object_quat[k]
            mujoco.mj_forward(model, data)
            self._read(i, self._views[i])
            self.ctrl[i] = qpos[k][7:]
            self.diverged[i] = False

    # -- state ----------------------------------------------------------------------------------

    def character_batch(self, env_ids: np.ndarray | None = None) -> CharacterBatch:
        """The characters' state (copies) after the last step or reset."""
        ids = slice(None) if env_ids is None else env_ids
        xpos, cvel = self._xpos[ids], self._cvel[ids]
        ang, com_lin = cvel[..., :3], cvel[..., 3:]
        lin = com_lin + cross(ang, xpos - self._com[ids][:, None, :])
        qpos, qvel = self._qpos[ids], self._qvel[ids]
        return CharacterBatch(
            root_pos=qpos[:, 0:3].copy(), root_quat=qpos[:, 3:7].copy(),
            root_lin_vel=qvel[:, 0:3].copy(), root_ang_vel=ang[:, 0].copy(),
            dof_pos=qpos[:, 7:].copy(), dof_vel=qvel[:, 6:].copy(),
            body_pos=xpos.copy(), body_quat=self._xquat[ids].copy(),
            body_lin_vel=lin, body_ang_vel=ang.copy(),
        )


class _DataViews:
    """Numpy views into one MjData, made once (attribute access on MjData builds a new view)."""

    def __init__(self, data: mujoco.MjData):
        self.ctrl = data.ctrl
        self.root_force = data.xfrc_applied[1, :3]
        self.torso_force = data.xfrc_applied[1 + TORSO_BODY_ID, :3]
        self.root_torque = data.xfrc_applied[1, 3:]
        self.qpos = data.qpos
        self.qvel = data.qvel
        self.xpos = data.xpos[_BODIES]
        self.xquat = data.xquat[_BODIES]
        self.cvel = data.cvel[_BODIES]
        self.com = data.subtree_com[1]
        self.bad_state = [data.warning[w] for w in _BAD_STATE_WARNINGS]


def _data_signature(model: mujoco.MjModel) -> tuple[int, ...]:
    """Every size of the model (n*): two models with equal signatures can share one MjData."""
    return tuple(getattr(model, name) for name in sorted(dir(model))
                 if name.startswith("n") and isinstance(getattr(model, name), int))


def _size_signature(model: mujoco.MjModel) -> tuple[int, ...]:
    return (model.nq, model.nv, model.nu, model.nbody, model.ngeom, model.nmocap, model.njnt,
            model.nconmax if hasattr(model, "nconmax") else 0)
