"""PPO and AMP loss functions against hand-derived values."""

import math
import warnings

import numpy as np
import pytest
import torch

from interscene_training import amp, ppo
from interscene_training.config import AMPConfig
from interscene_training.networks import Discriminator, RunningNormalizer

GAMMA, LAM = 0.9, 0.8
REWARDS = torch.tensor([[1.0], [2.0], [3.0]])
VALUES = torch.tensor([[0.5], [1.0], [1.5]])
NEXT_VALUES = torch.tensor([[1.0], [1.5], [2.0]])


def flags(*steps):
    out = torch.zeros(3, 1, dtype=torch.bool)
    for t in steps:
        out[t] = True
    return out


def test_gae_three_steps_without_ends():
    # deltas: 1 + .9*1 - .5 = 1.4, 2 + .9*1.5 - 1 = 2.35, 3 + .9*2 - 1.5 = 3.3; gamma*lambda = .72
    adv, ret = ppo.gae(REWARDS, VALUES, NEXT_VALUES, flags(), flags(), GAMMA, LAM)
    np.testing.assert_allclose(adv[:, 0], [1.4 + 0.72 * (2.35 + 0.72 * 3.3), 2.35 + 0.72 * 3.3, 3.3])
    np.testing.assert_allclose(ret, adv + VALUES)


def test_gae_fall_neither_bootstraps_nor_continues():
    adv, _ = ppo.gae(REWARDS, VALUES, NEXT_VALUES, flags(1), flags(1), GAMMA, LAM)
    # step 1: delta = 2 - 1 = 1 and no continuation; step 0 still continues into step 1.
    np.testing.assert_allclose(adv[:, 0], [1.4 + 0.72 * 1.0, 1.0, 3.3])


def test_gae_time_out_bootstraps_but_does_not_continue():
    adv, _ = ppo.gae(REWARDS, VALUES, NEXT_VALUES, flags(), flags(1), GAMMA, LAM)
    np.testing.assert_allclose(adv[:, 0], [1.4 + 0.72 * 2.35, 2.35, 3.3])


def test_clipped_surrogate():
    old = torch.zeros(3)
    log_prob = torch.log(torch.tensor([1.5, 0.5, 1.1]))
    adv = torch.tensor([1.0, -1.0, 2.0])
    # ratio 1.5, A=+1 -> clipped 1.2; ratio .5, A=-1 -> min(-.5, -.8) = -.8; ratio 1.1, A=2 -> 2.2
    loss = ppo.clipped_surrogate_loss(log_prob, old, adv, clip=0.2)
    assert loss.item() == pytest.approx(-(1.2 - 0.8 + 2.2) / 3)


def test_clipped_value_loss():
    values, old, returns = torch.tensor([2.0, 0.0]), torch.tensor([1.0, 0.1]), torch.tensor([1.5, 0.0])
    # sample 0: (2-1.5)^2 = .25 vs clipped v = 1.2: (1.2-1.5)^2 = .09 -> .25
    # sample 1: (0-0)^2 = 0 vs clipped v = .1 + clamp(-.1) = 0 -> 0
    assert ppo.clipped_value_loss(values, old, returns, clip=0.2).item() == pytest.approx(0.125)


def test_approx_kl_is_the_k3_estimator():
    # ratios 2 and 0.5: (2 - 1 - ln 2 + 0.5 - 1 + ln 2) / 2 = 0.25; equal policies give 0
    log_prob = torch.log(torch.tensor([2.0, 0.5]))
    assert ppo.approx_kl(log_prob, torch.zeros(2)).item() == pytest.approx(0.25)
    assert ppo.approx_kl(torch.zeros(4), torch.zeros(4)).item() == 0.0


def test_adapted_learning_rate_follows_the_kl_bands():
    target = 0.008
    assert ppo.adapted_learning_rate(3e-4, 0.017, target) == pytest.approx(2e-4)  # > 2 target
    assert ppo.adapted_learning_rate(2e-4, 0.003, target) == pytest.approx(3e-4)  # < target / 2
    assert ppo.adapted_learning_rate(2e-4, 0.010, target) == 2e-4                 # inside the band
    assert ppo.adapted_learning_rate(1.2e-6, 1.0, target) == 1e-6                 # floor
    assert ppo.adapted_learning_rate(9e-3, 0.0, target) == 1e-2                   # ceiling


def test_bounds_loss_penalises_only_beyond_one():
    mu = torch.tensor([[1.5, -2.0, 0.3], [0.9, -0.9, 0.0]])
    assert ppo.bounds_loss(mu).item() == pytest.approx((0.25 + 1.0) / 2)


def test_running_normalizer_equals_the_whole_batch_statistics():
    x = torch.randn(100, 3, dtype=torch.float64) * 3 + 1
    norm = RunningNormalizer(3)
    norm.update(x[:30])
    norm.update(x[30:])
    np.testing.assert_allclose(norm.mean, x.mean(0), rtol=1e-6)  # batch moments are float32
    np.testing.assert_allclose(norm.var, x.var(0, unbiased=False), rtol=1e-6)
    assert norm.count.item() == 100


def tiny_linear_discriminator():
    """D(x) = 1 x0 - 2 x1 + 0.5 on identity-normalised 2-feature, 1-frame inputs."""
    disc = Discriminator(frame_size=2, frames=1, context_size=0, hidden=())
    disc.frame_norm.var.fill_(1.0 - disc.frame_norm.eps)  # std exactly 1, mean 0
    with torch.no_grad():
        disc.mlp.output_layer.weight.copy_(torch.tensor([[1.0, -2.0]]))
        disc.mlp.output_layer.bias.fill_(0.5)
    return disc


def test_discriminator_loss_on_a_tiny_linear_discriminator():
    disc = tiny_linear_discriminator()
    agent, demo = torch.tensor([[1.0, 1.0]]), torch.tensor([[2.0, 0.0]])  # logits -0.5 and 2.5
    config = AMPConfig(logit_reg=0.01, grad_penalty=5.0, weight_decay=1e-4, grad_penalty_every=1)
    loss, stats = amp.discriminator_loss(disc, agent, demo, config, with_grad_penalty=True)
    bce = 0.5 * (math.log1p(math.exp(-0.5)) + math.log1p(math.exp(-2.5)))
    # d logit / d x = w for a linear D: |w|^2 = 5; logit reg and weight decay see the same |w|^2.
    expected = bce + 0.01 * 5.0 + 5.0 * 5.0 + 1e-4 * 5.0
    assert stats["disc_bce"].item() == pytest.approx(bce, rel=1e-6)
    assert stats["disc_grad_penalty"].item() == pytest.approx(5.0, rel=1e-6)
    assert loss.item() == pytest.approx(expected, rel=1e-6)


def test_gradient_penalty_every_k_keeps_its_average_weight():
    disc = tiny_linear_discriminator()
    agent, demo = torch.tensor([[1.0, 1.0]]), torch.tensor([[2.0, 0.0]])
    config = AMPConfig(logit_reg=0.0, grad_penalty=5.0, weight_decay=0.0, grad_penalty_every=4)
    with_gp, _ = amp.discriminator_loss(disc, agent, demo, config, with_grad_penalty=True)
    without, _ = amp.discriminator_loss(disc, agent, demo, config, with_grad_penalty=False)
    assert (with_gp - without).item() == pytest.approx(4 * 5.0 * 5.0, rel=1e-6)


def test_style_reward():
    rewards = amp.style_reward(torch.tensor([0.0, 30.0]), scale=2.0)
    np.testing.assert_allclose(rewards, [2 * math.log(2.0), -2 * math.log(1e-4)], rtol=1e-6)


def test_replay_buffer_wraps_around():
    buffer = amp.ReplayBuffer(capacity=4, size=1)
    buffer.insert(np.arange(3, dtype=np.float32)[:, None])
    buffer.insert(np.arange(3, 6, dtype=np.float32)[:, None])
    assert len(buffer) == 4
    assert sorted(buffer.data[:, 0].tolist()) == [2.0, 3.0, 4.0, 5.0]
    sample = buffer.sample(100, np.random.default_rng(0))
    assert sample.dtype == np.float32 and set(sample[:, 0].tolist()) <= {2.0, 3.0, 4.0, 5.0}


def test_replay_buffer_clips_values_beyond_float16():
    buffer = amp.ReplayBuffer(capacity=4, size=1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the overflowing cast warned before the clip
        buffer.insert(np.array([[1e6], [-np.inf], [np.nan], [1.5]], dtype=np.float32))
    assert buffer.data[:, 0].tolist() == [65504.0, -65504.0, 0.0, 1.5]
