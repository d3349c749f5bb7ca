"""Benchmarks whose figures are ratios measured in the same run (the machine is shared and noisy).

1. Environment overhead: the same N simulations stepped (a) bare - 4 mj_step calls per control
   step in a Python loop on the same worker threads, (b) `VecPhysics.step` (+ reading the states),
   (c) `TaskEnv.step` (+ features, rewards, ends, resets, AMP samples); and (d) `mujoco.rollout`
   with a persistent pool, physics only. Interleaved repeats from the same saved states; the best
   repeat of each (load from other jobs only slows a repeat down), printed as ratios to (a).
2. End to end: a few training iterations (rollout + learning) of the given configuration.
3. `--sweep`: learner-only cost per env step of network sizes, minibatch, epochs, gradient-penalty
   frequency and bf16 autocast, on synthetic rollouts of the real shapes.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np
import torch

from interscene_core.actions import pd_target_to_action

from .config import TrainConfig, add_config_arguments, apply_overrides, overrides_from_args
from .env import TaskEnv
from .tasks import make_task

STAND = pd_target_to_action(np.zeros(28))


def _bare_chunk(physics, envs) -> None:
    substeps = physics.physics.substeps
    for i in envs:
        model, data = physics.models[physics.model_index[i]], physics.datas[i]
        data.ctrl[:] = physics.ctrl[i]
        for _ in range(substeps):
            mujoco.mj_step(model, data)


def _bare_step(physics) -> None:
    if physics._pool is None:
        _bare_chunk(physics, physics._chunks[0])
    else:
        for f in [physics._pool.submit(_bare_chunk, physics, c) for c in physics._chunks]:
            f.result()


def _timed(fn, steps: int) -> float:
    start = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - start) / steps


def env_overhead(config: TrainConfig, steps: int, repeats: int) -> dict[str, float]:
    """Seconds per control step of all N envs for the variants of the module docstring."""
    from mujoco import rollout

    env = TaskEnv(make_task(config.task, config, config.env.num_envs), config.env, seed=0)
    env.reset()
    n, phys = env.num_envs, env.physics
    rng = np.random.default_rng(0)
    actions = lambda: STAND + rng.normal(0, 0.05, (n, 28))  # noqa: E731 (standing, slightly perturbed)
    nstate = mujoco.mj_stateSize(phys.models[0], mujoco.mjtState.mjSTATE_FULLPHYSICS)
    state = np.zeros((n, nstate))
    times: dict[str, list[float]] = {"bare": [], "vec_physics": [], "rollout": [], "task_env": []}
    pool = rollout.Rollout(nthread=phys.num_threads) if phys.num_threads > 1 else None
    datas = [mujoco.MjData(phys.models[0]) for _ in range(phys.num_threads)]
    full = mujoco.mjtState.mjSTATE_FULLPHYSICS

    def snapshot() -> np.ndarray:
        for i, d in enumerate(phys.datas):
            mujoco.mj_getState(phys.models[phys.model_index[i]], d, state[i], full)
        return state.copy()

    def restore(saved: np.ndarray) -> None:  # every variant starts from the same states
        for i, d in enumerate(phys.datas):
            model = phys.models[phys.model_index[i]]
            mujoco.mj_setState(model, d, saved[i], full)
            mujoco.mj_forward(model, d)

    try:
        for _ in range(repeats):
            saved = snapshot()
            times["bare"].append(_timed(lambda: _bare_step(phys), steps))
            restore(saved)
            times["vec_physics"].append(_timed(lambda: phys.step(phys.ctrl), steps))
            restore(saved)
            control = np.repeat(phys.ctrl[:, None, :], phys.physics.substeps, axis=1)
            models = [phys.models[k] for k in phys.model_index]  # resets may have switched objects
            state[:] = saved

            def roll():
                nonlocal state
                args = dict(nstep=phys.physics.substeps, control=control)
                out = (pool.rollout(models, datas, state, **args) if pool is not None
                       else rollout.rollout(models, datas[0], state, **args))[0]
                state = out[:, -1]
            times["rollout"].append(_timed(roll, steps))
            state = np.zeros_like(saved)
            times["task_env"].append(_timed(lambda: env.step(actions()), steps))
    finally:
        if pool is not None:
            pool.close()
        env.close()
    return {k: min(v) for k, v in times.items()}  # other jobs only ever slow a repeat down


def end_to_end(config: TrainConfig, iterations: int) -> dict[str, float]:
    from .train import Trainer

    trainer = Trainer(config, None)
    try:
        stats = [trainer.iterate() for _ in range(iterations)]
    finally:
        trainer.env.close()
    later = stats[1:] or stats
    med = lambda k: statistics.median(s[k] for s in later)  # noqa: E731
    return {"env_steps_per_s": med("perf/env_steps_per_s"), "rollout_s": med("perf/rollout_s"),
            "learn_s": med("perf/learn_s")}


def bench_command(argv) -> None:
    parser = argparse.ArgumentParser(prog="python -m interscene_training bench", description=__doc__)
    parser.add_argument("--steps", type=int, default=30, help="control steps per timed repeat")
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--iterations", type=int, default=3, help="end-to-end iterations (0 = skip)")
    parser.add_argument("--sweep", action="store_true", help="also time learner variants")
    add_config_arguments(parser, TrainConfig)
    args = parser.parse_args(argv)
    config = apply_overrides(TrainConfig(), overrides_from_args(args))
    torch.set_num_threads(config.torch_threads)
    n, threads = config.env.num_envs, config.env.num_threads
    print(f"== environment: task {config.task}, {n} envs, {threads} threads, {args.steps} steps x "
          f"{args.repeats} repeats (best of each)")
    t = env_overhead(config, args.steps, args.repeats)
    for name, seconds in t.items():
        print(f"{name:12s} {seconds / n * 1e6:8.1f} us per env step  {n / seconds:8.0f} env steps/s  "
              f"ratio to bare {seconds / t['bare']:.3f}")
    print(f"env overhead over bare physics: {100 * (t['task_env'] / t['bare'] - 1):.1f} % (goal <= 15 %)")
    if args.iterations:
        e = end_to_end(config, args.iterations)
        print(f"== end to end ({args.iterations} iterations of {n} x {config.ppo.horizon} steps): "
              f"{e['env_steps_per_s']:.0f} env steps/s, rollout {e['rollout_s']:.2f} s, "
              f"learn {e['learn_s']:.2f} s per iteration")
    if args.sweep:
        from .bench_learner import run_sweep

        run_sweep(config)
