"""The simulation core: one MuJoCo model + data driven by PD targets at the control rate.

The model must contain the humanoid from `humanoid.add_humanoid` (any static scene around it).
Units are SI; PD targets are hinge angles in radians, DOF_NAMES order; states are world frame with
quaternions (w, x, y, z) (see `state.CharacterState`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from .actions import clamp_to_joint_ranges, validate_pd_targets
from .humanoid import MUJOCO_INTEGRATORS, PhysicsConfig
from .state import CharacterIndex, CharacterState, character_state_from_mjdata

START_KEYFRAME = "start"
_DIVERGENCE_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
    mujoco.mjtWarning.mjWARN_CONTACTFULL,
    mujoco.mjtWarning.mjWARN_CNSTRFULL,
)


class Simulator:
    """Owns the MjData; advances `physics.substeps` physics steps per control step.

    The physics config is the source of truth: its timestep and integrator are written into
    `model.opt` at construction.
    """

    def __init__(self, model: mujoco.MjModel, physics: PhysicsConfig = PhysicsConfig()):
        self._model = model
        self._physics = physics
        model.opt.timestep = physics.timestep
        model.opt.integrator = getattr(mujoco.mjtIntegrator, MUJOCO_INTEGRATORS[physics.integrator])
        self._data = mujoco.MjData(model)
        self._index = CharacterIndex.from_model(model)
        self._start_key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, START_KEYFRAME)
        self._pd_targets = np.zeros(len(self._index.actuator_ids))
        self._step_count = 0
        self._derived_fresh = False
        self._last_reset_reason = ""
        self.reset()

    @property
    def model(self) -> mujoco.MjModel:
        return self._model

    @property
    def data(self) -> mujoco.MjData:
        """The live MjData (for renderers); do not step it behind the simulator's back."""
        return self._data

    @property
    def physics(self) -> PhysicsConfig:
        return self._physics

    @property
    def index(self) -> CharacterIndex:
        return self._index

    @property
    def time(self) -> float:
        """Simulated time since the last reset, s."""
        return float(self._data.time)

    @property
    def step_count(self) -> int:
        """Control steps since the last reset."""
        return self._step_count

    @property
    def pd_targets(self) -> np.ndarray:
        """The PD targets (rad) applied on the next control step (a copy)."""
        return self._pd_targets.copy()

    @property
    def last_reset_reason(self) -> str:
        return self._last_reset_reason

    def reset(self, qpos: np.ndarray | None = None, qvel: np.ndarray | None = None,
              reason: str = "requested") -> None:
        """Reset to `qpos` (model.nq) / `qvel` (model.nv), or to the keyframe "start" if the model
        has one, else to qpos0 (the standing pose at SPAWN_HEIGHT). Velocities default to zero.

        qvel uses MuJoCo's convention (free-joint angular velocity in the pelvis frame). The PD
        targets become the reset pose's joint angles, clamped to the joint ranges.
        """
        model, data = self._model, self._data
        if self._start_key >= 0:
            mujoco.mj_resetDataKeyframe(model, data, self._start_key)
        else:
            mujoco.mj_resetData(model, data)
        if qpos is not None:
            data.qpos[:] = _checked_vector(qpos, model.nq, "qpos")
        if qvel is not None:
            data.qvel[:] = _checked_vector(qvel, model.nv, "qvel")
        mujoco.mj_forward(model, data)
        self._pd_targets = clamp_to_joint_ranges(data.qpos[self._index.dof_qpos_adr])
        self._step_count = 0
        self._derived_fresh = True
        self._last_reset_reason = reason

    def set_pd_targets(self, targets) -> tuple[bool, str]:
        """Validate and keep `targets` (28 rad); rejected targets leave the previous ones in force.

        Returns (ok, reason) from `validate_pd_targets` (reason is a clamping note when ok).
        """
        ok, clamped, reason = validate_pd_targets(targets)
        if ok:
            self._pd_targets = clamped
        return ok, reason

    def step_control(self) -> None:
        """Advance one control step: `substeps` mj_step calls holding the current PD targets."""
        model, data = self._model, self._data
        data.ctrl[self._index.actuator_ids] = self._pd_targets
        for _ in range(self._physics.substeps):
            mujoco.mj_step(model, data)
        self._step_count += 1
        self._derived_fresh = False

    def state(self) -> CharacterState:
        """The character's state after the last step (derived quantities are recomputed lazily)."""
        if not self._derived_fresh:
            # After mj_step, xpos/cvel describe the start of the step; bring them up to qpos/qvel.
            mujoco.mj_kinematics(self._model, self._data)
            mujoco.mj_comPos(self._model, self._data)
            mujoco.mj_comVel(self._model, self._data)
            self._derived_fresh = True
        return character_state_from_mjdata(self._model, self._data, self._step_count, self._index)

    def divergence_reason(self) -> str:
        """"" if the simulation looks sane, else why not (non-finite state or MuJoCo warnings).

        MuJoCo resets the data itself on a bad acceleration; its warning counter still reports it.
        """
        data = self._data
        for name in ("qpos", "qvel", "qacc"):
            if not np.all(np.isfinite(getattr(data, name))):
                return f"non-finite {name}"
        for warning in _DIVERGENCE_WARNINGS:
            stat = data.warning[int(warning)]
            if stat.number > 0:
                return f"MuJoCo warning {warning.name} x{stat.number} (info {stat.lastinfo})"
        return ""

    def diverged(self) -> bool:
        return bool(self.divergence_reason())

    def reset_if_diverged(self) -> str:
        """Reset to the default pose if diverged; returns the reason ("" when nothing was done)."""
        reason = self.divergence_reason()
        if reason:
            self.reset(reason=f"diverged: {reason}")
        return reason


def _checked_vector(values, size: int, name: str) -> np.ndarray:
    vector = np.asarray(values, dtype=np.float64)
    if vector.shape != (size,):
        raise ValueError(f"{name} must have shape ({size},), got {vector.shape}")
    if not np.all(np.isfinite(vector)):
        raise ValueError(f"{name} must be finite")
    return vector
