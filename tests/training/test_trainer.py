"""The trainer end to end: it learns, it is deterministic, it resumes, the CLI and evaluation run."""

import json

import numpy as np
import pytest
import torch

from interscene_core.actions import pd_target_to_action
from interscene_core.checkpoint import load_policy
from interscene_training import checkpointing
from interscene_training.config import TrainConfig
from interscene_training.evaluate import evaluate
from interscene_training.tasks.base import Task
from interscene_training.train import Trainer, main


def small_config(**ppo) -> TrainConfig:
    """A reduced location task: stay standing at the start point (reach with ~0 offset)."""
    c = TrainConfig()
    c.task, c.motions, c.seed, c.torch_threads = "reach", "", 1, 1
    c.env.num_envs, c.env.num_threads, c.env.episode_seconds = 32, 1, 2.0
    c.reach.min_offset, c.reach.max_offset, c.reach.min_height, c.reach.max_height = 0.0, 0.1, 0.8, 0.9
    c.net.actor = c.net.critic = c.net.discriminator = "64,64"
    c.net.log_std = -1.2
    c.net.standing_init = False  # learn to stand from the falling init: a task with room to improve
    c.ppo.horizon, c.ppo.minibatch, c.ppo.epochs, c.ppo.learning_rate = 32, 256, 4, 1e-3
    c.ppo.task_weight, c.ppo.style_weight = 1.0, 0.0
    c.amp.minibatch = 128
    for k, v in ppo.items():
        setattr(c.ppo, k, v)
    return c


@pytest.mark.slow
def test_does_it_learn():
    """PPO on the reduced task: the episode return must rise clearly above the initial policy's
    (measured: ~8 -> ~14 after 40 iterations = 41k env steps, ~60 s on a busy 2-core machine)."""
    trainer = Trainer(small_config(), None)
    returns = [trainer.iterate().get("episode/task_return", np.nan) for _ in range(40)]
    trainer.env.close()
    first, last = np.nanmean(returns[:3]), np.nanmean(returns[-5:])
    assert last > 1.3 * first, f"return {first:.2f} -> {last:.2f}"


def test_standing_init_makes_the_untrained_policy_stand():
    """With `net.standing_init` the fresh actor's mean is the standing pose's action, so its
    deterministic rollout stands for 2 s; the zero init (knees at 80 deg) falls within ~1 s."""
    lengths = {}
    for standing in (True, False):
        config = small_config()
        config.net.standing_init = standing
        trainer = Trainer(config, None)
        obs, fell_at = trainer.env.reset(), np.full(config.env.num_envs, -1)
        for step in range(60):
            with torch.no_grad():
                mean = trainer.model.action_mean(torch.as_tensor(obs)).numpy()
            result = trainer.env.step(mean)
            fell_at[(fell_at < 0) & result.fell] = step
            obs = result.obs
        trainer.env.close()
        lengths[standing] = fell_at
        if standing:
            np.testing.assert_allclose(trainer.model.actor.output_layer.bias.detach().numpy(),
                                       pd_target_to_action(np.zeros(28)), atol=1e-6)
    assert (lengths[True] < 0).all(), f"standing init fell at steps {lengths[True]}"
    assert (lengths[False] >= 0).all() and lengths[False].max() < 45


@pytest.mark.slow
def test_amp_iterations_train_the_discriminator():
    config = small_config(style_weight=0.5, task_weight=0.5)
    config.env.num_envs, config.ppo.horizon, config.ppo.minibatch = 16, 16, 128
    trainer = Trainer(config, None)
    stats = [trainer.iterate() for _ in range(4)]
    trainer.env.close()
    assert all(np.isfinite(v) for s in stats for v in s.values())
    assert stats[-1]["amp/disc_demo_acc"] > 0.5 and stats[-1]["amp/disc_agent_acc"] > 0.5
    assert len(trainer.learner.replay) > 0
    assert "amp/disc_grad_penalty" in stats[-1] and stats[-1]["reward/style"] > 0


def test_same_seed_same_training():
    runs = []
    for _ in range(2):
        config = small_config()
        config.env.num_envs, config.ppo.horizon, config.env.num_threads = 8, 8, 2
        trainer = Trainer(config, None)
        runs.append([trainer.iterate() for _ in range(2)])
        trainer.env.close()
    for a, b in zip(*runs):
        assert {k: v for k, v in a.items() if not k.startswith("perf/")} == \
               {k: v for k, v in b.items() if not k.startswith("perf/")}


def test_checkpoint_resume_restores_everything(tmp_path, monkeypatch):
    config = small_config(style_weight=0.5, task_weight=0.5)
    config.env.num_envs, config.ppo.horizon = 8, 8
    trainer = Trainer(config, tmp_path)
    trainer.iterate()
    trainer.iterate()
    trainer.env.task.curriculum_state = lambda: {"window": 0.75}  # e.g. the sit task's backplay
    folder = checkpointing.save_training_state(tmp_path, trainer)
    (tmp_path / "checkpoints" / "iter_99999999.tmp").mkdir()  # a write killed half-way
    restored = []
    monkeypatch.setattr(Task, "restore_curriculum_state", lambda self, state: restored.append(state))
    resumed = Trainer(config, tmp_path)
    assert restored == [{"window": 0.75}]
    assert checkpointing.latest_checkpoint(tmp_path) == folder
    assert resumed.counters() == trainer.counters()
    for a, b in ((trainer.model, resumed.model), (trainer.disc, resumed.disc)):
        for (name, x), (_, y) in zip(a.state_dict().items(), b.state_dict().items()):
            assert torch.equal(x, y), name
    opt_a = trainer.learner.policy_optimizer.state_dict()["state"]
    opt_b = resumed.learner.policy_optimizer.state_dict()["state"]
    assert all(torch.equal(opt_a[k]["exp_avg"], opt_b[k]["exp_avg"]) for k in opt_a)
    assert torch.equal(trainer.collector.generator.get_state(), resumed.collector.generator.get_state())
    assert trainer.env.rng.random() == resumed.env.rng.random()
    resumed.iterate()
    assert resumed.env_steps == trainer.env_steps + 64
    policy = load_policy(tmp_path / "policy.json", skill="reach")
    assert policy.contract["training"]["env_steps"] == 128
    trainer.env.close()
    resumed.env.close()


def test_init_from_continues_another_run_with_new_learner_options(tmp_path, caplog):
    """A new run directory started from another run's checkpoint keeps weights and counters but
    runs at its own learning rate and minibatch; networks that differ are refused by name."""
    source_config = small_config()
    source_config.env.num_envs, source_config.ppo.horizon = 8, 8
    source = Trainer(source_config, tmp_path / "source")
    source.iterate()
    checkpointing.save_training_state(tmp_path / "source", source)
    forked_config = small_config(learning_rate=3e-4, minibatch=16)
    forked_config.env.num_envs, forked_config.ppo.horizon = 8, 8
    forked_config.init_from = str(tmp_path / "source")
    with caplog.at_level("WARNING", logger="interscene_training"):
        forked = Trainer(forked_config, tmp_path / "forked")
    changed = [r.getMessage() for r in caplog.records if "differ from the source" in r.getMessage()]
    assert len(changed) == 1 and "ppo.learning_rate" in changed[0] and "ppo.minibatch" in changed[0]
    assert "init_from" not in changed[0].split(" in ", 1)[1]
    assert forked.counters()["env_steps"] == source.counters()["env_steps"] == 64
    for (name, x), (_, y) in zip(source.model.state_dict().items(), forked.model.state_dict().items()):
        assert torch.equal(x, y), name
    assert [g["lr"] for g in forked.learner.policy_optimizer.param_groups] == [3e-4]
    forked.iterate()
    assert forked.learner.minibatch_count == source.learner.minibatch_count + 4 * 64 // 16
    quieter = small_config()
    quieter.env.num_envs, quieter.ppo.horizon = 8, 8
    quieter.net.log_std, quieter.init_from = -3.9, str(tmp_path / "source")  # exploration noise may change
    calmer = Trainer(quieter, tmp_path / "quieter")
    assert torch.allclose(calmer.model.log_std, torch.full((28,), -3.9))
    assert torch.equal(calmer.model.actor.output_layer.weight, source.model.actor.output_layer.weight)
    calmer.env.close()
    other = small_config()
    other.net.actor, other.init_from = "32,32", str(tmp_path / "source")
    with pytest.raises(SystemExit, match="net.actor"):
        Trainer(other, tmp_path / "other")
    for trainer in (source, forked):
        trainer.env.close()


def test_adaptive_learning_rate_moves_with_the_kl_and_survives_a_resume(tmp_path):
    """With ppo.kl_target a far too small rate grows (x1.5 per quiet minibatch) and a resumed run
    continues from the adapted rate, not from the configured start value."""
    config = small_config(learning_rate=1e-7, kl_target=0.01)
    config.env.num_envs, config.ppo.horizon = 8, 8
    trainer = Trainer(config, tmp_path)
    stats = trainer.iterate()
    adapted = trainer.learner.policy_optimizer.param_groups[0]["lr"]
    assert adapted == pytest.approx(1e-7 * 1.5 ** 4)
    assert stats["ppo/learning_rate"] == pytest.approx(1e-7 * (1 + 1.5 + 1.5 ** 2 + 1.5 ** 3) / 4)
    assert stats["ppo/approx_kl"] < 0.005
    checkpointing.save_training_state(tmp_path, trainer)
    resumed = Trainer(config, tmp_path)
    assert resumed.learner.policy_optimizer.param_groups[0]["lr"] == pytest.approx(adapted)
    for t in (trainer, resumed):
        t.env.close()


def test_a_frozen_observation_normaliser_keeps_its_statistics_while_ppo_learns(tmp_path):
    """ppo.freeze_obs_norm: the warm-up sets the statistics, the updates then leave them (and a
    resume restores them) while the actor moves; without it every rollout is folded in."""
    runs = {}
    for frozen in (False, True):
        config = small_config(freeze_obs_norm=frozen)
        config.env.num_envs, config.ppo.horizon = 8, 8
        trainer = Trainer(config, tmp_path / str(frozen))
        trainer.iterate()  # warm-up, then the first update
        norm = trainer.model.obs_norm
        before = (norm.mean.clone(), norm.var.clone(), float(norm.count))
        actor = [p.detach().clone() for p in trainer.model.actor.parameters()]
        trainer.iterate()
        moved = not all(torch.equal(a, b) for a, b in zip(actor, trainer.model.actor.parameters()))
        runs[frozen] = (before, (norm.mean.clone(), norm.var.clone(), float(norm.count)), moved)
        if frozen:
            checkpointing.save_training_state(tmp_path / str(frozen), trainer)
            resumed = Trainer(config, tmp_path / str(frozen))
            assert torch.equal(resumed.model.obs_norm.mean, norm.mean)
            resumed.env.close()
        trainer.env.close()
    (before, after, moved) = runs[True]
    assert moved and torch.equal(before[0], after[0]) and torch.equal(before[1], after[1])
    assert before[2] == after[2] == 8 * 8  # the warm-up's one rollout of 8 envs x 8 steps
    (before, after, moved) = runs[False]
    assert moved and after[2] == before[2] + 8 * 8 and not torch.equal(before[0], after[0])


def test_command_line_train_export_and_eval(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--run-dir", str(run), "--no-progress", "--task", "reach", "--motions", "",
            "--env.num-envs", "8", "--env.num-threads", "1", "--ppo.horizon", "8",
            "--ppo.style-weight", "0", "--net.actor", "32", "--net.critic", "32",
            "--max-env-steps", "128", "--torch-threads", "1"]
    main(args)
    assert (run / "policy.json").exists() and json.loads((run / "config.json").read_text())["task"] == "reach"
    with pytest.raises(SystemExit, match="ppo.horizon"):
        main(args[:-4] + ["--ppo.horizon", "16"])  # another configuration in the same run dir
    main(["export", "--run-dir", str(run), "--out", str(tmp_path / "exported")])
    main(["eval", "--policy", str(tmp_path / "exported.json"), "--trials", "4", "--episode-seconds", "0.5",
          "--num-threads", "1", "--seeds", "0,1", "--json", str(tmp_path / "eval.json"),
          "--md", str(tmp_path / "eval.md")])
    lines = capsys.readouterr().out.strip().splitlines()
    per_seed = [json.loads(line) for line in lines[-3:-1]]
    summary = json.loads(lines[-1])["summary"]
    assert [r["seed"] for r in per_seed] == [0, 1] and summary["trials"] == 8
    assert summary["success_rate"] == pytest.approx(np.mean([r["success_rate"] for r in per_seed]))
    report = json.loads((tmp_path / "eval.json").read_text())
    assert report["training"]["env_steps"] >= 128 and report["training"]["cpu_hours"] >= 0
    assert "| all | 8 |" in (tmp_path / "eval.md").read_text()


def test_evaluation_protocol_on_a_trivial_policy():
    config = small_config()
    config.reach.min_offset = config.reach.max_offset = 0.0
    config.reach.min_height = config.reach.max_height = 0.889  # the standing pelvis height
    stand = pd_target_to_action(np.zeros(28))
    result = evaluate(lambda obs: np.tile(stand, (len(obs), 1)), config, trials=4, seed=0,
                      episode_seconds=1.0)
    assert result.success_rate == 1.0 and result.fall_rate == 0.0
    assert result.mean_time_s == pytest.approx(1 / 30)  # inside the radius from the first step
    assert 0.0 <= result.mean_error_mm < 20.0
    assert result.max_penetration_mm == 0.0  # no furniture
    assert 0.0 <= result.mean_foot_sliding_mm_s < 10.0  # standing still
    assert result.mean_time_to_fall_s == pytest.approx(1.0)  # never fell: the episode's length
    assert result.mean_closest_m == pytest.approx(result.mean_error_mm / 1000.0)
    assert result.upright_success_rate is None  # only the get-ups judge the posture
    assert result.held_success_rate is None  # no scheduler step runs the reach task
    assert result.by_object is None  # nor has it furniture
    # the zero action bends the knees to 80 degrees: every trial falls, each at its own time
    falls = evaluate(lambda obs: np.zeros((len(obs), 28)), config, trials=4, seed=0, episode_seconds=3.0)
    assert falls.fall_rate == 1.0 and 0.2 < falls.mean_time_to_fall_s < 2.5
    assert falls.mean_closest_m < 0.2  # it starts on the target


def test_evaluation_renders_its_first_trials(tmp_path):
    import imageio_ffmpeg

    config = small_config()
    stand = pd_target_to_action(np.zeros(28))
    video = tmp_path / "trials.mp4"
    evaluate(lambda obs: np.tile(stand, (len(obs), 1)), config, trials=3, seed=0, episode_seconds=0.5,
             video_trials=2, video_path=video)
    frames, _ = imageio_ffmpeg.count_frames_and_secs(str(video))
    # each trial: its start state and the 14 states before the time-out (the env resets inside the
    # 15th step, so the last state of a trial is not seen)
    assert frames == 2 * 15


def test_benchmarks_run_on_a_small_configuration(capsys):
    from interscene_training.bench import env_overhead
    from interscene_training.bench_learner import run_sweep

    config = small_config()
    config.task, config.sit.num_objects, config.env.num_envs = "sit", 2, 4
    times = env_overhead(config, steps=2, repeats=1)
    assert set(times) == {"bare", "vec_physics", "rollout", "task_env"} and min(times.values()) > 0
    config.env.num_envs, config.ppo.horizon = 8, 4
    best = run_sweep(config, rounds=1, variants={"base": {}, "bf16": {"bf16": True}})
    assert set(best) == {"base", "bf16"} and "ratio to base" in capsys.readouterr().out
