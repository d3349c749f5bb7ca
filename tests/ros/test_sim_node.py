"""The simulator node in-process: lockstep stepping (plain and gated), target validation,
hold-on-timeout, services."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from graph_harness import InProcessGraph, call_service, rclpy, wait_until  # noqa: F401 (skips without ROS)

from interscene_msgs.msg import CharacterState, PDTargets, SimStatus, SceneDescription, StepGrant  # noqa: E402
from interscene_msgs.srv import ResetSim, StepSim  # noqa: E402
from rclpy.node import Node  # noqa: E402
from std_srvs.srv import SetBool  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_core.humanoid import DOF_RANGE_HIGH, NUM_DOF  # noqa: E402
from interscene_sim.ros_common import LATCHED_QOS, STATE_QOS  # noqa: E402
from interscene_sim.sim_node import SimConfig, SimNode  # noqa: E402


class Probe(Node):
    def __init__(self, context):
        super().__init__("probe", context=context)
        self.states: list[CharacterState] = []
        self.statuses: list[SimStatus] = []
        self.scenes: list[SceneDescription] = []
        self.create_subscription(CharacterState, names.CHARACTER_STATE, self.states.append, STATE_QOS)
        self.create_subscription(SimStatus, names.SIM_STATUS, self.statuses.append, STATE_QOS)
        self.create_subscription(SceneDescription, names.SCENE, self.scenes.append, LATCHED_QOS)
        self.targets = self.create_publisher(PDTargets, names.PD_TARGETS, STATE_QOS)
        self.reset = self.create_client(ResetSim, names.SIM_RESET)
        self.pause = self.create_client(SetBool, names.SIM_PAUSE)
        self.step = self.create_client(StepSim, names.SIM_STEP)
        self.grants = self.create_publisher(StepGrant, names.SIM_STEP_GRANT, STATE_QOS)

    def send(self, positions, step, source="test"):
        self.targets.publish(PDTargets(state_step=step, source=source, positions=list(positions)))

    def grant(self, step, skill="test"):
        self.grants.publish(StepGrant(step=step, skill=skill))


@pytest.fixture
def graph():
    graph = InProcessGraph()
    yield graph
    graph.close()


def make_sim(graph, **overrides):
    config = SimConfig(**overrides)
    sim = graph.add(SimNode(config, set(overrides), context=graph.context))
    probe = graph.add(Probe(graph.context))
    assert wait_until(lambda: probe.targets.get_subscription_count() > 0 and probe.scenes, 5.0)
    return sim, probe


def test_lockstep_steps_once_per_answering_target(graph):
    sim, probe = make_sim(graph, mode="lockstep", lockstep_timeout=5.0)
    assert sim.sim.step_count == 0
    for expected_step in range(1, 6):
        probe.send(np.zeros(NUM_DOF), sim.sim.step_count)
        assert wait_until(lambda: sim.sim.step_count == expected_step, 3.0)
    assert wait_until(lambda: probe.states and probe.states[-1].step == 5, 3.0)
    assert math.isclose(probe.states[-1].header.stamp.nanosec * 1e-9, 5 / 30, abs_tol=1e-6)


def test_lockstep_rejects_stale_nan_and_wrong_size_targets(graph):
    sim, probe = make_sim(graph, mode="lockstep", lockstep_timeout=5.0)
    probe.send(np.zeros(NUM_DOF), 7)  # answers a state that was never published
    assert wait_until(lambda: sim.rejected == 1, 3.0)
    assert "stale" in sim.last_rejection
    bad = np.zeros(NUM_DOF)
    bad[3] = np.nan
    probe.send(bad, 0)
    assert wait_until(lambda: sim.rejected == 2, 3.0)
    assert "finite" in sim.last_rejection or "nan" in sim.last_rejection.lower()
    probe.send(np.zeros(NUM_DOF - 1), 0)
    assert wait_until(lambda: sim.rejected == 3, 3.0)
    assert str(NUM_DOF) in sim.last_rejection
    assert sim.sim.step_count == 0 and sim.accepted == 0
    assert wait_until(lambda: any(s.last_rejection == sim.last_rejection for s in probe.statuses), 3.0)


def test_gated_lockstep_steps_only_on_a_grant_with_the_granted_skills_targets(graph):
    sim, probe = make_sim(graph, mode="lockstep", gated=True, lockstep_timeout=5.0)
    assert wait_until(lambda: probe.grants.get_subscription_count() > 0, 5.0)
    reset_pose = sim.sim.pd_targets
    probe.send(np.full(NUM_DOF, 0.1), 0, source="sit")
    assert wait_until(lambda: sim.accepted == 1, 3.0)
    assert not wait_until(lambda: sim.sim.step_count > 0, 0.5), "targets alone must not step a gated simulator"
    probe.grant(4, "sit")  # not the current step: ignored
    assert not wait_until(lambda: sim.sim.step_count > 0, 0.3)
    probe.grant(0, "sit")  # first grant after the start: one step holding the reset pose
    assert wait_until(lambda: sim.sim.step_count == 1, 3.0)
    np.testing.assert_allclose(sim.sim.pd_targets, reset_pose)
    probe.grant(1, "sit")
    probe.send(np.full(NUM_DOF, -0.1), 1, source="stand")  # not the granted skill
    assert not wait_until(lambda: sim.sim.step_count > 1, 0.5)
    probe.send(np.full(NUM_DOF, 0.1), 1, source="sit")
    assert wait_until(lambda: sim.sim.step_count == 2, 3.0)
    np.testing.assert_allclose(sim.sim.pd_targets, np.clip(0.1, None, DOF_RANGE_HIGH))
    probe.send(np.full(NUM_DOF, 0.2), 2, source="sit")  # an answer before the grant is kept for it
    assert wait_until(lambda: sim.accepted == 4, 3.0)
    probe.grant(2, "sit")
    assert wait_until(lambda: sim.sim.step_count == 3, 3.0)
    probe.grant(3, "stand")  # another skill: one step holding sit's last targets
    assert wait_until(lambda: sim.sim.step_count == 4, 3.0)
    np.testing.assert_allclose(sim.sim.pd_targets, np.clip(0.2, None, DOF_RANGE_HIGH))
    assert wait_until(lambda: any(s.gated and "grant" in s.message for s in probe.statuses), 3.0)


def test_gated_lockstep_holds_after_the_time_out_and_starts_over_after_a_reset(graph):
    sim, probe = make_sim(graph, mode="lockstep", gated=True, lockstep_timeout=0.3)
    assert wait_until(lambda: probe.grants.get_subscription_count() > 0, 5.0)
    probe.grant(0, "sit")
    assert wait_until(lambda: sim.sim.step_count == 1, 3.0)
    probe.grant(1, "sit")  # sit never answers: the watchdog steps once, holding
    deadline = time.monotonic() + 1.5
    while sim.sim.step_count < 2 and time.monotonic() < deadline:
        time.sleep(0.1)  # the scheduler repeats its grant while it waits: that must not delay the watchdog
        probe.grant(1, "sit")
    assert sim.sim.step_count == 2
    assert not wait_until(lambda: sim.sim.step_count > 2, 0.8), "one held step per grant"
    probe.send(np.full(NUM_DOF, 0.1), 2, source="sit")
    assert probe.states[-1].resets == 0
    assert call_service(probe, probe.reset, ResetSim.Request(to_scene_start=True)).success
    assert sim.sim.step_count == 0
    assert wait_until(lambda: probe.states[-1].step == 0 and probe.states[-1].resets == 1, 3.0)
    probe.grant(0, "sit")  # the answer from before the reset is gone: a held step
    assert wait_until(lambda: sim.sim.step_count == 1, 3.0)
    np.testing.assert_allclose(sim.sim.pd_targets, sim.compiled.start_qpos[7:].clip(None, DOF_RANGE_HIGH),
                               atol=1e-12)


def test_a_divergence_reset_starts_the_gate_over(graph):
    sim, probe = make_sim(graph, mode="lockstep", gated=True, lockstep_timeout=5.0)
    assert wait_until(lambda: probe.grants.get_subscription_count() > 0, 5.0)
    probe.grant(0, "sit")
    assert wait_until(lambda: sim.sim.step_count == 1, 3.0)
    sim.sim.data.qvel[4] = np.nan  # the gated simulator stands still until the next grant
    probe.send(np.full(NUM_DOF, 0.1), 1, source="sit")
    probe.grant(1, "sit")  # this step diverges: reset to the scene start, a new timeline
    assert wait_until(lambda: probe.states and probe.states[-1].resets == 1, 3.0)
    assert sim.sim.step_count == 0 and sim.gate.hold_next
    probe.send(np.full(NUM_DOF, 0.2), 0, source="sit")
    assert wait_until(lambda: sim.accepted == 2, 3.0)
    probe.grant(0, "sit")  # the first step of the new timeline holds the reset pose
    assert wait_until(lambda: sim.sim.step_count == 1, 3.0)
    np.testing.assert_allclose(sim.sim.pd_targets, sim.compiled.start_qpos[7:].clip(None, DOF_RANGE_HIGH),
                               atol=1e-12)


def test_a_paused_gated_simulator_takes_a_granted_step_when_it_resumes(graph):
    sim, probe = make_sim(graph, mode="lockstep", gated=True, start_paused=True, lockstep_timeout=5.0)
    assert wait_until(lambda: probe.grants.get_subscription_count() > 0, 5.0)
    probe.grant(0, "sit")
    assert not wait_until(lambda: sim.sim.step_count > 0, 0.5)
    assert call_service(probe, probe.pause, SetBool.Request(data=False)).success
    assert wait_until(lambda: sim.sim.step_count == 1, 3.0)


def test_gated_needs_lockstep(graph):
    with pytest.raises(ValueError, match="lockstep"):
        SimNode(SimConfig(mode="realtime", gated=True), {"mode", "gated"}, context=graph.context)


def test_targets_are_clamped_to_joint_ranges(graph):
    sim, probe = make_sim(graph, mode="lockstep", lockstep_timeout=5.0)
    probe.send(np.full(NUM_DOF, 100.0), 0)
    assert wait_until(lambda: sim.accepted == 1, 3.0)
    np.testing.assert_allclose(sim.sim.pd_targets, DOF_RANGE_HIGH)


def test_realtime_holds_and_reports_when_targets_stop(graph):
    sim, probe = make_sim(graph, mode="realtime", target_timeout=0.1)
    assert wait_until(lambda: sim.sim.step_count >= 3, 3.0)
    probe.send(np.zeros(NUM_DOF), 0)
    assert wait_until(lambda: any(s.state == SimStatus.STATE_RUNNING for s in probe.statuses), 3.0)
    assert wait_until(lambda: probe.statuses[-1].state == SimStatus.STATE_HOLDING, 3.0)
    assert "no valid PD target" in probe.statuses[-1].message


def test_pause_step_and_reset_services(graph):
    sim, probe = make_sim(graph, mode="realtime")
    assert call_service(probe, probe.pause, SetBool.Request(data=True)).success
    paused_at = sim.sim.step_count
    response = call_service(probe, probe.step, StepSim.Request(steps=4))
    assert response.success and response.step == paused_at + 4
    assert not call_service(probe, probe.step, StepSim.Request(steps=0)).success
    start = sim.compiled.start_qpos.copy()
    given = start.copy()
    given[0] += 0.5
    assert call_service(probe, probe.reset, ResetSim.Request(to_scene_start=False, qpos=given.tolist())).success
    assert sim.sim.step_count == 0 and math.isclose(sim.sim.state().root_pos[0], given[0])
    refused = call_service(probe, probe.reset, ResetSim.Request(to_scene_start=False, qpos=[0.0] * 3))
    assert not refused.success and "qpos" in refused.message
    assert call_service(probe, probe.reset, ResetSim.Request(to_scene_start=True)).success
    np.testing.assert_allclose(sim.sim.state().root_pos, start[:3])


def test_scene_description_is_latched_for_late_subscribers(graph):
    sim, probe = make_sim(graph, mode="lockstep", lockstep_timeout=5.0)
    late = graph.add(Probe(graph.context))
    assert wait_until(lambda: late.scenes, 3.0)
    scene = late.scenes[0]
    assert scene.name == sim.compiled.scene.name
    assert {o.name for o in scene.objects} == set(sim.compiled.objects)
