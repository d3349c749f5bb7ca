"""The get-up task (paper Sec. 3.3): from a seated state, stand up at a point in front of the seat.

World frame per environment: the object at the origin with a random yaw; the character starts in
a state of a seated-pose database (`seated_poses.py`; the training database for the train split,
the test one for evaluation) turned with the object. Target: the standing point of
`interscene_core.standing_targets` (0.25 m in front of the seat's front face, level sideways with
where the character sits, at the standing root height 0.89 m), the same point the scheduler checks
for completion. The policy sees the sit task's goal layout (bounding box corners, facing, target
minus root) with this target. Reward: the near term only, exp(-10 |target - root|^2), as the paper
says. Success: the root within `iet_radius` (0.2 m) of the target. IET as in the sit task.
"""

from __future__ import annotations

import numpy as np

from interscene_core.features import OBJECT_STATE_LAYOUT, SIT_GOAL_LAYOUT, object_state_features, sit_goal_features
from interscene_core.rotations import quat_mul, quat_rotate
from interscene_core.standing_targets import standing_points

from ..config import GetupTaskConfig
from ..object_pool import ObjectPool, build_pool, object_to_world, yaw_to_quat
from ..seated_poses import SeatedPoseDatabase, object_from_record
from ..vec_env import CharacterBatch
from .base import EpisodeStarts, Task, register_task


def getup_task_reward(root_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """exp(-10 |target - root|^2) per env, (n, 3) arrays in m."""
    return np.exp(-10.0 * np.sum((np.asarray(target) - np.asarray(root_pos)) ** 2, axis=-1))


class GetupTask(Task):
    name = "getup"
    goal_layout = SIT_GOAL_LAYOUT
    context_layout = OBJECT_STATE_LAYOUT

    def __init__(self, config: GetupTaskConfig, num_envs: int, split: str = "train"):
        super().__init__(num_envs)
        self.config = config
        path = config.database if split == "train" else config.test_database
        try:
            self.database = SeatedPoseDatabase.load(path)
        except ValueError as error:
            raise ValueError(f"get-up task ({split} split): {error}; build it with `python -m "
                             f"interscene_training sample-seated --out {path}`") from error
        objects = [object_from_record(r) for r in self.database.objects]
        self._pool = build_pool(objects)
        n = num_envs
        self.object_index = np.zeros(n, dtype=np.int64)
        self.object_pos = np.zeros((n, 3))
        self.object_yaw = np.zeros(n)
        self.bbox = np.zeros((n, 8, 3))
        self.facing = np.zeros((n, 2))
        self.target = np.zeros((n, 3))
        self.iet_count = np.zeros(n, dtype=np.int64)

    @property
    def pool(self) -> ObjectPool:
        return self._pool

    @property
    def success_radius(self) -> float:
        return self.config.iet_radius

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        env_ids = np.asarray(env_ids)
        n = len(env_ids)
        pick = rng.integers(0, len(self.database), n)
        index = self.database.object_index[pick]
        yaw = rng.uniform(-np.pi, np.pi, n)
        turn = yaw_to_quat(yaw)
        qpos, qvel = self.database.qpos[pick].copy(), self.database.qvel[pick].copy()
        qpos[:, 0:3] = quat_rotate(turn, qpos[:, 0:3])
        qpos[:, 3:7] = quat_mul(turn, qpos[:, 3:7])
        qvel[:, 0:3] = quat_rotate(turn, qvel[:, 0:3])  # angular velocity: pelvis frame, unchanged
        position = np.zeros((n, 3))
        self.object_index[env_ids] = index
        self.object_pos[env_ids] = position
        self.object_yaw[env_ids] = yaw
        self.bbox[env_ids] = object_to_world(self._pool.bbox_corners[index], position, yaw)
        self.facing[env_ids] = np.stack((np.cos(yaw), np.sin(yaw)), axis=-1)
        self.target[env_ids] = standing_points(self.bbox[env_ids], self.facing[env_ids], position, qpos[:, :2])
        self.iet_count[env_ids] = 0
        return EpisodeStarts(index, qpos, qvel, position, turn)

    def goal_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return sit_goal_features(batch.root_pos, batch.root_quat, self.bbox[env_ids], self.facing[env_ids],
                                 self.target[env_ids])

    def context_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return object_state_features(batch.root_pos, batch.root_quat, self.object_pos[env_ids],
                                     yaw_to_quat(self.object_yaw[env_ids]), self.bbox[env_ids],
                                     self.facing[env_ids])

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        return getup_task_reward(batch.root_pos, self.target)

    def target_distance(self, batch: CharacterBatch) -> np.ndarray:
        return np.linalg.norm(self.target - batch.root_pos, axis=-1)

    def finished(self, batch: CharacterBatch) -> np.ndarray:
        """Interaction early termination: cumulative steps within iet_radius reach iet_steps."""
        self.iet_count += self.target_distance(batch) < self.config.iet_radius
        if self.eval_mode or self.config.iet_steps <= 0:
            return np.zeros(self.num_envs, dtype=bool)
        return self.iet_count >= self.config.iet_steps


register_task("getup", lambda config, num_envs, split, demos: GetupTask(config.getup, num_envs, split))
