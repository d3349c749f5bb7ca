"""bf16 autocast only where bfloat16 is native: the probe and the learner's fall-back to float32."""

import logging
import math

import torch

from interscene_core.humanoid import NUM_DOF
from interscene_training import learner as learner_module
from interscene_training.config import TrainConfig
from interscene_training.learner import Learner
from interscene_training.networks import ActorCritic
from interscene_training.precision import MAX_BF16_SLOWDOWN, bf16_slowdown


def small_learner(bf16: bool) -> Learner:
    config = TrainConfig()
    config.bf16 = bf16
    model = ActorCritic(8, NUM_DOF, [16], [16], -1.0)
    return Learner(config, model, None, None, torch.device("cpu"), seed=0)


def test_the_probe_measures_a_positive_ratio_on_cpu_and_trusts_cuda():
    ratio = bf16_slowdown(torch.device("cpu"), rows=64, width=64, repeats=1)
    assert math.isfinite(ratio) and ratio > 0
    assert bf16_slowdown(torch.device("cuda")) == 1.0  # not timed: no GPU is touched


def test_the_learner_falls_back_to_float32_where_bf16_is_emulated(monkeypatch, caplog):
    monkeypatch.setattr(learner_module, "bf16_slowdown", lambda device: 10 * MAX_BF16_SLOWDOWN)
    with caplog.at_level(logging.WARNING, logger="interscene_training.learner"):
        slow = small_learner(bf16=True)
    assert not slow.bf16 and "--bf16 ignored" in caplog.text
    assert isinstance(slow.autocast(), type(learner_module.contextlib.nullcontext()))


def test_the_learner_keeps_bf16_where_it_is_fast(monkeypatch):
    monkeypatch.setattr(learner_module, "bf16_slowdown", lambda device: 0.5)
    assert small_learner(bf16=True).bf16
    monkeypatch.setattr(learner_module, "bf16_slowdown", lambda device: 1 / 0)  # never probed without --bf16
    assert not small_learner(bf16=False).bf16
