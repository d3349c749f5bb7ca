"""`ros2 run interscene_scheduler evaluate`: N trials per plan in every scene, a success table.

For each scene (bundled names or scene files, default the three bundled scenes) and each plan
(default: every plan of the scene; ``--plan`` runs one inline plan in every scene instead), trials
``first_trial .. first_trial + trials - 1`` run in gated lockstep (the scheduler grants every
step) in ``--workers`` worker processes (eval_worker; one ROS domain and one graph per scene each;
eval_pool dispatches). A trial starts
from the scene's start pose moved by a perturbation drawn from its trial seed (eval_trials: root
xy +-0.15 m, yaw +-15 deg; the seed is a function of the evaluation seed, the scene and the trial
index), so any trial is reproduced by the same scene, plan, --seed and --first-trial. A scene
whose character starts on furniture (its ``start_on``, or ``--start-on OBJECT[:sit|lie]`` for
every scene) starts each trial seated or lying there instead, in a posture varied by the seed
(eval_trials.furniture_start).

Output in ``--out`` (default runs/scene_eval/<timestamp>): results.json (configuration, git
commit, the policies with their checkpoint sha256, workers, every trial with per-step results,
the per-plan rows and the mean / min success over plans), table.md (eval_report), and logs/ (one
log per worker and one per node of every graph). The table is printed at the end.

Exit status: 0 when the evaluation ran (whatever the success rate), 2 for a bad scene, plan or
option, 3 when a worker could not bring up its graph (the reason and the log tail are printed),
130 when interrupted.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import math
import os
import signal
import subprocess
import sys
import time
from datetime import datetime
from pathlib import Path

from interscene_core.config import option, parse_config
from interscene_core.scene import SceneError, compile_scene
from interscene_core.scheduling import checkpoint_dir, deployable_skills
from interscene_core.scheduling.skills import CHECKPOINT_FREE_SKILLS

from .eval_pool import WorkerPool
from .eval_report import aggregate, overall, render_table
from .eval_trials import (FURNITURE_TEMPLATE_CHOICES, FURNITURE_XY_RANGE_M, FURNITURE_YAW_RANGE_DEG, XY_RANGE_M,
                          YAW_RANGE_DEG, TrialSpec, trial_seed)
from .plan_cli import load_scene_starting, resolve_scene_plan

DEFAULT_SCENES = "living_room,office,bedroom_suite"


@dataclasses.dataclass(frozen=True)
class EvalConfig:
    """Evaluate plans in scenes: N gated lockstep trials per plan from perturbed start poses, a success table."""

    scenes: str = option(DEFAULT_SCENES, "comma-separated bundled scene names or scene YAML files")
    plans: str = option("", "comma-separated plan names, each in every scene (empty: every plan of each scene)")
    plan: str = option("", "one inline plan (text or ';'-separated steps) run in every scene instead of --plans")
    start_on: str = option("", "OBJECT[:sit|lie]: every trial of every scene starts seated or lying on that object "
                               "(default: each scene's start_on, or standing); e.g. --start-on chair_1 --plan 'get up'")
    trials: int = option(10, "trials per plan")
    first_trial: int = option(0, "index of the first trial (reproduce trial i: --first-trial i --trials 1)")
    seed: int = option(1, "evaluation seed (start-pose perturbations; also the planner's RNG seed)")
    workers: int = option(2, "worker processes, each with its own ROS domain and one graph per scene")
    out: str = option("", "output folder (empty: runs/scene_eval/<timestamp>)")
    trial_timeout: float = option(300.0, "wall s per trial before its goal is cancelled")
    policies_dir: str = option("policies", "folder of learned policies (<dir>/<skill>/policy.json)")
    record: bool = option(False, "record a bag of every worker graph (logs/worker<i>/<graph>/bag)")
    discovery_timeout: float = option(2.0, "the scheduler's wall s for a policy node's services to appear (every "
                                           "node the evaluation starts is up before the first trial)")
    max_retries: int = option(1, "the scheduler's retries of stalled sits per instruction (0: none)")
    max_getup_retries: int = option(2, "the scheduler's get-ups engaged again per instruction (0: none)")
    arrival_speed: float = option(0.3, "m/s: the scheduler's follow steps arrive only under this root speed "
                                       "(scheduler --arrival-speed, its default; 0: no bound)")
    tuck_before_getup: bool = option(True, "the scheduler tucks before each get-up from sitting "
                                           "(scheduler --tuck-before-getup, its default)")


def build_trials(config: EvalConfig) -> tuple[list[TrialSpec], dict]:
    """Every trial, scene-major then trial index then plan; and the scenes with their plans'
    steps. SceneError / KeyError / FileNotFoundError / ValueError for bad input."""
    if config.trials < 1 or config.workers < 1 or config.first_trial < 0 or not config.trial_timeout > 0:
        raise ValueError("--trials and --workers must be >= 1, --first-trial >= 0, --trial-timeout > 0")
    if not (math.isfinite(config.arrival_speed) and config.arrival_speed >= 0):
        raise ValueError(f"--arrival-speed must be >= 0 m/s, got {config.arrival_speed}")
    if config.plan and config.plans:
        raise ValueError("give either --plans or --plan, not both")
    scenes: dict[str, dict] = {}
    for scene_arg in [s.strip() for s in config.scenes.split(",") if s.strip()]:
        scene_file, scene = load_scene_starting(scene_arg, config.start_on)
        if scene.name in scenes:
            raise ValueError(f"scene '{scene.name}' is given twice (--scenes)")
        if scene.start_on is not None:
            compile_scene(scene)  # SceneError now when no posture fits the object, not in a worker
        plans = {}
        for plan in _plans_of(config, scene):
            _, _, name, steps = resolve_scene_plan(scene_file, plan, "--plan" if config.plan else "--plans",
                                                   start_on=config.start_on)
            plans[name] = {"text": plan, "steps": [str(s) for s in steps]}
        if not plans:
            raise ValueError(f"scene '{scene.name}' has no plans (give --plan)")
        scenes[scene.name] = {"file": os.path.abspath(scene_file), "plans": plans,
                              "start_on": "" if scene.start_on is None else str(scene.start_on)}
    if not scenes:
        raise ValueError("no scene given (--scenes)")
    trials = [TrialSpec(name, info["file"], plan, spec["text"], index, trial_seed(config.seed, name, index),
                        info["start_on"])
              for name, info in scenes.items()
              for index in range(config.first_trial, config.first_trial + config.trials)
              for plan, spec in info["plans"].items()]
    return trials, scenes


def _plans_of(config: EvalConfig, scene) -> list[str]:
    if config.plan:
        return [config.plan]
    return [p.strip() for p in config.plans.split(",") if p.strip()] or list(scene.plans)


def git_commit() -> dict:
    here = Path(__file__).resolve().parent
    try:
        commit = subprocess.run(["git", "rev-parse", "HEAD"], cwd=here, capture_output=True, text=True,
                                timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=here,
                               capture_output=True, text=True, timeout=10).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return {"commit": None, "dirty": None}
    return {"commit": commit or None, "dirty": bool(dirty) if commit else None}


CHECKPOINT_FREE_CONTROLLERS = {"stand": "standing pose under PD", "tuck": "scripted knee bend under PD"}
assert set(CHECKPOINT_FREE_CONTROLLERS) == CHECKPOINT_FREE_SKILLS


def policies_used(skills: tuple[str, ...], policies_dir: str) -> dict:
    """Skill -> its checkpoint folder and the sha256 of its files (stand, tuck: none)."""
    used = {}
    for skill in skills:
        if skill in CHECKPOINT_FREE_SKILLS:
            used[skill] = {"checkpoint": None, "controller": f"{CHECKPOINT_FREE_CONTROLLERS[skill]} (no checkpoint)"}
            continue
        folder = checkpoint_dir(skill, policies_dir)
        contract = json.loads((folder / "policy.json").read_text())
        used[skill] = {"checkpoint": str(folder.resolve()),
                       "weights_sha256": hashlib.sha256((folder / "policy.safetensors").read_bytes()).hexdigest(),
                       "recorded_weights_sha256": contract.get("weights_sha256"),
                       "policy_json_sha256": hashlib.sha256((folder / "policy.json").read_bytes()).hexdigest(),
                       "training": contract.get("training")}
    return used


def out_dir(config: EvalConfig) -> Path:
    out = Path(config.out or Path("runs") / "scene_eval" / datetime.now().strftime("%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    return out


def start_text(scenes: dict) -> str:
    """The header's sentence on where trials start (standing and / or on furniture)."""
    standing = [name for name, info in scenes.items() if not info["start_on"]]
    seated = [f"{name} on {info['start_on']}" for name, info in scenes.items() if info["start_on"]]
    parts = []
    if standing:
        parts.append(f"standing at the scene's start pose moved by up to ±{XY_RANGE_M:g} m in x and y and "
                     f"±{YAW_RANGE_DEG:g}° in yaw" + (f" ({', '.join(standing)})" if seated else ""))
    if seated:
        parts.append(f"on furniture ({', '.join(seated)}): one of the {FURNITURE_TEMPLATE_CHOICES} best-fitting "
                     f"posture templates, moved by up to ±{100 * FURNITURE_XY_RANGE_M:g} cm along the object's axes "
                     f"and ±{FURNITURE_YAW_RANGE_DEG:g}° in yaw where it still fits")
    return "Start poses: " + "; ".join(parts) + "."


def header(config: EvalConfig, commit: dict, used: dict, trials: int, wall_s: float, when: datetime,
           scenes: dict) -> list[str]:
    policies = ", ".join(f"{s} ({info['weights_sha256'][:12]})" if info.get("weights_sha256")
                         else f"{s} (no checkpoint)" for s, info in used.items())
    version = (commit["commit"] or "unknown")[:12] + (" + local changes" if commit.get("dirty") else "")
    return ["# Scene evaluation", "",
            f"{when:%Y-%m-%d %H:%M}, commit {version}; {trials} trials, {config.trials} per plan "
            f"(indices {config.first_trial}..{config.first_trial + config.trials - 1}), seed {config.seed}, "
            f"gated lockstep, {config.workers} workers, {wall_s:.0f} s wall.",
            f"{start_text(scenes)} Policies: {policies}."
            + (" The scheduler tucks before each get-up from sitting." if config.tuck_before_getup
               else " The scheduler does not tuck before the get-ups (--no-tuck-before-getup).")
            + f" Retries per instruction: {config.max_retries} of stalled sits, {config.max_getup_retries} of get-ups."
            + (f" Follow steps arrive under {config.arrival_speed:g} m/s." if config.arrival_speed > 0
               else " Follow steps arrive at any speed (--arrival-speed 0).")]


def run(config: EvalConfig, argv: list[str]) -> int:
    try:
        pending, scenes = build_trials(config)
    except (SceneError, KeyError, FileNotFoundError, ValueError) as error:
        print(f"error: {error.args[0] if isinstance(error, KeyError) and error.args else error}", file=sys.stderr)
        return 2
    skills = deployable_skills(config.policies_dir)
    out = out_dir(config)
    total, commit, used = len(pending), git_commit(), policies_used(skills, config.policies_dir)
    workers = min(config.workers, total)
    print(f"{total} trials ({len(scenes)} scenes, {sum(len(s['plans']) for s in scenes.values())} plans x "
          f"{config.trials}), {workers} workers, policies: {', '.join(skills)} -> {out}", flush=True)
    worker_args = ["--skills", ",".join(skills), "--policies-dir", config.policies_dir,
                   "--seed", str(config.seed), "--discovery-timeout", str(config.discovery_timeout),
                   "--max-retries", str(config.max_retries), "--max-getup-retries", str(config.max_getup_retries),
                   "--arrival-speed", str(config.arrival_speed)]
    worker_args += ["--record"] if config.record else []
    worker_args += ["--tuck-before-getup" if config.tuck_before_getup else "--no-tuck-before-getup"]
    started, started_at, code = time.monotonic(), datetime.now(), 0

    def on_result(trial: dict) -> None:
        steps = trial.get("steps", [])
        failed = next((s for s in steps if not s["success"] and not s["not_run"]), None)
        verdict = "ok" if trial["success"] else (f"FAILED {failed['action']} {failed['error_name']}" if failed
                                                 else f"FAILED {trial['error_name']}: {trial['error_msg']}")
        verdict += " (trial time-out)" if trial.get("timed_out") else ""
        print(f"[{len(pool.trials)}/{total}] {trial['scene']}/{trial['plan']} #{trial['trial_index']}: {verdict} "
              f"({trial.get('wall_s', 0):.1f} s wall, {trial.get('sim_s', 0):.1f} s sim)", flush=True)

    with contextlib.ExitStack() as stack:
        pool = WorkerPool(workers, out, worker_args, config.trial_timeout, int(os.environ.get("ROS_DOMAIN_ID", "0")),
                          stack)
        try:
            pool.run(pending, on_result)
        except KeyboardInterrupt:
            code = 130
        finally:
            pool.close(grace_s=0.0 if code else 20.0)
    wall_s = time.monotonic() - started
    order = [(name, plan) for name, info in scenes.items() for plan in info["plans"]]
    rows = aggregate(pool.trials, order)
    trials = sorted(pool.trials, key=lambda t: (order.index((t["scene"], t["plan"])), t["trial_index"]))
    table = render_table(rows, header(config, commit, used, len(trials), wall_s, started_at, scenes))
    results = {"command": ["ros2", "run", "interscene_scheduler", "evaluate", *argv],
               "config": dataclasses.asdict(config), "git": commit,
               "started": started_at.isoformat(timespec="seconds"),
               "wall_s": round(wall_s, 2), "mode": "lockstep", "gated": True, "skills": used, "scenes": scenes,
               "perturbation": {"xy_range_m": XY_RANGE_M, "yaw_range_deg": YAW_RANGE_DEG,
                                "furniture": {"xy_range_m": FURNITURE_XY_RANGE_M,
                                              "yaw_range_deg": FURNITURE_YAW_RANGE_DEG,
                                              "template_choices": FURNITURE_TEMPLATE_CHOICES}},
               "workers": pool.describe(), "aborted": pool.abort, "interrupted": code == 130,
               "rows": [r.to_json() for r in rows], "overall": overall(rows), "trials": trials}
    (out / "results.json").write_text(json.dumps(results, indent=2))
    (out / "table.md").write_text(table)
    if pool.abort is not None:
        print(f"error: worker {pool.abort['worker']} could not bring up the graph of scene "
              f"'{pool.abort['scene']}': {pool.abort['reason']}\n{pool.abort['log_tail']}", file=sys.stderr)
        return 3
    print(table)
    print(f"results: {out / 'results.json'}\ntable:   {out / 'table.md'}")
    return code


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def main(argv: list[str] | None = None) -> int:
    args = list(sys.argv[1:] if argv is None else argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    signal.signal(signal.SIGTERM, _interrupt)  # stop the workers and their graphs as on Ctrl-C
    config = parse_config(EvalConfig, args, prog="ros2 run interscene_scheduler evaluate")
    started = time.monotonic()
    code = run(config, args)
    print(f"done in {time.monotonic() - started:.1f} s, exit {code}")
    return code


if __name__ == "__main__":
    sys.exit(main())
