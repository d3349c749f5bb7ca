"""The `plan` command's side of an instruction: send it to the scheduler as an ExecuteInstruction
goal, print the feedback, and turn the result into per-step rows.

Spun by the caller's EpisodeMonitor (single thread, no executor threads). Wall-clock time-outs.
A step result that never ran is marked by the scheduler with success False, error_code 0 and a
reason "not run: ...".

A service response can be lost when the server has not yet matched the client's response reader
(the server then warns "failed to send response (timeout)" and goes on). The client therefore
follows its goal on the action's status topic too: a goal listed there was accepted even if the
goal response never came, and a result request is repeated once the status says the goal ended.
"""

from __future__ import annotations

import math
import sys
import time
import uuid
from dataclasses import dataclass

from action_msgs.msg import GoalStatus, GoalStatusArray
from interscene_msgs.action import ExecuteInstruction
from interscene_msgs.msg import Instruction, PlanStepResult, SchedulerStatus
from rclpy.action import ActionClient
from rclpy.action.client import ClientGoalHandle
from rclpy.qos import qos_profile_action_status_default
from unique_identifier_msgs.msg import UUID

from interscene_core import graph_names as names
from interscene_core.scheduling import codes, error_name

from .episode_monitor import EpisodeMonitor


@dataclass
class StepResult:
    """One executed step as the plan command reports it."""

    action: str
    target_text: str
    success: bool
    duration_s: float
    error_code: int
    reason: str
    final_error: float

    @property
    def not_run(self) -> bool:
        """Never reached, or skipped: the runner's "not run" results (code 0). A follow interrupted
        because the character sat back down also has code 0, but it ran."""
        return not self.success and self.error_code == codes.NONE and self.reason.startswith("not run")

    @classmethod
    def from_msg(cls, msg: PlanStepResult) -> "StepResult":
        step = msg.step
        if step.target:
            target = step.target
        elif step.waypoints:
            target = f"({step.waypoints[-1].x:.2f}, {step.waypoints[-1].y:.2f})"
        elif step.duration:
            target = f"{step.duration:g} s"
        else:
            target = "-"
        return cls(step.action, target, bool(msg.success), float(msg.duration), int(msg.error_code), msg.reason,
                   float(msg.final_error))

    def to_json(self) -> dict:
        error = None if math.isnan(self.final_error) else round(self.final_error, 4)
        return {"action": self.action, "target": self.target_text, "success": self.success,
                "not_run": self.not_run, "duration_s": round(self.duration_s, 3), "error_code": self.error_code,
                "error_name": error_name(self.error_code), "final_error_m": error, "reason": self.reason}


@dataclass
class InstructionOutcome:
    success: bool
    error_code: int
    error_msg: str
    steps: list[StepResult]


class FeedbackPrinter:
    """Prints one line per change of (state, step, reason) of the scheduler's feedback."""

    def __init__(self, stream=sys.stdout):
        self.stream, self.last = stream, None
        self.latest: SchedulerStatus | None = None

    def __call__(self, feedback_msg) -> None:
        status: SchedulerStatus = feedback_msg.feedback.status
        self.latest = status
        key = (status.state, status.step_index, status.reason)
        if key == self.last:
            return
        self.last = key
        code = f" [{error_name(status.error_code)}]" if status.error_code else ""
        print(f"  [{status.step_index + 1}/{status.step_count}] {status.state:<10} {status.active_skill or '-':<8} "
              f"{status.reason}{code}", file=self.stream, flush=True)


TERMINAL_STATUSES = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_CANCELED, GoalStatus.STATUS_ABORTED)


class InstructionClient:
    """An ExecuteInstruction client on the monitor's node."""

    def __init__(self, monitor: EpisodeMonitor, result_retry_s: float = 3.0):
        self.monitor = monitor
        self.client = ActionClient(monitor, ExecuteInstruction, names.EXECUTE_INSTRUCTION)
        self.goal_handle = None
        self.result_futures = []
        self.printer = FeedbackPrinter()
        self.result_retry_s = result_retry_s
        self.goal_statuses: dict[bytes, GoalStatus] = {}
        self.lost_responses = 0
        self._status_sub = monitor.create_subscription(
            GoalStatusArray, f"{names.EXECUTE_INSTRUCTION}/_action/status", self._on_status,
            qos_profile_action_status_default)

    def _on_status(self, msg: GoalStatusArray) -> None:
        for status in msg.status_list:
            self.goal_statuses[bytes(status.goal_info.goal_id.uuid)] = status

    def wait_for_server(self, timeout_s: float) -> bool:
        return self.monitor.spin_until(self.client.server_is_ready, timeout_s)

    def send(self, instruction: Instruction, timeout_s: float = 10.0) -> str:
        """Send the goal; "" once accepted, else the reason."""
        goal_id = UUID(uuid=list(uuid.uuid4().bytes))
        key = bytes(goal_id.uuid)
        future = self.client.send_goal_async(ExecuteInstruction.Goal(instruction=instruction),
                                             feedback_callback=self.printer, goal_uuid=goal_id)
        if not self.monitor.spin_until(lambda: future.done() or key in self.goal_statuses, timeout_s):
            return f"the scheduler did not answer the goal request within {timeout_s:g} s"
        if future.done():
            self.goal_handle = future.result()
        else:
            status = self.goal_statuses[key]
            self.lost_responses += 1
            self.monitor.get_logger().warning("the goal response was lost; following the goal by its status")
            response = ExecuteInstruction.Impl.SendGoalService.Response(accepted=True, stamp=status.goal_info.stamp)
            self.goal_handle = ClientGoalHandle(self.client, goal_id, response)
        if not self.goal_handle.accepted:
            return "the scheduler rejected the goal"
        self.result_futures = [self.goal_handle.get_result_async()]
        return ""

    def _wait_done(self, timeout_s: float) -> bool:
        """Spin until a result arrived; ask again each ``result_retry_s`` after the goal's status ended."""
        deadline = time.monotonic() + timeout_s
        ended_at = None
        while not self.done():
            now = time.monotonic()
            if now >= deadline:
                return False
            if ended_at is None and self._ended():
                ended_at = now
            if ended_at is not None and now - ended_at >= self.result_retry_s:
                self.lost_responses += 1
                self.monitor.get_logger().warning("the goal ended but its result did not arrive; asking again")
                self.result_futures.append(self.goal_handle.get_result_async())
                ended_at = now
            self.monitor.spin_until(self.done, min(0.2, deadline - now))
        return True

    def _ended(self) -> bool:
        """Whether the goal's status says it ended (succeeded, canceled or aborted)."""
        status = self.goal_statuses.get(bytes(self.goal_handle.goal_id.uuid)) if self.goal_handle else None
        return status is not None and status.status in TERMINAL_STATUSES

    def done(self) -> bool:
        return any(future.done() for future in self.result_futures)

    def cancel(self, timeout_s: float = 5.0) -> None:
        if self.goal_handle is not None and not self.done():
            future = self.goal_handle.cancel_goal_async()
            self.monitor.spin_until(future.done, timeout_s)

    def destroy(self) -> None:
        """Destroy the action client (before the monitor's node: it would keep the node alive)."""
        self.client.destroy()

    def wait_result(self, timeout_s: float) -> InstructionOutcome:
        """The result (cancelling the goal if it does not finish within ``timeout_s`` wall s)."""
        if not self._wait_done(timeout_s):
            self.cancel()
            self.monitor.spin_until(self.done, 10.0)
            if not self.done():
                return InstructionOutcome(False, codes.UNKNOWN, f"no result within {timeout_s:g} s", [])
        result = next(future for future in self.result_futures if future.done()).result().result
        return InstructionOutcome(bool(result.success), int(result.error_code), result.error_msg,
                                  [StepResult.from_msg(r) for r in result.step_results])
