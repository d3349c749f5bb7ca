"""The sit task: bring the root onto a target above the centre of a chair, stool or sofa seat. The
lie task (`tasks/lie.py`) reuses its machinery for the posture "lie".

World frame per environment: the object stands at the origin with a random yaw; the character
starts 1-5 m away (uniform over the ring's area) at a random bearing and yaw, clear of the
object's footprint, in the default pose; with `approach_share`, instead near the object's approach
point (`approach_starts`: where the scheduler's follow step hands over to sit) heading roughly
towards the target; or, with `rsi_probability`, from a frame of a sit (lie)
clip with its fitted object (reference state init), the whole frame turned by a random yaw.
Reward (released sit code, `interaction_rewards.sit_task_reward`), interaction early termination
(IET) with a step parameter, off in evaluation.
"""

from __future__ import annotations

import logging

import numpy as np

from interscene_core.features import (OBJECT_STATE_LAYOUT, SIT_GOAL_LAYOUT, object_state_features,
                                      sit_goal_features)
from interscene_core.scene import APPROACH_DISTANCE

from ..config import SitTaskConfig
from ..furniture_sets import furniture_objects
from ..object_pool import ObjectPool, build_pool, object_to_world, yaw_to_quat
from ..vec_env import CharacterBatch
from .backplay import ReferenceCurriculum, parse_phase_weights  # noqa: F401 (parse_phase_weights: re-export)
from .base import EpisodeStarts, TargetWithIET, Task, register_task, standing_starts
from .interaction_rewards import sit_task_reward
from .object_curriculum import ObjectCurriculum

log = logging.getLogger(__name__)
STANDING_KINDS = ("approach", "ring")  # start kinds whose episodes the object curriculum counts


def ring_positions(n: int, rng: np.random.Generator, r_min: float, r_max: float) -> np.ndarray:
    """(n, 2) points uniform over the area of the ring r_min <= r <= r_max around the origin."""
    radius = np.sqrt(rng.uniform(r_min**2, r_max**2, n))
    angle = rng.uniform(-np.pi, np.pi, n)
    return np.stack((radius * np.cos(angle), radius * np.sin(angle)), axis=-1)


def approach_starts(n: int, rng: np.random.Generator, front_x: np.ndarray, radius: float) -> np.ndarray:
    """(n, 2) object-frame points uniform over the disc of `radius` (m) around each object's approach
    point (front_x (n,) + APPROACH_DISTANCE, 0): front_x the object's front face (footprint max x)."""
    r = radius * np.sqrt(rng.uniform(0.0, 1.0, n))
    angle = rng.uniform(-np.pi, np.pi, n)
    return np.stack((np.asarray(front_x) + APPROACH_DISTANCE + r * np.cos(angle), r * np.sin(angle)), axis=-1)


class SitTask(ReferenceCurriculum, TargetWithIET, Task):
    name = "sit"
    posture = "sit"  # whose object targets (pool.target(posture)) the root goes to
    goal_layout = SIT_GOAL_LAYOUT
    context_layout = OBJECT_STATE_LAYOUT

    def __init__(self, config: SitTaskConfig, num_envs: int, split: str = "train", reference=None,
                 extra_objects=()):
        super().__init__(num_envs)
        self.config = config
        categories = tuple(c.strip() for c in config.categories.split(",") if c.strip())
        objects = furniture_objects(config.furniture, categories, config.num_objects, split)
        objects = list(objects) + list(extra_objects)  # e.g. a seated database's (LieTask)
        lacking = sorted({f"{o.category}" for o in objects
                          if getattr(o.geometry, f"{self.posture}_target", None) is None})
        if lacking:
            raise ValueError(f"{self.name} task: furniture without a {self.posture} target ({', '.join(lacking)})")
        self._set_reference(reference, config)  # clips of the posture with fitted objects (RSI), or None
        self._reference_offset = len(objects)
        if self.reference is not None:
            objects = objects + list(self.reference.objects)
        self._pool = build_pool(objects)
        self._num_procedural = self._reference_offset - len(extra_objects)  # the extra objects follow
        self._allocate_object_goals(num_envs)
        self.object_for_env: np.ndarray | None = None  # (n,) fixed default-start objects, or random
        self.character_starts = None  # optional (object index, object yaw, rng) -> (qpos, qvel)
        self.object_curriculum = None
        if config.object_curriculum > 0:
            self.object_curriculum = ObjectCurriculum(self._num_procedural, config.object_curriculum,
                                                      config.object_curriculum_decay)
        self._reached = np.zeros(num_envs, dtype=bool)  # the episode's root came within the success radius
        self._counted = np.zeros(num_envs, dtype=bool)  # the episode counts for the object curriculum

    @property
    def pool(self) -> ObjectPool:
        return self._pool

    def _set_objects(self, env_ids, index, position, yaw) -> None:
        self._place_objects(env_ids, index, position, yaw)
        self.target[env_ids] = object_to_world(self._pool.target(self.posture)[index], position, yaw)

    def _clear_of_footprint(self, xy: np.ndarray, index: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        """(n,) whether world points xy (n, 2) keep `clearance` from the footprints (axis-aligned
        rectangles in the object frame) of objects `index` standing at the origin with `yaw`."""
        c, s = np.cos(yaw), np.sin(yaw)
        local = np.stack((c * xy[:, 0] + s * xy[:, 1], -s * xy[:, 0] + c * xy[:, 1]), axis=-1)
        footprint = self._pool.footprint[index]  # (n, 4, 2)
        low, high = footprint.min(axis=1), footprint.max(axis=1)
        gap = np.maximum(np.maximum(low - local, local - high), 0.0)
        return np.hypot(gap[:, 0], gap[:, 1]) >= self.config.clearance

    def _default_starts(self, env_ids, rng) -> EpisodeStarts:
        n = len(env_ids)
        if self.object_curriculum is not None and not self.eval_mode:
            index = self.object_curriculum.draw(n, rng)
        else:
            index = rng.integers(0, self._num_procedural, n)
        if self.object_for_env is not None:
            index = self.object_for_env[env_ids]
        yaw = rng.uniform(-np.pi, np.pi, n)
        position = np.zeros((n, 3))
        self._set_objects(env_ids, index, position, yaw)
        xy = ring_positions(n, rng, self.config.min_distance, self.config.max_distance)
        for _ in range(100):  # rejection sampling, vectorised: redraw the starts too close
            blocked = ~self._clear_of_footprint(xy, index, yaw)
            if not blocked.any():
                break
            xy[blocked] = ring_positions(int(blocked.sum()), rng, self.config.min_distance,
                                         self.config.max_distance)
        heading = rng.uniform(-np.pi, np.pi, n)
        near = np.zeros(n, dtype=bool)
        if self.config.approach_share > 0:  # no draw otherwise: ring-only runs keep their random stream
            near = rng.random(n) < self.config.approach_share
        if near.any():
            xy[near], heading[near] = self._approach_starts(env_ids[near], index[near], yaw[near], rng)
        self.start_kind[env_ids] = np.where(near, "approach", "ring")
        qpos, qvel = standing_starts(xy, heading)
        if self.character_starts is not None:
            qpos, qvel = self.character_starts(index, yaw, rng)
            self.start_kind[env_ids] = "custom"
        return EpisodeStarts(index, qpos, qvel, position, yaw_to_quat(yaw))

    def _approach_starts(self, env_ids, index, yaw, rng) -> tuple[np.ndarray, np.ndarray]:
        """World xy (n, 2) near the approach points of objects `index` at the origin with `yaw`
        (objects already set for env_ids), headings (n,) rad towards the target +- the noise."""
        front_x = self._pool.footprint[index][:, :, 0].max(axis=1)
        local = approach_starts(len(index), rng, front_x, self.config.approach_radius)
        xy = object_to_world(np.column_stack((local, np.zeros(len(index)))), self.object_pos[env_ids], yaw)[:, :2]
        to_target = self.target[env_ids, :2] - xy
        noise = np.radians(self.config.approach_heading_deg)
        heading = np.arctan2(to_target[:, 1], to_target[:, 0]) + rng.uniform(-noise, noise, len(index))
        return xy, heading

    def _reference_starts(self, env_ids, rng) -> EpisodeStarts:
        ref = self.reference.sample(len(env_ids), rng)
        index = ref.object_index + self._reference_offset
        self._set_objects(env_ids, index, ref.object_pos, ref.object_yaw)
        self.start_kind[env_ids] = self._start_kinds(ref.entry)
        return EpisodeStarts(index, ref.qpos, ref.qvel, ref.object_pos, yaw_to_quat(ref.object_yaw),
                             ref.disc_history)

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        env_ids = np.asarray(env_ids)
        if self.object_curriculum is not None:  # the episodes these resets end
            ended = env_ids[self._counted[env_ids]]
            self.object_curriculum.record(self.object_index[ended], self._reached[ended])
        starts = self._mixed_starts(env_ids, rng, self.config.rsi_probability, self._default_starts)
        self._reached[env_ids] = False
        self._counted[env_ids] = (np.isin(self.start_kind[env_ids], STANDING_KINDS)
                                  & (starts.model_index < self._num_procedural) & ~self.eval_mode)
        return starts

    def finished(self, batch: CharacterBatch) -> np.ndarray:
        self._reached |= self.target_distance(batch) < self.success_radius
        return super().finished(batch)

    def observe_episodes(self, summary: dict[str, float]) -> dict[str, float]:
        out = super().observe_episodes(summary)
        if self.object_curriculum is not None:
            out.update(self.object_curriculum.summary())
        return out

    def curriculum_state(self) -> dict:
        state = super().curriculum_state()
        if self.object_curriculum is not None:
            state["objects"] = self.object_curriculum.state()
        return state

    def restore_curriculum_state(self, state: dict) -> None:
        super().restore_curriculum_state(state)
        if self.object_curriculum is not None and "objects" in state:
            try:
                self.object_curriculum.restore(state["objects"])
            except ValueError as error:  # e.g. --init-from a run on another object count
                log.warning("%s; the object curriculum starts afresh", error)

    def goal_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return sit_goal_features(batch.root_pos, batch.root_quat, self.bbox[env_ids],
                                 self.facing[env_ids], self.target[env_ids])

    def context_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return object_state_features(batch.root_pos, batch.root_quat, self.object_pos[env_ids],
                                     yaw_to_quat(self.object_yaw[env_ids]), self.bbox[env_ids],
                                     self.facing[env_ids])

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        return sit_task_reward(batch.root_pos, prev_root_pos, batch.root_quat, self.target,
                               self.object_pos[:, :2], dt, self.config.target_speed,
                               self.config.near_distance_sq)


def _make_sit(config, num_envs: int, split: str, demos) -> SitTask:
    reference = None if demos is None else demos.sit_reference
    return SitTask(config.sit, num_envs, split, reference)


register_task("sit", _make_sit)
