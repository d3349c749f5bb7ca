"""Can the physics follow the getup_floor clips? Open-loop clip tracking through the training
environment, with the clip stabiliser at a given strength.

    python -m interscene_training.floor_clip_check [--strengths 0,0.5,1] [--envs 64] [--seconds 5]
                                                   [--rot-damping 15] [--motions data/motions/clips]

Every env starts from a random frame of a getup_floor clip (the task's clip starts, whole clips,
random yaw) and its actuators get the tracked clip frame's DoF angles every control step (no
policy); the clip stabiliser (`tasks/clip_stabiliser.py`) acts at the strength given. After
`--seconds` an env *stood* when its root is above STOOD_ROOT_HEIGHT and its head above
UPRIGHT_HEAD_HEIGHT; envs whose episode ended early (a diverged simulation) are counted apart.
A lower bound on what a policy can do with the clips: nothing corrects the balance but the
stabiliser. Units: m, s, N m.
"""

from __future__ import annotations

import argparse

import numpy as np

from interscene_core.actions import pd_target_to_action
from interscene_core.humanoid import HEAD_BODY_ID
from interscene_core.standing_targets import UPRIGHT_HEAD_HEIGHT

from . import tasks
from .config import TrainConfig
from .demos import load_demos
from .env import TaskEnv
from .tasks import clip_stabiliser

STOOD_ROOT_HEIGHT = 0.7


def open_loop_clip_tracking(strength: float, envs: int, seconds: float, motions: str, seed: int = 0) -> dict:
    """{"stood", "diverged", "envs"} of open-loop tracking with the stabiliser at `strength`."""
    config = TrainConfig()
    config.task, config.torch_threads = "getup_floor", 1
    config.env.num_envs, config.env.num_threads, config.env.episode_seconds = envs, 1, seconds + 1.0
    c = config.getup_floor
    c.fallen_states, c.clip_start_probability, c.clip_start_seconds = 16, 1.0, 0.0
    c.tracking_weight, c.tracking_stabilise, c.iet_steps = 0.5, strength, 0
    c.demo_kinds = "getup_floor"
    c.assist_episodes = 10 ** 9  # the strength stays as given
    demos = load_demos(motions, ("getup_floor",), config.env.disc_frames, 1 / 30, object_conditioning=False)
    task = tasks.make_task("getup_floor", config, envs, "train", demos)
    env = TaskEnv(task, config.env, seed=seed)
    try:
        env.reset()
        library = task.reference.library
        running = np.ones(envs, dtype=bool)
        for _ in range(int(round(seconds / env.dt))):
            frame = library.frames_at(task._track_clip, task._track_time + env.dt)
            running &= ~env.step(pd_target_to_action(frame.dof_pos)).done
        batch = env.batch
        stood = (batch.root_pos[:, 2] > STOOD_ROOT_HEIGHT) & (batch.body_pos[:, HEAD_BODY_ID, 2] > UPRIGHT_HEAD_HEIGHT)
        return {"envs": envs, "stood": int((stood & running).sum()), "diverged": int((~running).sum())}
    finally:
        env.close()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--strengths", default="0,0.5,1", help="stabiliser strengths (comma-separated)")
    parser.add_argument("--envs", type=int, default=64)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--rot-damping", type=float, default=clip_stabiliser.ROT_DAMPING,
                        help="N m s / rad at strength 1 (the module's value by default)")
    parser.add_argument("--motions", default="data/motions/clips")
    args = parser.parse_args(argv)
    clip_stabiliser.ROT_DAMPING = args.rot_damping
    for strength in (float(s) for s in args.strengths.split(",") if s.strip()):
        r = open_loop_clip_tracking(strength, args.envs, args.seconds, args.motions)
        print(f"strength {strength:.2f} (rot damping {args.rot_damping:g}): stood {r['stood']} of {r['envs']} "
              f"({100.0 * r['stood'] / r['envs']:.0f} %), diverged {r['diverged']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
