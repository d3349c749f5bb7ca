"""Gated lockstep with the scheduler in-process: an instruction that switches skills repeats state
for state, and the simulation stands still between instructions."""

from __future__ import annotations

import numpy as np
import pytest

from graph_harness import InProcessGraph, call_service, rclpy, wait_until  # noqa: F401 (skips without ROS)

from geometry_msgs.msg import Point  # noqa: E402
from interscene_msgs.msg import CharacterState, InstructionStep  # noqa: E402
from interscene_msgs.srv import ResetSim  # noqa: E402

from interscene_core import controllers, graph_names as names  # noqa: E402
from interscene_core.controllers import STANDING_POSE_TARGETS, StandController  # noqa: E402
from interscene_core.humanoid import DOF_NAMES  # noqa: E402
from interscene_policies.policy_node import PolicyConfig, PolicyNode  # noqa: E402
from interscene_scheduler.planner_node import PlannerConfig, PlannerNode  # noqa: E402
from interscene_scheduler.scheduler_node import SchedulerConfig, SchedulerNode  # noqa: E402
from interscene_sim.ros_common import CHARACTER_STATE_QOS  # noqa: E402
from interscene_sim.sim_node import SimConfig, SimNode  # noqa: E402

from test_scheduler_node import Probe  # noqa: E402

pytestmark = [pytest.mark.ros]


class ArmsOutFollower(StandController):
    """A 'follow' policy that stands with its arms raised sideways: every step it drives differs
    from a step the stand policy drives, so a switch landing one step early or late shows."""

    skill = "follow"

    def pd_targets(self, state, goal):
        targets = STANDING_POSE_TARGETS.copy()
        for name in ("right_shoulder_x", "left_shoulder_x"):
            targets[DOF_NAMES.index(name)] = 0.8 if name.startswith("left") else -0.8
        return targets


class StateLog:
    def __init__(self, node):
        self.states: list[CharacterState] = []
        node.create_subscription(CharacterState, names.CHARACTER_STATE, self.states.append, CHARACTER_STATE_QOS)


def build_graph(gated: bool):
    graph = InProcessGraph()
    context = graph.context
    overrides = {"scene": "living_room", "mode": "lockstep", "gated": gated}
    graph.sim = graph.add(SimNode(SimConfig(**overrides), set(overrides), context=context))
    graph.add(PlannerNode(PlannerConfig(scene="living_room", max_iterations=300), {"scene", "max_iterations"},
                          context=context))
    graph.add(PolicyNode(PolicyConfig(skill="stand"), {"skill"}, context=context))
    graph.add(PolicyNode(PolicyConfig(skill="follow"), {"skill"}, context=context))
    graph.add(SchedulerNode(SchedulerConfig(discovery_timeout=1.0), {"discovery_timeout"}, context=context))
    graph.probe = graph.add(Probe(context))
    graph.log = StateLog(graph.probe)
    assert graph.probe.action.wait_for_server(timeout_sec=10.0)
    return graph


@pytest.fixture
def gated_graph(monkeypatch):
    monkeypatch.setitem(controllers._REGISTRY, "follow", lambda checkpoint: ArmsOutFollower())
    graph = build_graph(gated=True)
    yield graph
    graph.close()


def _walk_step(x, y):
    return InstructionStep(action="walk_to", waypoints=[Point(x=x, y=y, z=0.0)])


def run_once(graph, instruction_id):
    probe, sim = graph.probe, graph.sim
    assert call_service(probe, probe.reset, ResetSim.Request(to_scene_start=True)).success
    start = sim.compiled.start_qpos
    steps = [InstructionStep(action="wait", duration=0.3), _walk_step(float(start[0]) + 0.05, float(start[1])),
             InstructionStep(action="wait", duration=0.3)]
    first = len(graph.log.states)
    result = probe.result(probe.send(steps=steps, instruction_id=instruction_id)).result
    assert result.success, result.error_msg
    assert [r.step.action for r in result.step_results] == ["wait", "follow", "wait"]
    trace = [(s.step, np.array(s.dof_pos)) for s in graph.log.states[first:] if s.step > 0]
    return result, trace


def test_an_instruction_that_switches_skills_repeats_exactly(gated_graph):
    first_result, first = run_once(gated_graph, "a")
    second_result, second = run_once(gated_graph, "b")
    assert [s for s, _ in first] == list(range(1, len(first) + 1)), "every step published once, in order"
    assert [s for s, _ in first] == [s for s, _ in second]
    for (step, a), (_, b) in zip(first, second):
        np.testing.assert_array_equal(a, b, err_msg=f"step {step} differs between the runs")
    assert [r.duration for r in first_result.step_results] == [r.duration for r in second_result.step_results]
    shoulder = DOF_NAMES.index("left_shoulder_x")
    assert max(q[shoulder] for _, q in first) > 0.2, "the follow policy drove some steps"


def test_the_gated_simulation_stands_still_between_instructions(gated_graph):
    run_once(gated_graph, "a")
    sim = gated_graph.sim
    frozen = sim.sim.step_count
    assert not wait_until(lambda: sim.sim.step_count != frozen, 1.0)
    assert sim.gate is not None and sim.gate.granted_step is None
