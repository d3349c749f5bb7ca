"""The get-up task (paper Sec. 3.3): from a seated state, stand up at a point in front of the seat.

World frame per environment: the object at the origin with a random yaw; the character starts in
a state of a seated-pose database (`seated_poses.py`; the training database for the train split,
the test one for evaluation) turned with the object; `max_start_feet_height` leaves the training
states with raised feet out (sitting with the legs stretched out on a deep seat).

Target (`config.target`): "feet" (default), above the feet of the start state at the standing
root height 0.89 m, at least 0.25 m ahead of the start root and 0.10-0.55 m in front of the
seat's front face (`standing_targets.feet_standing_points`, the paper's target "computed online
according to the states of foot bodies"; the scheduler anchors its getup step from sitting to
the feet the same way); or "front", 0.25 m in front of the front face, level sideways with where
the character sits (`standing_targets.standing_points`, the earlier checkpoints). The policy sees
the sit task's goal layout (bounding box corners, facing, target minus root) with this target.

Reward (`config.reward`):
* "near": the near term only, exp(-10 |target - root|^2), as the paper says for this task. With
  a discriminator that tells policy from clips apart (style reward ~0.1), the first get-up run
  learned an arched pose with the root at the target and the head against the backrest.
* "stand_up" (default): the paper's r^G of getting up from lying, whose feet and head height
  terms score that arch (head ~0.9-1.0 m) below standing (0.84 against 1).
* "upright": r^G with its root term gated by the head height (`upright_gate`: the arch keeps
  ~8 % of it, so it scores below sitting still).
* "near_upright": the near term gated by the head height, which pays little for sitting: at the
  seated starts of the test database a median 0.0006 (training database: 0.012), where "upright"
  pays 0.35 (0.39) for its feet and head terms; on high stools, whose seated root is near
  standing height, up to ~0.48 (95th percentile) under both.

Success: the root within `iet_radius` (0.2 m) of the target; IET as in the sit task, counting
only upright steps (head at least `UPRIGHT_HEAD_HEIGHT`) with `iet_upright`.

Clip starts (training only, `rsi_probability` of the resets): a frame of a get-up clip (seated,
then standing up; the walk away left out by `rsi_phase_weights`) with its fitted object at the
origin, turned by a random yaw, whose target comes from the clip frame's feet and root ("feet")
or takes the clip's seated root (its first frame) as the seat point ("front"), as the database
starts do. With `backplay_window` the clip frames follow the backplay curriculum (`backplay.py`):
first only the last moments of standing up, then earlier frames as the frontier finishes upright
(`backplay_metric` "finished"), until the seated frames are in.

Assisted rising (training only, `assist` > 0; `assist.py`): a force on the pelvis pulls the root
towards the target, weakened step by step as the share of helped episodes that held the stand
grows, so that standing up from low seats is seen before the policy can do it alone;
`assist_probability` of the episodes (with `assist_below_height`, of those starting lower) are
helped, drawn per episode and not observed, for their first `assist_seconds`.

Prioritised objects (training only, `object_curriculum` > 0; `database_curriculum.py`): a share
of the database starts draws its object by how rarely the policy held the stand from it, then a
row of that object.

Rise shaping (training only, `rise_shaping` > 0; `rise_shaping.py`): a potential-based term that
pays for moving the centre of mass over the feet and the root up to the target's height, the
preparation a rise from a low seat needs before the gated rewards pay anything.

The getup_lying task (`GetupLyingTask`, paper Sec. "Learning to Lie Down") is the same from the
lying states of a database sampled with ``--posture lie`` (sofas and beds). Its target is the
standing point of the object with the object's *lie target* as the seat point: what the
scheduler's getup step from lying carries (`scheduling.expansion.standing_point(info,
info.lie_target)`), so the policy trains on the target it is given. Reward: r^G of the paper
(`stand_up_reward`, the default `reward`): root distance, feet height and head height against the
standing pose. Clip starts (`rsi_probability`, backplay) come from the getup_lying clips (lying,
sitting up, standing up), whose standing point takes the clip object's lie target as the seat point.
"""

from __future__ import annotations

from functools import lru_cache

import mujoco
import numpy as np

from interscene_core.features import OBJECT_STATE_LAYOUT, SIT_GOAL_LAYOUT, object_state_features, sit_goal_features
from interscene_core.humanoid import FOOT_BODY_IDS as FEET
from interscene_core.humanoid import HEAD_BODY_ID as HEAD
from interscene_core.humanoid import BODY_NAMES, SPAWN_HEIGHT, build_humanoid_model
from interscene_core.motion.clip import forward_kinematics
from interscene_core.standing_targets import UPRIGHT_HEAD_HEIGHT, feet_standing_points, standing_points

from ..config import GETUP_REWARD_CHOICES, GetupTaskConfig
from ..object_pool import ObjectPool, build_pool, object_to_world, yaw_to_quat
from ..seated_poses import SeatedPoseDatabase, object_from_record
from ..vec_env import CharacterBatch
from .assist import AssistedRising
from .backplay import ReferenceCurriculum
from .base import EpisodeStarts, TargetWithIET, Task, register_task, turned_about_origin
from .database_curriculum import DatabaseCurriculum
from .rise_shaping import RiseShaping
from .start_noise import perturbed_starts




@lru_cache(maxsize=1)
def standing_heights() -> tuple[float, float]:
    """(head, foot) body-origin heights (m) of the default standing pose (all hinges 0, root at
    SPAWN_HEIGHT): the head and feet targets of `stand_up_reward` (1.350 and 0.059 m)."""
    model = build_humanoid_model()
    data = mujoco.MjData(model)
    data.qpos[2], data.qpos[3] = SPAWN_HEIGHT, 1.0
    mujoco.mj_kinematics(model, data)
    ids = [model.body(n).id for n in BODY_NAMES]
    z = data.xpos[ids, 2]
    return float(z[HEAD]), float(z[FEET].mean())


def getup_task_reward(root_pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """exp(-10 |target - root|^2) per env, (n, 3) arrays in m."""
    return np.exp(-10.0 * np.sum((np.asarray(target) - np.asarray(root_pos)) ** 2, axis=-1))


UPRIGHT_GATE_SCALE = 40.0
"""1/m^2 of `upright_gate`: a head 0.25 m below UPRIGHT_HEAD_HEIGHT keeps exp(-2.5) = 8 % of the root term."""


def upright_gate(head_height) -> np.ndarray:
    """(n,) exp(-40 max(0, UPRIGHT_HEAD_HEIGHT - head)^2): 1 for an upright head, small for an
    arched pose's (~0.95 m); multiplies the root term of the "upright" get-up reward and the
    whole "near_upright" one."""
    deficit = np.maximum(0.0, UPRIGHT_HEAD_HEIGHT - np.asarray(head_height, dtype=np.float64))
    return np.exp(-UPRIGHT_GATE_SCALE * deficit ** 2)


def stand_up_reward(root_pos, head_height, foot_height, target, head_target: float, foot_target: float,
                    root_gate=1.0) -> np.ndarray:
    """The paper's get-up reward r^G per env ("Learning to Lie Down"):

    0.5 exp(-10 |target - root|^2) + 0.3 mean_feet exp(-10 (foot_target - foot_h)^2)
    + 0.2 exp(-10 (head_target - head_h)^2)

    root_pos, target (n, 3); head_height (n,), foot_height (n, 2) body-origin heights (m); the
    targets are the standing pose's (`standing_heights`). Each foot is rewarded on its own and the
    two terms averaged, so a foot held up costs half the feet term. `root_gate` (scalar or (n,))
    multiplies the root term."""
    root_pos, target = np.asarray(root_pos, dtype=np.float64), np.asarray(target, dtype=np.float64)
    root_error = np.sum((target - root_pos) ** 2, axis=-1)
    feet = np.exp(-10.0 * (foot_target - np.asarray(foot_height)) ** 2).mean(axis=-1)
    head = np.exp(-10.0 * (head_target - np.asarray(head_height)) ** 2)
    return 0.5 * root_gate * np.exp(-10.0 * root_error) + 0.3 * feet + 0.2 * head


def getup_reward(kind: str, batch: CharacterBatch, target: np.ndarray, root_height_only: bool = False) -> np.ndarray:
    """(n,) the get-up reward `kind` (one of `config.GETUP_REWARD_CHOICES`, module docstring) of
    `batch` against `target` (n, 3), world frame, m. With `root_height_only` the root term
    measures the height error only (the scheduler's recover rule)."""
    head_height = batch.body_pos[:, HEAD, 2]
    root_pos = batch.root_pos
    if root_height_only:  # the root's own xy: no horizontal error
        target = np.column_stack((root_pos[:, :2], np.asarray(target)[:, 2]))
    if kind == "near":
        return getup_task_reward(root_pos, target)
    if kind == "near_upright":
        return upright_gate(head_height) * getup_task_reward(root_pos, target)
    if kind not in ("stand_up", "upright"):
        raise ValueError(f"unknown get-up reward {kind!r}; expected one of {', '.join(GETUP_REWARD_CHOICES)}")
    head, foot = standing_heights()
    gate = upright_gate(head_height) if kind == "upright" else 1.0
    return stand_up_reward(root_pos, head_height, batch.body_pos[:, FEET, 2], target, head, foot, root_gate=gate)


class GetupTask(DatabaseCurriculum, RiseShaping, AssistedRising, ReferenceCurriculum, TargetWithIET, Task):
    name = "getup"
    posture = "sit"  # of the database states
    goal_layout = SIT_GOAL_LAYOUT
    context_layout = OBJECT_STATE_LAYOUT
    perturb_in_eval = False  # evaluation perturbs database starts too (start_noise.py): a diagnostic only

    def __init__(self, config: GetupTaskConfig, num_envs: int, split: str = "train", reference=None):
        super().__init__(num_envs)
        self.config = config
        path = config.database if split == "train" else config.test_database
        try:
            self.database = SeatedPoseDatabase.load(path, posture=self.posture)
        except ValueError as error:
            raise ValueError(f"{self.name} task ({split} split): {error}; build it with `python -m "
                             f"interscene_training sample-seated --posture {self.posture} --out {path}`") from error
        objects = [object_from_record(r) for r in self.database.objects]
        # the database rows episodes start from (tuck-seated narrows it to one batch of rows)
        self.start_rows = np.arange(len(self.database))
        if split == "train" and config.max_start_feet_height > 0:
            feet = forward_kinematics(self.database.qpos)[0][:, FEET, 2].mean(axis=1)
            self.start_rows = np.flatnonzero(feet <= config.max_start_feet_height)
            if not len(self.start_rows):
                raise ValueError(f"{self.name} task: no state of {path} has its feet at most "
                                 f"{config.max_start_feet_height} m high (--{self.name}.max-start-feet-height)")
        self._set_reference(reference if config.rsi_probability > 0 else None, config)
        self._reference_offset = len(objects)
        if self.reference is not None:
            objects = objects + list(self.reference.objects)
        self._pool = build_pool(objects)
        if np.isnan(self._pool.target(self.posture)).any():
            raise ValueError(f"{self.name} task: {path} has objects without a {self.posture} target")
        self._allocate_object_goals(num_envs)
        self._init_assist(num_envs)
        self._init_shaping(num_envs, config.rise_shaping)
        self._init_database_curriculum(num_envs, config.object_curriculum, config.object_curriculum_decay)

    @property
    def pool(self) -> ObjectPool:
        return self._pool

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        env_ids = np.asarray(env_ids)
        self._end_database_episodes(env_ids)
        starts = self._mixed_starts(env_ids, rng, self.config.rsi_probability, self._database_starts)
        self._start_assisted_episodes(env_ids, rng, starts.qpos[:, 2])
        self._start_shaped_episodes(env_ids)
        return starts

    def _set_object(self, env_ids, index, position, yaw, seat_points, qpos) -> None:
        """Place the objects and set the targets: from the start states qpos (n, 35) (world) with
        ``target`` "feet", else in front of the front face, level with `seat_points`."""
        self._place_objects(env_ids, index, position, yaw)
        if self.config.target == "feet":
            self.target[env_ids] = feet_standing_points(forward_kinematics(qpos)[0], self.bbox[env_ids],
                                                        self.facing[env_ids], position)
        else:
            self.target[env_ids] = standing_points(self.bbox[env_ids], self.facing[env_ids], position, seat_points)

    def _reference_starts(self, env_ids, rng) -> EpisodeStarts:
        ref = self.reference.sample(len(env_ids), rng)
        index = ref.object_index + self._reference_offset
        self._set_object(env_ids, index, ref.object_pos, ref.object_yaw, self._reference_seat_points(ref, index),
                         ref.qpos)
        self.start_kind[env_ids] = self._start_kinds(ref.entry)
        return EpisodeStarts(index, ref.qpos, ref.qvel, ref.object_pos, yaw_to_quat(ref.object_yaw),
                             ref.disc_history)

    def _database_starts(self, env_ids, rng) -> EpisodeStarts:
        n = len(env_ids)
        pick = self._database_rows(n, rng)
        self._count_database_episodes(env_ids, pick)
        index = self.database.object_index[pick]
        yaw = rng.uniform(-np.pi, np.pi, n)
        qpos, qvel, turn = turned_about_origin(self.database.qpos[pick], self.database.qvel[pick], yaw)
        if (not self.eval_mode or self.perturb_in_eval) and (self.config.start_dof_noise != 0
                                                             or self.config.start_lift != 0):
            qpos = perturbed_starts(qpos, rng, self.config.start_dof_noise, self.config.start_lift)
        position = np.zeros((n, 3))
        self._set_object(env_ids, index, position, yaw, self._seat_points(index, position, yaw, qpos), qpos)
        if self.reference is not None:
            self.start_kind[env_ids] = "database"
        return EpisodeStarts(index, qpos, qvel, position, turn)

    def _reference_seat_points(self, ref, index) -> np.ndarray:
        """(n, 3) world points whose sideways offset the standing points of clip starts keep: the
        clip's seated root (its first frame)."""
        return object_to_world(self.reference.first_roots[ref.object_index], ref.object_pos, ref.object_yaw)

    @property
    def upright_head_height(self) -> float:
        return UPRIGHT_HEAD_HEIGHT

    def _seat_points(self, index, position, yaw, qpos) -> np.ndarray:
        """(n, 2+) world points whose sideways offset the standing points keep: the start root."""
        return qpos[:, :2]

    def goal_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return sit_goal_features(batch.root_pos, batch.root_quat, self.bbox[env_ids], self.facing[env_ids],
                                 self.target[env_ids])

    def context_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return object_state_features(batch.root_pos, batch.root_quat, self.object_pos[env_ids],
                                     yaw_to_quat(self.object_yaw[env_ids]), self.bbox[env_ids],
                                     self.facing[env_ids])

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        """The task reward (`config.reward`) plus the rise shaping (`config.rise_shaping`,
        `rise_shaping.py`); with an assist, also its per-step hold tracking."""
        self._track_hold(batch)
        self._track_database_hold(batch)
        return self._base_reward(batch) + self._shaping(batch)

    def _base_reward(self, batch: CharacterBatch) -> np.ndarray:
        return getup_reward(self.config.reward, batch, self.target)

    def iet_inside(self, batch: CharacterBatch) -> np.ndarray:
        inside = super().iet_inside(batch)
        if self.config.iet_upright:
            inside &= batch.body_pos[:, HEAD, 2] >= UPRIGHT_HEAD_HEIGHT
        return inside


class GetupLyingTask(GetupTask):
    """Get up from lying on a sofa or bed (module docstring): lying-database starts, the standing
    point of the object's lie target, reward r^G."""

    name = "getup_lying"
    posture = "lie"

    def _seat_points(self, index, position, yaw, qpos) -> np.ndarray:
        return object_to_world(self._pool.lie_target[index], position, yaw)

    def _reference_seat_points(self, ref, index) -> np.ndarray:
        """Clip starts stand up in front of their clip object's lie target, as database starts do."""
        return object_to_world(self._pool.lie_target[index], ref.object_pos, ref.object_yaw)


def _clip_reference(name: str, config, demos):
    """The task's clip reference for RSI (None without demos or with RSI off); ValueError when RSI
    is asked for but the demos have no clip of the task's kind with a fitted object."""
    if demos is None or config.rsi_probability <= 0:
        return None
    reference = demos.reference(name)
    if reference is None:
        raise ValueError(f"{name} task: --{name}.rsi-probability {config.rsi_probability} needs {name} clips "
                         f"with an interaction object among the motion clips (--motions)")
    return reference


register_task("getup", lambda config, num_envs, split, demos: GetupTask(
    config.getup, num_envs, split, _clip_reference("getup", config.getup, demos)))
register_task("getup_lying", lambda config, num_envs, split, demos: GetupLyingTask(
    config.getup_lying, num_envs, split, _clip_reference("getup_lying", config.getup_lying, demos)))
