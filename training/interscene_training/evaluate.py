"""The evaluation protocol of the paper for location tasks (sit): one trial per environment.

Objects from the *test* split, the character 1-5 m away at a random bearing and yaw (the task's
default starts; no reference-state init), deterministic actions (the policy mean), IET off,
20 s episodes. Per trial: success = the root came within the task's success radius (0.2 m for
sit) of the target at any step; execution time = time of the first such step; error = the
minimum root-target distance while inside the radius. Reported: success rate, mean execution time
over successes (s), mean error over successes (mm), and the share of trials that fell.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from interscene_core.checkpoint import load_policy

from . import tasks
from .config import TrainConfig
from .env import TaskEnv


@dataclass
class EvalResult:
    trials: int
    success_rate: float
    mean_time_s: float  # NaN without successes
    mean_error_mm: float  # NaN without successes
    fall_rate: float


def evaluate(act: Callable[[np.ndarray], np.ndarray], config: TrainConfig, trials: int, seed: int,
             episode_seconds: float = 20.0, split: str = "test") -> EvalResult:
    """Run `trials` episodes of `config.task` with `act(obs (n, O)) -> actions (n, 28)`."""
    task = tasks.make_task(config.task, config, trials, split, None)
    env = TaskEnv(task, config.env, seed=seed, eval_mode=True, episode_seconds=episode_seconds)
    try:
        obs = env.reset()
        radius = task.success_radius
        active = np.ones(trials, dtype=bool)
        success = np.zeros(trials, dtype=bool)
        fell = np.zeros(trials, dtype=bool)
        first_time = np.full(trials, np.nan)
        min_error = np.full(trials, np.inf)
        for step in range(env.episode_steps):
            result = env.step(act(obs))
            inside = active & (result.target_distance < radius)
            first_time[inside & ~success] = (step + 1) * env.dt
            success |= inside
            min_error[inside] = np.minimum(min_error[inside], result.target_distance[inside])
            fell |= active & result.fell
            active &= ~result.done
            obs = result.obs
            if not active.any():
                break
    finally:
        env.close()
    def mean(x: np.ndarray) -> float:
        return float(np.mean(x)) if len(x) else float("nan")

    return EvalResult(trials, float(success.mean()), mean(first_time[success]),
                      mean(min_error[success]) * 1000.0, float(fell.mean()))


def eval_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training eval",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="policy checkpoint (.json / .safetensors / stem)")
    parser.add_argument("--trials", type=int, default=256, help="episodes (one per environment)")
    parser.add_argument("--seeds", type=str, default="0", help="comma-separated seeds (paper: 3)")
    parser.add_argument("--num-threads", type=int, default=2, help="environment worker threads")
    parser.add_argument("--episode-seconds", type=float, default=20.0)
    parser.add_argument("--split", default="test", choices=("train", "test"), help="object split")
    parser.add_argument("--json", default="", help="also write the results to this file")
    args = parser.parse_args(argv)
    policy = load_policy(args.policy)
    config = TrainConfig()
    config.task, config.env.num_threads = policy.skill, args.num_threads
    results = []
    for seed in (int(s) for s in args.seeds.split(",")):
        result = evaluate(policy.action_mean, config, args.trials, seed, args.episode_seconds, args.split)
        row = {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in asdict(result).items()}
        results.append(row | {"seed": seed})
        print(json.dumps(results[-1]))  # no successes: time and error are null
    if args.json:
        Path(args.json).write_text(json.dumps({"policy": str(args.policy), "results": results}, indent=1))
