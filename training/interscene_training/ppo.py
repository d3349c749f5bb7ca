"""PPO pieces as pure functions of tensors: GAE with bootstrapping rules, clipped losses, bounds loss.

Bootstrapping: an episode that ends by a time-out or an early finish (IET) is cut off, not over, so
its last step still adds gamma * V(last observation); a fall ends the return (no bootstrap).
`gae` therefore takes the value of each step's *next* observation explicitly, which is the
observation before any automatic reset (`env.StepResult.final_obs`).
"""

from __future__ import annotations

import torch


def gae(rewards: torch.Tensor, values: torch.Tensor, next_values: torch.Tensor,
        terminal: torch.Tensor, episode_end: torch.Tensor, gamma: float,
        lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a (T, N) rollout.

    rewards r_t, values V(s_t), next_values V(s'_t) of the observation after step t (before any
    reset), terminal: step t ended the episode without bootstrap (fall), episode_end: step t ended
    the episode for any reason. delta_t = r_t + gamma (1 - terminal_t) V(s'_t) - V(s_t);
    A_t = delta_t + gamma lam (1 - episode_end_t) A_{t+1}. Returns (advantages, returns = A + V).
    """
    horizon = rewards.shape[0]
    not_terminal = 1.0 - terminal.to(rewards.dtype)
    continues = 1.0 - episode_end.to(rewards.dtype)
    deltas = rewards + gamma * not_terminal * next_values - values
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in reversed(range(horizon)):
        running = deltas[t] + gamma * lam * continues[t] * running
        advantages[t] = running
    return advantages, advantages + values


def clipped_surrogate_loss(log_prob: torch.Tensor, old_log_prob: torch.Tensor,
                           advantages: torch.Tensor, clip: float) -> torch.Tensor:
    """-mean(min(ratio A, clip(ratio, 1 - clip, 1 + clip) A)), ratio = exp(log_prob - old)."""
    ratio = torch.exp(log_prob - old_log_prob)
    unclipped = ratio * advantages
    clipped = torch.clamp(ratio, 1.0 - clip, 1.0 + clip) * advantages
    return -torch.min(unclipped, clipped).mean()


def clipped_value_loss(values: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor,
                       clip: float) -> torch.Tensor:
    """mean(max((v - R)^2, (v_old + clip(v - v_old, -clip, clip) - R)^2)) (rl_games' form)."""
    clipped = old_values + torch.clamp(values - old_values, -clip, clip)
    return torch.max((values - returns) ** 2, (clipped - returns) ** 2).mean()


def bounds_loss(action_mean: torch.Tensor, bound: float = 1.0) -> torch.Tensor:
    """Penalty on action means beyond +-bound: mean over samples of the per-sample sum over action
    dims of relu(mu - bound)^2 + relu(-bound - mu)^2."""
    high = torch.clamp_min(action_mean - bound, 0.0) ** 2
    low = torch.clamp_max(action_mean + bound, 0.0) ** 2
    return (high + low).sum(dim=-1).mean()


def approx_kl(log_prob: torch.Tensor, old_log_prob: torch.Tensor) -> torch.Tensor:
    """KL(old || new) estimated from samples of the old policy: mean((r - 1) - log r), r = p_new /
    p_old (Schulman's k3: unbiased, never negative)."""
    log_ratio = log_prob - old_log_prob
    return (torch.expm1(log_ratio) - log_ratio).mean()


def adapted_learning_rate(learning_rate: float, kl: float, kl_target: float,
                          lowest: float = 1e-6, highest: float = 1e-2) -> float:
    """rl_games' adaptive schedule: divide by 1.5 when kl > 2 kl_target, multiply by 1.5 when
    kl < kl_target / 2, otherwise keep; clamped to [lowest, highest]."""
    if kl > 2.0 * kl_target:
        return max(learning_rate / 1.5, lowest)
    if kl < 0.5 * kl_target:
        return min(learning_rate * 1.5, highest)
    return learning_rate


def normalize_advantages(advantages: torch.Tensor, eps: float = 1e-8) -> torch.Tensor:
    return (advantages - advantages.mean()) / (advantages.std() + eps)


def ppo_losses(model, obs: torch.Tensor, actions: torch.Tensor, old_log_prob: torch.Tensor,
               old_values: torch.Tensor, advantages: torch.Tensor, returns: torch.Tensor,
               config) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Total PPO loss of one minibatch for a `networks.ActorCritic` and its parts.

    old_values and returns are in the value normaliser's units (the critic's output space);
    `config` is a `config.PPOConfig`."""
    mean = model.action_mean(obs)
    log_prob = model.log_prob(actions, mean.float())
    actor = clipped_surrogate_loss(log_prob, old_log_prob, advantages, config.clip)
    critic = clipped_value_loss(model.value_normalized(obs).float(), old_values, returns, config.clip)
    bounds = bounds_loss(mean.float())
    total = actor + config.critic_coef * critic + config.bounds_coef * bounds
    ratio = torch.exp(log_prob - old_log_prob).detach()
    clip_fraction = ((ratio - 1.0).abs() > config.clip).float().mean()
    return total, {"actor_loss": actor.detach(), "critic_loss": critic.detach(),
                   "bounds_loss": bounds.detach(), "clip_fraction": clip_fraction,
                   "approx_kl": approx_kl(log_prob.detach(), old_log_prob)}
