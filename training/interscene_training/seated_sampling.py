"""``python -m interscene_training sample-seated``: build a seated-pose database (seated_poses.py).

    sample-seated --policy policies/sit/policy.json --out data/seated/train [--per-object 300]
    sample-seated --source clips --out data/seated/clips
    sample-seated --posture lie --source clips --out data/lying/train   (sofas and beds)
    sample-seated --posture lie --policy policies/lie/policy.json --starts seated \
        --seated-database data/seated/train_sit_ho --handover-seconds 1.0 --out data/lying/train_lie_ho

``--posture lie`` builds the lying database of the getup_lying task the same way: the lie task
(``--lie.*`` defaults: sofas and beds) instead of the sit task, a lie policy or the lie clips,
the lying criteria (`seated_poses.posture_criteria`).

Policy source: every environment runs the sit task (training furniture of ``--split``, default
starts 1-5 m away, deterministic actions, no IET) on one object, round robin over the objects;
the first state of an episode that passes the criteria is kept and the environment starts over;
with ``--handover-seconds S`` instead the first state after the root has been within the criteria's
target distance for S s without a break (the scheduler's hand-over from a sit step, settled or not).
An environment whose object has its quota moves to the objects still short of theirs.
With ``--posture lie --starts seated --seated-database D`` the lie policy starts instead from D's
seated states on sofas and beds (the scheduler's lie step after its sit step), on D's objects;
the starts are drawn over all of D's states, so an object with its quota still gets episodes.
Clip source: environments (one object each, round robin, as above) start from the seated frames of
the sit clips moved onto their object (`SeatedFrameTransplant`), with Gaussian noise of
``--pose-noise`` rad on the hinges, hold that pose under PD for ``--settle-seconds`` and keep the
state if it passes. Both stop when every object has ``--per-object`` states or after
``--max-minutes``; the JSON reports counts per object, acceptance and cost.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from dataclasses import asdict

import numpy as np

from interscene_core.actions import pd_target_to_action
from interscene_core.humanoid import HEAD_BODY_ID
from interscene_core.rotations import quat_mul, quat_rotate

from . import tasks
from .config import TrainConfig
from .dwell import DwellStreak
from .env import TaskEnv
from .object_pool import yaw_to_quat
from .seated_poses import (SeatContactProbe, SeatedCriteria, SeatedPoseDatabase, handover_inside, object_record,
                           posture_criteria, seated_checks, to_object_frame)

log = logging.getLogger(__name__)


class _Collector:
    """Per-object quotas and the kept states (object frame)."""

    def __init__(self, num_objects: int, per_object: int):
        self.per_object = per_object
        self.counts = np.zeros(num_objects, dtype=np.int64)
        self.qpos, self.qvel, self.index = [], [], []

    def full(self) -> bool:
        return bool((self.counts >= self.per_object).all())

    def take(self, env, env_ids: np.ndarray, offset: int = 0) -> np.ndarray:
        """Keep the states of env_ids whose object (the task's pool index - `offset`) still needs
        some; returns the ids kept."""
        keep = env_ids[self.counts[env.task.object_index[env_ids] - offset] < self.per_object]
        if len(keep) == 0:
            return keep
        physics, task = env.physics, env.task
        qpos, qvel = to_object_frame(physics._qpos[keep], physics._qvel[keep], task.object_pos[keep],
                                     task.object_yaw[keep])
        for k, i in enumerate(keep):
            obj = int(task.object_index[i]) - offset
            if self.counts[obj] < self.per_object:
                self.qpos.append(qpos[k]), self.qvel.append(qvel[k]), self.index.append(obj)
                self.counts[obj] += 1
        return keep


def sample_from_policy(act, config: TrainConfig, per_object: int, split: str, seed: int,
                       criteria: SeatedCriteria, max_minutes: float, posture: str = "sit",
                       handover_seconds: float = 0.0):
    """With `handover_seconds` > 0 a state is kept, instead of by `criteria`, once the root has been
    `handover_inside` for that long without a break: the state in which the scheduler's sit (lie)
    rule hands over to the next step (its 1 s dwell), settled or not.

    A lie task with a seated database (``config.lie.seated_database``) starts every episode from
    its seated states, as the scheduler's lie step starts after its sit step; the quotas and the
    written objects are then the database's objects with a lie target (whatever ``--split``), not
    procedural ones."""
    task = tasks.make_task(posture, config, config.env.num_envs, split, None)
    offset, num_objects = 0, task._num_procedural
    if getattr(task, "seated", None) is not None:  # starts on the database's objects, after the procedural ones
        offset, num_objects = task._num_procedural, task._reference_offset - task._num_procedural
    task.object_for_env = np.arange(config.env.num_envs) % task._num_procedural
    env = TaskEnv(task, config.env, seed=seed, eval_mode=True, episode_seconds=20.0)
    probe = SeatContactProbe(env.physics.models[0], criteria.contact_bodies)
    streak = DwellStreak(config.env.num_envs, int(round(handover_seconds / env.dt)))
    collector, episodes, steps = _Collector(num_objects, per_object), 0, 0
    deadline = time.monotonic() + 60.0 * max_minutes
    try:
        obs = env.reset()
        while not collector.full() and time.monotonic() < deadline:
            result = env.step(act(obs))
            steps += 1
            objects_now = task.object_for_env if offset == 0 else task.object_index - offset
            needed = collector.counts[objects_now] < per_object  # acceptance counts these only
            episodes += int((result.done & needed).sum())
            if handover_seconds > 0:
                passing = streak.update(handover_inside(env, criteria) & ~result.done)
            else:
                passing = seated_checks(env, probe, criteria)
            good = np.flatnonzero(passing & ~result.done)
            kept = collector.take(env, good, offset)
            if len(kept):
                env.restart(kept)
                episodes += len(kept)
            streak.reset(kept)
            if offset == 0:
                streak.reset(_move_off_full_objects(env, collector))
            obs = env.obs.copy()
    finally:
        env.close()
    objects = [object_record(o) for o in task.pool.objects[offset:offset + num_objects]]
    return collector, objects, {"episodes": episodes, "control_steps": steps * config.env.num_envs}


def _move_off_full_objects(env, collector: _Collector) -> np.ndarray:
    """Environments whose object has its quota start over at once on the objects that still need
    states (round robin), so the quota of the hard objects is not left to a few environments.
    Returns the ids restarted."""
    task = env.task
    full = collector.counts >= collector.per_object
    idle = np.flatnonzero(full[task.object_for_env])
    if len(idle) == 0 or full.all():
        return np.zeros(0, dtype=np.int64)
    open_objects = np.flatnonzero(~full)
    task.object_for_env[idle] = open_objects[np.arange(len(idle)) % len(open_objects)]
    env.restart(idle)
    return idle


class SeatedFrameTransplant:
    """Seated (lying) frames of the sit (lie) clips moved onto other furniture (the clip source's
    starts).

    A frame counts as seated when its root is within `near` m of its clip object's sit target; for
    `posture` "lie", as lying when its root is within `near` m of the lie target and its head at most
    `max_head_height` m above that target's height (the clips' sitting phase on the same spot has it
    ~0.7 m up). A bank of `bank_size` such frames (object frames) is drawn once; a start takes a
    random frame of a clip whose seat (lying surface) height is within `max_seat_difference` m of
    the new object's (the closest frames if none is) and moves it so that its root keeps its offset
    from the target, now the new object's. Called as the sit (lie) task's
    `character_starts(object index, object yaw, rng)`.
    """

    def __init__(self, reference, pool, near: float = 0.2, max_seat_difference: float = 0.08,
                 bank_size: int = 20000, seed: int = 0, posture: str = "sit", max_head_height: float = 0.2):
        rng = np.random.default_rng(seed)
        self.posture = posture
        clip_target = np.array([getattr(o.geometry, f"{posture}_target") for o in reference.objects], dtype=float)
        clip_seat = np.array([o.geometry.seat_height for o in reference.objects], dtype=float)
        qpos, qvel, seats = [], [], []
        for _ in range(20):
            ref = reference.sample(4096, rng)
            local, local_vel = to_object_frame(ref.qpos, ref.qvel, ref.object_pos, ref.object_yaw)
            target = clip_target[ref.object_index]
            local[:, :3] -= target  # root offset from the target
            ok = np.linalg.norm(local[:, :3], axis=1) < near
            if posture == "lie":
                ok &= ref.body_height[:, HEAD_BODY_ID] - target[:, 2] <= max_head_height
            qpos.append(local[ok]), qvel.append(local_vel[ok]), seats.append(clip_seat[ref.object_index[ok]])
            if sum(len(q) for q in qpos) >= bank_size:
                break
        self.qpos, self.qvel, seat = np.concatenate(qpos), np.concatenate(qvel), np.concatenate(seats)
        if len(self.qpos) == 0:
            what = "sits near the sit target" if posture == "sit" else "lies at the lie target"
            raise RuntimeError(f"no {posture} clip frame {what}")
        self.pool = pool
        self.candidates = []  # per pool object: bank rows with a close seat height
        for obj in pool.objects:
            difference = np.abs(seat - obj.geometry.seat_height)
            rows = np.flatnonzero(difference < max_seat_difference)
            self.candidates.append(rows if len(rows) else np.flatnonzero(difference <= difference.min() + 0.02))

    def __call__(self, index: np.ndarray, yaw: np.ndarray, rng: np.random.Generator):
        rows = np.array([c[rng.integers(0, len(c))] for c in (self.candidates[i] for i in index)], dtype=np.int64)
        local, local_vel = self.qpos[rows].copy(), self.qvel[rows].copy()
        local[:, :3] += self.pool.target(self.posture)[index]
        turn = yaw_to_quat(yaw)
        qpos, qvel = local, local_vel
        qpos[:, :3] = quat_rotate(turn, local[:, :3])
        qpos[:, 3:7] = quat_mul(turn, local[:, 3:7])
        qvel[:, :3] = quat_rotate(turn, local_vel[:, :3])
        return qpos, qvel


def sample_from_clips(config: TrainConfig, demos, per_object: int, split: str, seed: int,
                      criteria: SeatedCriteria, max_minutes: float, settle_seconds: float, pose_noise: float,
                      posture: str = "sit"):
    reference = None if demos is None else demos.reference(posture)
    if reference is None:
        raise SystemExit(f"the clip source needs {posture} clips with objects (python -m interscene_core.motion.prepare)")
    task = tasks.make_task(posture, config, config.env.num_envs, split, None)
    num_objects = len(task.pool.objects)
    task.object_for_env = np.arange(config.env.num_envs) % num_objects
    task.character_starts = SeatedFrameTransplant(reference, task.pool, posture=posture,
                                                  max_head_height=criteria.max_head_height or 0.2)
    env = TaskEnv(task, config.env, seed=seed, eval_mode=True, episode_seconds=settle_seconds + 5.0)
    probe = SeatContactProbe(env.physics.models[0], criteria.contact_bodies)
    rng = np.random.default_rng(seed)
    settle = int(round(settle_seconds / env.dt))
    collector, episodes = _Collector(num_objects, per_object), 0
    deadline = time.monotonic() + 60.0 * max_minutes
    hold = np.zeros((env.num_envs, 28))

    def noisy_hold(ids):  # perturb the start pose, then hold it under PD
        dof = env.physics._qpos[ids, 7:] + pose_noise * rng.standard_normal((len(ids), 28))
        hold[ids] = pd_target_to_action(dof)

    try:
        env.reset()
        noisy_hold(np.arange(env.num_envs))
        while not collector.full() and time.monotonic() < deadline:
            result = env.step(hold)
            restarted = result.done.copy()
            needed = collector.counts[task.object_for_env] < per_object  # acceptance counts these only
            due = np.flatnonzero((env.episode_step >= settle) & ~result.done)
            good = due[seated_checks(env, probe, criteria)[due]]
            collector.take(env, good)
            if len(due):
                env.restart(due)
            restarted[due] = True
            episodes += int((restarted & needed).sum())
            noisy_hold(np.flatnonzero(restarted))
    finally:
        env.close()
    return collector, [object_record(o) for o in task.pool.objects], {"episodes": episodes}


def sample_seated_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training sample-seated",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="database stem (writes <out>.npz and <out>.json)")
    parser.add_argument("--source", default="policy", choices=("policy", "clips"))
    parser.add_argument("--posture", default="sit", choices=("sit", "lie"),
                        help="seated states (get-up task) or lying states on sofas and beds (getup_lying task)")
    parser.add_argument("--policy", default="", help="sit (lie) policy checkpoint (policy source)")
    parser.add_argument("--starts", default="ring", choices=("ring", "approach", "seated"),
                        help="policy source: episodes start 1-5 m around the object ('ring') or near its "
                             "approach point ('approach', for a policy trained with --sit.approach-share); "
                             "--posture lie also 'seated': from the states of --seated-database, as the "
                             "scheduler's lie step starts after its sit step")
    parser.add_argument("--seated-database", default="",
                        help="--starts seated: the seated-pose database (e.g. the sitter's hand-over states) "
                             "whose states on sofas and beds the lie policy starts from")
    parser.add_argument("--handover-seconds", type=float, default=0.0,
                        help="policy source: keep the state once the root has been within the criteria's "
                             "target distance (lying: with the head down) this long without a break (the "
                             "scheduler's hand-over: 1.0), instead of checking the criteria; 0: the criteria")
    parser.add_argument("--per-object", type=int, default=300)
    parser.add_argument("--split", default="train", choices=("train", "test"))
    parser.add_argument("--furniture", default="procedural", help="furniture list (furniture_sets.py)")
    parser.add_argument("--num-objects", type=int, default=64, help="objects per 'procedural' entry")
    parser.add_argument("--categories", default="", help="furniture categories (default: the task's, "
                                                         "chair,stool,sofa to sit, sofa,bed to lie)")
    parser.add_argument("--num-envs", type=int, default=128)
    parser.add_argument("--num-threads", type=int, default=2)
    parser.add_argument("--max-minutes", type=float, default=60.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--settle-seconds", type=float, default=1.0, help="clip source: PD hold before the check")
    parser.add_argument("--pose-noise", type=float, default=0.1, help="clip source: hinge noise (rad)")
    parser.add_argument("--motions", default="data/motions/clips", help="clip source: motion clips")
    args = parser.parse_args(argv)
    config = TrainConfig()
    config.env.num_envs, config.env.num_threads = args.num_envs, args.num_threads
    section = getattr(config, args.posture)  # the sit or lie task's section
    section.furniture, section.num_objects = args.furniture, args.num_objects
    if args.categories:
        section.categories = args.categories
    section.approach_share = 1.0 if args.starts == "approach" else 0.0
    if args.starts == "seated":
        if args.posture != "lie" or args.source != "policy" or not args.seated_database:
            raise SystemExit("--starts seated needs --posture lie, the policy source and --seated-database")
        section.seated_database = section.seated_test_database = args.seated_database
        section.num_objects = 1  # the starts are on the database's objects, not procedural ones
    elif args.seated_database:
        raise SystemExit("--seated-database needs --starts seated")
    criteria = posture_criteria(args.posture)
    start_wall, start_cpu = time.perf_counter(), time.process_time()
    if args.source == "policy":
        from interscene_core.checkpoint import load_policy

        if not args.policy:
            raise SystemExit("--policy is needed for the policy source")
        policy = load_policy(args.policy, skill=args.posture)
        collector, objects, stats = sample_from_policy(policy.action_mean, config, args.per_object, args.split,
                                                       args.seed, criteria, args.max_minutes, args.posture,
                                                       args.handover_seconds)
        source = {"source": "policy", "policy": str(args.policy), "handover_seconds": args.handover_seconds,
                  "policy_weights_sha256": policy.contract.get("weights_sha256"),
                  "furniture": args.furniture, "split": args.split, "starts": args.starts}
        if args.seated_database:
            source["seated_database"] = args.seated_database
    else:
        from .demos import load_demos

        demos = load_demos(args.motions, (args.posture,), config.env.disc_frames, 1.0 / 30.0,
                           object_conditioning=True)
        collector, objects, stats = sample_from_clips(config, demos, args.per_object, args.split, args.seed,
                                                      criteria, args.max_minutes, args.settle_seconds,
                                                      args.pose_noise, args.posture)
        source = {"source": "clips", "motions": args.motions, "settle_seconds": args.settle_seconds,
                  "pose_noise_rad": args.pose_noise, "furniture": args.furniture, "split": args.split}
    if not collector.index:
        raise SystemExit(f"no {args.posture} state passed the criteria in {args.max_minutes} min "
                         f"({stats['episodes']} episodes): nothing written")
    report = source | {"posture": args.posture, "criteria": asdict(criteria), "per_object_goal": args.per_object,
                       "counts": collector.counts.tolist(), "seed": args.seed,
                       "acceptance": round(len(collector.index) / max(stats["episodes"], 1), 4),
                       "seconds": round(time.perf_counter() - start_wall, 1),
                       "cpu_seconds": round(time.process_time() - start_cpu, 1)} | stats
    database = SeatedPoseDatabase(np.array(collector.qpos), np.array(collector.qvel),
                                  np.array(collector.index), objects, report)
    path = database.save(args.out)
    print(json.dumps({k: v for k, v in report.items() if k != "counts"}))
    print(f"{len(database)} states, {int((collector.counts >= args.per_object).sum())} of {len(objects)} "
          f"objects complete -> {path}")
