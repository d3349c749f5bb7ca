"""Benchmark: batch-1 inference of a learned policy as its node runs it, against the bare MLP.

Run in a sourced shell: `python bench/bench_policy_inference.py [--skill sit] [--iterations 3000]`.
Uses `policies/<skill>` when it holds a checkpoint, else a randomly initialised one of the paper's
size (actor MLP 1024, 512; written to a temporary folder through the training package's export),
and a real state of the character standing in a scene with the goal of a real object.
Prints (all measured in this run, one thread, per call):
- the bare numpy MLP forward (the checkpoint's layers on an already normalised observation), the baseline;
- `Policy.action_mean` (observation normalisation + MLP);
- the controller's `pd_targets(state, goal)` as the policy node calls it: character + goal features,
  normalisation, MLP, action -> PD target mapping;
- the features alone;
each as p50 / p99 in microseconds and p50 as a ratio to the baseline's p50.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")  # batch-1 inference in a node is single-threaded

import numpy as np  # noqa: E402

from interscene_core import learned_controllers  # noqa: E402,F401  (registers the learned skills)
from interscene_core.actions import STANDING_POSE_TARGETS  # noqa: E402
from interscene_core.checkpoint import load_policy  # noqa: E402
from interscene_core.controllers import Goal, make_controller  # noqa: E402
from interscene_core.features import layout_size, observation_layout  # noqa: E402
from interscene_core.humanoid import NUM_DOF  # noqa: E402
from interscene_core.scene import compile_scene, load_scene, scene_path  # noqa: E402
from interscene_core.scheduling import has_checkpoint  # noqa: E402
from interscene_core.simulator import Simulator  # noqa: E402

PAPER_HIDDEN = (1024, 512)


def random_checkpoint(skill: str, folder: Path) -> Path:
    """A randomly initialised policy of the paper's size for `skill`, exported like a trained one."""
    import torch

    from interscene_training.checkpointing import export_policy
    from interscene_training.networks import ActorCritic

    torch.manual_seed(0)
    obs_size = layout_size(observation_layout(skill))
    model = ActorCritic(obs_size, NUM_DOF, PAPER_HIDDEN, PAPER_HIDDEN, log_std=-2.9)
    model.obs_norm.update(torch.randn(1000, obs_size, dtype=torch.float64))
    return export_policy(folder / "policy", skill, model, {"note": "random initialisation (benchmark)"})


def scene_state_and_goal(scene: str):
    """The character after 0.5 s standing at the scene start, and a sit goal: the first seat."""
    compiled = compile_scene(load_scene(scene_path(scene)))
    sim = Simulator(compiled.model)
    sim.set_pd_targets(STANDING_POSE_TARGETS)
    for _ in range(15):
        sim.step_control()
    state = sim.state()
    obj = next(o for o in compiled.objects.values() if o.sit_target is not None)
    return state, Goal(target=obj.sit_target, object_name=obj.name,
                       extra={"bbox_corners": obj.bbox_corners, "facing": obj.facing})


def timed_us(fn, iterations: int, warmup: int = 200) -> np.ndarray:
    for _ in range(warmup):
        fn()
    samples = np.empty(iterations)
    for i in range(iterations):
        start = time.perf_counter_ns()
        fn()
        samples[i] = (time.perf_counter_ns() - start) / 1e3
    return samples


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skill", default="sit", help="a learned skill whose goal is an object (sit)")
    parser.add_argument("--scene", default="living_room")
    parser.add_argument("--iterations", type=int, default=3000)
    parser.add_argument("--policies-dir", default="policies")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        if has_checkpoint(args.skill, args.policies_dir):
            checkpoint, origin = Path(args.policies_dir) / args.skill, "trained checkpoint"
        else:
            checkpoint, origin = random_checkpoint(args.skill, Path(tmp)), "random initialisation"
        policy = load_policy(checkpoint, skill=args.skill)
        controller = make_controller(args.skill, str(checkpoint))
    state, goal = scene_state_and_goal(args.scene)
    obs = controller.observation(state, goal)
    normalised = np.clip((obs.astype(np.float32) - policy.obs_mean) * policy.obs_inv_std,
                         -policy.obs_clip, policy.obs_clip).astype(np.float32)

    def bare_mlp():
        x = normalised
        for weight_t, bias in policy.layers[:-1]:
            x = np.maximum(x @ weight_t + bias, 0.0)
        weight_t, bias = policy.layers[-1]
        return x @ weight_t + bias

    np.testing.assert_allclose(bare_mlp(), policy.action_mean(obs), rtol=1e-5, atol=1e-6)
    sizes = [policy.obs_size] + [w.shape[1] for w, _ in policy.layers]
    print(f"policy '{args.skill}' ({origin}), layers {' -> '.join(map(str, sizes))}, "
          f"{args.iterations} calls each, batch 1, OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']}")
    baseline = timed_us(bare_mlp, args.iterations)
    rows = [("bare numpy MLP forward (baseline)", baseline),
            ("Policy.action_mean (normalise + MLP)", timed_us(lambda: policy.action_mean(obs), args.iterations)),
            ("controller.pd_targets (features + MLP + PD map)",
             timed_us(lambda: controller.pd_targets(state, goal), args.iterations)),
            ("features alone (character + goal)", timed_us(lambda: controller.observation(state, goal),
                                                            args.iterations))]
    base = np.percentile(baseline, 50)
    for name, samples in rows:
        p50, p99 = np.percentile(samples, 50), np.percentile(samples, 99)
        print(f"{name:<50} p50 {p50:8.1f} us  p99 {p99:8.1f} us  = {p50 / base:5.2f} x baseline p50")


if __name__ == "__main__":
    main()
