"""The plan command's ExecuteInstruction client against an in-process action server: the normal
round trip, a rejected goal, no server, and lost goal/result responses (the DDS race where the
server has not yet matched the client's response reader: the response is dropped, the goal runs)."""

from __future__ import annotations

import pytest

from graph_harness import InProcessGraph, rclpy  # noqa: F401 (skips without ROS)

from interscene_msgs.action import ExecuteInstruction  # noqa: E402
from interscene_msgs.msg import Instruction, InstructionStep, PlanStepResult  # noqa: E402
from rclpy.action import ActionServer, GoalResponse  # noqa: E402
from rclpy.node import Node  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_scheduler.episode_monitor import EpisodeMonitor  # noqa: E402
from interscene_scheduler.step_runner import InstructionClient  # noqa: E402

pytestmark = [pytest.mark.ros]


class FakeScheduler(Node):
    """Accepts (or rejects) every goal, sends one feedback and succeeds with one step result."""

    def __init__(self, context, accept: bool = True):
        super().__init__("fake_scheduler", context=context)
        self.accept, self.goals = accept, 0
        self.server = ActionServer(self, ExecuteInstruction, names.EXECUTE_INSTRUCTION, self._execute,
                                   goal_callback=self._on_goal)

    def destroy_node(self):
        self.server.destroy()  # the node does not destroy it; a latched status would outlive the test
        super().destroy_node()

    def _on_goal(self, goal) -> GoalResponse:
        self.goals += 1
        return GoalResponse.ACCEPT if self.accept else GoalResponse.REJECT

    def _execute(self, goal_handle):
        feedback = ExecuteInstruction.Feedback()
        feedback.status.state = "executing"
        feedback.status.step_count = 1
        goal_handle.publish_feedback(feedback)
        goal_handle.succeed()
        step = PlanStepResult(step=goal_handle.request.instruction.steps[0], success=True, duration=2.0,
                              final_error=0.05)
        return ExecuteInstruction.Result(success=True, step_results=[step])


@pytest.fixture
def graph():
    graph = InProcessGraph()
    yield graph
    graph.close()


def make_client(graph, result_retry_s: float = 0.5):
    monitor = EpisodeMonitor(context=graph.context)
    return InstructionClient(monitor, result_retry_s=result_retry_s)


def close(client: InstructionClient) -> None:
    client.destroy()
    client.monitor.close()


def instruction() -> Instruction:
    return Instruction(steps=[InstructionStep(action="stand", duration=2.0)])


def drop_goal_responses(client: InstructionClient) -> None:
    """Make the action client forget each goal request as soon as it is sent, so the server's
    response is ignored as if it never arrived."""
    send = client.client.send_goal_async

    def send_and_forget(*args, **kwargs):
        future = send(*args, **kwargs)
        client.client._goal_sequence_number_to_goal_id.clear()
        return future

    client.client.send_goal_async = send_and_forget


def test_goal_round_trip_gives_the_step_results(graph):
    server = graph.add(FakeScheduler(graph.context))
    client = make_client(graph)
    assert client.wait_for_server(10.0)
    assert client.send(instruction()) == ""
    outcome = client.wait_result(10.0)
    assert outcome.success and len(outcome.steps) == 1
    assert outcome.steps[0].action == "stand" and outcome.steps[0].target_text == "2 s"
    assert client.lost_responses == 0 and server.goals == 1
    close(client)


def test_rejected_goal_is_reported(graph):
    graph.add(FakeScheduler(graph.context, accept=False))
    client = make_client(graph)
    assert client.wait_for_server(10.0)
    assert client.send(instruction()) == "the scheduler rejected the goal"
    close(client)


def test_no_server_times_out_with_the_reason(graph):
    client = make_client(graph)
    assert client.send(instruction(), timeout_s=0.5) == \
        "the scheduler did not answer the goal request within 0.5 s"
    close(client)


def test_a_lost_goal_response_is_recovered_from_the_goal_status(graph):
    server = graph.add(FakeScheduler(graph.context))
    client = make_client(graph)
    assert client.wait_for_server(10.0)
    drop_goal_responses(client)
    assert client.send(instruction(), timeout_s=10.0) == ""
    outcome = client.wait_result(10.0)
    assert outcome.success and outcome.steps[0].final_error == pytest.approx(0.05)
    assert client.lost_responses == 1 and server.goals == 1  # followed, not sent again
    assert client.printer.latest is not None  # feedback of the goal still reached the printer
    close(client)


def test_a_lost_result_response_is_asked_for_again_after_the_goal_ended(graph):
    graph.add(FakeScheduler(graph.context))
    client = make_client(graph, result_retry_s=0.3)
    assert client.wait_for_server(10.0)
    assert client.send(instruction()) == ""
    client.client._pending_result_requests.clear()  # the first result response will be ignored
    outcome = client.wait_result(10.0)
    assert outcome.success and len(outcome.steps) == 1
    assert client.lost_responses >= 1
    close(client)
