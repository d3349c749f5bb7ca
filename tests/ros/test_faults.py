"""Faults against a multi-process graph (simulator in real time, planner, scheduler, stand policy as
processes; this test's probe in-process): unknown objects and actions, an unreachable target,
malformed and NaN messages, an instruction while another runs, and a policy node killed mid-episode.

The simulator runs with ``--target-timeout 0.05``: it declares `holding` after 50 ms of simulation
time without a valid PD target (the last valid targets stay applied all along).
"""

from __future__ import annotations

import math
import os
import shutil
import signal
import time

import pytest

from graph_harness import InProcessGraph, in_spin_thread, wait_until  # noqa: F401 (skips without ROS)

from geometry_msgs.msg import Point  # noqa: E402
from interscene_msgs.action import ExecuteInstruction  # noqa: E402
from interscene_msgs.msg import (CharacterState, Instruction, InstructionStep, PDTargets,  # noqa: E402
                                 SchedulerStatus, SimStatus)
from rclpy.action import ActionClient  # noqa: E402
from rclpy.node import Node  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_core.scheduling import codes  # noqa: E402
from interscene_scheduler.processes import ManagedProcess, ros2_run  # noqa: E402
from interscene_sim.ros_common import CHARACTER_STATE_QOS, STATE_QOS  # noqa: E402

pytestmark = [pytest.mark.ros, pytest.mark.slow]
SIM_TARGET_TIMEOUT_S = 0.05
HOLD_LATENCY_LIMIT_S = 0.1


class FaultProbe(Node):
    """Records what the graph publishes, with wall-clock arrival times (time.monotonic)."""

    def __init__(self, context):
        super().__init__("fault_probe", context=context)
        self.statuses: list[SchedulerStatus] = []
        self.sim_statuses: list[tuple[float, SimStatus]] = []
        self.targets: list[tuple[float, PDTargets]] = []
        self.heights: list[tuple[float, float]] = []
        self.create_subscription(SchedulerStatus, names.SCHEDULER_STATUS, self.statuses.append, STATE_QOS)
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_sim_status, STATE_QOS)
        self.create_subscription(PDTargets, names.PD_TARGETS, self._on_targets, STATE_QOS)
        self.create_subscription(CharacterState, names.CHARACTER_STATE, self._on_state, CHARACTER_STATE_QOS)
        self.instructions = self.create_publisher(Instruction, names.INSTRUCTION, STATE_QOS)
        self.rogue_targets = self.create_publisher(PDTargets, names.PD_TARGETS, STATE_QOS)
        self.action = ActionClient(self, ExecuteInstruction, names.EXECUTE_INSTRUCTION)

    def _on_sim_status(self, msg):
        self.sim_statuses.append((time.monotonic(), msg))

    def _on_targets(self, msg):
        self.targets.append((time.monotonic(), msg))

    def _on_state(self, msg):
        self.heights.append((time.monotonic(), float(msg.root_pos[2])))

    def destroy_node(self):
        self.action.destroy()  # Node.destroy_node leaves waitables, which would keep the node in the graph
        super().destroy_node()

    def send(self, text="", steps=(), instruction_id=""):
        goal = ExecuteInstruction.Goal(instruction=Instruction(id=instruction_id, text=text, steps=list(steps)))
        future = in_spin_thread(self, self.action.send_goal_async, goal)
        assert wait_until(future.done, 10.0), "goal not answered"
        assert future.result().accepted
        return future.result()

    def result(self, handle, timeout_s=60.0):
        future = in_spin_thread(self, handle.get_result_async)
        assert wait_until(future.done, timeout_s), "no result in time"
        return future.result().result

    def status_of(self, instruction_id, state=None):
        found = [s for s in self.statuses
                 if s.instruction_id == instruction_id and (state is None or s.state == state)]
        return found[-1] if found else None


class LiveGraph:
    def __init__(self, logs):
        self.logs = logs
        self.processes: dict[str, ManagedProcess] = {}

    def start(self, name, *command):
        process = ManagedProcess(name, ros2_run(*command), self.logs / f"{name}.{len(self.processes)}.log").start()
        self.processes[name] = process
        return process

    def start_policy(self):
        return self.start("policy_stand", "interscene_policies", "policy", "--skill", "stand")

    def dead(self):
        return [name for name, p in self.processes.items() if not p.running()]


@pytest.fixture(scope="module")
def live(tmp_path_factory):
    if shutil.which("ros2") is None:
        pytest.skip("needs the ROS 2 environment (source env.sh)")
    graph = LiveGraph(tmp_path_factory.mktemp("fault_logs"))
    graph.start("sim", "interscene_sim", "sim", "--scene", "living_room", "--mode", "realtime",
                "--target-timeout", str(SIM_TARGET_TIMEOUT_S))
    graph.start("planner", "interscene_scheduler", "planner", "--scene", "living_room", "--max-iterations", "300")
    graph.start("scheduler", "interscene_scheduler", "scheduler", "--policy-restart-timeout", "30")
    graph.start_policy()
    ros = InProcessGraph()
    probe = ros.add(FaultProbe(ros.context))
    try:
        assert wait_until(lambda: probe.action.server_is_ready() and probe.sim_statuses, 60.0), \
            f"graph did not come up (dead: {graph.dead()})"
        graph.probe = probe
        yield graph
    finally:
        ros.close()
        for process in reversed(list(graph.processes.values())):
            process.stop()


def test_unknown_objects_and_actions_fail_with_codes(live):
    probe = live.probe
    result = probe.result(probe.send("sit on the lamp", instruction_id="lamp"))
    assert result.error_code == codes.UNKNOWN_OBJECT and "'the lamp'" in result.error_msg
    result = probe.result(probe.send(steps=[InstructionStep(action="dance")], instruction_id="dance"))
    assert result.error_code == codes.UNKNOWN_ACTION and "'dance'" in result.error_msg
    result = probe.result(probe.send(steps=[InstructionStep(action="sit", target="coffee_table")]))
    assert result.error_code == codes.ACTION_NOT_AFFORDED
    assert wait_until(lambda: probe.status_of("dance", "failed"), 5.0)
    assert probe.status_of("dance", "failed").error_code == codes.UNKNOWN_ACTION


def test_an_unreachable_target_reports_the_planner_code(live):
    probe = live.probe
    into_table = InstructionStep(action="walk_to", waypoints=[Point(x=-1.2, y=0.7)])   # coffee_table's centre
    result = probe.result(probe.send(steps=[into_table], instruction_id="into_table"))
    assert result.error_code == 304, result.error_msg                                 # PlanPath GOAL_OCCUPIED
    assert "GOAL_OCCUPIED" in result.error_msg and "coffee_table" in result.error_msg
    assert wait_until(lambda: probe.status_of("into_table", "failed"), 5.0)
    status = probe.status_of("into_table", "failed")
    assert status.error_code == 304 and status.current_step.action == "follow"
    # A reachable goal with no follow policy running: the step fails for that reason instead.
    walk = InstructionStep(action="walk_to", waypoints=[Point(x=1.0, y=-0.5)])
    result = probe.result(probe.send(steps=[walk]))
    assert result.error_code == codes.POLICY_UNAVAILABLE and "'follow'" in result.error_msg


def test_malformed_and_nan_messages_are_refused_with_reasons(live):
    probe = live.probe
    nan = math.nan
    bad = {
        "nan_point": ([InstructionStep(action="walk_to", waypoints=[Point(x=nan, y=1.0)])], "",
                      codes.MALFORMED_INSTRUCTION, "finite"),
        "nan_wait": ([InstructionStep(action="wait", duration=nan)], "", codes.MALFORMED_INSTRUCTION, "positive"),
        "two_goals": ([InstructionStep(action="walk_to", waypoints=[Point(), Point(x=1.0)])], "",
                      codes.MALFORMED_INSTRUCTION, "exactly one waypoint"),
        "empty": ([], "", codes.MALFORMED_INSTRUCTION, "neither steps nor text"),
        "garbage": ([], "@@ ##", codes.UNKNOWN_ACTION, "cannot parse '@@ ##'"),
    }
    assert wait_until(lambda: probe.instructions.get_subscription_count() > 0, 10.0)
    for instruction_id, (steps, text, _, _) in bad.items():
        probe.instructions.publish(Instruction(id=instruction_id, steps=steps, text=text))
    assert wait_until(lambda: all(probe.status_of(i, "failed") for i in bad), 20.0), \
        [(s.instruction_id, s.state, s.reason) for s in probe.statuses[-10:]]
    for instruction_id, (_, _, code, words) in bad.items():
        status = probe.status_of(instruction_id, "failed")
        assert status.error_code == code and words in status.reason, (instruction_id, status.reason)
    # PD targets with NaN or the wrong size: the simulator refuses them and says why.
    rejected_before = probe.sim_statuses[-1][1].targets_rejected
    positions = [0.0] * 28
    positions[5] = nan
    probe.rogue_targets.publish(PDTargets(source="fuzz", positions=positions))
    assert wait_until(lambda: "fuzz" in probe.sim_statuses[-1][1].last_rejection, 5.0)
    assert "finite" in probe.sim_statuses[-1][1].last_rejection
    probe.rogue_targets.publish(PDTargets(source="fuzz_short", positions=[0.0] * 27))
    assert wait_until(lambda: "28" in probe.sim_statuses[-1][1].last_rejection, 5.0)
    assert probe.sim_statuses[-1][1].targets_rejected >= rejected_before + 2
    # Nothing crashed: every process runs and a good instruction still succeeds.
    assert live.dead() == []
    result = probe.result(probe.send("wait 0.5"))
    assert result.success, result.error_msg


def test_an_action_goal_while_another_runs_is_busy_and_a_topic_one_is_queued(live):
    probe = live.probe
    first = probe.send("wait 3", instruction_id="first")
    assert wait_until(lambda: probe.status_of("first", "executing"), 10.0)
    busy = probe.result(probe.send("wait 1", instruction_id="second"))
    assert busy.error_code == codes.BUSY and "'first'" in busy.error_msg and not busy.step_results
    probe.instructions.publish(Instruction(id="queued", text="wait 0.5"))
    assert wait_until(lambda: probe.status_of("queued"), 5.0)
    queued = probe.status_of("queued")
    assert queued.state == "idle" and "queued behind 'first'" in queued.reason
    assert probe.result(first).success
    assert wait_until(lambda: probe.status_of("queued", "succeeded"), 15.0)


def test_a_killed_policy_node_is_held_reported_and_resumed_after_a_restart(live):
    probe = live.probe
    handle = probe.send("wait 4", instruction_id="kill")
    assert wait_until(lambda: probe.status_of("kill", "executing"), 15.0)
    started = time.monotonic()
    assert wait_until(lambda: sum(1 for t, m in probe.targets if t > started and m.source == "stand") > 15, 5.0)
    assert probe.sim_statuses[-1][1].state == "running"
    t_kill = time.monotonic()
    os.killpg(live.processes["policy_stand"].process.pid, signal.SIGKILL)   # the whole `ros2 run` group
    assert wait_until(lambda: any(t > t_kill and m.state == "holding" for t, m in probe.sim_statuses), 5.0)
    t_holding = min(t for t, m in probe.sim_statuses if t > t_kill and m.state == "holding")
    stand_targets = [t for t, m in probe.targets if m.source == "stand"]
    last_target = max(stand_targets)
    assert wait_until(lambda: (s := probe.status_of("kill")) is not None and s.state == "recovering", 10.0)
    reported = probe.status_of("kill", "recovering")
    t_reported = time.monotonic()
    hold_heights = [h for t, h in probe.heights if t > t_kill]
    print(f"\nkill -> sim status holding {1e3 * (t_holding - t_kill):.0f} ms; last PD target "
          f"{1e3 * (last_target - t_kill):+.0f} ms from the kill; scheduler status recovering after "
          f"<= {t_reported - t_kill:.2f} s; root height after the kill {min(hold_heights):.3f}-"
          f"{max(hold_heights):.3f} m")
    assert reported.error_code == codes.POLICY_UNAVAILABLE and "interscene_policy_stand" in reported.reason
    assert t_holding - t_kill < HOLD_LATENCY_LIMIT_S
    assert last_target - t_kill < 0.05, "PD targets kept coming after the kill"
    assert min(hold_heights) > 0.8, "the held pose must keep the character standing"
    live.start_policy()
    result = probe.result(handle, timeout_s=60.0)
    assert result.success and result.step_results[0].success, result.error_msg
    assert probe.status_of("kill", "succeeded").active_skill == "stand"
