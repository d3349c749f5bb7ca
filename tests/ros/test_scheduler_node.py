"""The scheduler node in-process, with the simulator (lockstep: faster than real time), the planner
and policy nodes on one executor: steps, goals, feedback, re-planning, time-outs, falls, cancel;
and the policy node's goal handling with a learned (randomly initialised) sit checkpoint."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graph_harness import InProcessGraph, call_service, in_spin_thread, rclpy, wait_until  # noqa: F401 (skips without ROS)

from interscene_msgs.action import ExecuteInstruction  # noqa: E402
from geometry_msgs.msg import Point  # noqa: E402
from interscene_msgs.msg import (CharacterState, Instruction, InstructionStep, PDTargets,  # noqa: E402
                                 PolicyGoal, SceneDescription, SchedulerStatus)
from interscene_msgs.srv import ResetSim  # noqa: E402
from rclpy.action import ActionClient  # noqa: E402
from rclpy.lifecycle import TransitionCallbackReturn  # noqa: E402
from rclpy.node import Node  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_core.checkpoint import build_contract, save_policy  # noqa: E402
from interscene_core import controllers  # noqa: E402
from interscene_core.controllers import StandController  # noqa: E402
from interscene_core.scene import compile_scene, load_scene, scene_path  # noqa: E402
from interscene_core.scheduling import codes  # noqa: E402
from interscene_core.simulator import Simulator  # noqa: E402
from interscene_policies.policy_node import (POLICY_GOAL_QOS, PolicyConfig, PolicyNode,  # noqa: E402
                                             goal_from_msg, scene_objects)
from interscene_scheduler.planner_node import PlannerConfig, PlannerNode, path_msg  # noqa: E402
from interscene_scheduler.scheduler_node import SchedulerConfig, SchedulerNode  # noqa: E402
from interscene_sim.conversions import state_to_msg  # noqa: E402
from interscene_sim.ros_common import CHARACTER_STATE_QOS, LATCHED_QOS, STATE_QOS  # noqa: E402
from interscene_sim.scene_messages import scene_description_msg  # noqa: E402
from interscene_sim.sim_node import SimConfig, SimNode  # noqa: E402

pytestmark = [pytest.mark.ros]


class StandingFollower(StandController):
    """Stands where it is: a 'follow' policy that never follows, so the scheduler must re-plan."""

    skill = "follow"


class Probe(Node):
    """Action client + everything the scheduler publishes."""

    def __init__(self, context):
        super().__init__("scheduler_probe", context=context)
        self.statuses: list[SchedulerStatus] = []
        self.goals: list[PolicyGoal] = []
        self.targets: list[PDTargets] = []
        self.create_subscription(SchedulerStatus, names.SCHEDULER_STATUS, self.statuses.append, STATE_QOS)
        self.create_subscription(PolicyGoal, names.POLICY_GOAL, self.goals.append, POLICY_GOAL_QOS)
        self.create_subscription(PDTargets, names.PD_TARGETS, self.targets.append, STATE_QOS)
        self.action = ActionClient(self, ExecuteInstruction, names.EXECUTE_INSTRUCTION)
        self.reset = self.create_client(ResetSim, names.SIM_RESET)
        self.feedback: list[SchedulerStatus] = []

    def destroy_node(self):
        self.action.destroy()  # Node.destroy_node leaves waitables, which would keep the node in the graph
        super().destroy_node()

    def send(self, text: str = "", steps=(), instruction_id: str = ""):
        goal = ExecuteInstruction.Goal(instruction=Instruction(id=instruction_id, text=text, steps=list(steps)))
        future = in_spin_thread(self, self.action.send_goal_async, goal,
                                feedback_callback=lambda m: self.feedback.append(m.feedback.status))
        assert wait_until(future.done, 10.0), "goal not answered"
        handle = future.result()
        assert handle.accepted
        return handle

    def result(self, handle, timeout_s: float = 60.0):
        future = in_spin_thread(self, handle.get_result_async)
        assert wait_until(future.done, timeout_s), "no result in time"
        return future.result()


def _graph(monkeypatch, extra_skills=()):
    # The learned follow controller needs a checkpoint; here the follow node only stands.
    monkeypatch.setitem(controllers._REGISTRY, "follow", lambda checkpoint: StandingFollower())
    graph = InProcessGraph()
    context = graph.context
    sim = graph.add(SimNode(SimConfig(scene="living_room", mode="lockstep"), {"scene", "mode"}, context=context))
    graph.add(PlannerNode(PlannerConfig(scene="living_room", max_iterations=300), {"scene", "max_iterations"},
                          context=context))
    stand = graph.add(PolicyNode(PolicyConfig(skill="stand"), {"skill"}, context=context))
    follow = graph.add(PolicyNode(PolicyConfig(skill="follow"), {"skill"}, context=context))
    for skill in extra_skills:  # with their committed checkpoints
        graph.add(PolicyNode(PolicyConfig(skill=skill), {"skill"}, context=context))
    scheduler = graph.add(SchedulerNode(SchedulerConfig(discovery_timeout=1.0), {"discovery_timeout"},
                                        context=context))
    probe = graph.add(Probe(context))
    assert probe.action.wait_for_server(timeout_sec=10.0)
    graph.sim, graph.stand, graph.follow, graph.scheduler, graph.probe = sim, stand, follow, scheduler, probe
    return graph


@pytest.fixture
def graph(monkeypatch):
    graph = _graph(monkeypatch)
    yield graph
    graph.close()


@pytest.fixture
def recovering_graph(monkeypatch):
    graph = _graph(monkeypatch, extra_skills=("getup_floor",))
    yield graph
    graph.close()


@pytest.fixture
def probe(graph):
    return graph.probe


def test_wait_steps_succeed_with_goals_feedback_and_status(graph, probe):
    handle = probe.send("wait 1, then wait 0.5", instruction_id="two_waits")
    answer = probe.result(handle)
    result = answer.result
    assert answer.status == 4 and result.success and result.error_code == codes.NONE, result.error_msg
    assert [(r.step.action, r.success) for r in result.step_results] == [("wait", True), ("wait", True)]
    assert [round(r.duration, 2) for r in result.step_results] == [1.0, 0.5]
    states = [s.state for s in probe.feedback]
    assert states[0] == "planning" and "executing" in states and states[-1] == "succeeded"
    assert all(s.instruction_id == "two_waits" for s in probe.feedback)
    assert probe.feedback[-1].active_skill == "stand" and probe.feedback[-1].step_count == 2
    goals = [g for g in probe.goals if g.instruction_id == "two_waits"]
    assert [(g.skill, g.step_index) for g in goals] == [("stand", 0), ("stand", 1)]
    assert wait_until(lambda: probe.statuses and probe.statuses[-1].state == "succeeded", 3.0)
    assert graph.stand.active and not graph.follow.active


def test_follow_steps_are_planned_replanned_and_time_out(graph, probe):
    handle = probe.send(steps=[InstructionStep(action="walk_to", waypoints=[_point(1.0, -0.5)])],
                        instruction_id="walk")
    assert wait_until(lambda: graph.follow.active, 20.0), "the follow policy was not activated"
    assert not graph.stand.active, "the other skills must be deactivated"
    result = probe.result(handle).result
    assert result.error_code == codes.STEP_TIMEOUT and "not done after" in result.error_msg, result.error_msg
    goals = [g for g in probe.goals if g.instruction_id == "walk"]
    assert len(goals) >= 3, "the character stood still: the path must have been re-planned"
    for goal in goals:
        assert goal.skill == "follow" and goal.has_target
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in goal.path.poses])
        stamps = np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in goal.path.poses])
        np.testing.assert_allclose(xy[-1], [1.0, -0.5], atol=1e-6)
        np.testing.assert_allclose([goal.target.x, goal.target.y], [1.0, -0.5], atol=1e-6)
        assert stamps[0] == 0.0 and np.all(np.diff(stamps) > 0)
        assert math.dist(xy[0], (0.0, -1.02)) < 0.15, "paths start at the character's root"
        # The character stands (swaying by a few cm/s), so every path ramps up from about rest:
        # 1.5 m/s^2 * (0.6 s)^2 / 2 = 0.27 m along after 0.6 s, where an unramped path is 0.6 m along.
        assert stamps[6] == pytest.approx(0.6) and 0.2 < np.linalg.norm(xy[6] - xy[0]) < 0.3
    starts = [g.path_start_time for g in goals]
    assert np.all(np.diff(starts) >= 1.0 - 1e-6), "re-plans at least min_replan_interval apart"
    assert any("re-planned" in s.reason for s in probe.feedback)
    assert any(t.source == "follow" for t in probe.targets)


def knock_down_while_executing(probe) -> None:
    """Once the instruction executes, reset the simulator to the character lying face down."""
    assert wait_until(lambda: any(s.state == "executing" for s in probe.feedback), 10.0)
    qpos = np.zeros(35)
    qpos[:3] = (0.0, -1.0, 0.25)
    qpos[3:7] = (math.cos(math.pi / 4), 0.0, math.sin(math.pi / 4), 0.0)   # lying face down
    assert call_service(probe, probe.reset, ResetSim.Request(qpos=qpos.tolist())).success


def test_a_fall_is_recovered_by_the_committed_floor_rise_and_the_instruction_resumes(recovering_graph):
    probe = recovering_graph.probe
    handle = probe.send("wait 12", instruction_id="fall")
    knock_down_while_executing(probe)
    result = probe.result(handle, timeout_s=180.0).result
    rows = [(r.step.action, r.success, r.error_code) for r in result.step_results]
    assert rows[:2] == [("wait", False, codes.FELL), ("recover", True, codes.NONE)], result.error_msg
    recover = result.step_results[1]
    assert 3.0 < recover.duration < 15.0 and "within 0.2 m of the target" in recover.reason
    assert any(s.active_skill == "getup_floor" for s in probe.feedback)


def test_a_fall_inserts_a_recovery_that_fails_without_its_policy(graph, probe):
    handle = probe.send("wait 20", instruction_id="fall")
    knock_down_while_executing(probe)
    result = probe.result(handle).result
    assert result.error_code == codes.FELL, result.error_msg
    assert "fell:" in result.error_msg and "could not recover" in result.error_msg
    assert "getup_floor" in result.error_msg
    rows = [(r.step.action, r.success, r.error_code) for r in result.step_results]
    assert rows == [("wait", False, codes.FELL), ("recover", False, codes.POLICY_UNAVAILABLE),
                    ("wait", False, codes.NONE)]
    assert any(s.state == "recovering" and s.error_code == codes.FELL for s in probe.feedback)


class StandingSitter(StandController):
    """Stands where it is: a 'sit' policy that never sits, so every sit stalls."""

    skill = "sit"


def one_stool_scene(folder, stool_y: float):
    """A 6 m x 6 m room with one stool at (0, stool_y) facing -y; the character starts 0.1 m short
    of its approach point (so the inserted follow step has arrived at once), facing it."""
    def write(character_y: float):
        path = folder / "one_stool.yaml"
        path.write_text("name: one_stool\nroom: {size_x: 6.0, size_y: 6.0, walls: {height: 2.5, thickness: 0.1}}\n"
                        "objects:\n  - {name: stool_1, category: stool, asset: primitive, "
                        f"pose: {{x: 0.0, y: {stool_y}, yaw_deg: -90}}}}\n"
                        f"character: {{x: 0.0, y: {character_y}, yaw_deg: 90}}\n")
        return path
    approach = load_scene(write(0.0)).object_infos["stool_1"].approach_point
    return write(float(approach[1]) - 0.1), approach


@pytest.mark.parametrize("stool_y, retreat_planned", [(1.0, True), (-1.35, False)])
def test_a_stalled_sit_backs_off_and_tries_again(monkeypatch, tmp_path, stool_y, retreat_planned):
    """The retreat 0.8 m beyond the approach point, or, where the wall leaves no room for it (the
    stool at y = -1.35: approach point y = -2.15, retreat y = -2.95, on the wall of the 6 m room),
    the walk straight back to the approach point."""
    monkeypatch.setitem(controllers._REGISTRY, "follow", lambda checkpoint: StandingFollower())
    monkeypatch.setitem(controllers._REGISTRY, "sit", lambda checkpoint: StandingSitter())
    scene, approach = one_stool_scene(tmp_path, stool_y)
    graph = InProcessGraph()
    try:
        context = graph.context
        graph.add(SimNode(SimConfig(scene=str(scene), mode="lockstep"), {"scene", "mode"}, context=context))
        graph.add(PlannerNode(PlannerConfig(scene=str(scene), max_iterations=300), {"scene", "max_iterations"},
                              context=context))
        for skill in ("stand", "follow", "sit"):
            graph.add(PolicyNode(PolicyConfig(skill=skill), {"skill"}, context=context))
        graph.add(SchedulerNode(SchedulerConfig(discovery_timeout=1.0, stall_seconds=1.5),
                                {"discovery_timeout", "stall_seconds"}, context=context))
        probe = graph.add(Probe(context))
        assert probe.action.wait_for_server(timeout_sec=10.0)
        handle = probe.send("sit stool_1", instruction_id="stall")
        walk_goals = lambda: [g for g in probe.goals  # noqa: E731
                              if g.instruction_id == "stall" and g.step_index == (2 if retreat_planned else 3)]
        assert wait_until(lambda: walk_goals(), 60.0), "no walk back after the stalled sit"
        cancel = in_spin_thread(probe, handle.cancel_goal_async)
        assert wait_until(cancel.done, 5.0)
        result = probe.result(handle).result
    finally:
        graph.close()
    assert [r.step.action for r in result.step_results] == ["follow", "sit", "follow", "follow", "sit"]
    follow, sit = result.step_results[:2]
    assert follow.success and not sit.success and sit.error_code == codes.STEP_TIMEOUT
    assert "stalled: not 5 cm closer" in sit.reason and 1.5 < sit.duration < 2.0
    recovering = [s for s in probe.feedback if s.state == "recovering"]
    assert recovering and "backing off to try again (retry 1 of 1)" in recovering[0].reason
    goal = walk_goals()[0]
    assert goal.skill == "follow"
    retreat = result.step_results[2]
    if retreat_planned:
        np.testing.assert_allclose([goal.target.x, goal.target.y], [approach[0], approach[1] - 0.8], atol=1e-6)
    else:  # left out: reported as not run with the planner's answer; the walk goes to the approach point
        assert not retreat.success and retreat.error_code == codes.NONE
        assert retreat.reason.startswith("not run (skipped): planning follow to"), retreat.reason
        np.testing.assert_allclose([goal.target.x, goal.target.y], approach, atol=1e-6)
        assert not any(g.instruction_id == "stall" and g.step_index == 2 for g in probe.goals)
    assert result.error_code == codes.CANCELED


def test_cancel_ends_the_instruction(graph, probe):
    handle = probe.send("wait 30", instruction_id="cancel_me")
    assert wait_until(lambda: any(s.state == "executing" for s in probe.feedback), 10.0)
    cancel = in_spin_thread(probe, handle.cancel_goal_async)
    assert wait_until(cancel.done, 5.0)
    answer = probe.result(handle)
    assert answer.status == 5  # GoalStatus.STATUS_CANCELED
    assert answer.result.error_code == codes.CANCELED and not answer.result.success
    assert wait_until(lambda: probe.statuses and probe.statuses[-1].state == "canceled", 3.0)


def test_a_node_that_refuses_to_configure_makes_its_skill_unavailable(graph, tmp_path):
    bad = graph.add(PolicyNode(PolicyConfig(skill="sit", checkpoint=str(tmp_path / "missing")),
                               {"skill", "checkpoint"}, context=graph.context))
    task = graph.executor.create_task(graph.scheduler.switcher.ensure_configured, "sit")
    assert wait_until(task.done, 20.0)
    assert "interscene_policy_sit refused to configure" in task.result()
    assert not bad.active and bad.controller is None
    task = graph.executor.create_task(graph.scheduler.switcher.ensure_configured, "lie")
    assert wait_until(task.done, 20.0)
    assert "no policy node for skill 'lie'" in task.result()


# --- the policy node's goals ---------------------------------------------------------------------
def _point(x, y, z=0.0):
    return Point(x=float(x), y=float(y), z=float(z))


def random_sit_checkpoint(folder, reverse_joints=False):
    """A deployable sit policy with random weights (its contract is this build's)."""
    rng = np.random.default_rng(0)
    sizes, weights, layers = [252, 16, 28], {}, []
    for k, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        weights[f"w{k}"], weights[f"b{k}"] = rng.normal(0, 0.01, (n_out, n_in)), np.zeros(n_out)
        layers.append((f"w{k}", f"b{k}"))
    weights["mean"], weights["var"] = np.zeros(252), np.ones(252)
    contract = build_contract("sit", layers, weights, -2.9, {"mean": "mean", "var": "var", "eps": 1e-5, "clip": 5.0})
    if reverse_joints:
        contract["joint_order"] = contract["joint_order"][::-1]
    return save_policy(folder / "policy", weights, contract)


class PolicyProbe(Node):
    def __init__(self, context, scene_msg):
        super().__init__("policy_probe", context=context)
        self.targets: list[PDTargets] = []
        self.state_pub = self.create_publisher(CharacterState, names.CHARACTER_STATE, CHARACTER_STATE_QOS)
        self.goal_pub = self.create_publisher(PolicyGoal, names.POLICY_GOAL, POLICY_GOAL_QOS)
        self.scene_pub = self.create_publisher(SceneDescription, names.SCENE, LATCHED_QOS)
        self.scene_pub.publish(scene_msg)
        self.create_subscription(PDTargets, names.PD_TARGETS, self.targets.append, STATE_QOS)


@pytest.fixture(scope="module")
def living_room():
    compiled = compile_scene(load_scene(scene_path("living_room")))
    return compiled, Simulator(compiled.model).state()


def test_goal_messages_become_controller_goals(living_room):
    compiled, _ = living_room
    chair = compiled.scene.object_infos["chair_1"]
    objects = scene_objects(scene_description_msg(compiled))
    msg = PolicyGoal(skill="sit", object_name="chair_1", has_target=True, target=_point(*chair.sit_target))
    goal = goal_from_msg(msg, objects)
    np.testing.assert_allclose(goal.target, chair.sit_target)
    np.testing.assert_allclose(goal.extra["bbox_corners"], chair.bbox_corners)
    np.testing.assert_allclose(goal.extra["facing"], chair.facing)
    assert goal.object_name == "chair_1" and goal.path_xy is None
    msg = PolicyGoal(skill="follow", has_target=True, target=_point(1.0, 0.0), path_start_time=12.5)
    msg.path = path_msg(np.array([0.0, 0.1, 0.2]), np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]]), np.zeros(3))
    goal = goal_from_msg(msg, objects)
    np.testing.assert_allclose(goal.path_xy, [[0.0, 0.0], [0.1, 0.0], [0.2, 0.0]])
    assert goal.path_dt == pytest.approx(0.1) and goal.extra["path_start_time"] == 12.5
    assert goal.object_name is None and "bbox_corners" not in goal.extra


def test_a_learned_policy_publishes_only_with_a_goal(tmp_path, living_room):
    compiled, state = living_room
    random_sit_checkpoint(tmp_path / "good")
    random_sit_checkpoint(tmp_path / "bad", reverse_joints=True)
    graph = InProcessGraph()
    try:
        refused = graph.add(PolicyNode(PolicyConfig(skill="sit", checkpoint=str(tmp_path / "bad"),
                                                    node_name="refusing_sit"), {"skill", "checkpoint", "node_name"},
                                       context=graph.context))
        assert refused.trigger_configure() == TransitionCallbackReturn.FAILURE, "a mismatching contract is refused"
        assert refused.controller is None
        node = graph.add(PolicyNode(PolicyConfig(skill="sit", checkpoint=str(tmp_path / "good")),
                                    {"skill", "checkpoint"}, context=graph.context))
        probe = graph.add(PolicyProbe(graph.context, scene_description_msg(compiled)))
        assert node.trigger_configure() == TransitionCallbackReturn.SUCCESS
        assert node.trigger_activate() == TransitionCallbackReturn.SUCCESS and node.active
        assert wait_until(lambda: probe.state_pub.get_subscription_count() > 0, 5.0)
        fingerprint = node.fingerprint
        for step in range(5):
            probe.state_pub.publish(state_to_msg(state, fingerprint))
        assert not wait_until(lambda: probe.targets, 0.5), "no goal: no PD targets"
        chair = compiled.scene.object_infos["chair_1"]
        probe.goal_pub.publish(PolicyGoal(skill="lie", object_name="sofa_1"))   # another skill's goal
        probe.goal_pub.publish(PolicyGoal(skill="sit", object_name="chair_1", has_target=True, goal_id=7,
                                          target=_point(*chair.sit_target)))
        assert wait_until(lambda: node.goal is not None and "bbox_corners" in node.goal.extra, 5.0)
        assert node.goal.object_name == "chair_1"
        # The goal arrived after the states: the newest state is answered at once, with its goal_id.
        assert wait_until(lambda: probe.targets, 5.0)
        assert [(t.state_step, t.goal_id) for t in probe.targets] == [(state.step, 7)]
        probe.state_pub.publish(state_to_msg(state, fingerprint))
        assert wait_until(lambda: len(probe.targets) == 2, 5.0)
        assert probe.targets[-1].source == "sit" and len(probe.targets[-1].positions) == 28
        assert np.all(np.isfinite(probe.targets[-1].positions)) and probe.targets[-1].goal_id == 7
        probe.goal_pub.publish(PolicyGoal(skill="sit", object_name="chair_2", has_target=True, goal_id=8,
                                          target=_point(*compiled.scene.object_infos["chair_2"].sit_target)))
        assert wait_until(lambda: len(probe.targets) == 3, 5.0), "a new goal answers the same state again"
        assert (probe.targets[-1].state_step, probe.targets[-1].goal_id) == (state.step, 8)
        assert node.trigger_deactivate() == TransitionCallbackReturn.SUCCESS
        assert not node.active and node.goal is None
    finally:
        graph.close()


def test_asked_to_tuck_the_scheduler_runs_the_tuck_node_before_a_get_up_from_sitting():
    """--tuck-before-getup: seated on chair_1 (seated root under 0.6 m), "get up" runs the tuck
    step for its 1.5 s on the tuck policy node, whose PD targets bend the knees to TUCK_KNEE; the
    get-up step then fails for want of a get-up node."""
    from interscene_core.seated_tuck import KNEE_DOFS, TUCK_KNEE, TUCK_SECONDS

    graph = InProcessGraph()
    try:
        context = graph.context
        graph.add(SimNode(SimConfig(scene="living_room", mode="lockstep", start_on="chair_1"),
                          {"scene", "mode", "start_on"}, context=context))
        graph.add(PolicyNode(PolicyConfig(skill="stand"), {"skill"}, context=context))
        graph.add(PolicyNode(PolicyConfig(skill="tuck"), {"skill"}, context=context))
        graph.add(SchedulerNode(SchedulerConfig(scene="living_room", start_on="chair_1", discovery_timeout=1.0,
                                                tuck_before_getup=True),
                                {"scene", "start_on", "discovery_timeout", "tuck_before_getup"}, context=context))
        probe = graph.add(Probe(context))
        assert probe.action.wait_for_server(timeout_sec=10.0)
        result = probe.result(probe.send("get up", instruction_id="tuck")).result
        rows = [(r.step.action, r.success, r.error_code) for r in result.step_results]
        assert rows == [("tuck", True, codes.NONE), ("getup", False, codes.POLICY_UNAVAILABLE)], result.error_msg
        assert result.step_results[0].duration == pytest.approx(TUCK_SECONDS, abs=0.05)
        tuck_targets = [np.array(t.positions) for t in probe.targets if t.source == "tuck"]
        assert len(tuck_targets) >= 40  # 1.5 s at 30 Hz
        np.testing.assert_allclose(tuck_targets[-1][list(KNEE_DOFS)], TUCK_KNEE, atol=1e-6)
        assert tuck_targets[0][list(KNEE_DOFS)].min() < TUCK_KNEE - 0.3  # it starts from the seated knees (1.25 rad)
    finally:
        graph.close()


class SeatedGetup:
    """A 'getup' policy that holds the joint angles of the first state it sees: the character stays
    seated, so every get-up times out."""

    skill = "getup"

    def __init__(self):
        self.hold = None

    def reset(self) -> None:
        self.hold = None

    def pd_targets(self, state, goal):
        if self.hold is None:
            self.hold = np.asarray(state.dof_pos, dtype=float).copy()
        return self.hold


def test_a_getup_that_times_out_is_engaged_again_after_a_tuck(monkeypatch):
    """Seated on stool_2 with a get-up policy that never rises: the get-up times out after 15 s,
    the scheduler inserts the tuck (done at once: the seated root is above 0.6 m) and the get-up
    once more (max_getup_retries 1), and the second time-out ends the instruction."""
    monkeypatch.setitem(controllers._REGISTRY, "getup", lambda checkpoint: SeatedGetup())
    graph = InProcessGraph()
    try:
        context = graph.context
        graph.add(SimNode(SimConfig(scene="living_room", mode="lockstep", start_on="stool_2"),
                          {"scene", "mode", "start_on"}, context=context))
        for skill in ("stand", "tuck", "getup"):
            graph.add(PolicyNode(PolicyConfig(skill=skill), {"skill"}, context=context))
        graph.add(SchedulerNode(SchedulerConfig(scene="living_room", start_on="stool_2", discovery_timeout=1.0,
                                                tuck_before_getup=True, max_getup_retries=1),
                                {"scene", "start_on", "discovery_timeout", "tuck_before_getup", "max_getup_retries"},
                                context=context))
        probe = graph.add(Probe(context))
        assert probe.action.wait_for_server(timeout_sec=10.0)
        result = probe.result(probe.send("get up", instruction_id="again"), timeout_s=240.0).result
    finally:
        graph.close()
    rows = [(r.step.action, r.success, r.error_code) for r in result.step_results]
    assert rows == [("tuck", True, codes.NONE), ("getup", False, codes.STEP_TIMEOUT),
                    ("tuck", True, codes.NONE), ("getup", False, codes.STEP_TIMEOUT)], result.error_msg
    assert result.step_results[2].duration < 0.1  # perched: the tuck is not needed
    assert result.error_code == codes.STEP_TIMEOUT and "not done after 15.0 s" in result.error_msg
    recovering = [s.reason for s in probe.feedback if s.state == "recovering"]
    assert len(recovering) == 1 and recovering[0].endswith("getting up again (get-up retry 1 of 1)"), recovering
    getup_goals = [g.step_index for g in probe.goals if g.instruction_id == "again" and g.skill == "getup"]
    assert getup_goals == [1, 3]


def test_a_follow_after_a_getup_is_interrupted_when_the_character_sits_back_down():
    """After a get-up counted as done, the character can sink back onto the seat during the next
    follow; with the root under RETRY_GETUP_BELOW for SAT_BACK_S the runner's monitor ends the
    follow as interrupted (sat_back), while the instruction has a get-up retry left."""
    import asyncio
    from types import SimpleNamespace

    from interscene_core.humanoid import BODY_NAMES, NUM_BODIES, NUM_DOF
    from interscene_core.scheduling import RETRY_GETUP_BELOW, Seat, Step, StepRules, expand
    from interscene_core.state import CharacterState
    from interscene_scheduler.instruction_runner import SAT_BACK_S, InstructionRun

    def state(t: float, root_height: float) -> CharacterState:
        body_pos = np.tile([1.6, 1.2, 0.5], (NUM_BODIES, 1))
        body_pos[0, 2] = root_height
        body_pos[BODY_NAMES.index("head"), 2] = root_height + 0.5
        for foot in ("right_foot", "left_foot"):
            body_pos[BODY_NAMES.index(foot), 2] = 0.05
        quat, zeros = np.tile([1.0, 0, 0, 0], (NUM_BODIES, 1)), np.zeros((NUM_BODIES, 3))
        return CharacterState(t, int(round(t * 30)), body_pos[0].copy(), np.array([1.0, 0, 0, 0]), np.zeros(3),
                              np.zeros(3), np.zeros(NUM_DOF), np.zeros(NUM_DOF), body_pos, quat, zeros, zeros.copy())

    def monitor(index: int, heights, retries: int = 0):
        """Run the monitor on exec_steps[index] over states 1/30 s apart with root heights ``heights(t)``."""
        clock = {"t": 0.0}

        async def next_state(stop, skill=""):
            clock["t"] += 1 / 30
            return state(clock["t"], heights(clock["t"])), ""

        graph = SimpleNamespace(rules=StepRules(max_getup_retries=1), report=lambda run: None,
                                next_state=next_state, last_target_time=lambda skill: clock["t"])
        run = InstructionRun(graph, Instruction(), "sat", Seat("chair_1", "sit"))
        run.exec_steps, run.index, run.getup_retries = list(steps), index, retries
        return asyncio.run(run._monitor(steps[index], 0.0))

    living = load_scene(scene_path("living_room")).object_infos
    steps = expand([Step("getup"), Step("walk_to", point=(0.0, -1.0))], living, Seat("chair_1", "sit"),
                   tuck_before_getup=True)
    assert [s.action for s in steps] == ["tuck", "getup", "follow"]
    sinks = lambda t: 0.85 if t < 1.0 else RETRY_GETUP_BELOW - 0.15  # noqa: E731 (standing, then back on the seat)
    outcome = monitor(2, sinks)
    assert outcome.sat_back and not outcome.success and outcome.code == codes.NONE
    assert outcome.duration_s == pytest.approx(1.0 + SAT_BACK_S, abs=2 / 30)
    assert "interrupted: the root under 0.69 m (0.54 m) for 0.5 s after getup chair_1: back on the seat" \
        in outcome.reason, outcome.reason
    # a dip shorter than SAT_BACK_S, no retry left, or a follow not after a get-up: the step runs on
    # (here to its 10 s time limit: a follow without a path)
    dip = lambda t: RETRY_GETUP_BELOW - 0.15 if 1.0 < t < 1.0 + SAT_BACK_S - 0.1 else 0.85  # noqa: E731
    for outcome in (monitor(2, dip), monitor(2, sinks, retries=1)):
        assert not outcome.sat_back and outcome.code == codes.STEP_TIMEOUT, outcome.reason
    steps = expand([Step("walk_to", point=(0.0, -1.0))], living)
    assert not monitor(0, sinks).sat_back
