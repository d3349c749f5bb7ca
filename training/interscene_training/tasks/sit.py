"""The sit task: bring the root onto a target above the centre of a chair, stool or sofa seat;
and the lie task (`LieTask`, the same machinery for the posture "lie"): bring the root onto the
lie target of a sofa or bed with the head down at the target's height.

World frame per environment: the object stands at the origin with a random yaw; the character
starts 1-5 m away (uniform over the ring's area) at a random bearing and yaw, clear of the
object's footprint, in the default pose; with `approach_share`, instead near the object's approach
point (`approach_starts`: where the scheduler's follow step hands over to sit) heading roughly
towards the target; or, with `rsi_probability`, from a frame of a sit (lie)
clip with its fitted object (reference state init), the whole frame turned by a random yaw.
Reward (released sit code, see `sit_task_reward`), interaction early termination (IET) with a step
parameter, off in evaluation. The lie task's reward differs only in its near term
(`lie_task_reward`, the paper's Sec. "Learning to Lie Down"; with `head_goal` "along" it also asks
for the head where the lie clips put it, `lying_head_error`).
"""

from __future__ import annotations

import logging

import numpy as np

from interscene_core.features import (OBJECT_STATE_LAYOUT, SIT_GOAL_LAYOUT, object_state_features,
                                      sit_goal_features)
from interscene_core.humanoid import BODY_NAMES
from interscene_core.motion.synthesis.lying import LYING_HEAD_REACH
from interscene_core.rotations import heading_angle
from interscene_core.scene import APPROACH_DISTANCE
from interscene_core.standing_targets import LYING_HEAD_CLEARANCE

from ..config import LieTaskConfig, SitTaskConfig
from ..furniture_sets import furniture_objects
from ..object_pool import ObjectPool, build_pool, object_to_world, yaw_to_quat
from ..seated_poses import SeatedPoseDatabase, object_from_record
from ..vec_env import CharacterBatch
from .backplay import ReferenceCurriculum, parse_phase_weights  # noqa: F401 (parse_phase_weights: re-export)
from .base import (EpisodeStarts, TargetWithIET, Task, draw_rows, register_task, standing_starts,
                   turned_about_origin)
from .object_curriculum import ObjectCurriculum

log = logging.getLogger(__name__)
STANDING_KINDS = ("approach", "ring")  # start kinds whose episodes the object curriculum counts


def sit_task_reward(root_pos, prev_root_pos, root_quat, target, object_xy, dt: float,
                    target_speed: float = 1.5, near_distance_sq: float = 0.5) -> np.ndarray:
    """0.7 near + 0.3 far, vectorised over envs (arrays (n, 3), (n, 4), object_xy (n, 2)).

    near = exp(-10 |target - root|^2) (3D); far: `far_reward`.
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    near = np.exp(-10.0 * np.sum((np.asarray(target) - root_pos) ** 2, axis=-1))
    far = far_reward(root_pos, prev_root_pos, root_quat, object_xy, dt, target_speed, near_distance_sq)
    return 0.7 * near + 0.3 * far


def far_reward(root_pos, prev_root_pos, root_quat, object_xy, dt: float, target_speed: float = 1.5,
               near_distance_sq: float = 0.5) -> np.ndarray:
    """The far term of the sit and lie rewards (released sit code), per env.

    far = 0.5 exp(-0.5 d^2) + 0.4 exp(-2 e^2) + 0.1 f, d = horizontal root-to-object-origin
    distance, e = max(0, target_speed - v) with v the root's horizontal speed towards the object
    over the last control step (the velocity term is 0 when v <= 0), f = max(0, heading .
    direction to object); far = 1 where d^2 < near_distance_sq.
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    delta = np.asarray(object_xy) - root_pos[:, :2]
    d_sq = np.sum(delta**2, axis=-1)
    direction = delta / np.maximum(np.sqrt(d_sq), 1e-9)[:, None]
    speed = np.sum(direction * (root_pos[:, :2] - np.asarray(prev_root_pos)[:, :2]), axis=-1) / dt
    velocity = np.where(speed <= 0.0, 0.0, np.exp(-2.0 * np.maximum(0.0, target_speed - speed) ** 2))
    yaw = heading_angle(root_quat)
    facing = np.maximum(0.0, direction[:, 0] * np.cos(yaw) + direction[:, 1] * np.sin(yaw))
    far = 0.5 * np.exp(-0.5 * d_sq) + 0.4 * velocity + 0.1 * facing
    return np.where(d_sq < near_distance_sq, 1.0, far)


HEAD = BODY_NAMES.index("head")


def lie_task_reward(root_pos, prev_root_pos, root_quat, head_height, target, object_xy, dt: float,
                    target_speed: float = 1.5, near_distance_sq: float = 0.5,
                    head_xy_error=0.0) -> np.ndarray:
    """0.7 near + 0.3 far with the lie-down near term
    exp(-10 (|target - root|^2 + (target_z - head_z)^2 + head_xy_error)) (paper, "Learning to Lie
    Down": the head's target height is the target's height; `head_xy_error` (n,) m^2, 0 in the
    paper, e.g. `lying_head_error`); far: `far_reward`. head_height (n,): the head body's z (m).
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    error = np.sum((target - root_pos) ** 2, axis=-1) + (target[:, 2] - np.asarray(head_height)) ** 2
    error = error + np.asarray(head_xy_error, dtype=np.float64)
    far = far_reward(root_pos, prev_root_pos, root_quat, object_xy, dt, target_speed, near_distance_sq)
    return 0.7 * np.exp(-10.0 * error) + 0.3 * far


def lying_head_error(root_xy, head_xy, head_dirs, reach: float = LYING_HEAD_REACH) -> np.ndarray:
    """(n,) squared horizontal distance (m^2) of the head from the nearer of its lying places:
    root_xy + reach * head_dirs[:, k] for k = 0, 1. root_xy, head_xy (n, 2) world m; head_dirs
    (n, 2, 2) world unit vectors (`ObjectPool.lie_head_dirs` turned by the object's yaw)."""
    places = np.asarray(root_xy, dtype=np.float64)[:, None, :] + reach * np.asarray(head_dirs)
    squared = np.sum((np.asarray(head_xy, dtype=np.float64)[:, None, :] - places) ** 2, axis=-1)
    return squared.min(axis=1)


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


class LieTask(SitTask):
    """The lie task: the sit task's starts, goal features, IET and success on sofas and beds, with
    the lie target and the lie-down near reward (`lie_task_reward`). With `iet_lying`, IET counts
    only the steps with the head down as well (at most `LYING_HEAD_CLEARANCE` above the target),
    so that sitting on the edge at the lie target does not end an episode as finished; evaluation
    reports those steps as *lying* success (`lying_head_limit`)."""

    name = "lie"
    posture = "lie"

    def __init__(self, config: LieTaskConfig, num_envs: int, split: str = "train", reference=None):
        self.seated, objects = None, []
        if config.seated_database:
            self.seated, objects = _seated_on_lie_objects(
                config.seated_database if split == "train" else config.seated_test_database)
        self.head_dirs = np.full((num_envs, 2, 2), np.nan)  # world pelvis-to-head directions of lying
        super().__init__(config, num_envs, split, reference, extra_objects=objects)
        if config.head_goal == "along" and np.isnan(self.pool.lie_head_dirs).any():
            raise ValueError("lie task: --lie.head-goal along needs a lying axis on every object of the pool")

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
        head_xy_error = 0.0
        if self.config.head_goal == "along":
            head_xy_error = lying_head_error(batch.root_pos[:, :2], batch.body_pos[:, HEAD, :2], self.head_dirs)
        return lie_task_reward(batch.root_pos, prev_root_pos, batch.root_quat, batch.body_pos[:, HEAD, 2],
                               self.target, self.object_pos[:, :2], dt, self.config.target_speed,
                               self.config.near_distance_sq, head_xy_error)


def _seated_on_lie_objects(path: str):
    """The states of a seated-pose database (object frames, `seated_poses`) on objects with a lie
    target (sofas, beds): ((qpos (K, 35), qvel (K, 34), object row (K,) into the returned list),
    [PoolObject]). ValueError naming the database when none is left."""
    database = SeatedPoseDatabase.load(path, posture="sit")
    objects = [object_from_record(r) for r in database.objects]
    usable = [k for k, o in enumerate(objects) if o.geometry.lie_target is not None]
    renumber = np.full(len(objects), -1)
    renumber[usable] = np.arange(len(usable))
    keep = renumber[database.object_index] >= 0
    if not keep.any():
        raise ValueError(f"lie task: the seated database {path} has no state on an object with a lie target")
    states = (database.qpos[keep], database.qvel[keep], renumber[database.object_index[keep]])
    return states, [objects[k] for k in usable]


def _make_sit(config, num_envs: int, split: str, demos) -> SitTask:
    reference = None if demos is None else demos.sit_reference
    return SitTask(config.sit, num_envs, split, reference)


def _make_lie(config, num_envs: int, split: str, demos) -> LieTask:
    reference = None if demos is None else demos.lie_reference
    return LieTask(config.lie, num_envs, split, reference)


register_task("sit", _make_sit)
register_task("lie", _make_lie)
