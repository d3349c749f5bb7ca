"""An in-process node that watches an episode: latest character state and simulator status.

Spun by the caller (`spin_until`) from a single thread; no executor threads.
"""

from __future__ import annotations

import time

from interscene_msgs.msg import CharacterState as CharacterStateMsg
from interscene_msgs.msg import SimStatus
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from interscene_core import graph_names as names
from interscene_core.state import CharacterState
from interscene_sim.conversions import msg_to_state
from interscene_sim.ros_common import STATE_QOS


class EpisodeMonitor(Node):
    def __init__(self, context=None):
        super().__init__("interscene_episode_monitor", context=context)
        self.state: CharacterState | None = None
        self.states_received = 0
        self.sim_status: SimStatus | None = None
        self.create_subscription(CharacterStateMsg, names.CHARACTER_STATE, self._on_state, STATE_QOS)
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_status, STATE_QOS)
        self.executor_ = SingleThreadedExecutor(context=context)
        self.executor_.add_node(self)

    def _on_state(self, msg: CharacterStateMsg) -> None:
        self.state = msg_to_state(msg)
        self.states_received += 1

    def _on_status(self, msg: SimStatus) -> None:
        self.sim_status = msg

    def spin_until(self, predicate, timeout_s: float) -> bool:
        """Process callbacks until `predicate()` is true or `timeout_s` of wall time passed."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if predicate():
                return True
            self.executor_.spin_once(timeout_sec=0.05)
        return bool(predicate())

    def close(self) -> None:
        self.executor_.shutdown()
        self.destroy_node()
