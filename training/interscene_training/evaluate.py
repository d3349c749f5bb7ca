"""The evaluation protocol of the paper for location tasks (sit, lie, the get-ups): one trial per
environment.

Objects from the *test* split, the character 1-5 m away at a random bearing and yaw (the task's
default starts; no reference-state init), deterministic actions (the policy mean), IET off,
20 s episodes; ``--starts approach`` starts sit / lie trials near the object's approach point
instead (the scheduler's hand-over from its follow step, not the paper's protocol), ``--starts
seated`` starts lie trials from the sit policy's seated test states on sofas and beds (the
scheduler's lie step, which follows a sit step). The get-up tasks start from their test databases (getup, getup_lying) or from
fallen states generated with the test seed (getup_floor, whose distance is the root height error
and which has no fall check). Per trial: success = the root came within the task's success radius (0.2 m for
sit) of the target at any step; execution time = time of the first such step; error = the
minimum root-target distance while inside the radius; for the get-ups also *upright success*: a
step inside the radius with the head at least `standing_targets.UPRIGHT_HEAD_HEIGHT` (1.20 m) high, the
scheduler's rule too, which an arched pose leaning on the backrest does not reach; for lie also
*lying success*: a step inside the radius with the head at most `standing_targets.LYING_HEAD_CLEARANCE`
(0.2 m) above the lie target, the scheduler's lie rule, which sitting on the edge does not reach; and
*held success*: what the scheduler's step of the task needs (`scheduling.machine.ACTION_RULES`: sit,
lie, getup for both get-ups, recover for getup_floor), those steps (upright, lying as the step asks)
without a break for its dwell (1 s) within its time limit (15 s for the get-ups). Reported: success rate, mean execution time
over successes (s), mean error over successes (mm), the share of trials that fell, two graded
progress figures (the mean over trials of the closest root-target distance reached, and of the
time to the first fall, the episode length for trials that never fall), and the
plausibility of the motion (`plausibility.py`: deepest penetration into the furniture, foot
sliding). ``--furniture`` evaluates on any furniture list (`furniture_sets.py`: library ids, mesh
files, the library's test split); ``--database`` gives the get-up tasks another start database
(default: the task's test database); ``--video`` renders the first trials to an MP4. Get-ups from
sitting also break success, upright, held and falls down by the seated start (`eval_breakdown.py`:
legs stretched out with the feet raised; feet down on low seats, chairs, high stools); sit and lie
from standing (ring, approach) also by the start heading's angle to the target (`by_heading`) and
by the start distance to it (`by_distance`). ``--trials-csv`` writes one row per trial
(`eval_report.TRIAL_COLUMNS`) for finding the failing trials behind a rate.
"""

from __future__ import annotations

import argparse
import json
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from interscene_core.checkpoint import load_policy
from interscene_core.rotations import heading_angle

from . import tasks
from .config import TrainConfig
from .dwell import SCHEDULER_ACTION, HeldSuccess
from .eval_breakdown import (distance_breakdown, heading_breakdown, heading_errors, object_breakdown, object_label,
                             seat_breakdown, start_breakdown, start_distances)
from .eval_report import combine, markdown_table, trial_records, write_trials_csv
from .env import TaskEnv
from .eval_video import TrialTrack, render_trials
from .plausibility import PlausibilityMeter
from .tasks.getup import FEET, HEAD, GetupTask


@dataclass
class EvalResult:
    trials: int
    success_rate: float
    mean_time_s: float  # NaN without successes
    mean_error_mm: float  # NaN without successes
    fall_rate: float
    mean_max_penetration_mm: float = float("nan")  # per trial: deepest overlap with the furniture
    max_penetration_mm: float = float("nan")  # over all trials
    penetration_over_2cm_rate: float = float("nan")  # trials that ever overlapped > 2 cm
    mean_foot_sliding_mm_s: float = float("nan")  # per second of foot-floor contact
    mean_closest_m: float = float("nan")  # per trial: the smallest root-target distance reached
    mean_time_to_fall_s: float = float("nan")  # per trial: first fall, or the episode if none
    upright_success_rate: float | None = None  # get-ups: a success step with the head upright too
    lying_success_rate: float | None = None  # lie: a success step with the head down at the target too
    held_success_rate: float | None = None  # the scheduler's step rule: dwell without a break, in time
    by_start: list | None = None  # get-ups from sitting: the rates by the seated start (eval_breakdown)
    by_object: list | None = None  # object tasks: the rates by the trial's furniture object (eval_breakdown)
    by_seat: list | None = None  # object tasks: the rates by category and seat height (eval_breakdown)
    by_heading: list | None = None  # sit / lie from standing: the rates by the start heading error (eval_breakdown)
    by_distance: list | None = None  # sit / lie from standing: the rates by the start distance (eval_breakdown)
    trial_records: list | None = field(default=None, repr=False)  # eval_report.TRIAL_COLUMNS per trial; not in JSON


def evaluate(act: Callable[[np.ndarray], np.ndarray], config: TrainConfig, trials: int, seed: int,
             episode_seconds: float = 20.0, split: str = "test", video_trials: int = 0,
             video_path: str | Path | None = None, assist_in_eval: bool = False,
             perturb_in_eval: bool = False) -> EvalResult:
    """Run `trials` episodes of `config.task` with `act(obs (n, O)) -> actions (n, 28)`; with
    `video_trials` and `video_path`, the first trials are also rendered to that MP4. With
    `assist_in_eval` the task's training assist (its config's) acts too, with `perturb_in_eval`
    the get-up tasks perturb their database starts as in training (tasks/start_noise.py): diagnostics only."""
    task = tasks.make_task(config.task, config, trials, split, None)
    task.assist_in_eval = assist_in_eval
    task.perturb_in_eval = perturb_in_eval
    env = TaskEnv(task, config.env, seed=seed, eval_mode=True, episode_seconds=episode_seconds)
    tracks: list[TrialTrack] = []
    try:
        obs = env.reset()
        start_height = env.batch.root_pos[:, 2].copy()
        start_feet_height = env.batch.body_pos[:, FEET, 2].mean(axis=1)
        started_on = _trial_objects(task)  # read now: a trial that ends is reset onto another object
        start_heading_error, start_distance = _standing_start_geometry(task, env)
        meter = PlausibilityMeter(env.physics, env.dt)
        for i in range(min(video_trials, trials) if video_path else 0):
            data = env.physics.datas[i]
            tracks.append(TrialTrack(env.physics.models[env.physics.model_index[i]],
                                     data.mocap_pos[0].copy(), data.mocap_quat[0].copy(),
                                     [data.qpos.copy()]))
        radius = task.success_radius
        active = np.ones(trials, dtype=bool)
        success = np.zeros(trials, dtype=bool)
        fell = np.zeros(trials, dtype=bool)
        first_time = np.full(trials, np.nan)
        min_error = np.full(trials, np.inf)
        closest = np.full(trials, np.inf)
        fall_time = np.full(trials, episode_seconds)
        upright_head = task.upright_head_height
        upright = np.zeros(trials, dtype=bool)
        lying_limit = task.lying_head_limit()
        lying = np.zeros(trials, dtype=bool)
        action = SCHEDULER_ACTION.get(config.task)
        held = HeldSuccess(action, trials, env.dt) if action is not None else None
        for step in range(env.episode_steps):
            result = env.step(act(obs))
            body_pos = env.physics.character_batch().body_pos
            meter.update(body_pos, active & ~result.done)
            for i, track in enumerate(tracks):
                if active[i] and not result.done[i]:
                    track.qpos.append(env.physics.datas[i].qpos.copy())
            inside = active & (result.target_distance < radius)
            first_time[inside & ~success] = (step + 1) * env.dt
            success |= inside
            head = body_pos[:, HEAD, 2]
            upright_now = inside if upright_head is None else inside & (head >= upright_head)
            lying_now = inside if lying_limit is None else inside & (head <= lying_limit)
            upright |= upright_now
            lying |= lying_now
            if held is not None:
                held.update(step, upright_now if held.rule.needs_upright else
                            lying_now if held.rule.needs_lying else inside, result.fell)
            min_error[inside] = np.minimum(min_error[inside], result.target_distance[inside])
            closest[active] = np.minimum(closest[active], result.target_distance[active])
            fall_time[active & result.fell & ~fell] = (step + 1) * env.dt
            fell |= active & result.fell
            active &= ~result.done
            obs = result.obs
            if not active.any():
                break
    finally:
        env.close()
    def mean(x: np.ndarray) -> float:
        return float(np.mean(x)) if len(x) else float("nan")

    if tracks:
        render_trials(tracks, video_path, fps=1.0 / env.dt)
    depth = meter.penetration
    breakdown = None
    if isinstance(task, GetupTask) and task.posture == "sit":
        breakdown = start_breakdown(start_height, start_feet_height, success, upright,
                                    None if held is None else held.held, fell)
    by_object = by_seat = by_heading = by_distance = None
    object_labels = None if started_on is None else [f"#{i} " + object_label(o.category, o.dimensions)
                                                     for i, o in started_on]
    if started_on is not None:
        outcomes = {"success_rate": success, "upright_success_rate": None if upright_head is None else upright,
                    "lying_success_rate": None if lying_limit is None else lying,
                    "held_success_rate": None if held is None else held.held, "fall_rate": fell}
        by_object = object_breakdown(object_labels, outcomes)
        by_seat = seat_breakdown([o.category for _, o in started_on],
                                 [getattr(o.geometry, "seat_height", None) for _, o in started_on], outcomes)
        if start_heading_error is not None:
            by_heading = heading_breakdown(start_heading_error, outcomes)
            by_distance = distance_breakdown(start_distance, outcomes)
    records = trial_records(object_labels, start_distance, start_heading_error, start_height, start_feet_height,
                            success, upright if upright_head is not None else None,
                            lying if lying_limit is not None else None, None if held is None else held.held,
                            fell, first_time, closest, min_error, fall_time, depth)
    return EvalResult(trials, float(success.mean()), mean(first_time[success]),
                      mean(min_error[success]) * 1000.0, float(fell.mean()),
                      float(depth.mean() * 1000.0), float(depth.max() * 1000.0),
                      float((depth > 0.02).mean()), float(meter.foot_sliding().mean() * 1000.0),
                      float(closest.mean()), float(fall_time.mean()),
                      None if upright_head is None else float(upright.mean()),
                      None if lying_limit is None else float(lying.mean()),
                      None if held is None else float(held.held.mean()), breakdown, by_object, by_seat, by_heading,
                      by_distance, records)


def _standing_start_geometry(task, env: TaskEnv) -> tuple[np.ndarray | None, np.ndarray | None]:
    """Per trial (n,): the start heading's angle (deg) to the target (`eval_breakdown.heading_errors`)
    and the horizontal start distance (m) to it (`eval_breakdown.start_distances`), where every trial
    started standing on the ring or at the approach point; (None, None) otherwise."""
    kinds = getattr(task, "start_kind", None)
    if kinds is None or not hasattr(task, "target") or not np.isin(kinds, ("ring", "approach")).all():
        return None, None
    root_xy, target_xy = env.batch.root_pos[:, :2], task.target[:, :2]
    return (heading_errors(root_xy, heading_angle(env.batch.root_quat), target_xy),
            start_distances(root_xy, target_xy))


def _trial_objects(task) -> list[tuple[int, object]] | None:
    """Per trial (one episode per environment): (pool index, PoolObject) of the furniture object
    it started with, or None for tasks without objects."""
    pool, index = getattr(task, "pool", None), getattr(task, "object_index", None)
    if pool is None or index is None:
        return None
    return [(int(i), pool.objects[int(i)]) for i in index]


def evaluation_config(skill: str, starts: str = "ring", database: str = "", furniture: str = "procedural",
                      num_threads: int = 2) -> tuple[TrainConfig, str | None, str]:
    """The configuration `eval` runs a `skill` policy's trials with: the task's defaults (not a training
    run's options; lie aims where the scheduler's lie step does), `furniture`, the start kind
    (`starts`: ring, approach, seated) and a start database (the get-ups; lie with seated starts).
    Returns (config, the start database or None, the start label of the report); SystemExit names an
    option the task does not have."""
    config = TrainConfig()
    config.task, config.env.num_threads = skill, num_threads
    section = getattr(config, skill, None)
    if section is not None and hasattr(section, "furniture"):
        section.furniture = furniture
    if skill == "lie":  # aim where the scheduler's lie step does
        section.target = "step"
    if starts == "approach":
        if not hasattr(section, "approach_share"):
            raise SystemExit(f"--starts approach: the {skill} task has no approach starts")
        section.approach_share = 1.0
    if starts == "seated":
        if not hasattr(section, "seated_test_database"):
            raise SystemExit(f"--starts seated: the {skill} task has no seated starts")
        section.seated_test_database = database or section.seated_test_database
        section.seated_database = section.seated_test_database
    elif database:
        if not hasattr(section, "test_database"):
            raise SystemExit(f"--database: the {skill} task starts from no database")
        section.database = section.test_database = database
    used = (section.seated_test_database if starts == "seated"  # lie from sitting
            else getattr(section, "test_database", None))  # the get-up tasks start from one
    label = ("seated" if starts == "seated" else "database" if used is not None else
             starts if hasattr(section, "approach_share") else "default")
    return config, used, label


def eval_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training eval",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--policy", required=True, help="policy checkpoint (.json / .safetensors / stem)")
    parser.add_argument("--trials", type=int, default=256, help="episodes per seed (one per environment)")
    parser.add_argument("--seeds", type=str, default="0", help="comma-separated seeds (paper: 3)")
    parser.add_argument("--num-threads", type=int, default=2, help="environment worker threads")
    parser.add_argument("--episode-seconds", type=float, default=20.0)
    parser.add_argument("--split", default="test", choices=("train", "test"), help="object split")
    parser.add_argument("--furniture", default="procedural",
                        help="furniture list (furniture_sets.py): 'procedural', 'library', 'lib:<id>', "
                             "'<category>:<mesh file>', comma-separated")
    parser.add_argument("--database", default="", help="getup / getup_lying: the seated (lying) pose database "
                                                        "the trials start from (default: the task's test database)")
    parser.add_argument("--starts", default="ring", choices=("ring", "approach", "seated"),
                        help="sit / lie: where trials start: 'ring' (paper protocol: 1-5 m around the object, "
                             "random bearing and heading) or 'approach' (near the object's approach point, "
                             "heading towards it, where the scheduler's follow step hands over); lie: "
                             "'seated' (the seated test database's states on sofas and beds, or --database: "
                             "the scheduler's lie step after its sit step)")
    parser.add_argument("--assist", type=float, default=0.0,
                        help="diagnostic, not the skill's evaluation: the task's training assist acts with this "
                             "strength (share of the body weight) in every trial (get-up tasks: on the root; lie: "
                             "on the torso, seated starts); the report says so")
    parser.add_argument("--assist-seconds", type=float, default=0.0,
                        help="with --assist: seconds from the start it acts (0 = the whole trial)")
    parser.add_argument("--start-dof-noise", type=float, default=0.0,
                        help="diagnostic, not the skill's evaluation: get-up tasks perturb each database start's "
                             "hinge angles with Gaussian noise of this standard deviation (rad; tasks/start_noise.py); "
                             "the report says so")
    parser.add_argument("--start-lift", type=float, default=0.0,
                        help="diagnostic: get-up tasks raise each database start by up to this much (m, uniform) "
                             "and drop it onto the seat")
    parser.add_argument("--json", default="", help="also write the results to this file")
    parser.add_argument("--md", default="", help="also write a markdown table to this file")
    parser.add_argument("--trials-csv", default="", help="also write one row per trial (all seeds) to this CSV")
    parser.add_argument("--video", default="", help="render the first trials of the first seed to this MP4")
    parser.add_argument("--video-trials", type=int, default=4, help="trials in the video")
    args = parser.parse_args(argv)
    policy = load_policy(args.policy)
    if policy.skill == "follow":  # tracking on test paths instead (evaluate_follow.py)
        from .evaluate_follow import follow_eval_command

        return follow_eval_command(policy, args)
    config, database, starts = evaluation_config(policy.skill, args.starts, args.database, args.furniture,
                                                 args.num_threads)
    section = getattr(config, policy.skill, None)
    if args.assist < 0 or args.assist_seconds < 0 or (args.assist_seconds > 0 and args.assist == 0):
        raise SystemExit(f"--assist {args.assist} --assist-seconds {args.assist_seconds}: need --assist > 0 for "
                         f"--assist-seconds, and neither below 0")
    if args.assist > 0:
        if not hasattr(section, "assist"):
            raise SystemExit(f"--assist: the {policy.skill} task has no assist")
        section.assist, section.assist_probability, section.assist_seconds = args.assist, 1.0, args.assist_seconds
    perturbed = args.start_dof_noise != 0 or args.start_lift != 0
    if perturbed:
        if not hasattr(section, "start_dof_noise"):
            raise SystemExit(f"--start-dof-noise / --start-lift: the {policy.skill} task has no database starts to perturb")
        if args.start_dof_noise < 0 or args.start_lift < 0:
            raise SystemExit(f"--start-dof-noise {args.start_dof_noise} --start-lift {args.start_lift}: "
                             "neither may be below 0")
        section.start_dof_noise, section.start_lift = args.start_dof_noise, args.start_lift
    results, records = [], []
    for k, seed in enumerate(int(s) for s in args.seeds.split(",")):
        video = args.video if (args.video and k == 0) else None
        result = evaluate(policy.action_mean, config, args.trials, seed, args.episode_seconds, args.split,
                          video_trials=args.video_trials, video_path=video, assist_in_eval=args.assist > 0,
                          perturb_in_eval=perturbed)
        records += [r | {"seed": seed} for r in result.trial_records or []]
        row = {k: (None if isinstance(v, float) and np.isnan(v) else v) for k, v in asdict(result).items()
               if k != "trial_records"}
        results.append(row | {"seed": seed})
        print(json.dumps(results[-1]))  # no successes: time and error are null
    total = combine(results)
    training = policy.contract.get("training", {})
    report = {"policy": str(args.policy), "skill": policy.skill, "furniture": args.furniture,
              "split": args.split, "starts": starts, "episode_seconds": args.episode_seconds,
              "summary": total,
              "results": results, "training": {k: training.get(k) for k in
                                               ("env_steps", "iterations", "wall_hours", "cpu_hours", "seed")}}
    if database is not None:
        report["database"] = database
    if policy.skill == "lie":
        report["target"] = section.target  # where it aims (evaluation_config)
    if args.assist > 0:
        report["assist"] = {"scale": args.assist, "seconds": args.assist_seconds,
                            "note": "diagnostic: the training assist acted in every trial"}
    if perturbed:
        report["perturbed_starts"] = {"dof_noise_rad": args.start_dof_noise, "lift_m": args.start_lift,
                                      "note": "diagnostic: every database start was perturbed"}
    print(json.dumps({"summary": total}))
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=1))
    if args.trials_csv:
        write_trials_csv(records, args.trials_csv)
    if args.md:
        where = f"{database} starts" if database is not None else f"{starts} starts"
        title = f"{policy.skill}: {args.furniture} furniture, {args.split} split, {where}, {total['trials']} trials"
        if args.assist > 0:
            title = f"ASSISTED (diagnostic, {args.assist} body weights for {args.assist_seconds or 'all'} s) {title}"
        if perturbed:
            title = (f"PERTURBED STARTS (diagnostic, hinge noise {args.start_dof_noise} rad, lift up to "
                     f"{args.start_lift} m) {title}")
        Path(args.md).write_text(markdown_table(results, total, title))
