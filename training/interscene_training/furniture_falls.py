"""Fallen states beside furniture: the states in which the scheduler's recover step starts after a
failed get-up.

    python -m interscene_training.furniture_falls collect --policy policies/getup \
        --database data/seated/train_sit_ho192_tuck06 --split train --count 256 --out data/falls/train_getup
    python -m interscene_training.furniture_falls collect --policy policies/getup \
        --database data/seated/test_sit_ho_tuck06 --split test --count 256 --out data/falls/test_getup

*collect* runs a get-up policy (deterministic actions, the evaluation's settings: IET off, 15 s (the getup step's limit), the
recover step's fall rule, i.e. the environment's: a body other than the feet below 0.20 m or the head
below 0.30 m) from the states of a seated-pose database on that database's furniture, and keeps the
state of every trial at the control step its fall is detected, with the object it fell beside. That
is where the recover step takes over in a plan: the character is often still sliding off the seat
or leaning on it, not lying settled on an open floor like the states the floor-rise schedule was
first optimised on (`tasks.getup_floor`). Trials that end without a fall are counted, not kept.

A file (`<out>.npz` + `<out>.json`): qpos (n, 35), qvel (n, 34) (MuJoCo layout), model_index (n,)
into the database's object pool, object_pos (n, 3), object_quat (n, 4) (w, x, y, z), fall_time (n,)
s after the get-up's start; the JSON names the policy, database, split and seed and counts the
trials. :func:`load_falls` rebuilds the pool from the database, so the states replay on the same
collision geometry. World frame, m, s.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from interscene_core.checkpoint import load_policy
from interscene_core.scheduling.machine import ACTION_RULES, StepRules

from . import tasks
from .env import TaskEnv
from .evaluate import evaluation_config
from .floor_rollouts import StartStates

SECONDS = ACTION_RULES["getup"].time_limit_s(None, StepRules())
"""s per get-up trial: the scheduler's getup step limit."""


def getup_pool_models(database: str, split: str) -> tuple:
    """The object pool's models of the getup task on `database` (as `eval --database` builds it)."""
    config, _, _ = evaluation_config("getup", "ring", database, num_threads=1)
    return tasks.make_task("getup", config, 1, split, None).pool.models


def collect(policy_path: str, database: str, split: str, count: int, seed: int = 0, num_envs: int = 64,
            num_threads: int = 1, max_trials: int = 16384) -> tuple[dict, dict]:
    """Run get-up trials until `count` falls are kept or `max_trials` trials have ended; returns the
    arrays and the metadata of the file (module docstring)."""
    policy = load_policy(policy_path, skill="getup")
    config, _, _ = evaluation_config("getup", "ring", database, num_threads=num_threads)
    task = tasks.make_task("getup", config, num_envs, split, None)
    env = TaskEnv(task, config.env, seed=seed, eval_mode=True, episode_seconds=SECONDS)
    kept = {k: [] for k in ("qpos", "qvel", "model_index", "object_pos", "object_quat", "fall_time")}
    ended = {"trials": 0, "falls": 0, "diverged": 0}

    def keep(ids: np.ndarray, fell: np.ndarray) -> None:
        ended["trials"] += len(ids)
        for i in ids[fell]:
            if env.physics.diverged[i]:
                ended["diverged"] += 1
                continue
            ended["falls"] += 1
            if len(kept["qpos"]) >= count:
                continue
            data = env.physics.datas[i]
            kept["qpos"].append(data.qpos.copy()), kept["qvel"].append(data.qvel.copy())
            kept["model_index"].append(int(env.physics.model_index[i]))
            kept["object_pos"].append(data.mocap_pos[0].copy()), kept["object_quat"].append(data.mocap_quat[0].copy())
            kept["fall_time"].append(float(env.episode_step[i] * env.dt))

    env.on_episode_end = keep
    started = time.perf_counter()
    try:
        obs = env.reset()
        while len(kept["qpos"]) < count and ended["trials"] < max_trials:
            obs = env.step(policy.action_mean(obs)).obs
    finally:
        env.close()
    arrays = {k: np.asarray(v) for k, v in kept.items()}
    meta = {"policy": policy_path, "database": database, "split": split, "seed": seed, "seconds": SECONDS,
            "kept": len(kept["qpos"]), "wall_s": round(time.perf_counter() - started, 1)} | ended
    return arrays, meta


def save_falls(out: str, arrays: dict, meta: dict) -> None:
    Path(out).parent.mkdir(parents=True, exist_ok=True)
    np.savez_compressed(f"{out}.npz", **arrays)
    Path(f"{out}.json").write_text(json.dumps(meta, indent=1) + "\n")


def load_falls(stem: str) -> StartStates:
    """A collected file with its database's pool models; ValueError if it does not fit them."""
    meta = json.loads(Path(f"{stem}.json").read_text())
    with np.load(f"{stem}.npz") as f:
        arrays = {k: f[k] for k in f.files}
    models = getup_pool_models(meta["database"], meta["split"])
    if len(arrays["model_index"]) and arrays["model_index"].max() >= len(models):
        raise ValueError(f"{stem}: object index {arrays['model_index'].max()} beyond the {len(models)} objects "
                         f"of {meta['database']}")
    return StartStates(arrays["qpos"], arrays["qvel"], arrays["model_index"].astype(np.int64), arrays["object_pos"],
                       arrays["object_quat"], models, meta)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    c = sub.add_parser("collect", help="fallen states from failed get-ups")
    c.add_argument("--policy", default="policies/getup", help="get-up checkpoint")
    c.add_argument("--database", required=True, help="seated-pose database (stem) the get-ups start from")
    c.add_argument("--split", choices=("train", "test"), required=True, help="the database's object split")
    c.add_argument("--count", type=int, default=256, help="fallen states to keep")
    c.add_argument("--max-trials", type=int, default=16384,
                   help="stop after this many get-up trials (256 training falls took 5411)")
    c.add_argument("--seed", type=int, default=0)
    c.add_argument("--num-envs", type=int, default=64)
    c.add_argument("--num-threads", type=int, default=1)
    c.add_argument("--out", required=True, help="output stem (.npz + .json)")
    args = parser.parse_args(argv)
    if args.count < 1 or args.num_envs < 1:
        parser.error("--count and --num-envs must be at least 1")
    arrays, meta = collect(args.policy, args.database, args.split, args.count, args.seed, args.num_envs,
                           args.num_threads, args.max_trials)
    save_falls(args.out, arrays, meta)
    print(json.dumps(meta))
    return 0 if meta["kept"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
