"""Policy switching through the lifecycle services of the policy nodes (one node per skill).

Node ``interscene_policy_<skill>`` offers ``/<node>/get_state`` and ``/<node>/change_state``
(lifecycle_msgs). Exactly one skill is active at a time: :meth:`SkillSwitcher.engage` configures
the step's skill if needed, deactivates every other active skill, then (after the caller published
the goal) activates it. Between the two the simulator holds the last valid pose. All calls are
async (awaited in the scheduler's coroutine); every failure comes back as a reason string.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Callable

from lifecycle_msgs.msg import Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.node import Node

from interscene_core.graph_names import policy_node_name

from .async_tools import call, wait_until

_TRANSITION_IDS = {"configure": Transition.TRANSITION_CONFIGURE, "activate": Transition.TRANSITION_ACTIVATE,
                   "deactivate": Transition.TRANSITION_DEACTIVATE}
_AFTER = {"configure": "inactive", "activate": "active", "deactivate": "inactive"}


@dataclass(frozen=True)
class SwitchTimeouts:
    """Wall-clock s."""

    discovery_s: float = 3.0     # a node's services must appear within this
    query_s: float = 2.0         # get_state / activate / deactivate answers
    configure_s: float = 15.0    # configure loads and checks a checkpoint


class _PolicyClients:
    def __init__(self, node: Node, skill: str):
        self.name = policy_node_name(skill)
        self.get_state = node.create_client(GetState, f"/{self.name}/get_state")
        self.change_state = node.create_client(ChangeState, f"/{self.name}/change_state")


class SkillSwitcher:
    """Lifecycle clients for every skill; ``states`` caches each node's last known state label."""

    def __init__(self, node: Node, timeouts: SwitchTimeouts = SwitchTimeouts()):
        self.node, self.timeouts = node, timeouts
        self.clients: dict[str, _PolicyClients] = {}
        self.states: dict[str, str] = {}
        self.active_skill = ""

    def _clients(self, skill: str) -> _PolicyClients:
        if skill not in self.clients:
            self.clients[skill] = _PolicyClients(self.node, skill)
        return self.clients[skill]

    def node_name(self, skill: str) -> str:
        return policy_node_name(skill)

    async def query(self, skill: str, timeout_s: float | None = None,
                    stop: Callable[[], bool] = lambda: False) -> str | None:
        """The node's lifecycle state label ("unconfigured", "inactive", "active", ...), None if it
        does not answer within ``timeout_s`` (or its service is unknown)."""
        clients = self._clients(skill)
        if not clients.get_state.service_is_ready():
            return None
        timeout_s = timeout_s or self.timeouts.query_s
        answer = await call(clients.get_state, GetState.Request(), timeout_s, stop, resend_s=timeout_s / 3)
        if answer is None:
            self.states.pop(skill, None)
            return None
        self.states[skill] = answer.current_state.label
        return answer.current_state.label

    async def transition(self, skill: str, name: str, stop: Callable[[], bool] = lambda: False) -> str:
        """Run one lifecycle transition; "" on success, else the reason."""
        clients = self._clients(skill)
        timeout = self.timeouts.configure_s if name == "configure" else self.timeouts.query_s
        request = ChangeState.Request()
        request.transition.id = _TRANSITION_IDS[name]
        answer = await call(clients.change_state, request, timeout, stop)
        if answer is None:
            if await self.query(skill, stop=stop) == _AFTER[name]:
                self.node.get_logger().warning(f"{clients.name}: the answer to {name} was lost; its state shows "
                                               f"the transition done")
                return ""
            self.states.pop(skill, None)
            return f"{clients.name} did not answer the {name} request within {timeout:g} s"
        if not answer.success:
            await self.query(skill, stop=stop)
            hint = " (no checkpoint, or one that does not fit this build: its log lists why)" \
                if name == "configure" else ""
            return f"{clients.name} refused to {name}{hint}"
        self.states[skill] = _AFTER[name]
        return ""

    async def ensure_configured(self, skill: str, stop: Callable[[], bool] = lambda: False) -> str:
        """Make the skill's node at least inactive; "" on success, else why it is unavailable."""
        clients = self._clients(skill)
        found = await wait_until(clients.get_state.service_is_ready, self.timeouts.discovery_s, stop)
        if not found:
            return (f"no policy node for skill '{skill}' is running ({clients.name}: service "
                    f"/{clients.name}/get_state not found within {self.timeouts.discovery_s:g} s)")
        state = await self.query(skill, stop=stop)
        if state is None:
            return f"{clients.name} does not answer /{clients.name}/get_state"
        if state == "unconfigured":
            return await self.transition(skill, "configure", stop)
        if state not in ("inactive", "active"):
            return f"{clients.name} is {state}"
        return ""

    async def deactivate_others(self, keep: str, stop: Callable[[], bool] = lambda: False) -> None:
        """Deactivate every other skill known to be active (a node that does not answer is forgotten)."""
        for skill in [s for s, label in self.states.items() if label == "active" and s != keep]:
            reason = await self.transition(skill, "deactivate", stop)
            if reason:
                self.node.get_logger().warning(reason)
        if self.active_skill != keep:
            self.active_skill = ""

    async def activate(self, skill: str, stop: Callable[[], bool] = lambda: False) -> str:
        reason = "" if self.states.get(skill) == "active" else await self.transition(skill, "activate", stop)
        self.active_skill = "" if reason else skill
        return reason

    async def refresh(self, skills, stop: Callable[[], bool] = lambda: False) -> None:
        """Learn the states of the nodes of ``skills`` that are reachable (e.g. an autostarted one)."""
        for skill in skills:
            await self.query(skill, timeout_s=1.0, stop=stop)
        active = [s for s, label in self.states.items() if label == "active"]
        self.active_skill = active[0] if len(active) == 1 else ""

    async def wait_for_restart(self, skill: str, timeout_s: float,
                               stop: Callable[[], bool] = lambda: False) -> str | None:
        """After the skill's node stopped answering: poll get_state until a node answers (its state
        label) or ``timeout_s`` passes (None)."""

        deadline = time.monotonic() + timeout_s
        self.states.pop(skill, None)
        if self.active_skill == skill:
            self.active_skill = ""
        while time.monotonic() < deadline and not stop():
            if not await wait_until(self._clients(skill).get_state.service_is_ready,
                                    min(1.0, max(0.0, deadline - time.monotonic())), stop):
                continue
            label = await self.query(skill, timeout_s=min(1.0, max(0.1, deadline - time.monotonic())), stop=stop)
            if label is not None:
                return label
        return None
