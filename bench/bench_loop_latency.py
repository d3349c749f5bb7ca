"""Benchmark: the cross-process control loop (simulator -> stand policy -> simulator) at 30 Hz, and
lockstep speed with the real stand policy process.

Run in a sourced shell: `python bench/bench_loop_latency.py [--seconds 15] [--scene living_room]`.
CharacterState stamps are simulation time, so latency is measured by an in-process probe node in
wall time: from the arrival of CharacterState step k at the probe to the arrival of the PDTargets
whose `state_step` is k (the policy's answer). That is the policy's turnaround (receive, convert,
controller, publish) plus one DDS hop; the hop from the simulator to the policy and the probe is
about the same for both and not included. Prints (all measured in this run):
- real time, `ros2 run interscene_sim sim --mode realtime` with `ros2 run interscene_policies policy
  --skill stand --autostart` as separate processes: loop latency p50 / p99 / max;
- baseline, same simulator: an in-process echo in the probe's process answering every state with the
  same message type on its own topic through DDS (loopback): p50 / p99 / max, and the ratios;
- lockstep, the same two processes: control steps/s as a multiple of real time, against the baseline of
  an in-process responder answering the same simulator (the figure of bench_sim_node), as a ratio.
"""

from __future__ import annotations

import argparse
import os
import signal
import subprocess
import time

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
from interscene_sim.ros_common import CHARACTER_STATE_QOS, STATE_QOS  # noqa: E402

ECHO_TOPIC = "/bench/echo_pd_targets"
STANDING = STANDING_POSE_TARGETS.tolist()


class Probe(Node):
    """Arrival times of states and of the targets answering them; optionally echoes or responds."""

    def __init__(self):
        super().__init__("bench_loop_probe")
        self.state_arrival: dict[int, float] = {}
        self.latencies: list[float] = []
        self.steps: list[tuple[float, int]] = []
        self.echo = False      # answer on ECHO_TOPIC (latency baseline; the simulator ignores it)
        self.respond = False   # answer on PD_TARGETS (lockstep baseline)
        self.pub_echo = self.create_publisher(PDTargets, ECHO_TOPIC, STATE_QOS)
        self.pub_targets = self.create_publisher(PDTargets, names.PD_TARGETS, STATE_QOS)
        self.create_subscription(CharacterState, names.CHARACTER_STATE, self.on_state, CHARACTER_STATE_QOS)
        self.create_subscription(PDTargets, names.PD_TARGETS, self.on_targets, STATE_QOS)
        self.create_subscription(PDTargets, ECHO_TOPIC, self.on_targets, STATE_QOS)

    def answer(self, step: int) -> PDTargets:
        return PDTargets(state_step=step, source="bench", positions=STANDING)

    def on_state(self, msg: CharacterState) -> None:
        now = time.perf_counter()
        self.state_arrival[msg.step] = now
        self.steps.append((now, msg.step))
        if self.echo:
            self.pub_echo.publish(self.answer(msg.step))
        if self.respond:
            self.pub_targets.publish(self.answer(msg.step))

    def on_targets(self, msg: PDTargets) -> None:
        arrived = self.state_arrival.get(msg.state_step)
        if arrived is not None and (msg.source == "bench") == self.echo:
            self.latencies.append(time.perf_counter() - arrived)

    def clear(self) -> None:
        self.state_arrival.clear()
        self.latencies.clear()
        self.steps.clear()


def start(*command: str) -> subprocess.Popen:
    return subprocess.Popen(["ros2", "run", *command], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop(child: subprocess.Popen) -> None:
    os.killpg(child.pid, signal.SIGINT)
    try:
        child.wait(timeout=10)
    except subprocess.TimeoutExpired:
        os.killpg(child.pid, signal.SIGKILL)
        child.wait()


def spin(executor, seconds: float, until=None) -> bool:
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        if until is not None and until():
            return True
        executor.spin_once(timeout_sec=0.02)
    return until is None or until()


def measure_latency(executor, probe: Probe, seconds: float) -> np.ndarray:
    spin(executor, 2.0)  # past discovery transients
    probe.clear()
    spin(executor, seconds)
    return np.array(probe.latencies) * 1e3


def steps_per_s(probe: Probe) -> float:
    (t0, s0), (t1, s1) = probe.steps[0], probe.steps[-1]
    return (s1 - s0) / (t1 - t0)


def stats(latencies_ms: np.ndarray) -> tuple[float, float, float]:
    return float(np.percentile(latencies_ms, 50)), float(np.percentile(latencies_ms, 99)), float(latencies_ms.max())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=15.0)
    parser.add_argument("--scene", default="living_room")
    args = parser.parse_args()
    sim_cmd = ("interscene_sim", "sim", "--scene", args.scene)
    policy_cmd = ("interscene_policies", "policy", "--skill", "stand", "--autostart")
    with domain_id() as domain:
        os.environ["ROS_DOMAIN_ID"] = str(domain)
        rclpy.init()
        probe = Probe()
        executor = SingleThreadedExecutor()
        executor.add_node(probe)
        try:
            # real time: the stand policy process, then the in-process echo on the same simulator
            sim = start(*sim_cmd, "--mode", "realtime")
            policy = start(*policy_cmd)
            assert spin(executor, 60.0, lambda: len(probe.latencies) > 10), "no answering PD targets within 60 s"
            loop = measure_latency(executor, probe, args.seconds)
            stop(policy)
            probe.echo = True
            echo = measure_latency(executor, probe, args.seconds)
            probe.echo = False
            stop(sim)
            # lockstep: the stand policy process, then an in-process responder
            probe.clear()
            sim = start(*sim_cmd, "--mode", "lockstep", "--lockstep-timeout", "1.0")
            policy = start(*policy_cmd)
            assert spin(executor, 60.0, lambda: len(probe.steps) > 30), "the lockstep loop did not start within 60 s"
            spin(executor, 1.0)
            probe.clear()
            spin(executor, args.seconds)
            lock_policy = steps_per_s(probe)
            stop(policy)
            spin(executor, 1.5)  # the simulator's watchdog steps once per lockstep timeout meanwhile
            probe.respond = True
            probe.pub_targets.publish(probe.answer(probe.steps[-1][1]))  # restart the loop from the latest state
            spin(executor, 1.0)
            probe.clear()
            spin(executor, args.seconds)
            lock_responder = steps_per_s(probe)
            stop(sim)
        finally:
            executor.shutdown()
            probe.destroy_node()
            rclpy.try_shutdown()
    (p50, p99, peak), (b50, b99, bpeak) = stats(loop), stats(echo)
    print(f"real time, {args.scene}, {args.seconds:g} s per figure")
    print(f"stand policy process loop latency: p50 {p50:6.2f} ms  p99 {p99:6.2f} ms  max {peak:6.2f} ms "
          f"({len(loop)} states)")
    print(f"in-process DDS echo (baseline):    p50 {b50:6.2f} ms  p99 {b99:6.2f} ms  max {bpeak:6.2f} ms "
          f"({len(echo)} states)")
    print(f"ratios policy / echo:              p50 {p50 / b50:6.2f} x   p99 {p99 / b99:6.2f} x   "
          f"max {peak / bpeak:6.2f} x")
    print(f"lockstep with the stand policy process: {lock_policy:7.0f} control steps/s = "
          f"{lock_policy / 30.0:5.1f} x real time")
    print(f"lockstep with an in-process responder:  {lock_responder:7.0f} control steps/s = "
          f"{lock_responder / 30.0:5.1f} x real time (baseline); ratio {lock_policy / lock_responder:.2f}")


if __name__ == "__main__":
    main()
