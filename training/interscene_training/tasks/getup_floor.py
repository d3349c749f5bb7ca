"""The getup_floor task: fall recovery, the policy behind the scheduler's recover step.

No furniture (the empty pool). Episodes start on the floor:

* *generated fallen states* (`generate_fallen_states`): the default standing pose, pushed
  horizontally at 1-3 m/s in a random direction, falls while holding random PD targets (the
  standing pose plus Gaussian noise, redrawn every 0.5 s), then holds the pose it reached until
  it settles; a state is kept when a body other than the feet is below `max_fallen_height` and
  the character is still (root and hinge speed limits). Vectorised over a batch of simulations,
  seeded (the split is mixed into the seed), generated once per task instance (and shared by
  instances with the same settings in one process);
* with `clip_start_probability` (training only), a frame from the first `clip_start_seconds` of
  a getup_floor clip (reference-state init; the DeepMimic get-up clips lie face up / face down at
  their start), its discriminator history from the clip.

Every start is moved to the origin (xy) and turned by a random yaw. Target: the standing root
height above the start's root xy, as `scheduling.expansion.recover_step` sets it. Goal features:
`features.target_goal_features` (target minus root, heading frame). Reward: r^G of the paper
(`tasks.getup.stand_up_reward`); with `root_height_only` its root term measures the height only.
Success (`target_distance`, `success_radius`): the root height within `iet_radius` (0.2 m) of the
standing height, the scheduler's recover rule (machine.py: height distance, no fall check). The
environment's fall check is off (`checks_falls = False`): episodes end on time-out or IET.
The discriminator sees no object state.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from interscene_core.actions import clamp_to_joint_ranges
from interscene_core.features import TARGET_GOAL_LAYOUT, target_goal_features
from interscene_core.humanoid import BODY_NAMES, PhysicsConfig
from interscene_core.rotations import quat_mul, quat_rotate
from interscene_core.standing_targets import STANDING_ROOT_HEIGHT, UPRIGHT_HEAD_HEIGHT

from ..config import GetupFloorTaskConfig
from ..demos import ClipStates
from ..object_pool import ObjectPool, empty_pool, yaw_to_quat
from ..vec_env import CharacterBatch, VecPhysics
from .base import EpisodeStarts, TargetWithIET, Task, register_task, standing_starts
from .getup import FEET, HEAD, stand_up_reward, standing_heights
from .reach import FAR_AWAY

log = logging.getLogger(__name__)

SPLIT_STREAMS = {"train": 0, "test": 1}
_NON_FOOT = np.array([name not in ("right_foot", "left_foot") for name in BODY_NAMES])
_CACHE: dict[tuple, "FallenStates"] = {}


@dataclass
class FallenStates:
    """Settled states on the floor: qpos (K, 35) with the root over the origin, qvel (K, 34)."""

    qpos: np.ndarray
    qvel: np.ndarray
    report: dict

    def __len__(self) -> int:
        return len(self.qpos)


def fallen_checks(batch: CharacterBatch, c: GetupFloorTaskConfig) -> np.ndarray:
    """(n,) whether each state lies on the floor (a non-foot body below max_fallen_height) and is still."""
    low = (batch.body_pos[:, _NON_FOOT, 2] < c.max_fallen_height).any(axis=1)
    still = (np.linalg.norm(batch.root_lin_vel, axis=1) < c.max_root_speed) & (
        np.abs(batch.dof_vel).max(axis=1) < c.max_dof_speed)
    return low & still


def generate_fallen_states(count: int, c: GetupFloorTaskConfig, seed, num_threads: int = 1,
                           physics: PhysicsConfig = PhysicsConfig(), max_rounds: int = 20) -> FallenStates:
    """`count` fallen states (module docstring), from rounds of up to 256 simulations; raises
    RuntimeError if `max_rounds` rounds do not yield them."""
    rng = np.random.default_rng(seed)
    pool = empty_pool(physics)
    n = int(min(256, max(16, 1.25 * count + 1)))
    sim = VecPhysics(pool.models, n, num_threads, physics)
    redraw = max(1, int(round(0.5 * physics.control_hz)))
    fall_steps = int(round(c.fall_seconds * physics.control_hz))
    settle_steps = int(round(c.settle_seconds * physics.control_hz))
    kept_qpos, kept_qvel, candidates, start = [], [], 0, time.perf_counter()
    try:
        for _ in range(max_rounds):
            qpos, qvel = standing_starts(np.zeros((n, 2)), rng.uniform(-np.pi, np.pi, n))
            qpos[:, 7:] = clamp_to_joint_ranges(0.05 * rng.standard_normal((n, 28)))
            direction = rng.uniform(-np.pi, np.pi, n)
            speed = rng.uniform(c.push_min_speed, c.push_max_speed, n)
            qvel[:, 0], qvel[:, 1] = speed * np.cos(direction), speed * np.sin(direction)
            sim.reset(np.arange(n), np.zeros(n, dtype=np.int64), qpos, qvel, np.tile(FAR_AWAY, (n, 1)),
                      np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
            targets = np.zeros((n, 28))
            for step in range(fall_steps):
                if step % redraw == 0:
                    targets = clamp_to_joint_ranges(c.pose_noise * rng.standard_normal((n, 28)))
                sim.step(targets)
            targets = sim.character_batch().dof_pos  # hold the pose reached
            for _ in range(settle_steps):
                sim.step(targets)
            batch = sim.character_batch()
            good = fallen_checks(batch, c) & ~sim.diverged
            candidates += n
            q = sim._qpos[good].copy()
            q[:, :2] = 0.0
            kept_qpos.append(q), kept_qvel.append(sim._qvel[good].copy())
            if sum(len(k) for k in kept_qpos) >= count:
                break
    finally:
        sim.close()
    accepted = sum(len(k) for k in kept_qpos)
    if accepted < count:
        raise RuntimeError(f"fallen-state generation: {accepted} of {count} states after {candidates} falls")
    qpos, qvel = np.concatenate(kept_qpos)[:count], np.concatenate(kept_qvel)[:count]
    report = {"states": len(qpos), "candidates": candidates, "acceptance": round(accepted / max(candidates, 1), 4),
              "seconds": round(time.perf_counter() - start, 2)}
    return FallenStates(qpos, qvel, report)


def cached_fallen_states(c: GetupFloorTaskConfig, split: str, num_threads: int = 1) -> FallenStates:
    """`generate_fallen_states` for the task settings `c` and `split`, once per process."""
    if split not in SPLIT_STREAMS:
        raise ValueError(f"unknown split '{split}'; known: {', '.join(SPLIT_STREAMS)}")
    key = (dataclasses.astuple(c), split)
    if key not in _CACHE:
        _CACHE[key] = generate_fallen_states(c.fallen_states, c, [c.fallen_seed, SPLIT_STREAMS[split]], num_threads)
        log.info("getup_floor (%s split): %s", split, _CACHE[key].report)
    return _CACHE[key]


class FloorClipReference(ClipStates):
    """RSI states from the first `max_seconds` of the getup_floor clips of a demo bank
    (`demos.ClipStates`)."""

    def __init__(self, bank, max_seconds: float):
        lib = bank.library
        slots = [s for s, c in enumerate(bank.clip_ids) if lib.clips[c].kind == "getup_floor"]
        if not slots:
            raise ValueError("no getup_floor clip among the demos")
        super().__init__(bank, slots, [int(np.searchsorted(bank.times[s], max_seconds, side="right"))
                                       for s in slots])


class GetupFloorTask(TargetWithIET, Task):
    name = "getup_floor"
    goal_layout = TARGET_GOAL_LAYOUT
    checks_falls = False

    def __init__(self, config: GetupFloorTaskConfig, num_envs: int, split: str = "train",
                 reference: FloorClipReference | None = None, num_threads: int = 1):
        super().__init__(num_envs)
        self.config, self.split, self.reference = config, split, reference
        self._pool = empty_pool()
        self.fallen = cached_fallen_states(config, split, num_threads)
        self.target = np.zeros((num_envs, 3))
        self.iet_count = np.zeros(num_envs, dtype=np.int64)

    @property
    def pool(self) -> ObjectPool:
        return self._pool

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        env_ids = np.asarray(env_ids)
        n = len(env_ids)
        pick = rng.integers(0, len(self.fallen), n)
        qpos, qvel = self.fallen.qpos[pick].copy(), self.fallen.qvel[pick].copy()
        turn = yaw_to_quat(rng.uniform(-np.pi, np.pi, n))
        qpos[:, 3:7] = quat_mul(turn, qpos[:, 3:7])
        qvel[:, 0:3] = quat_rotate(turn, qvel[:, 0:3])  # the angular part is in the pelvis frame
        history = None
        use_clip = np.zeros(n, dtype=bool)
        if self.reference is not None and not self.eval_mode:
            use_clip = rng.random(n) < self.config.clip_start_probability
        if use_clip.any():
            clip_qpos, clip_qvel, clip_history = self.reference.sample(int(use_clip.sum()), rng)
            qpos[use_clip], qvel[use_clip] = clip_qpos, clip_qvel
            history = np.full((n,) + clip_history.shape[1:], np.nan)
            history[use_clip] = clip_history
        self.target[env_ids] = np.column_stack((qpos[:, :2], np.full(n, STANDING_ROOT_HEIGHT)))
        self.iet_count[env_ids] = 0
        return EpisodeStarts(np.zeros(n, dtype=np.int64), qpos, qvel, np.tile(FAR_AWAY, (n, 1)),
                             np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), history)

    def goal_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return target_goal_features(batch.root_pos, batch.root_quat, self.target[env_ids])

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        head, foot = standing_heights()
        return stand_up_reward(batch.root_pos, batch.body_pos[:, HEAD, 2], batch.body_pos[:, FEET, 2],
                               self.target, head, foot, self.config.root_height_only)

    @property
    def upright_head_height(self) -> float:
        return UPRIGHT_HEAD_HEIGHT

    def target_distance(self, batch: CharacterBatch) -> np.ndarray:
        """Root height error (m) against the standing height: the scheduler's recover rule."""
        return np.abs(batch.root_pos[:, 2] - self.target[:, 2])


def _make_getup_floor(config, num_envs: int, split: str, demos) -> GetupFloorTask:
    reference = None
    if demos is not None and config.getup_floor.clip_start_probability > 0:
        try:
            reference = FloorClipReference(demos.bank, config.getup_floor.clip_start_seconds)
        except ValueError as error:
            log.warning("getup_floor task: generated fallen starts only (%s)", error)
    return GetupFloorTask(config.getup_floor, num_envs, split, reference, config.env.num_threads)


register_task("getup_floor", _make_getup_floor, object_context=False)
