"""Validation while training: the `eval` command's protocol on a run's own checkpoints.

A run's training statistics come from stochastic episodes on its training starts; what a checkpoint
does on held-out starts can move the other way (docs/training.md, *More sofas, and beds*). With
``--validation.every k`` the trainer evaluates every k-th checkpoint it writes, deterministically,
on the same trials each time (`ValidationConfig`: trials, seed, starts, database, furniture), with
the configuration `eval` would use for that policy (`evaluate.evaluation_config`: the task's
defaults, not the run's training options), so the figures equal `eval --policy <checkpoint>/policy.json`
with the same options. Each validation

- writes ``validation.json`` into its checkpoint folder and appends a line to ``<run>/validation.jsonl``
  (iteration, env steps, the summary, its wall seconds);
- logs ``validation/<rate>`` scalars to TensorBoard against env steps;
- copies the checkpoint's policy into ``<run>/best/`` when its score beats the best so far (the
  score: the held success rate, the scheduler's step rule, where the task has one, else the success
  rate; for follow, the mean over both path sets of the share ending within the success radius).

The best survives a resume (read back from ``best/validation.json``) and the checkpoint pruning, which
keeps only the newest checkpoints. Validation time is not counted in the run's wall or CPU hours.
"""

from __future__ import annotations

import json
import logging
import shutil
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from interscene_core.checkpoint import load_policy

from .config import TrainConfig, ValidationConfig

log = logging.getLogger("interscene_training")

RATES = ("success_rate", "upright_success_rate", "lying_success_rate", "held_success_rate", "fall_rate")
FOLLOW_RATES = ("mean_error_m", "arrived_rate", "fall_rate")


def check_validation_config(config: ValidationConfig) -> None:
    """SystemExit naming the first option that cannot work."""
    if config.every < 0:
        raise SystemExit(f"--validation.every {config.every}: must be 0 (off) or a positive number of checkpoints")
    if config.every and (config.trials <= 0 or config.episode_seconds <= 0 or config.num_threads < 0):
        raise SystemExit(f"--validation.trials {config.trials} --validation.episode-seconds "
                         f"{config.episode_seconds} --validation.num-threads {config.num_threads}: trials and "
                         "seconds must be above 0, threads 0 (the run's) or more")


def validation_score(summary: dict) -> float:
    """The figure the best checkpoint is chosen by (module docstring)."""
    if "arrived_rate" in summary:
        return float(summary["arrived_rate"])
    held = summary.get("held_success_rate")
    return float(summary["success_rate"] if held is None else held)


def validate_policy(policy_path: Path, config: ValidationConfig, num_threads: int) -> dict:
    """Evaluate the exported policy at `policy_path` as `eval` would with these options; returns the
    summary (for follow, the mean over the two path sets and each set's figures under ``paths``)."""
    from .evaluate import evaluate, evaluation_config  # evaluate imports the tasks, which import config

    policy = load_policy(policy_path)
    threads = config.num_threads or num_threads
    if policy.skill == "follow":
        from .evaluate_follow import PATH_SETS, evaluate_follow

        eval_config, _, _ = evaluation_config("follow", num_threads=threads)
        rows = [asdict(evaluate_follow(policy.action_mean, eval_config, config.trials, config.seed, paths,
                                       config.episode_seconds)) for paths in PATH_SETS]
        summary = {key: float(np.mean([r[key] for r in rows])) for key in FOLLOW_RATES}
        return _finite(summary) | {"trials": config.trials * len(rows), "paths": [_finite(r) for r in rows]}
    eval_config, database, starts = evaluation_config(policy.skill, config.starts, config.database,
                                                      config.furniture, threads)
    result = evaluate(policy.action_mean, eval_config, config.trials, config.seed, config.episode_seconds)
    summary = {key: getattr(result, key) for key in ("trials", *RATES, "mean_closest_m")}
    return _finite(summary) | {"starts": starts, "database": database}


def _finite(summary: dict) -> dict:
    """NaN (no trial to average) as None, as `eval` writes its JSON."""
    return {k: None if isinstance(v, float) and np.isnan(v) else v for k, v in summary.items()}


class Validator:
    """Validates every `config.validation.every`-th checkpoint of a run (module docstring)."""

    def __init__(self, config: TrainConfig, run_dir: Path):
        self.config, self.run_dir = config.validation, Path(run_dir)
        check_validation_config(self.config)
        self.num_threads = config.env.num_threads
        self.checkpoints_seen = 0
        self.best_dir = self.run_dir / "best"
        best = self.best_dir / "validation.json"
        self.best_score = json.loads(best.read_text())["score"] if best.exists() else -np.inf

    @property
    def enabled(self) -> bool:
        return self.config.every > 0

    def after_checkpoint(self, folder: Path, iteration: int, env_steps: int, writer=None) -> dict | None:
        """Validate the checkpoint `folder` if it is due; returns the record written, else None."""
        self.checkpoints_seen += 1
        if not self.enabled or self.checkpoints_seen % self.config.every:
            return None
        began = time.monotonic()
        summary = validate_policy(Path(folder) / "policy.json", self.config, self.num_threads)
        score = validation_score(summary)
        record = {"iteration": iteration, "env_steps": env_steps, "checkpoint": Path(folder).name,
                  "score": score, "summary": summary, "seconds": round(time.monotonic() - began, 1),
                  "options": asdict(self.config)}
        (Path(folder) / "validation.json").write_text(json.dumps(record, indent=1))
        with open(self.run_dir / "validation.jsonl", "a") as f:
            f.write(json.dumps(record) + "\n")
        if writer is not None:
            for key, value in summary.items():
                if isinstance(value, float) and np.isfinite(value):
                    writer.add_scalar(f"validation/{key}", value, env_steps)
            writer.add_scalar("validation/score", score, env_steps)
        if score > self.best_score:
            self._keep_best(Path(folder), record)
        log.info("validation of iteration %d: score %.4f (best %.4f) in %.0f s", iteration, score,
                 self.best_score, record["seconds"])
        return record

    def _keep_best(self, folder: Path, record: dict) -> None:
        staging = self.run_dir / "best.tmp"
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir()
        for name in ("policy.json", "policy.safetensors"):
            shutil.copy2(folder / name, staging / name)
        (staging / "validation.json").write_text(json.dumps(record, indent=1))
        previous = self.run_dir / "best.old"
        shutil.rmtree(previous, ignore_errors=True)
        if self.best_dir.exists():
            self.best_dir.rename(previous)
        staging.rename(self.best_dir)
        shutil.rmtree(previous, ignore_errors=True)
        self.best_score = record["score"]
