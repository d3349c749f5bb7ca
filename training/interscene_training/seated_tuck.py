"""``tuck-seated``: run the tuck (`interscene_core.seated_tuck`) on every state of a seated-pose
database, in physics, and write the states it ends in as a new database.

Each state is put on its object (at the origin, a random yaw) as the get-up task does, then driven
for TUCK_SECONDS with `tuck_pd_targets` (knees and ankle pitches towards the get-up clips' seated
angles) where the seated root is under TUCK_BELOW_ROOT_HEIGHT; the other states are kept as they
are, as the scheduler's tuck step ends at once for them. Tucked states that fell or still move
(root faster than `max_root_speed`) at the end are dropped; the others are stored in the object
frame with the source database's objects, so the get-up task starts from them
(``--getup.database``) exactly as the scheduler's get-up step starts after its tuck step. The report records the source, the tuck's constants and how many states were kept.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from interscene_core.actions import pd_target_to_action
from interscene_core.seated_tuck import (TUCK_ANKLE_PITCH, TUCK_BELOW_ROOT_HEIGHT, TUCK_KNEE, TUCK_RAMP_SECONDS,
                                         TUCK_SECONDS, needs_tuck, tuck_pd_targets)

from . import tasks
from .config import TrainConfig
from .env import TaskEnv
from .seated_poses import SeatedPoseDatabase, to_object_frame


def tuck_database(source: str, num_threads: int = 2, seed: int = 0, max_root_speed: float = 0.3,
                  batch: int = 2048, below_root_height: float | None = None) -> SeatedPoseDatabase:
    """The tucked states of the seated database `source` (stem), in batches of `batch` envs;
    `below_root_height` (m) replaces TUCK_BELOW_ROOT_HEIGHT (experiments: the scheduler's tuck
    step keeps the constant)."""
    below = TUCK_BELOW_ROOT_HEIGHT if below_root_height is None else below_root_height
    # evaluation mode draws each row of `start_rows` once when the envs are as many: one batch each
    config = TrainConfig()
    config.task, config.env.num_threads = "getup", num_threads
    config.getup.database = config.getup.test_database = source
    size = len(SeatedPoseDatabase.load(source, posture="sit"))
    qpos, qvel, index, tucked = [], [], [], 0
    started = time.time()
    for first in range(0, size, batch):
        n = min(batch, size - first)
        task = tasks.make_task("getup", config, n, "test", None)
        task.start_rows = np.arange(first, first + n)
        env = TaskEnv(task, config.env, seed=seed + first, eval_mode=True, episode_seconds=TUCK_SECONDS + 1.0)
        try:
            env.reset()
            start = env.batch.dof_pos.copy()
            tuck = needs_tuck(env.batch.root_pos[:, 2], below)
            start_qpos = np.stack([d.qpos.copy() for d in env.physics.datas])
            start_qvel = np.stack([d.qvel.copy() for d in env.physics.datas])
            alive = np.ones(n, dtype=bool)
            for step in range(int(round(TUCK_SECONDS / env.dt))):
                result = env.step(pd_target_to_action(tuck_pd_targets(start, (step + 1) * env.dt, tuck)))
                alive &= ~result.done & ~result.fell
            batch_state = env.physics.character_batch()
            settled = alive & (np.linalg.norm(batch_state.root_lin_vel, axis=1) < max_root_speed)
            keep = np.where(tuck, settled, True)
            # states that need no tuck are kept as they started: the scheduler skips their tuck step
            world_qpos = np.where(tuck[:, None], np.stack([d.qpos.copy() for d in env.physics.datas]), start_qpos)[keep]
            world_qvel = np.where(tuck[:, None], np.stack([d.qvel.copy() for d in env.physics.datas]), start_qvel)[keep]
            local_qpos, local_qvel = to_object_frame(world_qpos, world_qvel, task.object_pos[keep],
                                                     task.object_yaw[keep])
            qpos.append(local_qpos)
            qvel.append(local_qvel)
            index.append(task.object_index[keep].copy())
            tucked += int(tuck[keep].sum())
        finally:
            env.close()
    source_db = task.database
    report = {k: v for k, v in source_db.report.items() if k not in ("states", "counts")}
    kept = int(sum(len(q) for q in qpos))
    report["tuck"] = {"source": str(source), "source_states": size, "kept": kept, "tucked": tucked,
                      "knee_rad": TUCK_KNEE, "ankle_pitch_rad": TUCK_ANKLE_PITCH,
                      "ramp_seconds": TUCK_RAMP_SECONDS, "seconds": TUCK_SECONDS,
                      "below_root_height": below, "max_root_speed": max_root_speed, "untucked": "kept as sampled",
                      "seed": seed, "wall_seconds": round(time.time() - started, 1)}
    database = SeatedPoseDatabase(np.concatenate(qpos), np.concatenate(qvel), np.concatenate(index),
                                  source_db.objects, report)
    database.report["counts"] = database.counts()
    return database


def tuck_seated_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training tuck-seated",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--database", required=True, help="seated-pose database stem, e.g. data/seated/train")
    parser.add_argument("--out", required=True, help="stem of the tucked database to write")
    parser.add_argument("--num-threads", type=int, default=2, help="environment worker threads")
    parser.add_argument("--seed", type=int, default=0, help="seed of the objects' yaw")
    parser.add_argument("--below-root-height", type=float, default=None,
                        help=f"tuck where the seated root is lower than this (m; default {TUCK_BELOW_ROOT_HEIGHT}, "
                             "the scheduler's tuck step; other values are for experiments)")
    args = parser.parse_args(argv)
    try:
        database = tuck_database(args.database, args.num_threads, args.seed,
                                 below_root_height=args.below_root_height)
    except ValueError as error:
        raise SystemExit(f"tuck-seated: {error}")
    path = database.save(args.out)
    info = database.report["tuck"]
    print(f"{path}: {info['kept']} of {info['source_states']} states kept, {info['tucked']} of them tucked "
          f"(seated root under {info['below_root_height']} m), {info['wall_seconds']} s")
