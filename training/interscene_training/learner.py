"""One learning iteration: style rewards, GAE, PPO epochs with the discriminator trained alongside.

Order within an iteration (so PPO's probability ratios start at exactly 1):
  1. style rewards of the rollout's AMP samples with the current discriminator;
  2. r = task_weight * task + style_weight * style; GAE (ppo.gae) with bootstrapping;
  3. the value normaliser takes in the returns; advantages are normalised over the batch;
  4. `epochs` passes of minibatches: one actor-critic step and (with AMP) one discriminator step
     on fresh agent + replay samples against demo samples;
  5. the observation and discriminator normalisers take in this rollout's data; a share of the
     agent samples goes into the replay buffer.
"""

from __future__ import annotations

import contextlib
import logging
from collections import defaultdict

import numpy as np
import torch

from . import amp, ppo
from .config import TrainConfig
from .networks import ActorCritic, Discriminator
from .precision import MAX_BF16_SLOWDOWN, bf16_slowdown
from .rollout import Rollout

log = logging.getLogger(__name__)
NORMALIZER_DEMO_SAMPLES = 4096
"""Demo samples mixed into the discriminator normalisers' statistics per iteration."""


class Learner:
    def __init__(self, config: TrainConfig, model: ActorCritic, disc: Discriminator | None,
                 demos, device: torch.device, seed: int):
        self.config, self.model, self.disc, self.demos, self.device = config, model, disc, demos, device
        self.rng = np.random.default_rng(seed)
        self.generator = torch.Generator(device="cpu").manual_seed(seed)
        self.policy_optimizer = torch.optim.Adam(model.parameters(), lr=config.ppo.learning_rate)
        self.disc_optimizer = None
        self.replay = None
        if disc is not None:
            self.disc_optimizer = torch.optim.Adam(disc.parameters(), lr=config.amp.learning_rate)
            self.replay = amp.ReplayBuffer(config.amp.replay_size, disc.input_size)
        self.minibatch_count = 0
        self.bf16 = config.bf16
        if self.bf16:
            slowdown = bf16_slowdown(device)
            if slowdown > MAX_BF16_SLOWDOWN:
                log.warning("--bf16 ignored: a bfloat16 matrix product ran %.0f times slower than float32 on "
                            "this %s (no native bfloat16); the learner runs in float32", slowdown, device.type)
                self.bf16 = False

    def autocast(self):
        if not self.bf16:
            return contextlib.nullcontext()
        return torch.autocast(device_type=self.device.type, dtype=torch.bfloat16)

    def disc_inputs(self, amp_obs: torch.Tensor) -> torch.Tensor:
        """The environment's AMP samples cut to what the discriminator reads (object state or not)."""
        return amp_obs[..., : self.disc.input_size]

    @torch.no_grad()
    def style_rewards(self, amp_obs: torch.Tensor) -> torch.Tensor:
        flat = self.disc_inputs(amp_obs.reshape(-1, amp_obs.shape[-1])).to(self.device)
        with self.autocast():
            out = torch.cat([self.disc(chunk).float() for chunk in flat.split(16384)])
        return amp.style_reward(out, self.config.amp.reward_scale).reshape(amp_obs.shape[:2]).cpu()

    def update(self, rollout: Rollout, freeze_actor: bool = False) -> dict[str, float]:
        """One PPO (+ AMP) update from `rollout`; with `freeze_actor` the actor's weights and the
        adaptive learning rate stay as they are (the critic and the discriminator learn)."""
        cfg, dev, model = self.config, self.device, self.model
        stats: dict[str, list] = defaultdict(list)
        use_amp = self.disc is not None and cfg.ppo.style_weight > 0
        reward = cfg.ppo.task_weight * rollout.task_reward
        if use_amp:
            style = self.style_rewards(rollout.amp_obs)
            reward = reward + cfg.ppo.style_weight * style
            stats["reward/style"].append(style.mean())
        stats["reward/task"].append(rollout.task_reward.mean())
        advantages, returns = ppo.gae(reward, rollout.values, rollout.next_values, rollout.fell,
                                      rollout.ended, cfg.ppo.gamma, cfg.ppo.gae_lambda)
        def flat(x: torch.Tensor) -> torch.Tensor:  # (T, N, ...) -> (T*N, ...) on the learner device
            return x.reshape((-1,) + x.shape[2:]).to(dev)

        obs, actions, old_log_prob = flat(rollout.obs), flat(rollout.actions), flat(rollout.log_prob)
        returns_raw, values_raw = flat(returns), flat(rollout.values)
        model.value_norm.update(returns_raw.unsqueeze(-1))
        returns_n, old_values_n = model.value_norm.scale(returns_raw), model.value_norm.scale(values_raw)
        adv = ppo.normalize_advantages(flat(advantages))
        agent_amp = self.disc_inputs(flat(rollout.amp_obs)) if use_amp else None
        total = obs.shape[0]
        for _ in range(cfg.ppo.epochs):
            order = torch.randperm(total, generator=self.generator).to(dev)
            for start in range(0, total, cfg.ppo.minibatch):
                idx = order[start:start + cfg.ppo.minibatch]
                stats["ppo/learning_rate"].append(self.policy_optimizer.param_groups[0]["lr"])
                with self.autocast():
                    loss, parts = ppo.ppo_losses(model, obs[idx], actions[idx], old_log_prob[idx],
                                                 old_values_n[idx], adv[idx], returns_n[idx], cfg.ppo)
                self._step(self.policy_optimizer, loss, model.parameters(),
                           frozen=model.actor.parameters() if freeze_actor else ())
                for k, v in parts.items():
                    stats["ppo/" + k].append(v)
                if cfg.ppo.kl_target > 0 and not freeze_actor:
                    self._adapt_learning_rate(float(parts["approx_kl"]))
                if use_amp:
                    for k, v in self._disc_step(agent_amp, idx).items():
                        stats["amp/" + k].append(v)
                self.minibatch_count += 1
        if not cfg.ppo.freeze_obs_norm:
            model.obs_norm.update(obs)
        if use_amp:
            self._after_epochs(agent_amp)
        out = {k: float(torch.stack([torch.as_tensor(x, dtype=torch.float32) for x in v]).mean())
               for k, v in stats.items()}
        out["reward/total"] = float(reward.mean())
        out["value/mean"] = float(values_raw.mean())
        return out

    @torch.no_grad()
    def warm_up(self, rollout: Rollout) -> None:
        """Initialise the normalisers from a rollout of the initial policy (nothing is learned)."""
        self.model.obs_norm.update(rollout.obs.reshape(-1, rollout.obs.shape[-1]).to(self.device))
        if self.disc is not None and self.demos is not None:
            agent = self.disc_inputs(rollout.amp_obs.reshape(-1, rollout.amp_obs.shape[-1]).to(self.device))
            self._after_epochs(agent)

    def _adapt_learning_rate(self, kl: float) -> None:
        for group in self.policy_optimizer.param_groups:
            group["lr"] = ppo.adapted_learning_rate(group["lr"], kl, self.config.ppo.kl_target)

    def _step(self, optimizer, loss, params, frozen=()) -> None:
        """One optimiser step on `loss`; parameters in `frozen` get no gradient, so Adam skips them."""
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        for param in frozen:
            param.grad = None
        if self.config.ppo.max_grad_norm > 0:
            torch.nn.utils.clip_grad_norm_(params, self.config.ppo.max_grad_norm)
        optimizer.step()

    def _disc_step(self, agent_amp: torch.Tensor, idx: torch.Tensor) -> dict[str, torch.Tensor]:
        cfg = self.config.amp
        n = min(cfg.minibatch, len(idx))
        n_replay = int(round(n * cfg.replay_share)) if len(self.replay) > 0 else 0
        parts = [agent_amp[idx[: n - n_replay]]]
        if n_replay:
            parts.append(torch.from_numpy(self.replay.sample(n_replay, self.rng)).to(self.device))
        negatives = torch.cat(parts)
        demo = torch.from_numpy(self.demos.bank.sample(n, self.rng)).to(self.device)
        every = max(1, cfg.grad_penalty_every)
        with_gp = self.minibatch_count % every == 0
        with self.autocast():
            loss, stats = amp.discriminator_loss(self.disc, negatives, self.disc_inputs(demo), cfg, with_gp)
        self._step(self.disc_optimizer, loss, self.disc.parameters())
        return stats

    def _after_epochs(self, agent_amp: torch.Tensor) -> None:
        cfg = self.config.amp
        n_demo = min(len(agent_amp), NORMALIZER_DEMO_SAMPLES)
        demo = torch.from_numpy(self.demos.bank.sample(n_demo, self.rng)).to(self.device)
        self.disc.update_normalizers(torch.cat((agent_amp, self.disc_inputs(demo))))
        keep = self.rng.random(len(agent_amp)) < cfg.replay_keep
        self.replay.insert(agent_amp[torch.from_numpy(keep).to(self.device)].cpu().numpy())
