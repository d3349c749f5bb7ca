"""Learner-only cost of configuration variants, on synthetic rollouts with the real tensor shapes.

Each variant changes a few fields of the base configuration; its cost is the wall time of one
`Learner.update` (PPO epochs + discriminator steps) divided by the rollout's env steps, the best of
interleaved rounds (the machine is shared: the minimum is the least disturbed), printed with the ratio to
the base variant measured in the same run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import torch

from interscene_core.features import DISCRIMINATOR_FRAME_SIZE, OBJECT_STATE_SIZE
from interscene_core.humanoid import NUM_DOF

from .config import TrainConfig, apply_overrides, hidden_sizes
from .learner import Learner
from .networks import ActorCritic, Discriminator
from .rollout import Rollout

VARIANTS: dict[str, dict] = {
    "base (512,256) mb2048 ep4": {},
    "paper nets (1024,512)": {"net.actor": "1024,512", "net.critic": "1024,512",
                              "net.discriminator": "1024,512"},
    "paper nets + 6 epochs": {"net.actor": "1024,512", "net.critic": "1024,512",
                              "net.discriminator": "1024,512", "ppo.epochs": 6},
    "nets (256,256)": {"net.actor": "256,256", "net.critic": "256,256", "net.discriminator": "256,256"},
    "epochs 2": {"ppo.epochs": 2},
    "epochs 6": {"ppo.epochs": 6},
    "minibatch 4096": {"ppo.minibatch": 4096},
    "minibatch 1024": {"ppo.minibatch": 1024},
    "disc minibatch 512": {"amp.minibatch": 512},
    "disc minibatch 2048": {"amp.minibatch": 2048},
    "grad penalty every 4": {"amp.grad_penalty_every": 4},
    "bf16 autocast": {"bf16": True},
    "disc 2 frames": {"env.disc_frames": 2},
    "no AMP (style weight 0)": {"ppo.style_weight": 0.0},
}


class _RandomBank:
    """Like demos.DemoBank: samples are rows gathered from a bank drawn once."""

    def __init__(self, size: int, rows: int = 20_000):
        self.rows = np.random.default_rng(0).normal(size=(rows, size)).astype(np.float32)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        return self.rows[rng.integers(0, len(self.rows), n)]


@dataclass
class _RandomDemos:
    bank: _RandomBank
    with_object: bool = True


def synthetic_rollout(horizon: int, num_envs: int, obs_size: int, amp_size: int, seed: int) -> Rollout:
    g = torch.Generator().manual_seed(seed)
    shape = (horizon, num_envs)
    rand = lambda *s: torch.randn(shape + s, generator=g)  # noqa: E731
    ended = torch.rand(shape, generator=g) < 0.01
    return Rollout(obs=rand(obs_size), actions=rand(NUM_DOF) * 0.1, log_prob=rand(), values=rand(),
                   next_values=rand(), task_reward=torch.rand(shape, generator=g), fell=ended & (rand() > 0),
                   ended=ended, amp_obs=rand(amp_size))


def build_variant(config: TrainConfig, obs_size: int):
    """A learner with random weights and a synthetic rollout of the variant's shapes."""
    device = torch.device(config.device)
    frames = config.env.disc_frames
    amp_size = frames * DISCRIMINATOR_FRAME_SIZE + OBJECT_STATE_SIZE
    model = ActorCritic(obs_size, NUM_DOF, hidden_sizes(config.net.actor), hidden_sizes(config.net.critic),
                        config.net.log_std).to(device)
    disc = demos = None
    if config.ppo.style_weight > 0:
        disc = Discriminator(DISCRIMINATOR_FRAME_SIZE, frames, OBJECT_STATE_SIZE,
                             hidden_sizes(config.net.discriminator)).to(device)
        demos = _RandomDemos(_RandomBank(amp_size))
    learner = Learner(config, model, disc, demos, device, seed=0)
    rollout = synthetic_rollout(config.ppo.horizon, config.env.num_envs, obs_size, amp_size, seed=0)
    learner.warm_up(rollout)
    return learner, rollout


def time_update(learner: Learner, rollout: Rollout) -> float:
    """Seconds per env step of one Learner.update."""
    start = time.perf_counter()
    learner.update(rollout)
    return (time.perf_counter() - start) / rollout.num_samples


def run_sweep(config: TrainConfig, obs_size: int = 252, rounds: int = 3,
              variants: dict[str, dict] | None = None) -> dict[str, float]:
    """Time every variant once per round (interleaved, so load changes hit all alike); best per variant."""
    variants = VARIANTS if variants is None else variants
    config = apply_overrides(config, {"amp.replay_size": 20_000})  # speed does not depend on it
    print(f"== learner variants ({config.env.num_envs} envs x {config.ppo.horizon} steps per update, "
          f"{torch.get_num_threads()} torch threads, best of {rounds} interleaved rounds)")
    built = {name: build_variant(apply_overrides(config, o), obs_size) for name, o in variants.items()}
    best = {name: float("inf") for name in variants}
    for _ in range(rounds):
        for name, (learner, rollout) in built.items():
            best[name] = min(best[name], time_update(learner, rollout))
    base = next(iter(best.values()))
    for name, seconds in best.items():
        print(f"{name:32s} {seconds * 1e6:9.1f} us per env step  {1 / seconds:8.0f} env steps/s  "
              f"ratio to base {seconds / base:.2f}", flush=True)
    return best
