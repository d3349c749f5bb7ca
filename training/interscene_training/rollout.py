"""Collecting on-policy rollouts: (T, N) tensors of one iteration and per-episode statistics.

Actions are sampled on the learner's device from N(mean, std^2) with the fixed std, using a torch
generator owned by the collector (deterministic for a seed). Values are the critic's in reward
units; `next_values[t]` is V of the observation after step t *before* any reset (for the envs that
ended, V(final_obs)), so `ppo.gae` can bootstrap time-outs and IET ends but not falls.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from .env import TaskEnv
from .networks import ActorCritic


@dataclass
class Rollout:
    obs: torch.Tensor  # (T, N, O)
    actions: torch.Tensor  # (T, N, A)
    log_prob: torch.Tensor  # (T, N)
    values: torch.Tensor  # (T, N)
    next_values: torch.Tensor  # (T, N)
    task_reward: torch.Tensor  # (T, N)
    fell: torch.Tensor  # (T, N) bool
    ended: torch.Tensor  # (T, N) bool
    amp_obs: torch.Tensor  # (T, N, D)

    @property
    def num_samples(self) -> int:
        return self.obs.shape[0] * self.obs.shape[1]


@dataclass
class EpisodeStats:
    """Per-env accumulators and the episodes completed since the last `summary`.

    `start_kind` (optional, (num_envs,) labels kept up to date by the task, e.g. "approach" or
    "rsi_seated"): the summary then also breaks success, falls and early finishes down by what each episode
    started from (`episode/by_start/<kind>/success`, `.../fall`, `.../finished`, `.../count`). Where the
    steps report `held` (`StepResult.held`), the share of episodes that held is `episode/held` and
    `episode/by_start/<kind>/held`.
    """

    num_envs: int
    success_radius: float
    start_kind: np.ndarray | None = None
    returns: np.ndarray = field(init=False)
    lengths: np.ndarray = field(init=False)
    reached: np.ndarray = field(init=False)
    kinds: np.ndarray = field(init=False)  # the start kind of each env's running episode
    completed: list = field(default_factory=list)  # (return, length, reached, fell, finished, held, kind)
    reports_held: bool = field(init=False, default=False)

    def __post_init__(self):
        self.returns = np.zeros(self.num_envs)
        self.lengths = np.zeros(self.num_envs, dtype=np.int64)
        self.reached = np.zeros(self.num_envs, dtype=bool)
        self.held = np.zeros(self.num_envs, dtype=bool)
        self.kinds = np.full(self.num_envs, "", dtype=object)
        if self.start_kind is not None:
            self.kinds[:] = self.start_kind

    def record(self, result) -> None:
        """Accumulate one step; call after the environment has reset the envs that ended (the
        task's `start_kind` then already labels their next episodes)."""
        self.returns += result.reward
        self.lengths += 1
        self.reached |= result.target_distance < self.success_radius
        if result.held is not None:
            self.reports_held = True
            self.held |= result.held
        for i in np.flatnonzero(result.done):
            self.completed.append((self.returns[i], self.lengths[i], self.reached[i],
                                   result.fell[i], result.finished[i], self.held[i], self.kinds[i]))
            self.returns[i], self.lengths[i], self.reached[i], self.held[i] = 0.0, 0, False, False
            if self.start_kind is not None:
                self.kinds[i] = self.start_kind[i]

    def summary(self) -> dict[str, float]:
        if not self.completed:
            return {}
        *columns, kinds = zip(*self.completed)
        ret, length, reached, fell, finished, held = (np.array(x, dtype=float) for x in columns)
        kinds = np.array(kinds, dtype=object)
        self.completed = []
        out = {"episode/task_return": ret.mean(), "episode/length": length.mean(),
               "episode/success": reached.mean(), "episode/fall": fell.mean(),
               "episode/finished": finished.mean(), "episode/count": float(len(ret))}
        if self.reports_held:
            out["episode/held"] = held.mean()
        for kind in sorted(set(kinds) - {""}):
            mine = kinds == kind
            out[f"episode/by_start/{kind}/success"] = reached[mine].mean()
            out[f"episode/by_start/{kind}/fall"] = fell[mine].mean()
            out[f"episode/by_start/{kind}/finished"] = finished[mine].mean()
            if self.reports_held:
                out[f"episode/by_start/{kind}/held"] = held[mine].mean()
            out[f"episode/by_start/{kind}/count"] = float(mine.sum())
        return out


class RolloutCollector:
    """Steps `env` with `model` for `horizon` steps per call."""

    def __init__(self, env: TaskEnv, model: ActorCritic, horizon: int, device: torch.device, seed: int):
        self.env, self.model, self.horizon, self.device = env, model, horizon, device
        self.generator = torch.Generator(device="cpu").manual_seed(seed)
        self.obs = torch.from_numpy(env.reset())
        self.stats = EpisodeStats(env.num_envs, env.task.success_radius, env.task.start_kind)

    @torch.no_grad()
    def collect(self) -> Rollout:
        env, model, dev = self.env, self.model, self.device
        T, N = self.horizon, env.num_envs
        A = model.log_std.numel()
        buf = {name: torch.zeros((T, N) + shape) for name, shape in (
            ("obs", (env.obs_size,)), ("actions", (A,)), ("log_prob", ()), ("values", ()),
            ("next_values", ()), ("task_reward", ()), ("amp_obs", (env.amp_obs_size,)))}
        fell = torch.zeros((T, N), dtype=torch.bool)
        ended = torch.zeros((T, N), dtype=torch.bool)
        std = torch.exp(model.log_std)
        obs = self.obs
        value = model.value(obs.to(dev))
        for t in range(T):
            mean = model.action_mean(obs.to(dev))
            noise = torch.randn(mean.shape, generator=self.generator).to(dev)
            action = mean + std * noise
            buf["obs"][t] = obs
            buf["actions"][t] = action.cpu()
            buf["log_prob"][t] = model.log_prob(action, mean).cpu()
            buf["values"][t] = value.float().cpu()
            result = env.step(action.cpu().numpy())
            self.stats.record(result)
            obs = torch.from_numpy(result.obs)
            value = model.value(obs.to(dev))
            next_value = value.float().cpu()
            done = result.done
            if done.any():
                ids = torch.from_numpy(np.flatnonzero(done))
                final = torch.from_numpy(result.final_obs[done])
                next_value[ids] = model.value(final.to(dev)).float().cpu()
            buf["next_values"][t] = next_value
            buf["task_reward"][t] = torch.from_numpy(result.reward).float()
            buf["amp_obs"][t] = torch.from_numpy(result.amp_obs)
            fell[t] = torch.from_numpy(result.fell)
            ended[t] = torch.from_numpy(done)
        self.obs = obs
        return Rollout(fell=fell, ended=ended, **buf)
