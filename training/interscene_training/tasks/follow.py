"""The trajectory-following task: the navigation controller's policy (paper Sec. 3.4).

No furniture (the empty pool; its object body is parked under the floor and collides with
nothing). Every episode gets a timed root path that starts at the character's start position,
stored on a 0.1 s grid (the paper's spacing) for the episode plus the goal's 1 s look-ahead:

* *random* paths (`random_trajectories`): pieces of 1-3 s, each with a walking speed (0.5-1.5 m/s;
  the first piece draws one, later pieces keep the previous speed or, with
  `speed_change_probability`, draw a new one; speed changes ramp at `acceleration`), a constant
  turn rate (|w| <= 2 rad/s, or none), sometimes a stop (speed 0) and rarely a sharp turn (a
  heading jump of 0.8-2.4 rad) at the start of a piece;
* *polyline* paths (`polyline_trajectories`, share `polyline_probability`): 1-4 straight segments
  of 1-4 m with corners of up to 2.4 rad, timed by `planning.time_path` with its corner slow-down
  at one speed, as the planner times what the scheduler sends; the path holds its end point.

Starts: `rsi_probability` of the resets begin from a frame of a locomotion clip (reference-state
init, the whole frame turned by a random yaw, its discriminator history from the clip) and the path
leaves along the root's velocity at its speed (clipped to max_speed); the others stand in the
default pose at a random yaw with a path in a random direction, from rest.

Goal: `features.follow_goal_features` of the path's points at t, t+0.1, ..., t+0.9 s (t = time
since the episode start; the first point is the current one, as `planning.future_targets`
gives it). Reward exp(-2 |root xy - path(t)|^2) (the paper's); `target_distance` is that xy
distance; the episode fails (ended like a fall: no bootstrap) when it exceeds `max_distance`
(1 m; the related work used 4 m), except in evaluation. The discriminator sees no object state.

Evaluation (`eval_mode`): the path holds its final point for the last `eval_settle_seconds` of the
episode, so "arrived" can be judged at the end; `final_point` gives that point. The train and test
splits draw their paths from different random streams (the split mixes into the seed).
"""

from __future__ import annotations

import logging

import numpy as np

from interscene_core.features import FOLLOW_GOAL_LAYOUT, FOLLOW_TARGET_DT, FOLLOW_TARGETS, follow_goal_features
from interscene_core.planning.trajectory import time_path
from interscene_core.rotations import heading_angle

from ..config import FollowTaskConfig
from ..demos import ClipStates
from ..object_pool import ObjectPool, empty_pool
from ..vec_env import CharacterBatch
from .base import EpisodeStarts, Task, register_task, standing_starts
from .reach import FAR_AWAY

log = logging.getLogger(__name__)

PATH_DT = FOLLOW_TARGET_DT
"""s between the stored samples of a training path (the paper's 0.1 s)."""
LOOKAHEAD = FOLLOW_TARGETS * FOLLOW_TARGET_DT
"""s of path the goal needs beyond the current time."""
SPLIT_STREAMS = {"train": 0, "test": 1}


def sample_paths(paths: np.ndarray, times: np.ndarray, dt: float = PATH_DT,
                 rows: np.ndarray | None = None) -> np.ndarray:
    """Points (n, K, 2) of grid paths (N, T, 2) (sample k at k dt s) at `times` (n, K) s, linear
    between samples, holding the first / last sample outside [0, (T-1) dt]; `rows` (n,) picks
    the paths (default: all, n = N)."""
    rows = np.arange(len(paths)) if rows is None else np.asarray(rows)
    last = paths.shape[1] - 1
    u = np.clip(np.asarray(times, dtype=np.float64) / dt, 0.0, last)
    i0 = np.minimum(np.floor(u).astype(np.int64), max(last - 1, 0))
    frac = (u - i0)[..., None]
    i1 = np.minimum(i0 + 1, last)
    r = rows[:, None]
    return paths[r, i0] * (1.0 - frac) + paths[r, i1] * frac


def random_trajectories(start_xy: np.ndarray, heading: np.ndarray, start_speed: np.ndarray, steps: int,
                        rng: np.random.Generator, c: FollowTaskConfig, dt: float = PATH_DT) -> np.ndarray:
    """(n, steps + 1, 2) random piecewise paths sampled every `dt` s from `start_xy` (n, 2),
    leaving along `heading` (n,) rad at `start_speed` (n,) m/s (see the module docstring).

    Pieces are whole numbers of intervals. Interval k (from sample k to k+1) is walked at the
    speed of its midpoint along one heading; the heading changes between consecutive intervals
    by at most max_turn_rate * dt, except by a sharp turn at the first interval of a piece."""
    n = len(heading)
    lo = max(1, int(round(c.min_segment / dt)))
    hi = max(lo, int(round(c.max_segment / dt)))
    pieces = steps // lo + 2
    piece_steps = rng.integers(lo, hi + 1, (n, pieces))
    piece_start = np.cumsum(piece_steps, axis=1) - piece_steps  # (n, S) first interval of each piece
    k = np.arange(steps)
    piece = (piece_start[:, None, :] <= k[None, :, None]).sum(axis=-1) - 1  # (n, steps)

    new_speed = rng.uniform(c.min_speed, c.max_speed, (n, pieces))
    change = rng.random((n, pieces)) < c.speed_change_probability
    change[:, 0] = True
    cruise = np.take_along_axis(new_speed, np.maximum.accumulate(
        np.where(change, np.arange(pieces), 0), axis=1), axis=1)
    speed = np.where(rng.random((n, pieces)) < c.stop_probability, 0.0, cruise)
    turn = rng.uniform(-c.max_turn_rate, c.max_turn_rate, (n, pieces))
    turn *= rng.random((n, pieces)) >= c.straight_probability
    sharp = rng.random((n, pieces)) < c.sharp_turn_probability
    sharp[:, 0] = False
    sharp_angle = np.where(sharp, rng.choice((-1.0, 1.0), (n, pieces))
                           * rng.uniform(c.min_sharp_turn, c.max_sharp_turn, (n, pieces)), 0.0)
    previous = np.concatenate((np.asarray(start_speed, dtype=np.float64)[:, None], speed[:, :-1]), axis=1)
    ramp = np.minimum(np.abs(speed - previous) / max(c.acceleration, 1e-9), 0.5 * piece_steps * dt)

    def at(values):  # per-piece values -> per-interval values
        return np.take_along_axis(values, piece, axis=1)

    into = (k[None, :] + 0.5 - at(piece_start)) * dt  # s into the piece at the interval's midpoint
    r = at(ramp)
    alpha = np.where(r > 0, np.clip(into / np.maximum(r, 1e-12), 0.0, 1.0), 1.0)
    v = at(previous) + (at(speed) - at(previous)) * alpha
    jump = np.where(k[None, :] == at(piece_start), at(sharp_angle), 0.0)
    turned = np.concatenate((np.zeros((n, 1)), np.cumsum(at(turn) * dt, axis=1)[:, :-1]), axis=1)
    h = np.asarray(heading, dtype=np.float64)[:, None] + np.cumsum(jump, axis=1) + turned
    step = (v * dt)[..., None] * np.stack((np.cos(h), np.sin(h)), axis=-1)
    out = np.empty((n, steps + 1, 2))
    out[:, 0] = start_xy
    out[:, 1:] = np.asarray(start_xy, dtype=np.float64)[:, None, :] + np.cumsum(step, axis=1)
    return out


def polyline_trajectories(start_xy: np.ndarray, heading: np.ndarray, steps: int, rng: np.random.Generator,
                          c: FollowTaskConfig, dt: float = PATH_DT) -> np.ndarray:
    """(n, steps + 1, 2) planner-like paths sampled every `dt` s: polylines from `start_xy` (n, 2)
    leaving along `heading` (n,), timed by `planning.time_path` (corner slow-down) at a speed
    uniform in [min_speed, max_speed] (lowered by under one sample's worth so the path's duration
    is a whole number of samples), holding their end point."""
    n = len(heading)
    most = c.polyline_max_corners + 1
    segments = rng.integers(1, most + 1, n)
    lengths = rng.uniform(c.polyline_min_length, c.polyline_max_length, (n, most))
    corners = rng.uniform(-c.polyline_max_corner, c.polyline_max_corner, (n, most))
    corners[:, 0] = 0.0
    speeds = rng.uniform(c.min_speed, c.max_speed, n)
    times = np.arange(steps + 1) * dt
    out = np.empty((n, steps + 1, 2))
    for i in range(n):
        m = segments[i]
        direction = heading[i] + np.cumsum(corners[i, :m])
        legs = lengths[i, :m, None] * np.stack((np.cos(direction), np.sin(direction)), axis=-1)
        points = np.asarray(start_xy[i], dtype=np.float64) + np.vstack((np.zeros(2), np.cumsum(legs, axis=0)))
        timed = time_path(points, float(speeds[i]), dt)
        # Slow down a little so the duration is a whole number of samples: the grid then holds
        # exactly the samples time_path gives the scheduler (durations scale with 1 / speed).
        whole = np.ceil(timed.duration / dt - 1e-6) * dt
        if whole - timed.duration > 1e-9:
            timed = time_path(points, float(speeds[i]) * timed.duration / whole, dt)
        out[i] = timed.position_at(times)
    return out


class LocomotionReference(ClipStates):
    """RSI states from the locomotion clips of a demo bank whose mean root speed is at most
    `max_speed` (m/s), any frame (`demos.ClipStates`)."""

    def __init__(self, bank, max_speed: float):
        lib = bank.library
        slots = [s for s, c in enumerate(bank.clip_ids) if lib.clips[c].kind == "locomotion"
                 and np.linalg.norm(lib.clips[c].root_lin_vel[:, :2], axis=1).mean() <= max_speed]
        if not slots:
            raise ValueError(f"no locomotion clip with a mean root speed <= {max_speed} m/s")
        super().__init__(bank, slots, [len(bank.times[s]) for s in slots])


class FollowTask(Task):
    name = "follow"
    goal_layout = FOLLOW_GOAL_LAYOUT

    def __init__(self, config: FollowTaskConfig, num_envs: int, split: str = "train",
                 reference: LocomotionReference | None = None):
        super().__init__(num_envs)
        if split not in SPLIT_STREAMS:
            raise ValueError(f"unknown split '{split}'; known: {', '.join(SPLIT_STREAMS)}")
        self.config, self.split, self.reference = config, split, reference
        self._pool = empty_pool()
        self.time = np.zeros(num_envs)  # s since each episode's start
        self.paths = np.zeros((num_envs, 2, 2))  # (N, T, 2), sized at the first reset
        self.final_point = np.zeros((num_envs, 2))  # where each path ends (holds in evaluation)

    @property
    def pool(self) -> ObjectPool:
        return self._pool

    @property
    def success_radius(self) -> float:
        return self.config.success_radius

    @property
    def path_steps(self) -> int:
        """Intervals of a stored path: the episode plus the goal's look-ahead."""
        return int(np.ceil((self.episode_seconds + LOOKAHEAD) / PATH_DT - 1e-9)) + 1

    def sample_starts(self, env_ids, rng) -> EpisodeStarts:
        env_ids = np.asarray(env_ids)
        n, c, steps = len(env_ids), self.config, self.path_steps
        stream = np.random.default_rng([int(rng.integers(0, 2**62)), SPLIT_STREAMS[self.split]])
        if self.paths.shape[1] != steps + 1:
            self.paths = np.zeros((self.num_envs, steps + 1, 2))
        qpos, qvel = standing_starts(np.zeros((n, 2)), stream.uniform(-np.pi, np.pi, n))
        heading = stream.uniform(-np.pi, np.pi, n)
        speed = np.zeros(n)
        history = None
        use_rsi = np.zeros(n, dtype=bool)
        if self.reference is not None and not self.eval_mode:
            use_rsi = stream.random(n) < c.rsi_probability
        if use_rsi.any():
            ref_qpos, ref_qvel, ref_history = self.reference.sample(int(use_rsi.sum()), stream)
            qpos[use_rsi], qvel[use_rsi] = ref_qpos, ref_qvel
            velocity = ref_qvel[:, :2]
            moving = np.linalg.norm(velocity, axis=1)
            heading[use_rsi] = np.where(moving > 0.1, np.arctan2(velocity[:, 1], velocity[:, 0]),
                                        heading_angle(ref_qpos[:, 3:7]))
            speed[use_rsi] = np.minimum(moving, c.max_speed)
            history = np.full((n,) + ref_history.shape[1:], np.nan)
            history[use_rsi] = ref_history
        start = qpos[:, :2].copy()
        polyline = stream.random(n) < c.polyline_probability
        paths = np.empty((n, steps + 1, 2))
        if (~polyline).any():
            paths[~polyline] = random_trajectories(start[~polyline], heading[~polyline], speed[~polyline],
                                                   steps, stream, c)
        if polyline.any():
            paths[polyline] = polyline_trajectories(start[polyline], heading[polyline], steps, stream, c)
        if self.eval_mode:  # hold the final point for the last eval_settle_seconds
            end = int(round(max(self.episode_seconds - c.eval_settle_seconds, PATH_DT) / PATH_DT))
            paths[:, end:] = paths[:, end: end + 1]
        self.paths[env_ids] = paths
        self.final_point[env_ids] = paths[:, -1]
        self.time[env_ids] = 0.0
        return EpisodeStarts(np.zeros(n, dtype=np.int64), qpos, qvel, np.tile(FAR_AWAY, (n, 1)),
                             np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)), history)

    def advance(self, dt: float) -> None:
        self.time += dt

    def targets(self, env_ids: np.ndarray | None = None) -> np.ndarray:
        """(n, 10, 2) world root xy targets of the goal at each env's current time."""
        ids = np.arange(self.num_envs) if env_ids is None else np.asarray(env_ids)
        times = self.time[ids, None] + FOLLOW_TARGET_DT * np.arange(FOLLOW_TARGETS)
        return sample_paths(self.paths, times, PATH_DT, ids)

    def current_point(self) -> np.ndarray:
        """(num_envs, 2) where each path says the root should be now."""
        return sample_paths(self.paths, self.time[:, None], PATH_DT)[:, 0]

    def goal_features(self, batch: CharacterBatch, env_ids) -> np.ndarray:
        return follow_goal_features(batch.root_pos, batch.root_quat, self.targets(env_ids))

    def target_distance(self, batch: CharacterBatch) -> np.ndarray:
        return np.linalg.norm(batch.root_pos[:, :2] - self.current_point(), axis=-1)

    def reward(self, batch: CharacterBatch, prev_root_pos, dt: float) -> np.ndarray:
        return np.exp(-2.0 * self.target_distance(batch) ** 2)

    def failed(self, batch: CharacterBatch) -> np.ndarray:
        """The root is farther than max_distance from the path's current point (not in evaluation)."""
        if self.eval_mode or self.config.max_distance <= 0:
            return np.zeros(self.num_envs, dtype=bool)
        return self.target_distance(batch) > self.config.max_distance


def _make_follow(config, num_envs: int, split: str, demos) -> FollowTask:
    reference = None
    if demos is not None and config.follow.rsi_probability > 0:
        try:
            reference = LocomotionReference(demos.bank, config.follow.rsi_max_speed)
        except ValueError as error:
            log.warning("follow task: standing starts only (%s)", error)
    return FollowTask(config.follow, num_envs, split, reference)


register_task("follow", _make_follow, object_context=False)
