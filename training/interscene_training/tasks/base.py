"""The small task interface the environment calls, and the task registry.

A task owns its object pool and its per-environment goal (world frame, m; quaternions w, x, y, z)
and answers five questions for a batch of characters: where episodes start (`sample_starts`),
what the policy sees of the goal (`goal_features`), what the discriminator sees of the scene
(`context_features`), the task reward (`reward`), whether an episode is finished early
(`finished`, e.g. interaction early termination) and whether it failed without falling (`failed`,
ended like a fall, e.g. a character that lost its trajectory). Falls and time-outs are generic and
live in the environment, which also calls `advance` once per control step (task clocks) and sets
`eval_mode` and `episode_seconds`; a task that starts on the floor sets `checks_falls = False` and
the environment skips its fall check. Every location task also reports `target_distance` (root to target, m), which the
evaluation protocol turns into success, execution time and error.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable

import numpy as np

from interscene_core.features import Layout
from interscene_core.humanoid import SPAWN_HEIGHT
from interscene_core.rotations import quat_mul, quat_rotate

from ..object_pool import ObjectPool, object_to_world, yaw_to_quat
from ..vec_env import NQ, NV, CharacterBatch


@dataclass
class EpisodeStarts:
    """Initial states of n environments (world frame; qvel in MuJoCo's layout, see vec_env)."""

    model_index: np.ndarray  # (n,) pool model of each env
    qpos: np.ndarray  # (n, 35)
    qvel: np.ndarray  # (n, 34)
    object_pos: np.ndarray  # (n, 3)
    object_quat: np.ndarray  # (n, 4)
    disc_history: np.ndarray | None = None  # (n, K, 125) newest first, from a reference clip


def standing_starts(xy: np.ndarray, yaw: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """qpos (n, 35), qvel (n, 34) of the default pose (all hinges 0) standing at xy (n, 2), yaw (n,)."""
    n = len(yaw)
    qpos = np.zeros((n, NQ))
    qpos[:, 0:2] = xy
    qpos[:, 2] = SPAWN_HEIGHT
    qpos[:, 3:7] = yaw_to_quat(yaw)
    return qpos, np.zeros((n, NV))


def turned_about_origin(qpos: np.ndarray, qvel: np.ndarray, yaw: np.ndarray):
    """Copies of character states qpos (n, 35), qvel (n, 34) turned by `yaw` (n,, rad) about the
    world z axis through the origin (root position, orientation and linear velocity; the angular
    velocity is in the pelvis frame and stays), and the turn as quaternions (n, 4) (w, x, y, z)."""
    turn = yaw_to_quat(yaw)
    qpos, qvel = qpos.copy(), qvel.copy()
    qpos[:, 0:3] = quat_rotate(turn, qpos[:, 0:3])
    qpos[:, 3:7] = quat_mul(turn, qpos[:, 3:7])
    qvel[:, 0:3] = quat_rotate(turn, qvel[:, 0:3])
    return qpos, qvel, turn


def draw_rows(size: int, n: int, rng: np.random.Generator, eval_mode: bool) -> np.ndarray:
    """(n,) rows of a start database of `size`: uniform with replacement in training; in
    evaluation, consecutive permutations of the whole database, so n trials use min(n, size)
    distinct states."""
    if not eval_mode:
        return rng.integers(0, size, n)
    return np.concatenate([rng.permutation(size) for _ in range(-(-n // size))])[:n]


def merge_starts(n: int, parts) -> EpisodeStarts:
    """Interleave the EpisodeStarts of disjoint masks `parts` [(mask (n,), starts)] back into env
    order; rows without a discriminator history get NaN where another part has one."""
    first = parts[0][1]
    out = {}
    for name in ("model_index", "qpos", "qvel", "object_pos", "object_quat"):
        value = getattr(first, name)
        out[name] = np.zeros((n,) + value.shape[1:], dtype=value.dtype)
    histories = [p.disc_history for _, p in parts if p.disc_history is not None]
    history = None if not histories else np.full((n,) + histories[0].shape[1:], np.nan)
    for mask, starts in parts:
        for name in out:
            out[name][mask] = getattr(starts, name)
        if history is not None and starts.disc_history is not None:
            history[mask] = starts.disc_history
    return EpisodeStarts(**out, disc_history=history)


class Task(ABC):
    """Base class of a training task for `num_envs` environments (see the module docstring)."""

    name: str = ""
    goal_layout: Layout = ()
    context_layout: Layout = ()
    checks_falls: bool = True  # False: the environment's fall rule does not end this task's episodes

    def __init__(self, num_envs: int):
        self.num_envs = num_envs
        self.eval_mode = False
        self.episode_seconds = 10.0  # set by the environment before the first reset
        # What each env's current episode started from (e.g. "ring", "approach", "rsi_seated"),
        # set by tasks that mix start distributions; "" = not broken down.
        self.start_kind = np.full(num_envs, "", dtype=object)

    @property
    @abstractmethod
    def pool(self) -> ObjectPool:
        """The models the environments run (one size signature)."""

    @abstractmethod
    def sample_starts(self, env_ids: np.ndarray, rng: np.random.Generator) -> EpisodeStarts:
        """New episodes for `env_ids`; the task also draws and keeps their goals."""

    @abstractmethod
    def goal_features(self, batch: CharacterBatch, env_ids: np.ndarray) -> np.ndarray:
        """(n, goal size) for the characters `batch` of environments `env_ids`."""

    def root_forces(self, batch: CharacterBatch) -> np.ndarray | None:
        """(n, 3) world-frame forces (N) on the pelvis's centre of mass during the next control
        step, from the current states `batch`; None (the default) for none. Training aids only
        (e.g. `assist.py`): a task returns None in eval mode."""
        return None

    def torso_forces(self, batch: CharacterBatch) -> np.ndarray | None:
        """As `root_forces`, on the torso's centre of mass (e.g. `lie_assist.py`); None by default."""
        return None

    def root_torques(self, batch: CharacterBatch) -> np.ndarray | None:
        """(num_envs, 3) N m, world frame: a torque on the pelvis during the next control step
        (training help, e.g. `clip_stabiliser.py`), or None for none (the default)."""
        return None

    def advance(self, dt: float) -> None:
        """One control step of `dt` s has passed in every env (called after the physics, before
        `reward`); nothing by default."""

    def observe_episodes(self, summary: dict[str, float]) -> dict[str, float]:
        """Called once per training iteration with the episode summary (`EpisodeStats.summary`);
        a task with a curriculum adapts its starts here. Returns scalars to log."""
        return {}

    def curriculum_state(self) -> dict:
        """JSON-able curriculum state saved with training checkpoints ({}: none)."""
        return {}

    def restore_curriculum_state(self, state: dict) -> None:
        """Restore what `curriculum_state` returned (from a checkpoint of this run)."""

    def context_features(self, batch: CharacterBatch, env_ids: np.ndarray) -> np.ndarray:
        """(n, context size) scene state for the discriminator; none by default."""
        return np.zeros((len(env_ids), 0))

    @abstractmethod
    def reward(self, batch: CharacterBatch, prev_root_pos: np.ndarray, dt: float) -> np.ndarray:
        """(num_envs,) task reward after a control step of `dt` s from `prev_root_pos` (N, 3)."""

    def finished(self, batch: CharacterBatch) -> np.ndarray:
        """(num_envs,) episodes that ended successfully early (bootstrapped like time-outs)."""
        return np.zeros(self.num_envs, dtype=bool)

    def failed(self, batch: CharacterBatch) -> np.ndarray:
        """(num_envs,) episodes that failed without a fall; they end like falls (no bootstrap)."""
        return np.zeros(self.num_envs, dtype=bool)

    hold_steps: int = 30
    """Consecutive `holding` steps that make an episode *held* (1 s at 30 Hz, the scheduler's dwell)."""

    def holding(self, batch: CharacterBatch) -> np.ndarray | None:
        """(num_envs,) bool: the step counts towards a held success (e.g. upright within the success
        radius), or None where the task has no such measure. The environment counts streaks of
        `hold_steps` such steps without a break and a fall (`StepResult.held`)."""
        return None

    @abstractmethod
    def target_distance(self, batch: CharacterBatch) -> np.ndarray:
        """(num_envs,) distance (m) from the root to the goal's target point."""

    @property
    def success_radius(self) -> float:
        """Root-target distance (m) that counts as success in evaluation."""
        return 0.2

    @property
    def upright_head_height(self) -> float | None:
        """Get-up tasks: the lowest head height (m, body origin) at which a success also counts as
        *upright* in evaluation (the root near the target is not enough: a character can reach it
        arched against the backrest); None where it does not apply."""
        return None

    def lying_head_limit(self) -> np.ndarray | None:
        """Lying tasks: (num_envs,) the highest head height (m, body origin) at which a success
        also counts as *lying* in evaluation (sitting at the lie target is not lying); None where
        it does not apply."""
        return None


class TargetWithIET:
    """Mixin for tasks with a per-environment root target ``self.target`` (n, 3) and interaction
    early termination: ``self.iet_count`` (n,) counts the steps with the root within
    ``config.iet_radius`` (cumulative, reset by the task at each start) and the episode ends as
    finished at ``config.iet_steps`` (0 = off; always off in evaluation)."""

    def _allocate_object_goals(self, n: int) -> None:
        """Per-env arrays of an object task: object index, position (3), yaw, bbox corners (8, 3),
        facing (2), root target (3) and the IET count."""
        self.object_index = np.zeros(n, dtype=np.int64)
        self.object_pos = np.zeros((n, 3))
        self.object_yaw = np.zeros(n)
        self.bbox = np.zeros((n, 8, 3))
        self.facing = np.zeros((n, 2))
        self.target = np.zeros((n, 3))
        self.iet_count = np.zeros(n, dtype=np.int64)

    def _place_objects(self, env_ids, index, position, yaw) -> None:
        """Pool objects `index` (n,) at world `position` (n, 3) with `yaw` (n,, rad) for env_ids:
        their bbox corners and facing in the world frame; the IET counts restart. The task sets
        the targets."""
        self.object_index[env_ids] = index
        self.object_pos[env_ids] = position
        self.object_yaw[env_ids] = yaw
        self.bbox[env_ids] = object_to_world(self.pool.bbox_corners[index], position, yaw)
        self.facing[env_ids] = np.stack((np.cos(yaw), np.sin(yaw)), axis=-1)
        self.iet_count[env_ids] = 0

    def target_distance(self, batch: CharacterBatch) -> np.ndarray:
        return np.linalg.norm(self.target - batch.root_pos, axis=-1)

    @property
    def success_radius(self) -> float:
        return self.config.iet_radius

    def iet_inside(self, batch: CharacterBatch) -> np.ndarray:
        """(n,) steps that count towards IET: the root within ``config.iet_radius`` of the target."""
        return self.target_distance(batch) < self.config.iet_radius

    def finished(self, batch: CharacterBatch) -> np.ndarray:
        self.iet_count += self.iet_inside(batch)
        if self.eval_mode or self.config.iet_steps <= 0:
            return np.zeros(self.num_envs, dtype=bool)
        return self.iet_count >= self.config.iet_steps


TaskFactory = Callable[..., Task]
_TASKS: dict[str, TaskFactory] = {}
_NO_OBJECT_CONTEXT: set[str] = set()


def register_task(name: str, factory: TaskFactory, object_context: bool = True) -> None:
    """Register `factory(config: TrainConfig, num_envs, split, demos) -> Task` under `name`;
    `object_context=False` declares a task whose discriminator sees no object state (its demos
    are loaded without object conditioning)."""
    if name in _TASKS:
        raise ValueError(f"task '{name}' is already registered")
    _TASKS[name] = factory
    if not object_context:
        _NO_OBJECT_CONTEXT.add(name)


def has_object_context(name: str) -> bool:
    """Whether task `name` conditions its discriminator on an object's state."""
    return name not in _NO_OBJECT_CONTEXT


def available_tasks() -> tuple[str, ...]:
    return tuple(sorted(_TASKS))


def make_task(name: str, config, num_envs: int, split: str = "train", demos=None) -> Task:
    """The task `name`; ValueError naming the known tasks for an unknown one."""
    if name not in _TASKS:
        raise ValueError(f"unknown task '{name}'; known tasks: {', '.join(available_tasks())}")
    return _TASKS[name](config, num_envs, split, demos)
