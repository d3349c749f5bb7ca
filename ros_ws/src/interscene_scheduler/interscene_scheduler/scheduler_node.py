"""`ros2 run interscene_scheduler scheduler`: the rule-based action scheduler node.

Instructions arrive on INSTRUCTION (interscene_msgs/Instruction) or as ExecuteInstruction action
goals (feedback = SchedulerStatus, cancel, coded errors). One instruction runs at a time:

* a topic instruction that arrives while another runs is **queued** (FIFO, ``queue_size``; when the
  queue is full it is dropped with BUSY on the status topic);
* an action goal that arrives while another instruction runs is **refused with BUSY** (accepted,
  then aborted at once with error_code BUSY and the running instruction's id in error_msg), so an
  action client always learns why; cancel the running goal first.

Each instruction is expanded (interscene_core.scheduling) and executed by instruction_runner:
follow steps planned through PlanPath (async client), policies switched through their lifecycle
services, goals on POLICY_GOAL, the rules of scheduling.machine on every CharacterState. Status
on SCHEDULER_STATUS on every change and at ``status_rate`` Hz; every failure carries a code and a
reason. After an instruction the skill of its last step stays active (the character keeps sitting
or standing). When the scheduler starts, and after a simulator reset while no instruction runs, the
character is where the simulated scene starts it: standing, or seated / lying on the object the
simulator's SceneDescription names (start_on_object; the scheduler's own scene file until that
message arrives).

Single-threaded: callbacks and the instruction coroutine interleave on one executor; a 20 Hz timer
keeps it waking so that time-outs fire without traffic. The action server has its own reentrant
callback group so that goal and cancel requests are never held up.

With a gated lockstep simulator (its SimStatus says ``gated``) the scheduler grants every control
step of a running instruction (StepGrant on SIM_STEP_GRANT) once it has evaluated the state before
it, naming the step's skill; between instructions, and while it plans or switches policies, the
simulation stands still (`interscene_core.step_gate`).
"""

from __future__ import annotations

import collections
import dataclasses
import sys
import time

import numpy as np
from interscene_msgs.action import ExecuteInstruction
from interscene_msgs.msg import CharacterState as CharacterStateMsg
from interscene_msgs.msg import (Instruction, PDTargets, PolicyGoal, SceneDescription, SchedulerStatus, SimStatus,
                                 StepGrant)
from interscene_msgs.srv import PlanPath
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.node import Node

from interscene_core import graph_names as names
from interscene_policies.policy_node import POLICY_GOAL_QOS
from interscene_core.config import option
from interscene_core.scene import Scene, SceneError, load_scene, resolve_scene_file, with_start_on
from interscene_core.scheduling import Seat, StepRules, codes
from interscene_core.state import CharacterState
from interscene_sim.conversions import msg_to_state, sim_time_msg, time_msg_seconds
from interscene_sim.ros_common import (CHARACTER_STATE_QOS, LATCHED_QOS, STATE_QOS, apply_ros_parameters,
                                       run_scene_node)

from .async_tools import wait_until
from .instruction_messages import exec_step_to_msg
from .instruction_runner import InstructionRun, Outcome
from .skill_switcher import SkillSwitcher, SwitchTimeouts

WAKE_PERIOD_S = 0.05
PAUSED_STATUS_MAX_AGE_S = 2.0


@dataclasses.dataclass(frozen=True)
class SchedulerConfig:
    """Rule-based action scheduler of InterScene: instructions in, policies switched."""

    scene: str = option("", "scene (bundled name or YAML); empty: the one the simulator publishes")
    start_on: str = option("", "with --scene: the character starts on OBJECT[:sit|lie] (as the simulator's "
                               "--start-on); the simulator's scene message overrides it")
    planner: str = option("", "planner id of PlanPath requests (empty: the planner's default)")
    walk_speed: float = option(0.0, "m/s of planned paths (0: the planner's default)")
    success_radius: float = option(0.2, "m: root-target distance that counts as reached (sit, lie, getup)")
    arrival_radius: float = option(0.3, "m: root-path end xy distance at which a follow step has arrived")
    arrival_speed: float = option(0.3, "m/s: a follow step has arrived only with the root's horizontal speed "
                                       "under this (0: no bound), so the sit or lie after it starts near rest")
    drift_radius: float = option(0.6, "m from the timed path before a follow step is re-planned")
    policy_silence: float = option(0.5, "simulation s without PD targets from the active policy: lost")
    policy_start: float = option(8.0, "simulation s an activated policy may take to send its first PD target")
    policy_restart_timeout: float = option(20.0, "wall s to wait for a lost policy node to come back")
    max_recoveries: int = option(2, "falls recovered per instruction")
    max_retries: int = option(1, "stalled sits backed off from and tried again per instruction")
    max_getup_retries: int = option(2, "get-ups engaged again per instruction (after a time-out, or before a "
                                       "follow that would start with the character back on the seat)")
    tuck_before_getup: bool = option(True, "insert a tuck step (the knees bent to draw the feet back on a low "
                                           "seat) before each get-up from sitting, as the committed get-up policy "
                                           "was trained on tucked states (tuck-seated)")
    stall_seconds: float = option(8.0, "simulation s a sit may go without coming 5 cm closer to its target "
                                       "before it counts as stalled (and is retried while retries are left)")
    plan_timeout: float = option(10.0, "wall s for a PlanPath answer")
    sim_timeout: float = option(10.0, "wall s without character states (simulator not paused): failure")
    discovery_timeout: float = option(3.0, "wall s for a policy node's services to appear")
    queue_size: int = option(8, "topic instructions that may wait while one runs")
    status_rate: float = option(2.0, "Hz of the periodic SchedulerStatus")


class SchedulerNode(Node):
    def __init__(self, config: SchedulerConfig, explicit: set[str] = frozenset(), context=None):
        super().__init__(names.SCHEDULER_NODE, context=context)
        self.config = apply_ros_parameters(self, config, explicit)
        self.rules = StepRules(success_radius=self.config.success_radius,
                               arrival_radius=self.config.arrival_radius, arrival_speed=self.config.arrival_speed,
                               drift_radius=self.config.drift_radius,
                               policy_silence_s=self.config.policy_silence, policy_start_s=self.config.policy_start,
                               max_recoveries=self.config.max_recoveries, max_retries=self.config.max_retries,
                               max_getup_retries=self.config.max_getup_retries,
                               stall_s=self.config.stall_seconds, tuck_before_getup=self.config.tuck_before_getup)
        self.switcher = SkillSwitcher(self, SwitchTimeouts(discovery_s=self.config.discovery_timeout))
        self.scene: Scene | None = None
        self.scene_problem = ""
        if self.config.scene:
            self.scene = with_start_on(load_scene(resolve_scene_file(self.config.scene)), self.config.start_on)
        self._state: CharacterState | None = None
        self._state_count = 0
        self._sim_status: SimStatus | None = None
        self._sim_status_wall = 0.0
        self._target_times: dict[str, float] = {}
        self._goal_count = 0
        self._sim_resets = 0
        self._goal_ids: dict[str, int] = {}  # skill -> goal_id of the newest goal published for it
        self.current: InstructionRun | None = None
        self.last_run: InstructionRun | None = None
        self.queue: collections.deque[Instruction] = collections.deque()
        self.start_seat: Seat | None = _start_seat(self.scene)
        self.seat: Seat | None = self.start_seat
        self._instruction_count = 0
        self._last_status_wall = 0.0

        self.create_subscription(CharacterStateMsg, names.CHARACTER_STATE, self._on_state, CHARACTER_STATE_QOS)
        self.create_subscription(PDTargets, names.PD_TARGETS, self._on_targets, STATE_QOS)
        self.create_subscription(SimStatus, names.SIM_STATUS, self._on_sim_status, STATE_QOS)
        self.create_subscription(SceneDescription, names.SCENE, self._on_scene, LATCHED_QOS)
        self.create_subscription(Instruction, names.INSTRUCTION, self._on_instruction, STATE_QOS)
        self.pub_status = self.create_publisher(SchedulerStatus, names.SCHEDULER_STATUS, STATE_QOS)
        self.pub_goal = self.create_publisher(PolicyGoal, names.POLICY_GOAL, POLICY_GOAL_QOS)
        self.pub_grant = self.create_publisher(StepGrant, names.SIM_STEP_GRANT, STATE_QOS)
        self.plan_client = self.create_client(PlanPath, names.PLAN_PATH)
        self.action_server = ActionServer(
            self, ExecuteInstruction, names.EXECUTE_INSTRUCTION, execute_callback=self._execute_goal,
            goal_callback=lambda goal: GoalResponse.ACCEPT, cancel_callback=self._on_cancel,
            callback_group=ReentrantCallbackGroup())
        self.create_timer(WAKE_PERIOD_S, self._on_wake)
        self.get_logger().info("scheduler ready: instructions on "
                               f"{names.INSTRUCTION} (queued) and {names.EXECUTE_INSTRUCTION} (BUSY while one runs)")

    # --- inputs ---------------------------------------------------------------------------------
    def _on_state(self, msg: CharacterStateMsg) -> None:
        state = msg_to_state(msg)
        reset = self._state is not None and (state.step < self._state.step or state.time < self._state.time
                                             or msg.resets != self._sim_resets)
        self._state, self._sim_resets = state, int(msg.resets)
        self._state_count += 1
        if reset:
            self._on_sim_reset()
            if self.current is None:
                self.publish_status()  # its sim_resets tells an evaluation the reset was taken in

    def _on_sim_reset(self) -> None:
        """The simulation was reset (time went back): PD-target stamps of the old timeline no longer
        say anything about the policies, and a reset while no instruction runs puts the character
        on its feet as far as the scheduler knows (as at start-up): the next instruction is expanded
        for a standing character."""
        self._target_times.clear()
        if self.current is None and self.seat != self.start_seat:
            self.get_logger().info(f"simulation reset while idle: the character is back at the scene start "
                                   f"({_seat_text(self.start_seat)}; it was {_seat_text(self.seat)})")
            self.seat = self.start_seat

    def _on_targets(self, msg: PDTargets) -> None:
        positions = np.asarray(msg.positions, dtype=float)
        if positions.shape == (28,) and np.all(np.isfinite(positions)):
            self._target_times[msg.source] = time_msg_seconds(msg.header.stamp)

    def _on_sim_status(self, msg: SimStatus) -> None:
        self._sim_status, self._sim_status_wall = msg, time.monotonic()

    def _on_scene(self, msg: SceneDescription) -> None:
        announced = Seat(msg.start_on_object, msg.start_on_posture or "sit") if msg.start_on_object else None
        if announced != self.start_seat:
            if self.current is None and self.last_run is None and self.seat == self.start_seat:
                self.seat = announced  # nothing has moved the character yet
            self.start_seat = announced
            self.get_logger().info(f"the simulator starts the character {_seat_text(announced)}")
        if self.config.scene or (self.scene is not None and self.scene.source == msg.source_file):
            return
        try:
            self.scene, self.scene_problem = load_scene(resolve_scene_file(msg.source_file)), ""
            self.get_logger().info(f"scene '{self.scene.name}' ({msg.source_file})")
        except (SceneError, KeyError, OSError) as error:
            self.scene_problem = f"cannot load the simulator's scene {msg.source_file!r}: {error}"
            self.get_logger().error(self.scene_problem)

    def _on_instruction(self, msg: Instruction) -> None:
        if self.current is None and not self.queue:
            self._start(msg)
            return
        instruction_id = msg.id or "(no id)"
        if len(self.queue) >= self.config.queue_size:
            self._publish_one_off(instruction_id, SchedulerStatus.STATE_FAILED, codes.BUSY,
                                  f"dropped: {len(self.queue)} instructions are already queued")
            return
        self.queue.append(msg)
        running = self.current.id if self.current else "?"
        self._publish_one_off(instruction_id, SchedulerStatus.STATE_IDLE, codes.NONE,
                              f"queued behind '{running}' (position {len(self.queue)})")

    def _on_wake(self) -> None:
        if time.monotonic() - self._last_status_wall >= 1.0 / self.config.status_rate:
            self.publish_status()

    # --- instructions ---------------------------------------------------------------------------
    def _next_id(self, given: str) -> str:
        self._instruction_count += 1
        return given or f"instruction_{self._instruction_count}"

    def _start(self, msg: Instruction) -> None:
        run = InstructionRun(self, msg, self._next_id(msg.id), self.seat)
        self.current = run
        self.executor.create_task(self._run, run)

    async def _run(self, run: InstructionRun) -> Outcome:
        self.current = run
        try:
            outcome = await run.execute()
        finally:
            self.current, self.last_run = None, run
        self.seat = outcome.seat
        if self.queue:
            self._start(self.queue.popleft())
        return outcome

    async def _execute_goal(self, goal_handle) -> ExecuteInstruction.Result:
        instruction = goal_handle.request.instruction
        if self.current is not None:
            goal_handle.abort()
            running = self.current
            return ExecuteInstruction.Result(
                success=False, error_code=codes.BUSY,
                error_msg=f"busy: instruction '{running.id}' is running (step {running.index + 1} of "
                          f"{len(running.exec_steps)}); cancel it first, or publish on {names.INSTRUCTION} to queue")
        run = InstructionRun(self, instruction, self._next_id(instruction.id), self.seat,
                             stop=lambda: goal_handle.is_cancel_requested,
                             feedback=lambda status: goal_handle.publish_feedback(
                                 ExecuteInstruction.Feedback(status=status)))
        outcome = await self._run(run)
        if outcome.success:
            goal_handle.succeed()
        elif outcome.code == codes.CANCELED and goal_handle.is_cancel_requested:
            goal_handle.canceled()
        else:
            goal_handle.abort()
        return ExecuteInstruction.Result(success=outcome.success, error_code=outcome.code,
                                         error_msg=outcome.reason, step_results=outcome.results)

    def _on_cancel(self, goal_handle) -> CancelResponse:
        return CancelResponse.ACCEPT

    # --- what a run uses (instruction_runner.Graph) ----------------------------------------------
    def latest_state(self) -> CharacterState | None:
        return self._state

    def _sim_paused(self) -> bool:
        status = self._sim_status
        return (status is not None and status.state == SimStatus.STATE_PAUSED
                and time.monotonic() - self._sim_status_wall < PAUSED_STATUS_MAX_AGE_S)

    def _sim_gated(self) -> bool:
        return self._sim_status is not None and bool(self._sim_status.gated)

    def _grant(self, skill: str) -> None:
        """Gated lockstep: let the simulator take the step from the latest state, driven by `skill`
        with the newest goal published for it."""
        if skill and self._state is not None and self._sim_gated():
            self.pub_grant.publish(StepGrant(step=int(self._state.step), skill=skill,
                                             goal_id=self._goal_ids.get(skill, 0)))

    async def _wait_for_state(self, have, stop, grant_skill: str = "") -> tuple[CharacterState | None, str]:
        waited_since = time.monotonic()
        while True:
            self._grant(grant_skill)  # repeated while waiting: harmless, and it survives a late match
            if await wait_until(have, 0.25, stop):
                return self._state, ""
            if stop():
                return None, "canceled by the client"
            if self._sim_paused():
                waited_since = time.monotonic()
            elif time.monotonic() - waited_since > self.config.sim_timeout:
                return None, (f"no character state on {names.CHARACTER_STATE} for {self.config.sim_timeout:g} s "
                              "(is the simulator running?)")

    async def current_state(self, stop) -> tuple[CharacterState | None, str]:
        """The latest character state (waiting for the first one)."""
        return await self._wait_for_state(lambda: self._state is not None, stop)

    async def next_state(self, stop, skill: str = "") -> tuple[CharacterState | None, str]:
        """The next character state after the latest one seen (no time-out while the sim is paused);
        a gated simulator is granted that step for `skill`."""
        seen = self._state_count
        return await self._wait_for_state(lambda: self._state_count > seen, stop, grant_skill=skill)

    async def wait_scene(self, stop) -> tuple[Scene | None, str]:
        await wait_until(lambda: self.scene is not None or bool(self.scene_problem), self.config.sim_timeout, stop)
        if self.scene is not None:
            return self.scene, ""
        return None, self.scene_problem or (f"no scene description on {names.SCENE} within "
                                            f"{self.config.sim_timeout:g} s (is the simulator running?)")

    def last_target_time(self, skill: str) -> float | None:
        return self._target_times.get(skill)

    def publish_goal(self, msg: PolicyGoal) -> None:
        self._goal_count += 1
        msg.goal_id = self._goal_count
        self._goal_ids[msg.skill] = msg.goal_id
        self.pub_goal.publish(msg)

    def timing(self, name: str) -> float:
        return {"plan": self.config.plan_timeout, "plan_discovery": max(self.config.discovery_timeout, 5.0),
                "policy_restart": self.config.policy_restart_timeout}[name]

    def plan_settings(self) -> tuple[str, float]:
        return self.config.planner, self.config.walk_speed

    def log(self, text: str, error: bool = False) -> None:
        if error:  # rclpy wants one severity per logging call site
            self.get_logger().error(text)
        else:
            self.get_logger().info(text)

    def report(self, run: InstructionRun) -> None:
        msg = self.publish_status(run)
        if run.feedback is not None:
            run.feedback(msg)

    def destroy_node(self) -> None:
        """Destroy the action server first: Node.destroy_node leaves waitables alone, and one that
        still holds the node keeps it (and its endpoints) alive in the graph."""
        self.action_server.destroy()
        super().destroy_node()

    # --- status ---------------------------------------------------------------------------------
    def _stamp(self, msg) -> None:
        msg.header.stamp = sim_time_msg(self._state.time if self._state is not None else 0.0)
        msg.header.frame_id = names.WORLD_FRAME

    def status_msg(self, run: InstructionRun | None) -> SchedulerStatus:
        msg = SchedulerStatus(active_skill=self.switcher.active_skill, sim_resets=self._sim_resets)
        self._stamp(msg)
        if run is None:
            msg.state, msg.reason = SchedulerStatus.STATE_IDLE, "waiting for an instruction"
            return msg
        msg.instruction_id, msg.state, msg.error_code, msg.reason = run.id, run.state, run.code, run.reason
        msg.step_count = len(run.exec_steps)
        if run.exec_steps:
            msg.step_index = min(run.index, len(run.exec_steps) - 1)
            msg.current_step = exec_step_to_msg(run.exec_steps[msg.step_index])
        return msg

    def publish_status(self, run: InstructionRun | None = None) -> SchedulerStatus:
        msg = self.status_msg(run or self.current or self.last_run)
        self.pub_status.publish(msg)
        self._last_status_wall = time.monotonic()
        return msg

    def _publish_one_off(self, instruction_id: str, state: str, code: int, reason: str) -> None:
        msg = SchedulerStatus(instruction_id=instruction_id, state=state, error_code=code, reason=reason,
                              active_skill=self.switcher.active_skill)
        self._stamp(msg)
        self.pub_status.publish(msg)
        self.get_logger().info(f"instruction '{instruction_id}': {reason}")


def main(argv: list[str] | None = None) -> int:
    return run_scene_node(SchedulerNode, SchedulerConfig, "ros2 run interscene_scheduler scheduler", argv)


if __name__ == "__main__":
    sys.exit(main())


def _start_seat(scene: Scene | None) -> Seat | None:
    start = None if scene is None else scene.start_on
    return None if start is None else Seat(start.object_name, start.posture)


def _seat_text(seat: Seat | None) -> str:
    return "standing" if seat is None else f"{'seated' if seat.posture == 'sit' else 'lying'} on {seat.object_name}"
