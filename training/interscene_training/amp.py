"""Adversarial motion prior: discriminator losses, style reward and the agent replay buffer.

A discriminator sample is K stacked discriminator frames (features.discriminator_frame, newest
first) followed by the target object's state (features.object_state_features), as `env.TaskEnv`
builds it. Labels: agent and replay samples 0, demo samples 1. The loss of one minibatch is

    BCE = 0.5 (BCE(agent+replay logits, 0) + BCE(demo logits, 1))
        + logit_reg * |W_out|^2 + grad_penalty * mean |d logit_demo / d x_demo|^2
        + weight_decay * sum of all |W|^2

with the gradient taken with respect to the *normalised* demo input, and the style reward of a
sample is -log(max(1 - sigmoid(logit), 1e-4)) * reward_scale.
"""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from .networks import Discriminator


def bce_loss(agent_logits: torch.Tensor, demo_logits: torch.Tensor) -> torch.Tensor:
    """0.5 (mean BCE of agent logits against 0 + mean BCE of demo logits against 1)."""
    agent = F.binary_cross_entropy_with_logits(agent_logits, torch.zeros_like(agent_logits))
    demo = F.binary_cross_entropy_with_logits(demo_logits, torch.ones_like(demo_logits))
    return 0.5 * (agent + demo)


def gradient_penalty(demo_logits: torch.Tensor, demo_inputs: torch.Tensor) -> torch.Tensor:
    """mean over samples of |d logit / d input|^2 (`demo_inputs` must require grad)."""
    (grad,) = torch.autograd.grad(demo_logits.sum(), demo_inputs, create_graph=True)
    return grad.pow(2).sum(dim=-1).mean()


def logit_regularization(disc: Discriminator) -> torch.Tensor:
    return disc.mlp.output_layer.weight.pow(2).sum()


def weight_decay_term(disc: Discriminator) -> torch.Tensor:
    return sum(layer.weight.pow(2).sum() for layer in disc.mlp.layers)


def style_reward(logits: torch.Tensor, scale: float) -> torch.Tensor:
    """-log(max(1 - sigmoid(logit), 1e-4)) * scale."""
    prob = torch.sigmoid(logits)
    return -torch.log(torch.clamp_min(1.0 - prob, 1e-4)) * scale


def discriminator_loss(disc: Discriminator, agent: torch.Tensor, demo: torch.Tensor, config,
                       with_grad_penalty: bool) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Loss of one minibatch (raw, unnormalised inputs; agent = fresh + replay samples).

    `config` is a `config.AMPConfig`; when `with_grad_penalty`, the penalty is weighted by
    grad_penalty * grad_penalty_every so that computing it every k-th minibatch keeps its mean.
    """
    agent_n = disc.normalize(agent)
    demo_n = disc.normalize(demo).detach().requires_grad_(with_grad_penalty)
    agent_logits = disc.logits_normalized(agent_n).float()
    demo_logits = disc.logits_normalized(demo_n).float()
    bce = bce_loss(agent_logits, demo_logits)
    total = bce + config.logit_reg * logit_regularization(disc) \
        + config.weight_decay * weight_decay_term(disc)
    stats = {"disc_bce": bce.detach(),
             "disc_agent_acc": (agent_logits < 0).float().mean().detach(),
             "disc_demo_acc": (demo_logits > 0).float().mean().detach(),
             "disc_agent_logit": agent_logits.mean().detach(),
             "disc_demo_logit": demo_logits.mean().detach()}
    if with_grad_penalty:
        penalty = gradient_penalty(demo_logits, demo_n)
        total = total + config.grad_penalty * max(1, config.grad_penalty_every) * penalty
        stats["disc_grad_penalty"] = penalty.detach()
    return total, stats


class ReplayBuffer:
    """Ring buffer of past agent discriminator samples, stored as float16 (sampling returns float32).

    Values beyond float16's finite range (|x| > 65504, a diverging simulation) are clipped to it on
    insert, and NaN is stored as 0, so no inf or NaN enters the buffer.
    """

    def __init__(self, capacity: int, size: int):
        self.data = np.zeros((capacity, size), dtype=np.float16)
        self.capacity = capacity
        self.count = 0
        self._next = 0

    def __len__(self) -> int:
        return self.count

    def insert(self, samples: np.ndarray) -> None:
        samples = np.asarray(samples)[-self.capacity:]
        limit = float(np.finfo(np.float16).max)
        samples = np.nan_to_num(samples, nan=0.0, posinf=limit, neginf=-limit).clip(-limit, limit)
        n = len(samples)
        end = self._next + n
        if end <= self.capacity:
            self.data[self._next:end] = samples
        else:
            first = self.capacity - self._next
            self.data[self._next:] = samples[:first]
            self.data[: n - first] = samples[first:]
        self._next = end % self.capacity
        self.count = min(self.capacity, self.count + n)

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        if self.count == 0:
            raise ValueError("the replay buffer is empty")
        return self.data[rng.integers(0, self.count, n)].astype(np.float32)
