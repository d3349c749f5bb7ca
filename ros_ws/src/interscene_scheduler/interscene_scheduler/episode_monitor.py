"""An in-process node that watches an episode: latest character state and simulator status.

Spun by the caller (`spin_until`) from a single thread; no executor threads.
"""

from __future__ import annotations

import time

from interscene_msgs.msg import CharacterState as CharacterStateMsg
from interscene_msgs.msg import SchedulerStatus, SimStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from std_srvs.srv import SetBool

from interscene_core import graph_names as names
from interscene_core.state import CharacterState
from interscene_sim.conversions import msg_to_state
from interscene_sim.ros_common import STATE_QOS


class EpisodeMonitor(Node):
    def __init__(self, context=None):
        super().__init__("interscene_episode_monitor", context=context)
        self.state: CharacterState | None = None
        self.states_received = 0
        self.state_resets = -1
        self.sim_status: SimStatus | None = None
        self.scheduler_status: SchedulerStatus | None = None
        self.create_subscription(CharacterStateMsg, names.CHARACTER_STATE, self._on_state, STATE_QOS)
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_status, STATE_QOS)
        self.create_subscription(SchedulerStatus, names.SCHEDULER_STATUS, self._on_scheduler_status, STATE_QOS)
        self.pause_client = self.create_client(SetBool, names.SIM_PAUSE)
        self.executor_ = SingleThreadedExecutor(context=context)
        self.executor_.add_node(self)

    def _on_state(self, msg: CharacterStateMsg) -> None:
        self.state = msg_to_state(msg)
        self.state_resets = int(msg.resets)
        self.states_received += 1

    def _on_status(self, msg: SimStatus) -> None:
        self.sim_status = msg

    def _on_scheduler_status(self, msg: SchedulerStatus) -> None:
        self.scheduler_status = msg

    def scheduler_saw_reset(self, resets_before: int, timeout_s: float = 2.0) -> bool:
        """After a simulator reset: wait until this monitor has the reset state (its ``resets``
        above ``resets_before``) and a scheduler status says the scheduler has taken in that
        state too (its ``sim_resets``); False after ``timeout_s``."""
        def seen() -> bool:
            status = self.scheduler_status
            return (self.state_resets > resets_before and status is not None
                    and status.sim_resets >= self.state_resets)
        return self.spin_until(seen, timeout_s)

    def spin_until(self, predicate, timeout_s: float) -> bool:
        """Process callbacks until `predicate()` is true or `timeout_s` of wall time passed."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor_.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def graph_matched(self, state_subscribers: int, target_publishers: int, stream_subscribers: int = 1) -> bool:
        """Whether the simulator reports at least these matched endpoints (DDS matching, not just
        discovery): subscriptions on its character state (and on every other per-step stream) and
        publishers of PD targets."""
        status = self.sim_status
        return (status is not None and status.state_subscribers >= state_subscribers
                and status.stream_subscribers >= stream_subscribers
                and status.target_publishers >= target_publishers)

    def pause_and_read(self, timeout_s: float = 2.0) -> tuple[str, CharacterState | None]:
        """Pause the simulator; (problem or "", the state of the step it stopped at). The pause
        publishes a fresh status naming that step; the newest state seen is returned if it has not
        arrived within ``timeout_s``."""
        self.sim_status = None
        problem = self.set_paused(True)

        def caught_up() -> bool:
            status = self.sim_status
            return (status is not None and status.state == SimStatus.STATE_PAUSED and self.state is not None
                    and self.state.step == status.step)
        if not problem:
            self.spin_until(caught_up, timeout_s)
        return problem, self.state

    def set_paused(self, paused: bool, timeout_s: float = 10.0) -> str:
        """Pause or resume the simulator; "" on success, else the reason."""
        if not self.pause_client.wait_for_service(timeout_sec=timeout_s):
            return f"the pause service {names.SIM_PAUSE} is not available"
        answer = self.call(self.pause_client, SetBool.Request(data=paused), timeout_s)
        if answer is None:
            return "the pause service did not answer"
        return "" if answer.success else answer.message

    def call(self, client, request, timeout_s: float, resend_s: float = 2.0):
        """The response to an idempotent ``request``, or None after ``timeout_s`` wall s. An unanswered
        request is sent again every ``resend_s`` (a response is lost when the server has not yet
        matched this client's response reader)."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            future = client.call_async(request)
            if self.spin_until(future.done, min(resend_s, deadline - time.monotonic())):
                return future.result()
            client.remove_pending_request(future)
        return None

    def close(self) -> None:
        self.executor_.shutdown()
        self.destroy_node()
