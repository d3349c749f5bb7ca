"""Validation while training (validation.py): the figures `eval` gives, the best checkpoint kept."""

import json

import pytest

from interscene_training import validation
from interscene_training.config import TrainConfig
from interscene_training.train import Trainer, main
from interscene_training.validation import Validator, validation_score


def test_a_run_validates_its_checkpoints_with_the_figures_of_eval(tmp_path, capsys):
    run = tmp_path / "run"
    main(["train", "--run-dir", str(run), "--no-progress", "--task", "reach", "--motions", "",
          "--env.num-envs", "8", "--env.num-threads", "1", "--ppo.horizon", "8", "--ppo.style-weight", "0",
          "--net.actor", "32", "--net.critic", "32", "--max-env-steps", "192", "--torch-threads", "1",
          "--checkpoint-minutes", "0", "--validation.every", "2", "--validation.trials", "4",
          "--validation.seed", "3", "--validation.episode-seconds", "0.5", "--validation.num-threads", "1"])
    records = [json.loads(line) for line in (run / "validation.jsonl").read_text().splitlines()]
    # a checkpoint after each of the 3 iterations and one at the end: the 2nd and the 4th are validated
    assert [r["iteration"] for r in records] == [2, 3]
    assert all(r["summary"]["trials"] == 4 and r["options"]["seed"] == 3 for r in records)
    last = records[-1]
    assert json.loads((run / "checkpoints" / last["checkpoint"] / "validation.json").read_text()) == last
    capsys.readouterr()
    main(["eval", "--policy", str(run / "policy.json"), "--trials", "4", "--seeds", "3",
          "--episode-seconds", "0.5", "--num-threads", "1"])
    summary = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["summary"]
    for key in ("success_rate", "fall_rate", "mean_closest_m"):
        assert last["summary"][key] == pytest.approx(summary[key], abs=1e-12)
    best = json.loads((run / "best" / "validation.json").read_text())
    assert best["score"] == max(r["score"] for r in records)
    assert (run / "best" / "policy.safetensors").exists() and not (run / "best.tmp").exists()


def test_the_best_checkpoint_is_replaced_only_by_a_better_one_and_survives_a_resume(tmp_path, monkeypatch):
    config = TrainConfig()
    config.validation.every = 1
    scores = iter([0.2, 0.5, 0.4, 0.45, 0.7])
    monkeypatch.setattr(validation, "validate_policy",
                        lambda path, cfg, threads: {"trials": 4, "success_rate": 0.0,
                                                    "held_success_rate": next(scores)})

    def checkpoint(k: int):
        folder = tmp_path / "checkpoints" / f"iter_{k}"
        folder.mkdir(parents=True)
        (folder / "policy.json").write_text(json.dumps({"iteration": k}))
        (folder / "policy.safetensors").write_bytes(bytes([k]))
        return folder

    validator = Validator(config, tmp_path)
    for k in range(3):
        validator.after_checkpoint(checkpoint(k), k, 100 * k)
    assert (tmp_path / "best" / "policy.safetensors").read_bytes() == bytes([1])  # 0.5 beat 0.2; 0.4 did not
    resumed = Validator(config, tmp_path)
    assert resumed.best_score == 0.5
    resumed.after_checkpoint(checkpoint(3), 3, 300)
    assert (tmp_path / "best" / "policy.safetensors").read_bytes() == bytes([1])
    resumed.after_checkpoint(checkpoint(4), 4, 400)
    assert json.loads((tmp_path / "best" / "validation.json").read_text())["iteration"] == 4
    assert len((tmp_path / "validation.jsonl").read_text().splitlines()) == 5


def test_validation_scores_the_scheduler_rule_where_the_task_has_one():
    assert validation_score({"success_rate": 0.9, "held_success_rate": 0.6}) == 0.6
    assert validation_score({"success_rate": 0.9, "held_success_rate": None}) == 0.9
    assert validation_score({"arrived_rate": 0.8, "mean_error_m": 0.3}) == 0.8


@pytest.mark.parametrize("options, message", [({"every": -1}, "validation.every"),
                                              ({"every": 1, "trials": 0}, "validation.trials")])
def test_unusable_validation_options_are_refused_before_anything_is_built(tmp_path, options, message):
    config = TrainConfig()
    config.task, config.motions = "reach", ""
    for key, value in options.items():
        setattr(config.validation, key, value)
    with pytest.raises(SystemExit, match=message):
        Trainer(config, tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_a_follow_policy_is_validated_on_both_path_sets_as_eval_reports_them(tmp_path, capsys):
    from interscene_core.actions import STANDING_POSE_TARGETS, pd_target_to_action
    from interscene_training.checkpointing import export_policy
    from interscene_training.config import ValidationConfig
    from interscene_training.networks import ActorCritic
    from interscene_training.validation import validate_policy

    net = ActorCritic(243, 28, (16,), (8,), log_std=-2.9, initial_action=pd_target_to_action(STANDING_POSE_TARGETS))
    export_policy(tmp_path / "follow", "follow", net, {"env_steps": 1})
    options = ValidationConfig(every=1, trials=2, seed=1, episode_seconds=0.5, num_threads=1)
    summary = validate_policy(tmp_path / "follow.json", options, num_threads=2)
    assert [row["paths"] for row in summary["paths"]] == ["random", "polyline"] and summary["trials"] == 4
    main(["eval", "--policy", str(tmp_path / "follow.json"), "--trials", "2", "--seeds", "1",
          "--episode-seconds", "0.5", "--num-threads", "1"])
    totals = json.loads(capsys.readouterr().out.strip().splitlines()[-1])["summary"]
    for key in ("mean_error_m", "arrived_rate", "fall_rate"):
        assert summary[key] == pytest.approx((totals[0][key] + totals[1][key]) / 2, abs=1e-12)
    assert validation_score(summary) == summary["arrived_rate"]
