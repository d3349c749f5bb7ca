"""Networks and running normalisers of the learner (torch).

All three networks are ReLU MLPs over normalised inputs. Parameter names follow the deployment
contract of `interscene_core.checkpoint`: an MLP's linear layers are ``<net>.layers.<k>.weight``
/ ``.bias`` (k = 0, 1, ...), the last layer is the output; a normaliser stores ``mean``, ``var``
and ``count``.
"""

from __future__ import annotations

import math

import torch
from torch import nn


class RunningNormalizer(nn.Module):
    """Running mean/variance over batches (parallel Welford); normalises and clips to +-clip."""

    def __init__(self, size: int, clip: float = 5.0, eps: float = 1e-5):
        super().__init__()
        self.clip = clip
        self.eps = eps
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))

    @torch.no_grad()
    def update(self, x: torch.Tensor) -> None:
        x = x.reshape(-1, self.mean.numel())
        n = x.shape[0]
        if n == 0:
            return
        # Batch moments in float32 (fast), the running merge in float64 (no drift over long runs).
        batch_var, batch_mean = torch.var_mean(x.float(), dim=0, unbiased=False)
        batch_var, batch_mean = batch_var.to(torch.float64), batch_mean.to(torch.float64)
        total = self.count + n
        delta = batch_mean - self.mean
        self.mean += delta * n / total
        m2 = self.var * self.count + batch_var * n + delta**2 * self.count * n / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        mean = self.mean.to(x.dtype)
        std = torch.sqrt(self.var.to(x.dtype) + self.eps)
        return torch.clamp((x - mean) / std, -self.clip, self.clip)

    def scale(self, x: torch.Tensor) -> torch.Tensor:
        """(x - mean) / std without clipping, for value targets."""
        return (x - self.mean.to(x.dtype)) / torch.sqrt(self.var.to(x.dtype) + self.eps)

    def denormalize(self, y: torch.Tensor) -> torch.Tensor:
        """Inverse of the normalisation (without clipping), for value targets."""
        return y * torch.sqrt(self.var.to(y.dtype) + self.eps) + self.mean.to(y.dtype)


class MLP(nn.Module):
    """Linear layers with ReLU between them; `output_gain` scales the output layer's init."""

    def __init__(self, in_size: int, hidden: tuple[int, ...], out_size: int, output_gain: float = 1.0):
        super().__init__()
        sizes = (in_size,) + tuple(hidden) + (out_size,)
        self.layers = nn.ModuleList(nn.Linear(a, b) for a, b in zip(sizes[:-1], sizes[1:]))
        for layer in self.layers[:-1]:
            nn.init.kaiming_uniform_(layer.weight, a=math.sqrt(5))
            nn.init.zeros_(layer.bias)
        with torch.no_grad():
            self.layers[-1].weight.mul_(output_gain)
            nn.init.zeros_(self.layers[-1].bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        for layer in self.layers[:-1]:
            x = torch.relu(layer(x))
        return self.layers[-1](x)

    @property
    def output_layer(self) -> nn.Linear:
        return self.layers[-1]

    def shapes(self) -> list[tuple[int, int]]:
        """(out, in) of each linear layer, input to output."""
        return [tuple(layer.weight.shape) for layer in self.layers]


class ActorCritic(nn.Module):
    """Gaussian policy with a fixed log-std, a critic predicting normalised values, and their
    shared observation normaliser."""

    def __init__(self, obs_size: int, action_size: int, actor_hidden, critic_hidden, log_std: float,
                 initial_action=None):
        """`initial_action` (action_size,), if given, is the actor's output bias at init, so the
        untrained policy's mean is that action (e.g. the standing pose) instead of 0."""
        super().__init__()
        self.obs_norm = RunningNormalizer(obs_size)
        self.value_norm = RunningNormalizer(1, clip=math.inf)
        self.actor = MLP(obs_size, actor_hidden, action_size, output_gain=0.01)
        if initial_action is not None:
            with torch.no_grad():
                self.actor.output_layer.bias.copy_(torch.as_tensor(initial_action, dtype=torch.float32))
        self.critic = MLP(obs_size, critic_hidden, 1)
        self.register_buffer("log_std", torch.full((action_size,), float(log_std)))

    def action_mean(self, obs: torch.Tensor) -> torch.Tensor:
        """Always float32, also under bf16 autocast: bf16 rounds a mean of ~0.5 by ~1e-3, which
        against the std of 0.055 would shift PPO's probability ratios over 28 DoF by ~10 %."""
        with torch.autocast(device_type=obs.device.type, enabled=False):
            return self.actor(self.obs_norm(obs.float()))

    def value_normalized(self, obs: torch.Tensor) -> torch.Tensor:
        return self.critic(self.obs_norm(obs)).squeeze(-1)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """Value in reward units (the critic's output de-normalised)."""
        return self.value_norm.denormalize(self.value_normalized(obs).unsqueeze(-1)).squeeze(-1)

    def log_prob(self, actions: torch.Tensor, mean: torch.Tensor) -> torch.Tensor:
        """Log density of `actions` under N(mean, exp(log_std)^2), summed over action dims."""
        std = torch.exp(self.log_std)
        z = (actions - mean) / std
        return (-0.5 * z**2 - self.log_std - 0.5 * math.log(2 * math.pi)).sum(-1)


class Discriminator(nn.Module):
    """AMP discriminator: normalised (stacked frames + object state) -> one logit (demo = high).

    The stacked frames share one running normaliser of one frame's size; the object state has
    its own."""

    def __init__(self, frame_size: int, frames: int, context_size: int, hidden):
        super().__init__()
        self.frame_size, self.frames, self.context_size = frame_size, frames, context_size
        self.frame_norm = RunningNormalizer(frame_size)
        self.context_norm = RunningNormalizer(max(context_size, 1))
        self.mlp = MLP(frame_size * frames + context_size, hidden, 1)

    @property
    def input_size(self) -> int:
        return self.frame_size * self.frames + self.context_size

    def normalize(self, x: torch.Tensor) -> torch.Tensor:
        """(x - mean) / std, clipped, with the frame statistics tiled over the stacked frames."""
        frame, context = self.frame_norm, self.context_norm
        means = [frame.mean.repeat(self.frames)]
        variances = [frame.var.repeat(self.frames)]
        if self.context_size:
            means.append(context.mean)
            variances.append(context.var)
        mean = torch.cat(means).to(x.dtype)
        inv_std = torch.rsqrt(torch.cat(variances) + frame.eps).to(x.dtype)
        return torch.clamp((x - mean) * inv_std, -frame.clip, frame.clip)

    def update_normalizers(self, x: torch.Tensor) -> None:
        """Take in the newest frame of each sample (older frames repeat earlier samples' newest)."""
        stacked = self.frame_size * self.frames
        self.frame_norm.update(x[:, : self.frame_size])
        if self.context_size:
            self.context_norm.update(x[:, stacked:])

    def logits_normalized(self, x_normalized: torch.Tensor) -> torch.Tensor:
        return self.mlp(x_normalized).squeeze(-1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.logits_normalized(self.normalize(x))
