"""Transfer between tasks: first-layer columns remapped by slice, the rest copied, normaliser
statistics of shared slices kept through the warm-up."""

import pytest
import torch

from interscene_core.checkpoint import load_policy
from interscene_core.features import POLICY_CHARACTER_SIZE
from interscene_training import checkpointing
from interscene_training.train import Trainer
from interscene_training.transfer import remap_input_weight, shared_columns

from test_trainer import small_config


def test_shared_columns_follow_slice_names_and_sizes():
    source = [("a", 2), ("b", 1), ("c", 2)]
    target = [("c", 2), ("x", 3), ("a", 2), ("b", 2)]  # b has another size: not shared
    assert shared_columns(source, target) == ([0, 1, 5, 6], [3, 4, 0, 1])


def test_remap_input_weight_copies_shared_columns_and_zeroes_new_ones():
    weight = torch.arange(10.0).reshape(2, 5)  # inputs a0 a1 b0 c0 c1
    out = remap_input_weight(weight, [("a", 2), ("b", 1), ("c", 2)], [("c", 2), ("new", 1), ("a", 2)])
    assert out.tolist() == [[3.0, 4.0, 0.0, 0.0, 1.0], [8.0, 9.0, 0.0, 5.0, 6.0]]
    with pytest.raises(ValueError, match="inputs"):
        remap_input_weight(weight, [("a", 2)], [("a", 2)])


def _reach_source(folder, iterations=1):
    """A small reach run of `iterations` iterations, checkpointed (and exported) in `folder`."""
    config = small_config()
    config.env.num_envs, config.ppo.horizon = 8, 8
    source = Trainer(config, folder)
    for _ in range(iterations):
        source.iterate()
    checkpointing.save_training_state(folder, source)
    source.env.close()
    return source


def _follow_config(source_dir):
    config = small_config()
    config.task, config.transfer_from = "follow", str(source_dir)
    config.env.num_envs, config.ppo.horizon = 8, 8
    config.follow.rsi_probability = 0.0
    return config


def test_transfer_from_another_task_keeps_the_character_state_part(tmp_path):
    source = _reach_source(tmp_path / "reach", iterations=2)

    follow = Trainer(_follow_config(tmp_path / "reach"), tmp_path / "follow")
    n = POLICY_CHARACTER_SIZE
    for mine, theirs in ((follow.model.actor, source.model.actor), (follow.model.critic, source.model.critic)):
        first, first_source = mine.layers[0].weight, theirs.layers[0].weight
        assert first.shape[1] == n + 20 and first_source.shape[1] == n + 3
        assert torch.equal(first[:, :n], first_source[:, :n])
        assert not first[:, n:].any()
        for a, b in zip(mine.layers[1:], theirs.layers[1:]):
            assert torch.equal(a.weight, b.weight) and torch.equal(a.bias, b.bias)
    assert follow.env_steps == 0
    learn, warm_up, warm_rollouts = follow.learner.update, follow.learner.warm_up, []
    follow.learner.update = lambda rollout, **_: {}  # the warm-up alone: no learning update moves the statistics
    follow.learner.warm_up = lambda rollout: (warm_rollouts.append(rollout), warm_up(rollout))[1]
    follow.iterate()
    norm, source_norm = follow.model.obs_norm, source.model.obs_norm
    assert torch.equal(norm.mean[:n], source_norm.mean[:n]) and torch.equal(norm.var[:n], source_norm.var[:n])
    assert float(norm.count) == float(source_norm.count)  # the warm-up's batch (64) is smaller
    # the goal's statistics are the warm-up rollout's alone (not merged into a fresh normaliser's 0 / 1)
    goal = warm_rollouts[0].obs.reshape(-1, warm_rollouts[0].obs.shape[-1])[:, n:].float()
    warm_var, warm_mean = torch.var_mean(goal, dim=0, unbiased=False)
    assert torch.allclose(norm.mean[n:], warm_mean.double(), atol=1e-6)
    assert torch.allclose(norm.var[n:], warm_var.double(), atol=1e-6)
    follow.learner.update = learn
    follow.iterate()
    checkpointing.save_training_state(tmp_path / "follow", follow)
    follow.env.close()
    resumed = Trainer(_follow_config(tmp_path / "reach"), tmp_path / "follow")
    assert resumed.transferred_from["task"] == "reach" and resumed.env_steps == follow.env_steps
    resumed.env.close()
    training = load_policy(tmp_path / "follow" / "policy.json", skill="follow").contract["training"]
    assert training["transferred_from"] == {"run": "reach", "checkpoint": "iter_00000002", "task": "reach",
                                            "env_steps": source.env_steps,
                                            "cpu_hours": round(source.cpu_seconds / 3600, 5)}
    # a transfer of a transferred run keeps the chain on record
    chained = small_config()
    chained.transfer_from, chained.env.num_envs, chained.ppo.horizon = str(tmp_path / "follow"), 8, 8
    back = Trainer(chained, tmp_path / "reach_again")
    assert back.transferred_from["run"] == "follow" and back.transferred_from["transferred_from"]["run"] == "reach"
    back.env.close()


def test_transfer_refuses_other_hidden_sizes_and_init_from(tmp_path):
    _reach_source(tmp_path / "reach")
    wider = _follow_config(tmp_path / "reach")
    wider.net.actor = "32,32"
    with pytest.raises(SystemExit, match="net.actor"):
        Trainer(wider, tmp_path / "wider")
    both = _follow_config(tmp_path / "reach")
    both.init_from = str(tmp_path / "reach")
    with pytest.raises(SystemExit, match="exclude"):
        Trainer(both, tmp_path / "both")
    with pytest.raises(SystemExit, match="no checkpoint"):
        Trainer(_follow_config(tmp_path / "nothing"), tmp_path / "none")


def test_actor_from_an_export_then_the_critic_learns_first(tmp_path):
    source = _reach_source(tmp_path / "reach", iterations=2)

    config = _follow_config("")
    config.transfer_from, config.actor_from = "", str(tmp_path / "reach" / "policy.json")
    config.ppo.actor_freeze_iterations, config.ppo.kl_target = 1, 0.008
    follow = Trainer(config, tmp_path / "follow")
    n = POLICY_CHARACTER_SIZE
    first, first_source = follow.model.actor.layers[0].weight, source.model.actor.layers[0].weight
    assert torch.equal(first[:, :n], first_source[:, :n]) and not first[:, n:].any()
    for a, b in zip(follow.model.actor.layers[1:], source.model.actor.layers[1:]):
        assert torch.equal(a.weight, b.weight) and torch.equal(a.bias, b.bias)
    assert not torch.equal(follow.model.critic.layers[1].weight, source.model.critic.layers[1].weight)  # fresh
    actor = [p.detach().clone() for p in follow.model.actor.parameters()]
    critic = [p.detach().clone() for p in follow.model.critic.parameters()]
    lr = follow.learner.policy_optimizer.param_groups[0]["lr"]
    update, seen = follow.learner.update, {}

    def first_update(rollout, **kwargs):  # the statistics after the warm-up, before any learning
        seen.setdefault("mean", follow.model.obs_norm.mean.clone())
        seen.setdefault("var", follow.model.obs_norm.var.clone())
        seen.setdefault("count", float(follow.model.obs_norm.count))
        return update(rollout, **kwargs)

    follow.learner.update = first_update
    follow.iterate()  # frozen: the critic learns, the actor and its adaptive learning rate stay
    assert all(torch.equal(a, b) for a, b in zip(actor, follow.model.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic, follow.model.critic.parameters()))
    assert follow.learner.policy_optimizer.param_groups[0]["lr"] == lr
    source_norm = source.model.obs_norm  # exported as float32
    assert torch.equal(seen["mean"][:n], source_norm.mean[:n].float().double())
    assert torch.equal(seen["var"][:n], source_norm.var[:n].float().double())
    assert seen["count"] == source.env_steps  # the source's env steps stand for its sample count
    follow.iterate()
    assert not all(torch.equal(a, b) for a, b in zip(actor, follow.model.actor.parameters()))
    record = follow.transferred_from
    assert record["task"] == "reach" and record["env_steps"] == source.env_steps
    assert record["policy"].endswith("policy.json") and len(record["weights_sha256"]) == 12
    follow.env.close()


def test_actor_from_refuses_a_missing_or_misshapen_export_and_other_sources(tmp_path):
    _reach_source(tmp_path / "reach")
    config = _follow_config("")
    config.transfer_from = ""
    config.actor_from = str(tmp_path / "nothing" / "policy.json")
    with pytest.raises(SystemExit, match="--actor-from"):
        Trainer(config, tmp_path / "missing")
    config.actor_from, config.net.actor = str(tmp_path / "reach" / "policy.json"), "32,32"
    with pytest.raises(SystemExit, match="--actor-from: actor layer 0"):
        Trainer(config, tmp_path / "wider")
    config.transfer_from = str(tmp_path / "reach")
    with pytest.raises(SystemExit, match="--transfer-from and --actor-from exclude each other"):
        Trainer(config, tmp_path / "both")
