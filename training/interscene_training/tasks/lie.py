"""The lie task (`LieTask`): the sit task's machinery for the posture "lie". Bring the root onto the
lie target of a sofa or bed with the head down at the target's height, from the sit task's
standing starts or, with a seated database, from seated states (lying down from sitting). With
``target`` "step" the target is where the scheduler's lie step aims (`interscene_core.lie_step_target`:
a bed's sit target, in front of a sofa's lie target) instead of the object's lie target.

World frame per environment as in the sit task (`tasks/sit.py`); reward `lie_task_reward` (with
`head_goal` "along" also the head where the lie clips put it, `lying_head_error`).
"""

from __future__ import annotations

import numpy as np

from interscene_core.humanoid import HEAD_BODY_ID as HEAD
from interscene_core.lie_step_target import lie_step_target
from interscene_core.standing_targets import LYING_HEAD_CLEARANCE

from ..config import LieTaskConfig
from ..object_pool import object_to_world
from ..seated_poses import SeatedPoseDatabase, object_from_record
from ..vec_env import CharacterBatch
from .base import EpisodeStarts, draw_rows, register_task, turned_about_origin
from .interaction_rewards import lie_task_reward, lying_head_error
from .lie_assist import AssistedLying
from .sit import SitTask


class LieTask(AssistedLying, SitTask):
    """The lie task: the sit task's starts, goal features, IET and success on sofas and beds, with
    the lie target and the lie-down near reward (`lie_task_reward`). With `iet_lying`, IET counts
    only the steps with the head down as well (at most `LYING_HEAD_CLEARANCE` above the target),
    so that sitting on the edge at the lie target does not end an episode as finished; evaluation
    reports those steps as *lying* success (`lying_head_limit`). With `config.assist` seated
    starts are helped by the lying assist (`lie_assist.py`)."""

    name = "lie"
    posture = "lie"

    def __init__(self, config: LieTaskConfig, num_envs: int, split: str = "train", reference=None):
        self.seated, objects = None, []
        if config.seated_database:
            self.seated, objects = _seated_on_lie_objects(
                config.seated_database if split == "train" else config.seated_test_database,
                config.seated_max_depth if split == "train" else 0.0)
        self.head_dirs = np.full((num_envs, 2, 2), np.nan)  # world pelvis-to-head directions of lying
        super().__init__(config, num_envs, split, reference, extra_objects=objects)
        if config.target == "step":  # where the scheduler's lie step aims (object frame: facing +x)
            for k, o in enumerate(self._pool.objects):
                self._pool.lie_target[k] = lie_step_target(o.category, self._pool.sit_target[k],
                                                           self._pool.lie_target[k], (1.0, 0.0))
        if (config.head_goal == "along" or config.assist > 0) and np.isnan(self.pool.lie_head_dirs).any():
            raise ValueError("lie task: --lie.head-goal along and --lie.assist need a lying axis on every "
                             "object of the pool")
        self._check_lie_assist()
        self._init_assist(num_envs)

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        starts = super().sample_starts(env_ids, rng)
        self._start_assisted_lying(np.asarray(env_ids), rng)
        return starts

    def _default_starts(self, env_ids, rng) -> EpisodeStarts:
        """Seated-database starts where the task has one (lying down from sitting), else the
        sit task's standing starts."""
        if self.seated is None:
            return super()._default_starts(env_ids, rng)
        n, (qpos, qvel, rows) = len(env_ids), self.seated
        pick = draw_rows(len(rows), n, rng, self.eval_mode)
        yaw = rng.uniform(-np.pi, np.pi, n)
        start_qpos, start_qvel, turn = turned_about_origin(qpos[pick], qvel[pick], yaw)
        index = self._num_procedural + rows[pick]  # the database's objects follow the procedural ones
        position = np.zeros((n, 3))
        self._set_objects(env_ids, index, position, yaw)
        self.start_kind[env_ids] = "seated"
        return EpisodeStarts(index, start_qpos, start_qvel, position, turn)

    def _set_objects(self, env_ids, index, position, yaw) -> None:
        super()._set_objects(env_ids, index, position, yaw)
        local = self._pool.lie_head_dirs[index]  # (n, 2, 2) object-frame directions, turned as points at 0
        flat = np.concatenate((local, np.zeros(local.shape[:2] + (1,))), axis=-1)
        self.head_dirs[env_ids] = object_to_world(flat, np.zeros((len(index), 3)), yaw)[..., :2]

    def lying_head_limit(self) -> np.ndarray:
        return self.target[:, 2] + LYING_HEAD_CLEARANCE

    def iet_inside(self, batch: CharacterBatch) -> np.ndarray:
        inside = super().iet_inside(batch)
        if self.config.iet_lying:
            inside &= batch.body_pos[:, HEAD, 2] <= self.lying_head_limit()
        return inside

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        self._track_hold(batch)
        head_xy_error = 0.0
        if self.config.head_goal == "along":
            head_xy_error = lying_head_error(batch.root_pos[:, :2], batch.body_pos[:, HEAD, :2], self.head_dirs)
        return lie_task_reward(batch.root_pos, prev_root_pos, batch.root_quat, batch.body_pos[:, HEAD, 2],
                               self.target, self.object_pos[:, :2], dt, self.config.target_speed,
                               self.config.near_distance_sq, head_xy_error)


def _seated_on_lie_objects(path: str, max_depth: float = 0.0):
    """The states of a seated-pose database (object frames, `seated_poses`) on objects with a lie
    target (sofas, beds), with `max_depth` > 0 only on sofas at most that deep (m): ((qpos (K, 35),
    qvel (K, 34), object row (K,) into the returned list), [PoolObject]). ValueError naming the
    database when none is left."""
    database = SeatedPoseDatabase.load(path, posture="sit")
    objects = [object_from_record(r) for r in database.objects]
    usable = [k for k, o in enumerate(objects) if o.geometry.lie_target is not None
              and (max_depth <= 0 or (o.category == "sofa" and o.dimensions.get("depth", np.inf) <= max_depth))]
    renumber = np.full(len(objects), -1)
    renumber[usable] = np.arange(len(usable))
    keep = renumber[database.object_index] >= 0
    if not keep.any():
        which = f"a sofa at most {max_depth} m deep" if max_depth > 0 else "an object with a lie target"
        raise ValueError(f"lie task: the seated database {path} has no state on {which}")
    states = (database.qpos[keep], database.qvel[keep], renumber[database.object_index[keep]])
    return states, [objects[k] for k in usable]


def _make_lie(config, num_envs: int, split: str, demos) -> LieTask:
    reference = None if demos is None else demos.lie_reference
    return LieTask(config.lie, num_envs, split, reference)


register_task("lie", _make_lie)
