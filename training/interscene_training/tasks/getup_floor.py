"""The getup_floor task: fall recovery, the policy behind the scheduler's recover step.

No furniture (the empty pool). Episodes start on the floor:

* *generated fallen states* (`generate_fallen_states`): the default standing pose, pushed
  horizontally at 1-3 m/s in a random direction, falls while holding random PD targets (the
  standing pose plus Gaussian noise, redrawn every 0.5 s), then holds the pose it reached until
  it settles; a state is kept when a body other than the feet is below `max_fallen_height` and
  the character is still (root and hinge speed limits). Vectorised over a batch of simulations,
  seeded (the split is mixed into the seed), generated once per task instance (and shared by
  instances with the same settings in one process);
* with `clip_start_probability` (training only), a frame of a getup_floor clip
  (reference-state init; the DeepMimic get-up clips lie face up / face down at their start) from
  its first `clip_start_seconds` (<= 0: anywhere), its discriminator history from the clip. With
  `backplay_window` > 0 the frames come through the backplay curriculum (`tasks/backplay.py`):
  first those at most that many seconds before the clip stands (its "standing" phase: the root
  near the standing height, with `standing_phase_upright` the head upright too), the window
  moving back towards the floor as those episodes finish by IET.

Every start is moved to the origin (xy) and turned by a random yaw. Target: the standing root
height above the start's root xy, as `scheduling.expansion.recover_step` sets it. Goal features:
`features.target_goal_features` (target minus root, heading frame). Reward: r^G of the paper
(`tasks.getup.stand_up_reward`); with `root_height_only` its root term measures the height only.
With `reward` another of the get-up rewards (`getup.getup_reward`: e.g. "near_upright", the root
term gated by the head height, so kneeling earns little), and with `rise_shaping` > 0 the
potential-based shaping towards a balanced rise (`rise_shaping.py`: CoM over the feet, root up to
the standing height), as for the seated get-up. With `tracking_weight` > 0 (training only) the
reward of clip-started episodes, and with `tracking_fallen` of fallen ones, is blended with a
DeepMimic-style tracking term along a getup_floor clip, and `tracking_fail_height` ends the
episodes that leave it (`clip_tracking.py`); `tracking_stabilise` keeps the pelvis of clip
starts upright along their clip while the policy learns (`clip_stabiliser.py`).
Success (`target_distance`, `success_radius`): the root height within `iet_radius` (0.2 m) of the
standing height, the scheduler's recover rule (machine.py: height distance, no fall check). The
environment's fall check is off (`checks_falls = False`): episodes end on time-out or IET.
The discriminator sees no object state.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import time
from dataclasses import dataclass

import numpy as np

from interscene_core.actions import clamp_to_joint_ranges
from interscene_core.features import TARGET_GOAL_LAYOUT, target_goal_features
from interscene_core.humanoid import BODY_NAMES, HEAD_BODY_ID, PhysicsConfig
from interscene_core.standing_targets import STANDING_ROOT_HEIGHT, UPRIGHT_HEAD_HEIGHT

from ..config import GetupFloorTaskConfig
from ..demos import ClipStates, draw_entries, phase_weighted
from ..object_pool import ObjectPool, empty_pool
from ..vec_env import CharacterBatch, VecPhysics
from .assist import AssistedRising
from .backplay import ReferenceCurriculum
from .base import EpisodeStarts, TargetWithIET, Task, register_task, standing_starts, turned_about_origin
from .clip_stabiliser import ClipStabiliser
from .clip_tracking import ClipTracking
from .getup import getup_reward
from .rise_shaping import RiseShaping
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


class FloorClipReference:
    """RSI states from the getup_floor clips of a demo bank, frame by frame, in the shape the
    backplay curriculum (`tasks.backplay.ReferenceCurriculum`) expects of a clip reference.

    Entries are the clips' grid frames within their first `max_seconds` (<= 0: the whole clip).
    Each frame has a phase: "getup" before the clip's root first comes within `standing_radius`
    (m) of the standing root height - with `standing_head_height` (m, world z of the head body's
    origin) also the head at least that high - and "standing" from there on; backplay measures lead
    times to the "standing" phase. `probabilities` (per entry; None = uniform) is what the
    curriculum sets.
    """

    PHASES = ("getup", "standing")

    def __init__(self, bank, max_seconds: float, standing_radius: float = 0.2,
                 standing_head_height: float | None = None):
        lib = bank.library
        slots = [s for s, c in enumerate(bank.clip_ids) if lib.clips[c].kind == "getup_floor"]
        if not slots:
            raise ValueError("no getup_floor clip among the demos")
        self.bank = bank
        self.slots = np.array(slots, dtype=np.int64)
        self._states = ClipStates(bank, slots, [len(bank.times[s]) for s in slots])
        entries, standing = [], []
        for k, s in enumerate(slots):
            times = bank.times[s]
            rows = len(times) if max_seconds <= 0 else max(int(np.searchsorted(times, max_seconds, "right")), 1)
            frames = lib.frames_at(np.full(len(times), bank.clip_ids[s]), times)
            standing_now = frames.root_pos[:, 2] >= STANDING_ROOT_HEIGHT - standing_radius
            if standing_head_height is not None:
                standing_now &= frames.body_pos[:, HEAD_BODY_ID, 2] >= standing_head_height
            up = np.flatnonzero(standing_now)
            standing.append(times[up[0]] if len(up) else np.nan)
            entries += [(k, r) for r in range(rows)]
        self.entries = np.array(entries, dtype=np.int64)
        self._standing_times = np.array(standing)
        times = self.entry_times()
        self.entry_phases = np.where(times >= np.nan_to_num(self._standing_times[self.entries[:, 0]], nan=np.inf),
                                     "standing", "getup").astype(object)
        self.probabilities: np.ndarray | None = None

    @property
    def library(self):
        """The motion library of the clips (`MotionLibrary.frames_at` gives their frames)."""
        return self.bank.library

    @property
    def clip_ids(self) -> np.ndarray:
        """(n_clips,) library indices of the reference's clips."""
        return np.asarray(self.bank.clip_ids, dtype=np.int64)[self.slots]

    def entry_clips_times(self, entries: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Library clip index (n,) and clip time (n,) s of `entries` (n,)."""
        k, row = self.entries[entries, 0], self.entries[entries, 1]
        times = np.array([self.bank.times[self.slots[i]][r] for i, r in zip(k, row)])
        return self.clip_ids[k], times

    def entry_times(self) -> np.ndarray:
        """(n_entries,) clip time (s) of every entry."""
        return np.array([self.bank.times[self.slots[k]][r] for k, r in self.entries])

    def phase_start_times(self, phase: str) -> np.ndarray:
        """(n_entries,) time (s) at which `phase` begins in each entry's clip (NaN: never)."""
        if phase not in self.PHASES:
            raise ValueError(f"getup_floor clips have the phases {', '.join(self.PHASES)}, not {phase!r}")
        starts = np.zeros(len(self.slots)) if phase == "getup" else self._standing_times
        return starts[self.entries[:, 0]]

    def with_phase_weights(self, weights: dict[str, float]) -> "FloorClipReference":
        """A copy drawing each phase with probability proportional to its weight (uniform within)."""
        weighted = copy.copy(self)
        weighted.probabilities = phase_weighted(self.entry_phases, weights, self.PHASES, "getup_floor")
        return weighted

    def sample(self, n: int, rng: np.random.Generator):
        """qpos (n, 35), qvel (n, 34), discriminator history (n, K, 125) of frames drawn by
        `probabilities` (root over the origin, random yaw), and the entries drawn (n,)."""
        chosen = draw_entries(len(self.entries), self.probabilities, n, rng)
        k, row = self.entries[chosen, 0], self.entries[chosen, 1]
        return (*self._states.states_at(self.slots[k], row, rng), chosen)


class GetupFloorTask(ClipStabiliser, ClipTracking, RiseShaping, AssistedRising, ReferenceCurriculum,
                     TargetWithIET, Task):
    name = "getup_floor"
    goal_layout = TARGET_GOAL_LAYOUT
    checks_falls = False

    def __init__(self, config: GetupFloorTaskConfig, num_envs: int, split: str = "train",
                 reference: FloorClipReference | None = None, num_threads: int = 1):
        super().__init__(num_envs)
        self.config, self.split = config, split
        self._set_reference(reference, config)
        self._pool = empty_pool()
        self.fallen = cached_fallen_states(config, split, num_threads)
        self.target = np.zeros((num_envs, 3))
        self.iet_count = np.zeros(num_envs, dtype=np.int64)
        self._init_assist(num_envs)
        self._init_shaping(num_envs, config.rise_shaping)
        self._init_tracking(num_envs, self.reference)
        self._clip_started = np.zeros(num_envs, dtype=bool)
        self._init_stabiliser(num_envs, self._pool.models[0].body_subtreemass[1])

    @property
    def pool(self) -> ObjectPool:
        return self._pool

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        env_ids = np.asarray(env_ids)
        starts = self._mixed_starts(env_ids, rng, self.config.clip_start_probability, self._fallen_starts)
        self._start_assisted_episodes(env_ids, rng, starts.qpos[:, 2])
        self._start_shaped_episodes(env_ids)
        self._start_stabilised(env_ids, self._clip_started[env_ids], starts.qpos)
        n = len(env_ids)
        self.target[env_ids] = np.column_stack((starts.qpos[:, :2], np.full(n, STANDING_ROOT_HEIGHT)))
        self.iet_count[env_ids] = 0
        return starts

    def _fallen_starts(self, env_ids, rng) -> EpisodeStarts:
        n = len(env_ids)
        pick = rng.integers(0, len(self.fallen), n)
        qpos, qvel, _ = turned_about_origin(self.fallen.qpos[pick], self.fallen.qvel[pick],
                                            rng.uniform(-np.pi, np.pi, n))  # the root is over the origin
        self._start_tracking(env_ids, self._clips_lying_like(qpos[:, 3:7], rng), 0.0)
        self._clip_started[env_ids] = False
        if self.reference is not None:
            self.start_kind[env_ids] = "fallen"
        return self._starts(qpos, qvel)

    def _reference_starts(self, env_ids, rng) -> EpisodeStarts:
        qpos, qvel, history, entry = self.reference.sample(len(env_ids), rng)
        self.start_kind[env_ids] = self._start_kinds(entry)
        self._start_tracking(env_ids, *self.reference.entry_clips_times(entry))
        self._clip_started[env_ids] = True
        return self._starts(qpos, qvel, history)

    @staticmethod
    def _starts(qpos, qvel, history=None) -> EpisodeStarts:
        n = len(qpos)
        return EpisodeStarts(np.zeros(n, dtype=np.int64), qpos, qvel, np.tile(FAR_AWAY, (n, 1)),
                             np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), history)

    def goal_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return target_goal_features(batch.root_pos, batch.root_quat, self.target[env_ids])

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        """The get-up reward `config.reward` (`getup.getup_reward`, r^G by default) plus the rise
        shaping (`config.rise_shaping`), blended with the clip-tracking term in tracked episodes
        (`clip_tracking.py`); with an assist, also its per-step hold tracking."""
        self._track_hold(batch)
        self._track_stabilised_hold(self.holding(batch))
        task = getup_reward(self.config.reward, batch, self.target, self.config.root_height_only)
        return self._tracked_reward(batch, task) + self._shaping(batch)

    @property
    def upright_head_height(self) -> float:
        return UPRIGHT_HEAD_HEIGHT

    def target_distance(self, batch: CharacterBatch) -> np.ndarray:
        """Root height error (m) against the standing height: the scheduler's recover rule."""
        return np.abs(batch.root_pos[:, 2] - self.target[:, 2])


def _make_getup_floor(config, num_envs: int, split: str, demos) -> GetupFloorTask:
    reference, c = None, config.getup_floor
    tracks_fallen = c.tracking_weight > 0 and c.tracking_fallen
    if demos is not None and (c.clip_start_probability > 0 or tracks_fallen):
        try:
            reference = FloorClipReference(demos.bank, c.clip_start_seconds, c.iet_radius,
                                           UPRIGHT_HEAD_HEIGHT if c.standing_phase_upright else None)
        except ValueError as error:
            log.warning("getup_floor task: generated fallen starts only (%s)", error)
    return GetupFloorTask(c, num_envs, split, reference, config.env.num_threads)


register_task("getup_floor", _make_getup_floor, object_context=False)
