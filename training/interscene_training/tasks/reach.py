"""A small location task: move the root to a 3D point near the start (tests and smoke runs).

No furniture. The character starts standing at the origin with a random yaw; the target lies
`min_offset`..`max_offset` m away horizontally in a random direction, at a height between
`min_height` and `max_height` (so reaching it means stepping, leaning or crouching). Reward
exp(-10 |target - root|^2), the sit task's near term. Goal features: target minus root in the
heading frame (3), registered as the observation layout of skill "reach".
"""

from __future__ import annotations

import numpy as np

from interscene_core.features import (OBSERVATION_LAYOUTS, POLICY_CHARACTER_LAYOUT, FeatureSlice,
                                      HeadingFrame, register_observation_layout)

from ..config import ReachTaskConfig
from ..object_pool import ObjectPool, empty_pool
from ..vec_env import CharacterBatch
from .base import EpisodeStarts, Task, register_task, standing_starts

REACH_GOAL_LAYOUT = (FeatureSlice("reach_target", 3, "target minus root, heading frame (m)"),)
if "reach" not in OBSERVATION_LAYOUTS:
    register_observation_layout("reach", POLICY_CHARACTER_LAYOUT + REACH_GOAL_LAYOUT)

FAR_AWAY = np.array([0.0, 0.0, -10.0])
"""Where the (empty) object body is parked."""


class ReachTask(Task):
    name = "reach"
    goal_layout = REACH_GOAL_LAYOUT

    def __init__(self, config: ReachTaskConfig, num_envs: int):
        super().__init__(num_envs)
        self.config = config
        self._pool = empty_pool()
        self.target = np.zeros((num_envs, 3))

    @property
    def pool(self) -> ObjectPool:
        return self._pool

    @property
    def success_radius(self) -> float:
        return self.config.radius

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        n = len(env_ids)
        c = self.config
        qpos, qvel = standing_starts(np.zeros((n, 2)), rng.uniform(-np.pi, np.pi, n))
        bearing = rng.uniform(-np.pi, np.pi, n)
        offset = rng.uniform(c.min_offset, c.max_offset, n)
        self.target[env_ids] = np.stack((offset * np.cos(bearing), offset * np.sin(bearing),
                                         rng.uniform(c.min_height, c.max_height, n)), axis=-1)
        return EpisodeStarts(np.zeros(n, dtype=np.int64), qpos, qvel, np.tile(FAR_AWAY, (n, 1)),
                             np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))

    def goal_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return HeadingFrame(batch.root_quat).vectors(self.target[env_ids] - batch.root_pos)

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        return np.exp(-10.0 * np.sum((self.target - batch.root_pos) ** 2, axis=-1))

    def target_distance(self, batch: CharacterBatch) -> np.ndarray:
        return np.linalg.norm(self.target - batch.root_pos, axis=-1)


register_task("reach", lambda config, num_envs, split, demos: ReachTask(config.reach, num_envs),
              object_context=False)
