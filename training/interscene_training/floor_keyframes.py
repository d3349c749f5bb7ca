"""Optimising and measuring the keyframe schedules of the floor-rise controller
(`interscene_core.floor_rise`, skill getup_floor: the scheduler's recover step).

    python -m interscene_training.floor_keyframes optimise --clip facedown --balance policies/follow/policy.json \
        --generations 30 --population 16 --starts 8 --out runs/floor_keyframes/facedown.json
    python -m interscene_training.floor_keyframes export \
        --schedules runs/floor_keyframes/facedown.json,runs/floor_keyframes/faceup.json --out policies/getup_floor
    python -m interscene_training.floor_keyframes evaluate --checkpoint policies/getup_floor --states 128
    python -m interscene_training.floor_keyframes evaluate --checkpoint policies/getup_floor --falls data/falls/test_getup

*optimise*: the starting schedule is a getup_floor clip (face down or face up, DeepMimic): K+1 = 6
frames evenly spaced over the clip, its timing stretched by ``STRETCH``, the first frame the arrange
pose (or ``--init``, a saved schedule). CMA-ES (the ``cma`` package) optimises offsets of the K
keyframes (clipped to the joint ranges) and log-factors of their durations on a fixed set of
training fallen states lying the clip's way up (``orientation``; with ``--any-orientation`` lying
any way, as the controller meets them with one schedule), maximising, averaged over them,
``stood + 0.5 mean(heights) + 0.3 max(head) / 1.4`` per rollout (stood: the share of the last 1 s
upright, root above 0.7 m and head above 1.2 m; heights: root / 0.9 m plus head / 1.4 m, capped,
averaged over the rollout). Each generation also rolls out the distribution's mean; the schedule
written (whenever it improves) is the best one rolled out. With ``--falls`` the starts also take the first ``--falls-starts``
states of a training file of fallen states beside furniture (`furniture_falls`: where failed
get-ups end). With ``--balance`` the rollouts hand over to that follow policy as the controller
does (`floor_rollouts.Rollouts`, batched, with the controller's settle phase); without, the
schedule holds its last keyframe.
*export* writes the checkpoint; *evaluate* runs its controller itself, one per env with per-state
calls as in the policy node, on test fallen states (or, with ``--falls``, a collected file's).
Open-floor fallen states: `tasks.getup_floor`'s generator, the training split for optimising, the
test split for evaluating (distinct random streams).
World frame, m, s; quaternions w, x, y, z.
"""

from __future__ import annotations

import argparse
import copy
import json
import time
from pathlib import Path

import numpy as np

from interscene_core.floor_rise import CLIPS, SWITCH_HEAD, FloorRiseController, KeyframeSchedule, orientation, \
    save_floor_rise
from interscene_core.humanoid import DOF_RANGE_HIGH, DOF_RANGE_LOW, HEAD_BODY_ID, NUM_DOF, PhysicsConfig
from interscene_core.motion.clip_io import load_clip
from interscene_core.motion.library import MotionLibrary
from interscene_core.scheduling.machine import RECOVER_TIME_LIMIT_S
from interscene_core.standing_targets import UPRIGHT_HEAD_HEIGHT

from .floor_rollouts import STOOD_ROOT_HEIGHT, Rollouts, StartStates, open_floor_starts
from .vec_env import VecPhysics

KEYFRAMES = 5
STRETCH = 1.5
"""The clip's timing is slowed by this factor in the starting schedule."""


def clip_schedule(clip: str, motions: str = "data/motions/clips", keyframes: int = KEYFRAMES) -> KeyframeSchedule:
    """The starting schedule: `keyframes` + 1 frames of the clip, evenly spaced, timing x STRETCH."""
    library = MotionLibrary([load_clip(Path(motions) / f"getup_{clip}.npz")])
    times = np.linspace(0.0, float(library.durations[0]), keyframes + 1)
    dof = library.frames_at(np.zeros(keyframes + 1, dtype=np.int64), times).dof_pos
    return KeyframeSchedule(clip, dof[0].tolist(), dof[1:].tolist(), (np.diff(times) * STRETCH).tolist())


def perturbed(base: KeyframeSchedule, theta: np.ndarray) -> KeyframeSchedule:
    """`base` with keyframe offsets theta[:K*28] (rad, clipped to the joint ranges) and duration
    log-factors theta[K*28:] (clipped to +-1.5)."""
    keys = np.asarray(base.keys)
    k = len(keys)
    moved = np.clip(keys + theta[:k * NUM_DOF].reshape(k, NUM_DOF), DOF_RANGE_LOW, DOF_RANGE_HIGH)
    durations = np.asarray(base.durations) * np.exp(np.clip(theta[k * NUM_DOF:], -1.5, 1.5))
    return KeyframeSchedule(base.clip, base.arrange_pose, moved.tolist(), durations.tolist(), base.arrange_s)


def training_starts(args) -> tuple[StartStates, int]:
    """The optimisation's starts and how many of them (the first) are on the open floor: `--starts`
    open-floor training falls, then with `--falls` the first `--falls-starts` states of that collected
    file (`furniture_falls`), all in the file's furniture models; both lying the clip's way up, or
    with `--any-orientation` any way."""
    kind = "all" if args.any_orientation else args.clip
    floor = open_floor_starts(kind, "train", args.starts, args.num_threads)
    if not args.falls:
        return floor, len(floor)
    from .furniture_falls import load_falls

    falls = load_falls(args.falls)
    if falls.meta.get("split") != "train":
        raise SystemExit(f"--falls {args.falls}: states of the {falls.meta.get('split')} split; optimise on training ones")
    rows = np.flatnonzero((orientation(falls.qpos[:, 3:7]) == kind) | (kind == "all"))[:args.falls_starts]
    return StartStates.concatenate([floor.on_models(falls.models), falls.take(rows)]), len(floor)


def optimise(args) -> int:
    import cma

    base = KeyframeSchedule.load(args.init) if args.init else clip_schedule(args.clip, args.motions)
    if base.clip != args.clip:
        if not args.init_other_clip:
            raise SystemExit(f"--init {args.init} is a schedule of the {base.clip} clip, not {args.clip} "
                             f"(--init-other-clip starts the {args.clip} schedule from it)")
        base.clip = args.clip
    starts, floor = training_starts(args)
    rollouts = Rollouts((args.population + 1) * len(starts), starts.models, args.num_threads, args.balance,
                        args.switch_head)
    dims = len(base.keys) * NUM_DOF + len(base.keys)
    es = cma.CMAEvolutionStrategy(np.zeros(dims), args.sigma, {"popsize": args.population, "seed": args.seed,
                                                               "verbose": -9})
    started, log = time.perf_counter(), []
    best_theta, best_score = np.zeros(dims), -np.inf
    try:
        for generation in range(args.generations):
            thetas = es.ask()
            # The distribution's mean is rolled out too (not told): on a sharp landscape it can beat
            # every sample, and in generation 0 it is the starting schedule itself.
            candidates = [np.asarray(t) for t in thetas] + [np.asarray(es.mean)]
            result = rollouts.run([perturbed(base, t) for t in candidates], starts, args.seconds)
            scores = result["score"].mean(axis=1)
            es.tell(thetas, list(-scores[:-1]))
            best = int(np.argmax(scores))
            if scores[best] > best_score:
                best_theta, best_score = candidates[best].copy(), float(scores[best])
                perturbed(base, best_theta).save(args.out)  # a stopped run keeps its best
            log.append({"generation": generation, "best_score": float(scores[best]),
                        "best_stood": float(result["stood"][best].mean()), "mean_score": float(scores[-1]),
                        "mean_stood": float(result["stood"][-1].mean()), "seconds": time.perf_counter() - started})
            if floor < len(starts):
                log[-1]["best_stood_floor"] = float(result["stood"][best, :floor].mean())
                log[-1]["best_stood_furniture"] = float(result["stood"][best, floor:].mean())
            print(json.dumps(log[-1]), flush=True)
    finally:
        rollouts.close()
    perturbed(base, best_theta).save(args.out)  # the best schedule rolled out, samples and means alike
    Path(args.out).with_suffix(".log.json").write_text(json.dumps(log))
    print(f"schedule: {args.out} (score {best_score:.3f})")
    return 0


def evaluate_checkpoint(checkpoint: str, states: int, seconds: float, num_threads: int = 1,
                        video: str = "", video_trials: int = 2, falls: str = "") -> dict:
    """The deployed controller (:class:`FloorRiseController`, one per env, per-state calls as in the
    policy node) on the first `states` test fallen states: stood = upright (root above 0.7 m, head
    above 1.2 m) for the whole last 1 s of `seconds`, by orientation too; rose = handed over to the
    balance policy in some attempt (the controller starts over after a fall once risen and when its
    schedule ends without lifting the character), and how many stood only after another attempt;
    the median hand-over time, the median time by which the character had been upright for 1 s (the scheduler's recover rule is of that kind), and how far the root ended from
    where it lay (those that stood). `video`: the first `video_trials` trials as an MP4. `falls`: the
    first `states` states of that collected file (`furniture_falls`, beside furniture) instead of
    open-floor ones."""
    from interscene_core.state import CharacterState

    if falls:
        from .furniture_falls import load_falls

        starts = load_falls(falls)
        starts = starts.take(np.arange(min(states, len(starts))))
    else:
        starts = open_floor_starts("all", "test", states, num_threads)
    qpos, n = starts.qpos, len(starts)
    sim = VecPhysics(starts.models, n, num_threads, PhysicsConfig())
    template = FloorRiseController(checkpoint)  # loaded once; the copies share its schedules and policy
    controllers = [copy.copy(template) for _ in range(n)]
    for controller in controllers:
        controller.reset()
    dt = 1.0 / PhysicsConfig().control_hz
    steps, last = int(round(seconds / dt)), int(round(1.0 / dt))
    upright, handed = np.zeros(n), np.zeros(n, dtype=bool)
    handed_at, first_up = np.full(n, np.nan), np.full(n, np.nan)
    held = np.zeros(n)
    tracks = []
    if video:
        from .eval_video import TrialTrack
        tracks = [TrialTrack(sim.models[starts.model_index[i]], starts.object_pos[i].astype(float),
                             starts.object_quat[i].astype(float), label=f"fallen test state {i}")
                  for i in range(min(video_trials, n))]
    try:
        sim.reset(np.arange(n), starts.model_index, qpos, starts.qvel, starts.object_pos, starts.object_quat)
        for step in range(steps):
            b = sim.character_batch()
            targets = np.stack([controllers[i].pd_targets(CharacterState(
                step * dt, step, b.root_pos[i], b.root_quat[i], b.root_lin_vel[i], b.root_ang_vel[i], b.dof_pos[i],
                b.dof_vel[i], b.body_pos[i], b.body_quat[i], b.body_lin_vel[i], b.body_ang_vel[i])) for i in range(n)])
            now_handed = np.array([ctrl.handed_over for ctrl in controllers])
            handed_at[now_handed & ~handed] = step * dt
            handed |= now_handed
            for i, track in enumerate(tracks):
                track.qpos.append(sim._qpos[i, :35].copy())
                track.focus.append(sim._qpos[i, :2].copy())
            sim.step(targets)
            b = sim.character_batch()
            up = (b.root_pos[:, 2] > STOOD_ROOT_HEIGHT) & (b.body_pos[:, HEAD_BODY_ID, 2] > UPRIGHT_HEAD_HEIGHT)
            held = np.where(up, held + 1, 0)
            first_up[(held >= last) & np.isnan(first_up)] = (step + 1) * dt
            if step >= steps - last:
                upright += up
        drift = np.linalg.norm(sim.character_batch().root_pos[:n, :2] - qpos[:, :2], axis=1)
        diverged = sim.diverged[:n].copy()
    finally:
        sim.close()
    if tracks:
        from .eval_video import render_trials
        render_trials(tracks, video, fps=1.0 / dt)
    stood = (upright >= last) & ~diverged
    attempts = np.array([ctrl.attempts for ctrl in controllers])
    kinds = orientation(qpos[:, 3:7])
    by = {k: {"states": int((kinds == k).sum()), "stood": int(stood[kinds == k].sum()),
              "rose": int(handed[kinds == k].sum())} for k in ("facedown", "faceup", "side")}
    return {"checkpoint": checkpoint, "states": n, "seconds": seconds,
            "split": starts.meta.get("split", "test"), "source": falls or "open floor",
            "stood": int(stood.sum()), "stood_rate": float(stood.mean()), "rose": int(handed.sum()),
            "stood_after_another_attempt": int((stood & (attempts > 1)).sum()),
            "diverged": int(diverged.sum()),
            "median_handover_s": float(np.nanmedian(handed_at)) if handed.any() else None,
            "median_first_stand_s": float(np.nanmedian(first_up)) if np.isfinite(first_up).any() else None,
            "median_root_drift_m": float(np.median(drift[stood])) if stood.any() else None,
            "by_orientation": by}


def evaluate(args) -> int:
    summary = evaluate_checkpoint(args.checkpoint, args.states, args.seconds, args.num_threads, args.video,
                                  args.video_trials, args.falls)
    text = json.dumps(summary, indent=1)
    print(text)
    if args.json:
        Path(args.json).write_text(text + "\n")
    return 0


def plot_curves(logs: list[str], out_png: str) -> None:
    """Best score and its stood share per generation of each optimisation log (.log.json)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    figure = Figure(figsize=(9, 3.2))
    FigureCanvasAgg(figure)
    score_ax, stood_ax = figure.subplots(1, 2)
    offset = 0
    for path in logs:
        log = json.loads(Path(path).read_text())
        generations = offset + np.arange(len(log))
        label = Path(path).name.replace(".log.json", "")
        score_ax.plot(generations, [e["best_score"] for e in log], label=label)
        stood_ax.plot(generations, [e["best_stood"] for e in log], label=label)
        offset += len(log)
    score_ax.set(xlabel="CMA-ES generation (stages in turn)", ylabel="best candidate's score")
    stood_ax.set(xlabel="CMA-ES generation (stages in turn)", ylabel="its share of starts stood", ylim=(-0.05, 1.05))
    score_ax.legend(fontsize=7)
    figure.tight_layout()
    figure.savefig(out_png, dpi=110)


def export(args) -> int:
    schedules = {}
    for path in (p for p in args.schedules.split(",") if p.strip()):
        schedule = KeyframeSchedule.load(path.strip())
        schedules[schedule.clip] = schedule
    save_floor_rise(args.out, schedules, args.balance)
    if args.curve:
        plot_curves([p.strip() for p in args.curve_logs.split(",") if p.strip()], args.curve)
    print(f"checkpoint: {args.out} ({', '.join(sorted(schedules))}; balance {args.balance})")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--balance", default="", help="follow checkpoint that takes over once upright ('' = none)")
    common.add_argument("--switch-head", type=float, default=SWITCH_HEAD, help="m: head height of the hand-over")
    common.add_argument("--seconds", type=float, default=12.0, help="s per rollout")
    common.add_argument("--num-threads", type=int, default=1)
    opt = sub.add_parser("optimise", parents=[common], help="CMA-ES on training fallen states")
    opt.add_argument("--clip", choices=CLIPS, required=True)
    opt.add_argument("--motions", default="data/motions/clips")
    opt.add_argument("--generations", type=int, default=80)
    opt.add_argument("--population", type=int, default=16)
    opt.add_argument("--starts", type=int, default=8, help="training fallen states per candidate")
    opt.add_argument("--sigma", type=float, default=0.3, help="rad: CMA-ES initial step size")
    opt.add_argument("--seed", type=int, default=1)
    opt.add_argument("--any-orientation", action="store_true",
                     help="optimise on fallen states lying any way, not only the clip's way up")
    opt.add_argument("--falls", default="", help="also optimise on fallen states beside furniture: a training "
                                                 "file of furniture_falls (stem)")
    opt.add_argument("--falls-starts", type=int, default=8, help="with --falls: its first states used")
    opt.add_argument("--init", default="", help="start from this schedule instead of the clip's frames")
    opt.add_argument("--init-other-clip", action="store_true",
                     help="let --init be another orientation's schedule: a copy of it becomes this clip's start")
    opt.add_argument("--out", required=True)
    ev = sub.add_parser("evaluate", help="the controller of a checkpoint on test fallen states")
    ev.add_argument("--checkpoint", default="policies/getup_floor")
    ev.add_argument("--states", type=int, default=128)
    ev.add_argument("--seconds", type=float, default=RECOVER_TIME_LIMIT_S, help="s per trial (the recover step's limit)")
    ev.add_argument("--num-threads", type=int, default=1)
    ev.add_argument("--falls", default="", help="start from the states of this furniture_falls file (stem) "
                                                "instead of open-floor test falls")
    ev.add_argument("--json", default="", help="write the summary here")
    ev.add_argument("--video", default="", help="render the first trials to this MP4")
    ev.add_argument("--video-trials", type=int, default=2)
    ex = sub.add_parser("export", help="schedules + balance policy -> a getup_floor checkpoint")
    ex.add_argument("--schedules", required=True, help="schedule JSON files, comma-separated (one per clip)")
    ex.add_argument("--balance", default="../follow/policy.json", help="follow checkpoint, relative to --out")
    ex.add_argument("--out", default="policies/getup_floor")
    ex.add_argument("--curve", default="", help="also plot the optimisation logs (--curve-logs) to this PNG")
    ex.add_argument("--curve-logs", default="", help="optimise's .log.json files, comma-separated, in stage order")
    args = parser.parse_args(argv)
    if args.command == "optimise":
        if args.generations < 1 or args.population < 2 or args.starts < 1 or not args.sigma > 0:
            parser.error("--generations >= 1, --population >= 2, --starts >= 1 and --sigma > 0")
        return optimise(args)
    if args.command == "evaluate":
        if args.states < 1 or not args.seconds > 1.0:
            parser.error("--states >= 1 and --seconds > 1")
        return evaluate(args)
    return export(args)


if __name__ == "__main__":
    raise SystemExit(main())
