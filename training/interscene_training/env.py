"""A task on top of the vectorised physics: actions in; observations, rewards, ends and AMP samples out.

One `step` = actions (N, 28) in [-1, 1] -> PD targets (actions.action_to_pd_target) -> one control
step of every env -> features of the new states -> task reward, falls, early finishes, time-outs ->
the discriminator sample of the transition -> automatic reset of the envs that ended (with fresh
kinematics, so no observation is stale after a reset).

Observation (float32, N x (223 + goal)): `features.policy_character_features` then the task's
`goal_features`. AMP sample (float32, N x (K*125 + context)): the K newest discriminator frames,
newest first, then the task's `context_features` (the target object's state) at the newest frame.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from interscene_core.actions import action_to_pd_target
from interscene_core.features import (DISCRIMINATOR_FRAME_SIZE, POLICY_CHARACTER_SIZE,
                                      discriminator_frame, key_body_positions, layout_size,
                                      policy_character_features)
from interscene_core.humanoid import BODY_NAMES, FOOT_BODY_IDS, HEAD_BODY_ID, PhysicsConfig

from .config import EnvConfig
from .tasks.base import Task
from .dwell import DwellStreak
from .vec_env import CharacterBatch, VecPhysics



@dataclass
class StepResult:
    """What one step returns (N envs). Rows of envs that ended hold the *new* episode's obs in
    `obs` and the ended episode's last obs in `final_obs`."""

    obs: np.ndarray  # (N, obs_size) float32
    reward: np.ndarray  # (N,) task reward
    fell: np.ndarray  # (N,) bool: fall, divergence or the task's failure (no bootstrap)
    timed_out: np.ndarray  # (N,) bool: episode length reached (bootstrap)
    finished: np.ndarray  # (N,) bool: task finished early, e.g. IET (bootstrap)
    final_obs: np.ndarray  # (N, obs_size) float32
    amp_obs: np.ndarray  # (N, amp_obs_size) float32, of the transition (before any reset)
    target_distance: np.ndarray  # (N,) m, before any reset
    held: np.ndarray | None = None  # (N,) bool: `task.hold_steps` holding steps in a row end here (None: no measure)

    @property
    def done(self) -> np.ndarray:
        return self.fell | self.timed_out | self.finished


def fall_heights(config: EnvConfig) -> np.ndarray:
    """(15,) height (m) under which each body counts as fallen: -inf for the feet, the head's
    own threshold, `fall_height` for the rest."""
    heights = np.full(len(BODY_NAMES), config.fall_height)
    heights[FOOT_BODY_IDS] = -np.inf
    heights[HEAD_BODY_ID] = config.head_fall_height
    return heights


class TaskEnv:
    """`task` in `config.num_envs` MuJoCo simulations; `eval_mode` turns IET and RSI off."""

    def __init__(self, task: Task, config: EnvConfig, seed: int = 0, eval_mode: bool = False,
                 episode_seconds: float | None = None, physics: PhysicsConfig = PhysicsConfig()):
        self.task = task
        self.config = config
        self.dt = 1.0 / physics.control_hz
        seconds = config.episode_seconds if episode_seconds is None else episode_seconds
        self.episode_steps = int(round(seconds * physics.control_hz))
        task.eval_mode = eval_mode
        task.episode_seconds = seconds
        self.num_envs = n = task.num_envs
        self.physics = VecPhysics(task.pool.models, n, config.num_threads, physics)
        self.rng = np.random.default_rng(seed)
        self.frames = config.disc_frames
        self.obs_size = POLICY_CHARACTER_SIZE + layout_size(task.goal_layout)
        self.context_size = layout_size(task.context_layout)
        self.amp_obs_size = self.frames * DISCRIMINATOR_FRAME_SIZE + self.context_size
        self._fall_heights = fall_heights(config)
        self.episode_step = np.zeros(n, dtype=np.int64)
        self.history = np.zeros((n, self.frames, DISCRIMINATOR_FRAME_SIZE), dtype=np.float32)
        self.batch: CharacterBatch | None = None
        self.obs = np.zeros((n, self.obs_size), dtype=np.float32)
        self.episodes_started = 0
        self._hold = DwellStreak(n, task.hold_steps)  # consecutive `task.holding` steps per env
        self.on_episode_end: Callable[[np.ndarray, np.ndarray], None] | None = None
        """Called by `step` with the ids of the envs whose episode ended and their fell flags, before
        they are reset: their simulations still hold the last state (e.g. to keep fallen states)."""

    def close(self) -> None:
        self.physics.close()

    # -- features -------------------------------------------------------------------------------

    def _observations(self, batch: CharacterBatch, env_ids: np.ndarray) -> np.ndarray:
        character = policy_character_features(batch.root_pos, batch.root_quat, batch.body_pos,
                                              batch.body_quat, batch.body_lin_vel, batch.body_ang_vel)
        goal = self.task.goal_features(batch, env_ids)
        return np.concatenate((character, goal), axis=-1).astype(np.float32)

    @staticmethod
    def _disc_frames(batch: CharacterBatch) -> np.ndarray:
        return discriminator_frame(batch.root_pos, batch.root_quat, batch.root_lin_vel,
                                   batch.root_ang_vel, batch.dof_pos, batch.dof_vel,
                                   key_body_positions(batch.body_pos))

    def _amp_obs(self, batch: CharacterBatch) -> np.ndarray:
        out = np.empty((self.num_envs, self.amp_obs_size), dtype=np.float32)
        stacked = self.frames * DISCRIMINATOR_FRAME_SIZE
        out[:, :stacked] = self.history.reshape(self.num_envs, -1)
        out[:, stacked:] = self.task.context_features(batch, np.arange(self.num_envs))
        return out

    # -- episodes -------------------------------------------------------------------------------

    def reset(self) -> np.ndarray:
        """Start a new episode in every env; returns the observations (N, obs_size)."""
        ids = np.arange(self.num_envs)
        self._reset_envs(ids)
        return self.obs.copy()

    def restart(self, env_ids) -> None:
        """Start new episodes in `env_ids` now (e.g. after a sample was taken from them)."""
        self._reset_envs(np.asarray(env_ids, dtype=np.int64))

    def _reset_envs(self, env_ids: np.ndarray) -> None:
        self._hold.reset(env_ids)
        starts = self.task.sample_starts(env_ids, self.rng)
        self.physics.reset(env_ids, starts.model_index, starts.qpos, starts.qvel, starts.object_pos,
                           starts.object_quat)
        fresh = self.physics.character_batch(env_ids)
        if self.batch is None:
            self.batch = self.physics.character_batch()
        else:
            self.batch.put(env_ids, fresh)
        self.obs[env_ids] = self._observations(fresh, env_ids)
        frame = self._disc_frames(fresh)
        history = np.repeat(frame[:, None, :], self.frames, axis=1)
        if starts.disc_history is not None:
            given = starts.disc_history[:, : self.frames]
            usable = np.isfinite(given).all(axis=(1, 2)) & (given.shape[1] == self.frames)
            history[usable] = given[usable]
        self.history[env_ids] = history
        self.episode_step[env_ids] = 0
        self.episodes_started += len(env_ids)

    def step(self, actions: np.ndarray) -> StepResult:
        prev_root = self.batch.root_pos.copy()
        forces = self.task.root_forces(self.batch)
        self.physics.root_force[:] = 0.0 if forces is None else forces
        forces = self.task.torso_forces(self.batch)
        self.physics.torso_force[:] = 0.0 if forces is None else forces
        torques = self.task.root_torques(self.batch)
        self.physics.root_torque[:] = 0.0 if torques is None else torques
        self.physics.step(action_to_pd_target(actions))
        batch = self.physics.character_batch()
        self.batch = batch
        self.episode_step += 1
        self.task.advance(self.dt)
        all_ids = np.arange(self.num_envs)
        reward = self.task.reward(batch, prev_root, self.dt)
        if self.task.checks_falls:
            fell = (batch.body_pos[..., 2] < self._fall_heights).any(axis=1)
            fell &= self.episode_step > self.config.fall_grace_steps
        else:  # e.g. fall recovery: lying on the floor is where its episodes start
            fell = np.zeros(self.num_envs, dtype=bool)
        fell |= self.task.failed(batch)
        diverged = self.physics.diverged.copy()
        fell |= diverged
        reward = np.where(diverged | ~np.isfinite(reward), 0.0, reward)
        finished = self.task.finished(batch) & ~fell
        holding = self.task.holding(batch)
        held = None if holding is None else self._hold.update(holding & ~fell)
        timed_out = (self.episode_step >= self.episode_steps) & ~fell & ~finished
        self.history[:, 1:] = self.history[:, :-1]
        self.history[:, 0] = self._disc_frames(batch)
        amp_obs = self._amp_obs(batch)
        obs = self._observations(batch, all_ids)
        distance = self.task.target_distance(batch)
        if diverged.any():  # keep NaNs of a diverged simulation out of the learner
            obs[diverged] = 0.0
            amp_obs[diverged] = 0.0
            distance[diverged] = np.inf
        self.obs = obs
        final_obs = obs.copy()
        done = fell | finished | timed_out
        if done.any() and self.on_episode_end is not None:
            ended = np.flatnonzero(done)
            self.on_episode_end(ended, fell[ended])
        if done.any():
            self._reset_envs(np.flatnonzero(done))
        return StepResult(self.obs.copy(), reward, fell, timed_out, finished, final_obs, amp_obs,
                          distance, held)
