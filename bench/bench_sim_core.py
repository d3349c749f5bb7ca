"""Throughput of Simulator.step_control relative to raw mj_step on the same model, same run.

Prints medians over interleaved repeats (a shared machine is noisy: read the ratios, not the
absolute times). Usage: python bench/bench_sim_core.py [--steps N] [--repeats R]
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np

from interscene_core.actions import STANDING_POSE_TARGETS
from interscene_core.humanoid import build_humanoid_model
from interscene_core.simulator import Simulator
from interscene_core.state import character_state_from_mjdata


def time_raw_mj_step(model: mujoco.MjModel, physics_steps: int) -> float:
    """Seconds per mj_step, standing targets, from the reset pose."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    data.ctrl[:] = STANDING_POSE_TARGETS
    start = time.perf_counter()
    for _ in range(physics_steps):
        mujoco.mj_step(model, data)
    return (time.perf_counter() - start) / physics_steps


def time_step_control(sim: Simulator, control_steps: int) -> float:
    """Seconds per Simulator.step_control, standing targets, from the reset pose."""
    sim.reset()
    sim.set_pd_targets(STANDING_POSE_TARGETS)
    start = time.perf_counter()
    for _ in range(control_steps):
        sim.step_control()
    return (time.perf_counter() - start) / control_steps


def time_state(sim: Simulator, calls: int) -> tuple[float, float]:
    """Seconds per Simulator.state() right after a step (with the derived-quantity refresh), and
    per character_state_from_mjdata alone on already consistent data."""
    total = 0.0
    for _ in range(calls):
        sim.step_control()
        start = time.perf_counter()
        sim.state()
        total += time.perf_counter() - start
    start = time.perf_counter()
    for _ in range(calls):
        character_state_from_mjdata(sim.model, sim.data, 0, sim.index)
    return total / calls, (time.perf_counter() - start) / calls


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=300, help="control steps per repeat")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()

    model = build_humanoid_model()
    sim = Simulator(model)
    substeps = sim.physics.substeps
    raw, control, state_full, state_extract = [], [], [], []
    for _ in range(args.repeats):
        raw.append(time_raw_mj_step(model, args.steps * substeps))
        control.append(time_step_control(sim, args.steps))
        full, extract = time_state(sim, args.steps)
        state_full.append(full)
        state_extract.append(extract)
    raw_s, control_s = statistics.median(raw), statistics.median(control)
    full_s, extract_s = statistics.median(state_full), statistics.median(state_extract)
    print(f"model: nq={model.nq} nv={model.nv} nu={model.nu}, {substeps} substeps of {model.opt.timestep:.5f} s")
    print(f"raw mj_step:              {raw_s * 1e6:8.1f} us/step   ({1 / raw_s:8.0f} steps/s)")
    print(f"Simulator.step_control:   {control_s * 1e6:8.1f} us/ctrl   ({1 / control_s:8.0f} ctrl steps/s)")
    print(f"  ratio to {substeps} raw mj_step: {control_s / (substeps * raw_s):.3f}")
    print(f"Simulator.state():        {full_s * 1e6:8.1f} us  ({full_s / control_s:.3f} x one control step)")
    print(f"  of which extraction:    {extract_s * 1e6:8.1f} us")
    print(f"control step + state():   {1 / (control_s + full_s):8.0f} per s, "
          f"ratio to raw {(control_s + full_s) / (substeps * raw_s):.3f}")
    assert np.isfinite(sim.data.qpos).all()


if __name__ == "__main__":
    main()
