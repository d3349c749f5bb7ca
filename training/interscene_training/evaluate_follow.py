"""Evaluation of the trajectory-following policy: tracking error on test paths.

One trial per environment, paths from the *test* random stream (another stream than training's
for the same seed), the character standing at the path's start (no reference-state init),
deterministic actions, no far-off termination, 20 s episodes whose path holds its final point for
the last `follow.eval_settle_seconds` (2 s). Two path sets are run separately: *random* paths (the
training generator: speed changes, turns, stops, rare sharp turns) and *polyline* paths (straight
segments with corners, timed with the planner's corner slow-down, as the scheduler sends them).

Per set: the mean and 95th percentile of the per-step tracking error (xy distance from the root
to where the path says it should be at that step, pooled over every step of every trial until
it ends), the share of trials whose root ends within `follow.success_radius` (0.3 m) of the
path's final point, the share that fell, and the share that were ever farther than
`follow.max_distance` (1 m) from the path (the training's far-off end). With `--video X.mp4` the
first trials of the first seed are rendered per path set, to `X_random.mp4` and `X_polyline.mp4`.
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Callable

import numpy as np

from . import tasks
from .config import TrainConfig, apply_overrides
from .env import TaskEnv
from .eval_video import TrialTrack, render_trials

PATH_SETS = ("random", "polyline")


@dataclass
class FollowEvalResult:
    paths: str  # "random" or "polyline"
    trials: int
    mean_error_m: float
    p95_error_m: float
    arrived_rate: float  # root within success_radius of the final point at the end
    fall_rate: float
    lost_rate: float  # ever farther than max_distance from the path


def evaluate_follow(act: Callable[[np.ndarray], np.ndarray], config: TrainConfig, trials: int, seed: int,
                    paths: str = "random", episode_seconds: float = 20.0,
                    split: str = "test", video_trials: int = 0,
                    video_path: str | Path | None = None) -> FollowEvalResult:
    """Run `trials` follow episodes on one path set with `act(obs (n, O)) -> actions (n, 28)`; with
    `video_trials` and `video_path`, the first trials are also rendered to that MP4 (the camera
    keeps the character and the path's current point in view)."""
    if paths not in PATH_SETS:
        raise ValueError(f"unknown path set '{paths}'; known: {', '.join(PATH_SETS)}")
    config = apply_overrides(config, {"task": "follow",
                                      "follow.polyline_probability": float(paths == "polyline")})
    task = tasks.make_task("follow", config, trials, split, None)
    env = TaskEnv(task, config.env, seed=seed, eval_mode=True, episode_seconds=episode_seconds)
    errors = []
    active = np.ones(trials, dtype=bool)
    fell = np.zeros(trials, dtype=bool)
    lost = np.zeros(trials, dtype=bool)
    arrived = np.zeros(trials, dtype=bool)
    tracks: list[TrialTrack] = []
    try:
        obs = env.reset()
        start_point = task.current_point()
        for i in range(min(video_trials, trials) if video_path else 0):
            data = env.physics.datas[i]
            tracks.append(TrialTrack(env.physics.models[env.physics.model_index[i]], data.mocap_pos[0].copy(),
                                     data.mocap_quat[0].copy(), [data.qpos.copy()], focus=[start_point[i].copy()],
                                     path=task.paths[i].copy()))
        for _ in range(env.episode_steps):
            result = env.step(act(obs))
            point = task.current_point() if tracks else None
            for i, track in enumerate(tracks):
                if active[i] and not result.done[i]:
                    track.qpos.append(env.physics.datas[i].qpos.copy())
                    track.focus.append(point[i].copy())
            distance = result.target_distance
            errors.append(distance[active & np.isfinite(distance)])
            lost |= active & (distance > config.follow.max_distance)
            fell |= active & result.fell
            # at the time-out the path's current point is its (held) final point
            arrived |= active & result.timed_out & (distance < task.success_radius)
            active &= ~result.done
            obs = result.obs
            if not active.any():
                break
    finally:
        env.close()
    if tracks:
        render_trials(tracks, video_path, fps=1.0 / env.dt)
    pooled = np.concatenate(errors) if errors else np.zeros(0)
    mean = float(pooled.mean()) if len(pooled) else float("nan")
    p95 = float(np.percentile(pooled, 95)) if len(pooled) else float("nan")
    return FollowEvalResult(paths, trials, mean, p95, float(arrived.mean()), float(fell.mean()),
                            float(lost.mean()))


METRICS = (("mean_error_m", "mean error (m)", "{:.3f}"), ("p95_error_m", "p95 error (m)", "{:.3f}"),
           ("arrived_rate", "ended within radius", "{:.1%}"), ("fall_rate", "falls", "{:.1%}"),
           ("lost_rate", "lost the path", "{:.1%}"))


def combine(rows: list[dict]) -> dict:
    """Trial-weighted means over seeds (the p95 too: an approximation of the pooled p95)."""
    trials = np.array([r["trials"] for r in rows], dtype=float)
    out = {"paths": rows[0]["paths"], "trials": int(trials.sum())}
    for key, _, _ in METRICS:
        values = np.array([np.nan if r.get(key) is None else r[key] for r in rows], dtype=float)
        keep = np.isfinite(values)
        out[key] = float(np.average(values[keep], weights=trials[keep])) if keep.any() else None
    return out


def markdown_table(rows: list[dict], totals: list[dict], title: str) -> str:
    def cell(value, fmt):
        return "n/a" if value is None else fmt.format(value)

    lines = [f"### {title}", "", "| paths | seed | trials | " + " | ".join(h for _, h, _ in METRICS) + " |",
             "|---|---|---:|" + "---:|" * len(METRICS)]
    for row in rows + [dict(t, seed="all") for t in totals]:
        lines.append(f"| {row['paths']} | {row['seed']} | {row['trials']} | "
                     + " | ".join(cell(row.get(k), f) for k, _, f in METRICS) + " |")
    return "\n".join(lines) + "\n"


def follow_eval_command(policy, args) -> None:
    """`eval` for a follow policy (`args` from evaluate.eval_command: trials, seeds, num_threads,
    episode_seconds, split, json, md)."""
    from .evaluate import evaluation_config  # evaluate imports this module lazily, for its follow policies

    config, _, _ = evaluation_config("follow", num_threads=args.num_threads)
    rows = []
    seeds = [int(s) for s in args.seeds.split(",")]
    video_stem = Path(args.video) if getattr(args, "video", "") else None
    for paths in PATH_SETS:
        for seed in seeds:
            video = None
            if video_stem is not None and seed == seeds[0]:
                video = video_stem.with_name(f"{video_stem.stem}_{paths}{video_stem.suffix}")
            result = evaluate_follow(policy.action_mean, config, args.trials, seed, paths,
                                     args.episode_seconds, args.split, getattr(args, "video_trials", 0), video)
            row = {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in asdict(result).items()}
            rows.append(row | {"seed": seed})
            print(json.dumps(rows[-1]))
    totals = [combine([r for r in rows if r["paths"] == p]) for p in PATH_SETS]
    print(json.dumps({"summary": totals}))
    training = policy.contract.get("training", {})
    report = {"policy": str(args.policy), "skill": policy.skill, "split": args.split,
              "episode_seconds": args.episode_seconds, "summary": totals, "results": rows,
              "training": {k: training.get(k) for k in ("env_steps", "iterations", "wall_hours", "cpu_hours",
                                                        "seed", "transferred_from")}}
    if getattr(args, "json", ""):
        Path(args.json).write_text(json.dumps(report, indent=1))
    if getattr(args, "md", ""):
        title = f"follow: {args.split} paths, {args.trials} trials per seed and path set"
        Path(args.md).write_text(markdown_table(rows, totals, title))
