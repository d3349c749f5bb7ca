"""Benchmark: the simulator node in lockstep vs raw mj_step, and the real-time state period.

Run in a sourced shell: `python bench/bench_sim_node.py [--seconds 10] [--scene living_room]`.
Prints (all measured in this run):
- raw control steps/s (4 x mj_step on the compiled scene, one thread), the baseline;
- lockstep control steps/s of `ros2 run interscene_sim sim --mode lockstep` answered by an in-process
  responder (stand targets), as a ratio to the raw figure and as a multiple of real time;
- real-time mode: the period between CharacterState messages, p50 / p99 / max, and the rate.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import time

import mujoco
import numpy as np

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("FASTDDS_BUILTIN_TRANSPORTS", "UDPv4")

import rclpy  # noqa: E402
from domain_coordinator import domain_id  # noqa: E402
from interscene_msgs.msg import CharacterState, PDTargets  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.node import Node  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_core.actions import STANDING_POSE_TARGETS  # noqa: E402
from interscene_core.scene import compile_scene, load_scene, scene_path  # noqa: E402
from interscene_core.simulator import Simulator  # noqa: E402
from interscene_sim.ros_common import STATE_QOS  # noqa: E402


def raw_control_steps_per_s(scene: str, seconds: float) -> float:
    compiled = compile_scene(load_scene(scene_path(scene)))
    sim = Simulator(compiled.model)  # sets timestep and integrator like the node does
    model, data = sim.model, sim.data
    steps, end = 0, time.perf_counter() + seconds
    while time.perf_counter() < end:
        for _ in range(sim.physics.substeps):
            mujoco.mj_step(model, data)
        steps += 1
    return steps / seconds


class Responder(Node):
    def __init__(self):
        super().__init__("bench_responder")
        self.stamps: list[float] = []
        self.steps: list[int] = []
        self.answer = False
        self.pub = self.create_publisher(PDTargets, names.PD_TARGETS, STATE_QOS)
        self.create_subscription(CharacterState, names.CHARACTER_STATE, self.on_state, STATE_QOS)

    def on_state(self, msg: CharacterState) -> None:
        self.stamps.append(time.perf_counter())
        self.steps.append(msg.step)
        if self.answer:
            self.pub.publish(PDTargets(state_step=msg.step, source="bench",
                                       positions=STANDING_POSE_TARGETS.tolist()))


def measure_node(scene: str, mode: str, seconds: float) -> Responder:
    child = subprocess.Popen(["ros2", "run", "interscene_sim", "sim", "--scene", scene, "--mode", mode,
                              "--lockstep-timeout", "1.0"], start_new_session=True,
                             stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    node = Responder()
    node.answer = mode == "lockstep"
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        end = time.perf_counter() + 30
        while not node.stamps and time.perf_counter() < end:
            executor.spin_once(timeout_sec=0.1)
        if node.answer:  # kick the loop: answer the latest state again in case the first one was missed
            node.pub.publish(PDTargets(state_step=node.steps[-1], source="bench",
                                       positions=STANDING_POSE_TARGETS.tolist()))
        node.stamps.clear()
        node.steps.clear()
        end = time.perf_counter() + seconds
        while time.perf_counter() < end:
            executor.spin_once(timeout_sec=0.05)
    finally:
        os.killpg(child.pid, signal.SIGINT)
        child.wait(timeout=10)
        executor.shutdown()
    return node


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--scene", default="living_room")
    args = parser.parse_args()
    with domain_id() as domain:
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        rclpy.init()
        raw = raw_control_steps_per_s(args.scene, args.seconds)
        lockstep = measure_node(args.scene, "lockstep", args.seconds)
        realtime = measure_node(args.scene, "realtime", args.seconds)
        rclpy.shutdown()
    lock_rate = (lockstep.steps[-1] - lockstep.steps[0]) / (lockstep.stamps[-1] - lockstep.stamps[0])
    periods_ms = np.diff(realtime.stamps) * 1e3
    print(f"raw mj_step (4 substeps, 1 thread):  {raw:8.0f} control steps/s  (baseline)")
    print(f"sim node, lockstep:                  {lock_rate:8.0f} control steps/s  = {lock_rate / raw:.3f} x raw"
          f"  = {lock_rate / 30.0:.1f} x real time")
    print(f"sim node, real time: {len(realtime.stamps) / args.seconds:.2f} states/s; period p50 "
          f"{np.percentile(periods_ms, 50):.2f} ms, p99 {np.percentile(periods_ms, 99):.2f} ms, "
          f"max {periods_ms.max():.2f} ms (ideal 33.33 ms)")


if __name__ == "__main__":
    main()
