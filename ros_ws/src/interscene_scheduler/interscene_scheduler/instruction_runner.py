"""Executes one instruction: the paper's state machine (sit -> get up -> follow -> sit ...) with
re-planning, fall recovery and policy loss, as a coroutine awaited inside the scheduler node.

The rules (completion, time-outs, drift, falls) are interscene_core.scheduling.machine; this
module only sequences them with the graph: PlanPath for follow steps, the lifecycle services of the
policy nodes, goals on POLICY_GOAL and a status report on every change. Time is simulation time
from the character states; service time-outs are wall time.

* A getup step from sitting takes its target when it starts: above the character's feet
  (expansion.anchored_to_feet), where the get-up policy trains to stand.
* A step whose planning fails ends the instruction with the planner's code (3xx) or
  PLANNING_FAILED when the planner does not answer.
* A step whose skill has no usable policy node fails with POLICY_UNAVAILABLE.
* The active policy falls silent (no PD targets for ``policy_silence`` s): the status reports
  POLICY_UNAVAILABLE (state recovering) and the scheduler waits up to ``policy_restart_timeout``
  wall s for the node to answer again; then it configures and activates it and restarts the step
  (a follow step is re-planned from where the character is). Otherwise the step fails.
* A fall: a recover step (skill getup_floor) is inserted and the rest of the instruction is
  re-expanded for a standing character (expansion.resume_after_fall), at most ``max_recoveries``
  times per instruction.
* A sit that stalls (machine.py's stall rule): a getup where the root is low, a retreat, the walk
  back to the approach point and the sit again are inserted (expansion.retry_interaction), at most ``max_retries`` times per
  instruction; the last try has no stall rule and runs to its time limit. A skippable step (the
  retreat) whose path cannot be planned is left out.
* A get-up engaged again (expansion.getup_again, at most ``max_getup_retries`` times per
  instruction): one that timed out is followed by its tuck and the get-up once more; a follow step
  right after a get-up during which the root stays under expansion.RETRY_GETUP_BELOW for
  ``SAT_BACK_S`` (the character sank back onto the seat once the get-up counted as done) is
  interrupted and followed by the tuck, the get-up and the follow again.
"""

from __future__ import annotations

import dataclasses
import math
import traceback
from dataclasses import dataclass, field
from typing import Callable, Mapping, Protocol

import numpy as np
from interscene_msgs.msg import Instruction, PlanStepResult, SchedulerStatus
from interscene_msgs.srv import PlanPath

from interscene_core.planning import time_path
from interscene_core.planning.trajectory import STOP_DECELERATION
from interscene_core.scheduling.machine import horizontal_speed
from interscene_core.scene import ObjectInfo, Scene
from interscene_core.scheduling import (ALL_SKILLS, CONTINUE, FELL, REPLAN, RETRY_GETUP_BELOW, STALLED, SUCCEEDED,
                                        ExecStep, InstructionError, Seat, Step, StepRules, anchored_to_feet, codes,
                                        error_name, evaluate, expand, getup_again, policy_silence_reason,
                                        resume_after_fall, retry_interaction, seat_after, start_progress)
from interscene_core.state import CharacterState

from .async_tools import call, wait_until
from .instruction_messages import policy_goal_msg, step_result_msg, steps_from_instruction, trajectory_from_path
from .planner_node import SPEED_RANGE
from .skill_switcher import SkillSwitcher


class Graph(Protocol):
    """What a run needs from the scheduler node."""

    rules: StepRules
    switcher: SkillSwitcher
    plan_client: object

    def latest_state(self) -> CharacterState | None: ...
    async def current_state(self, stop: Callable[[], bool]) -> tuple[CharacterState | None, str]: ...
    async def next_state(self, stop: Callable[[], bool], skill: str = "") -> tuple[CharacterState | None, str]: ...
    async def wait_scene(self, stop: Callable[[], bool]) -> tuple[Scene | None, str]: ...
    def last_target_time(self, skill: str) -> float | None: ...
    def publish_goal(self, msg) -> None: ...
    def report(self, run: "InstructionRun") -> None: ...
    def timing(self, name: str) -> float: ...
    def plan_settings(self) -> tuple[str, float]: ...
    def log(self, text: str, error: bool = False) -> None: ...


@dataclass
class StepOutcome:
    success: bool
    code: int = codes.NONE
    reason: str = ""
    duration_s: float = 0.0
    final_error: float = math.nan
    root_xy: np.ndarray | None = None
    stalled: bool = False
    sat_back: bool = False  # a follow after a get-up found the character back on the seat


SAT_BACK_S = 0.5
"""Simulation s the root must stay under RETRY_GETUP_BELOW during a follow right after a get-up
before the follow counts as interrupted by sitting back down."""


_RESTART = StepOutcome(False, reason="restart")


@dataclass
class Outcome:
    """How an instruction ended; ``seat``: where the character is afterwards (None = standing)."""

    success: bool
    code: int
    reason: str
    results: list[PlanStepResult] = field(default_factory=list)
    seat: Seat | None = None


def _planning_failure(code: int) -> bool:
    """A planner error (3xx, passed through) or no answer from the planner."""
    return code == codes.PLANNING_FAILED or 300 <= code < 400


class InstructionRun:
    """One instruction for a character at ``seat`` (None = standing); ``stop()`` is true once a
    cancel was requested; ``feedback(status_msg)`` receives every status change."""

    def __init__(self, graph: Graph, instruction: Instruction, instruction_id: str, seat: Seat | None,
                 stop: Callable[[], bool] = lambda: False,
                 feedback: Callable[[SchedulerStatus], None] | None = None):
        self.graph, self.instruction, self.id, self.seat = graph, instruction, instruction_id, seat
        self.stop, self.feedback = stop, feedback
        self.steps: list[Step] = []
        self.exec_steps: list[ExecStep] = []
        self.index = 0
        self.results: list[PlanStepResult] = []
        self.state, self.code, self.reason = SchedulerStatus.STATE_PLANNING, codes.NONE, ""
        self._reported_index = -1
        self.fall_reason = ""
        self.retries = 0
        self.getup_retries = 0

    # --- reporting ------------------------------------------------------------------------------
    def set_status(self, state: str, code: int = codes.NONE, reason: str = "") -> None:
        """Report a change of state, code, reason or step (nothing when all are as reported)."""
        if (state, code, reason, self.index) != (self.state, self.code, self.reason, self._reported_index):
            self.state, self.code, self.reason, self._reported_index = state, code, reason, self.index
            self.graph.report(self)

    def _finish(self, success: bool, code: int, reason: str) -> Outcome:
        done = [s for s, r in zip(self.exec_steps, self.results) if r.success]
        for step in self.exec_steps[len(self.results):]:
            self.results.append(step_result_msg(step, False, 0.0, math.nan, codes.NONE,
                                                "not run: an earlier step failed"))
        canceled = code == codes.CANCELED
        state = SchedulerStatus.STATE_SUCCEEDED if success else (
            SchedulerStatus.STATE_CANCELED if canceled else SchedulerStatus.STATE_FAILED)
        self.set_status(state, code, reason)
        self.graph.log(f"instruction '{self.id}': {reason}", error=not success and not canceled)
        seat = seat_after(done, self.seat)
        return Outcome(success, code, reason, self.results, seat)

    # --- the instruction ------------------------------------------------------------------------
    async def execute(self) -> Outcome:
        try:
            return await self._execute()
        except Exception as error:  # noqa: BLE001 (an internal error fails the instruction, never the node)
            self.graph.log(traceback.format_exc(), error=True)
            return self._finish(False, codes.UNKNOWN, f"internal error: {type(error).__name__}: {error}")

    async def _execute(self) -> Outcome:
        scene, problem = await self.graph.wait_scene(self.stop)
        if scene is None:
            return self._finish(False, codes.SIMULATOR_UNAVAILABLE, problem)
        state, problem = await self.graph.current_state(self.stop)
        if state is None:
            return self._finish(False, codes.CANCELED if self.stop() else codes.SIMULATOR_UNAVAILABLE,
                                "canceled by the client" if self.stop() else problem)
        try:
            self.steps = steps_from_instruction(self.instruction, scene.object_infos)
            self.exec_steps = expand(self.steps, scene.object_infos, self.seat,
                                     tuck_before_getup=self.graph.rules.tuck_before_getup)
        except InstructionError as error:
            return self._finish(False, error.code, str(error))
        self.graph.report(self)
        await self.graph.switcher.refresh(sorted(set(ALL_SKILLS) | {s.skill for s in self.exec_steps}), self.stop)
        recoveries = 0
        while self.index < len(self.exec_steps):
            step = self.exec_steps[self.index]
            outcome = await self._run_step(step, scene.object_infos)
            step = self.exec_steps[self.index]
            skipped = step.skippable and not outcome.success and _planning_failure(outcome.code)
            if skipped:  # reported as not run (code NONE), with the planner's answer
                self.results.append(step_result_msg(step, False, 0.0, math.nan, codes.NONE,
                                                    f"not run (skipped): {outcome.reason}"))
            else:
                self.results.append(step_result_msg(step, outcome.success, outcome.duration_s,
                                                    outcome.final_error, outcome.code, outcome.reason))
            if outcome.success or skipped:
                if skipped:
                    self.graph.log(f"{step.describe()}: skipped ({outcome.reason})")
                self.index += 1
                continue
            rules = self.graph.rules
            if outcome.stalled and self.retries < rules.max_retries and step.object_name in scene.object_infos:
                self.retries += 1
                height = float(self.graph.latest_state().root_pos[2])
                self.exec_steps = retry_interaction(self.exec_steps, self.index, scene.object_infos[step.object_name],
                                                    height, tuck_before_getup=rules.tuck_before_getup)
                self.index += 1
                self.set_status(SchedulerStatus.STATE_RECOVERING, outcome.code, f"{outcome.reason}: backing off "
                                f"to try again (retry {self.retries} of {rules.max_retries})")
                continue
            if outcome.sat_back:
                self._getup_again(self.index + 1, self.exec_steps[self.index - 1], f"{outcome.reason}: getting up "
                                  "again", then=step)
                self.index += 1
                continue
            if (step.action == "getup" and outcome.code == codes.STEP_TIMEOUT
                    and self.getup_retries < rules.max_getup_retries):
                self._getup_again(self.index + 1, step, f"{outcome.reason}: getting up again")
                self.index += 1
                continue
            recoverable = outcome.code == codes.FELL and step.action != "recover"
            if recoverable and recoveries < self.graph.rules.max_recoveries:
                recoveries += 1
                self.fall_reason = outcome.reason
                self.exec_steps = resume_after_fall(self.steps, scene.object_infos, self.exec_steps,
                                                    self.index, outcome.root_xy,
                                                    tuck_before_getup=self.graph.rules.tuck_before_getup)
                self.index += 1
                self.set_status(SchedulerStatus.STATE_RECOVERING, codes.FELL, f"{outcome.reason}: recovering")
                continue
            if step.action == "recover" and outcome.code != codes.CANCELED:
                return self._finish(False, codes.FELL, f"{self.fall_reason}; could not recover: {outcome.reason}")
            return self._finish(False, outcome.code, outcome.reason)
        return self._finish(True, codes.NONE, f"all {len(self.exec_steps)} steps succeeded")

    def _getup_again(self, at: int, getup: ExecStep, why: str, then: ExecStep | None = None) -> None:
        self.getup_retries += 1
        self.exec_steps = getup_again(self.exec_steps, at, getup, self.graph.rules.tuck_before_getup, then)
        self.set_status(SchedulerStatus.STATE_RECOVERING, codes.NONE, f"{why} (get-up retry {self.getup_retries} "
                        f"of {self.graph.rules.max_getup_retries})")

    def _watches_sitting_back(self, step: ExecStep) -> bool:
        """Whether the running ``step`` is a follow right after a get-up, with a get-up retry left:
        then sitting back down interrupts it (``SAT_BACK_S``)."""
        previous = self.exec_steps[self.index - 1] if self.index > 0 else None
        return (step.action == "follow" and previous is not None and previous.action == "getup"
                and self.getup_retries < self.graph.rules.max_getup_retries)

    # --- one step -------------------------------------------------------------------------------
    async def _run_step(self, step: ExecStep, objects: Mapping[str, ObjectInfo]) -> StepOutcome:
        while True:
            if self.stop():
                return StepOutcome(False, codes.CANCELED, "canceled by the client")
            if step.needs_path:
                step, failure = await self._plan(step)
                if failure is not None:
                    return failure
                self.exec_steps[self.index] = step
            if step.object_name in objects:  # a getup from sitting stands where the feet are now
                step = anchored_to_feet(step, objects[step.object_name], self.graph.latest_state().body_pos)
                self.exec_steps[self.index] = step
            failure, start = await self._engage(step)
            if failure is not None:
                return failure
            outcome = await self._monitor(step, start)
            if outcome is not _RESTART:
                return outcome
            step = self.exec_steps[self.index]

    async def _plan(self, step: ExecStep) -> tuple[ExecStep, StepOutcome | None]:
        """The step with a timed path from the current root position."""
        self.set_status(SchedulerStatus.STATE_PLANNING, reason=f"planning: {step.describe()}")
        state = self.graph.latest_state()
        start = np.asarray(state.root_pos[:2], dtype=float)
        start_speed = horizontal_speed(state)
        start_speed = min(start_speed, SPEED_RANGE[1]) if math.isfinite(start_speed) else 0.0
        planner, speed = self.graph.plan_settings()
        if step.waypoints is not None:
            path = time_path(np.vstack([start, step.waypoints]), speed or 1.0, start_speed=start_speed,
                             stop_deceleration=STOP_DECELERATION)
            return step.with_path(path), None
        client = self.graph.plan_client
        if not await wait_until(client.service_is_ready, self.graph.timing("plan_discovery"), self.stop):
            return step, self._stopped_or(codes.PLANNING_FAILED, f"planning {step.describe()}: the planner "
                                          f"service {client.srv_name} is not available")
        request = PlanPath.Request(planner_id=planner, speed=float(speed), start_speed=start_speed)
        request.start.x, request.start.y = float(start[0]), float(start[1])
        request.goal.x, request.goal.y = (float(v) for v in step.goal_xy)
        answer = await call(client, request, self.graph.timing("plan"), self.stop,
                            resend_s=self.graph.timing("plan") / 2)
        if answer is None:
            return step, self._stopped_or(codes.PLANNING_FAILED, f"planning {step.describe()}: no answer "
                                          f"from {client.srv_name} within {self.graph.timing('plan'):g} s")
        if answer.error_code:
            return step, StepOutcome(False, int(answer.error_code), f"planning {step.describe()} from "
                                     f"({start[0]:.2f}, {start[1]:.2f}) failed ({error_name(answer.error_code)}): "
                                     f"{answer.error_msg}")
        return step.with_path(trajectory_from_path(answer.path)), None

    def _stopped_or(self, code: int, reason: str) -> StepOutcome:
        return StepOutcome(False, codes.CANCELED, "canceled by the client") if self.stop() \
            else StepOutcome(False, code, reason)

    async def _engage(self, step: ExecStep) -> tuple[StepOutcome | None, float]:
        """Configure the step's skill, deactivate the others, publish the goal, activate; returns
        (failure or None, the sim time the goal's path starts at)."""
        switcher = self.graph.switcher
        reason = await switcher.ensure_configured(step.skill, self.stop)
        if not reason:
            await switcher.deactivate_others(step.skill, self.stop)
        now = self.graph.latest_state().time
        if not reason:
            self.graph.publish_goal(policy_goal_msg(step, self.id, self.index, now, now))
            reason = await switcher.activate(step.skill, self.stop)
        if reason:
            return self._stopped_or(codes.POLICY_UNAVAILABLE, f"{step.describe()}: {reason}"), now
        return None, now

    async def _monitor(self, step: ExecStep, start: float) -> StepOutcome:
        rules = self.graph.rules
        if self.retries >= rules.max_retries:  # the last try runs to its time limit
            rules = dataclasses.replace(rules, stall_s=0.0)
        progress = start_progress(step, start)
        active_since = start
        silence_seen = False
        watch_sitting = self._watches_sitting_back(step)
        low_since = None  # sim time since which the root has been under RETRY_GETUP_BELOW
        self.set_status(SchedulerStatus.STATE_EXECUTING, reason=step.describe())
        while True:
            state, problem = await self.graph.next_state(self.stop, step.skill)
            if state is None:
                return self._stopped_or(codes.SIMULATOR_UNAVAILABLE, problem)
            now = state.time
            if now < progress.started_at - 1e-6:
                self.graph.log(f"simulation time went back ({progress.started_at:.2f} -> {now:.2f} s): "
                               "restarting the step")
                return _RESTART
            silence = policy_silence_reason(step.skill, self.graph.last_target_time(step.skill), active_since,
                                            now, rules)
            # Silence counts only when the next state confirms it: right after a simulator reset the
            # policy's answer to the reset state can arrive before that state does (two topics, two
            # publishers), which for one state looks like a silence as long as the old timeline.
            if silence and silence_seen:
                failure = await self._await_policy_return(step, silence)
                return _RESTART if failure is None else failure
            silence_seen = bool(silence)
            if silence:
                continue
            decision = evaluate(step, progress, state, now, rules)
            progress = decision.progress
            if decision.verdict == CONTINUE and watch_sitting:
                height = float(state.root_pos[2])
                low_since = (now if low_since is None else low_since) if height < RETRY_GETUP_BELOW else None
                if low_since is not None and now - low_since >= SAT_BACK_S - 1e-9:
                    getup = self.exec_steps[self.index - 1]
                    return StepOutcome(False, codes.NONE, f"{step.describe()}: interrupted: the root under "
                                       f"{RETRY_GETUP_BELOW:.2f} m ({height:.2f} m) for {SAT_BACK_S:g} s after "
                                       f"{getup.describe()}: back on the seat", now - start, decision.distance,
                                       sat_back=True)
            if decision.verdict == CONTINUE:
                continue
            elapsed = now - start
            if decision.verdict == SUCCEEDED:
                return StepOutcome(True, codes.NONE, decision.reason, elapsed, decision.distance)
            if decision.verdict == REPLAN:
                self.graph.log(decision.reason)
                step, failure = await self._plan(step)
                if failure is not None:
                    return failure
                self.exec_steps[self.index] = step
                now = self.graph.latest_state().time
                progress = progress.replanned(now)
                self.graph.publish_goal(policy_goal_msg(step, self.id, self.index, now, now))
                self.set_status(SchedulerStatus.STATE_EXECUTING, reason=f"{step.describe()} (re-planned "
                                f"{progress.replans}x)")
                continue
            root_xy = np.asarray(state.root_pos[:2], dtype=float) if decision.verdict == FELL else None
            return StepOutcome(False, decision.code, decision.reason, elapsed, decision.distance, root_xy,
                               stalled=decision.verdict == STALLED)

    async def _await_policy_return(self, step: ExecStep, silence: str) -> StepOutcome | None:
        """None once the lost policy node answers again (the step restarts), else the failure."""
        switcher, wait_s = self.graph.switcher, self.graph.timing("policy_restart")
        node = switcher.node_name(step.skill)
        self.set_status(SchedulerStatus.STATE_RECOVERING, codes.POLICY_UNAVAILABLE,
                        f"{step.describe()}: {silence}; waiting up to {wait_s:g} s for {node} to come back")
        if await switcher.query(step.skill, timeout_s=1.0, stop=self.stop) == "active":
            return self._stopped_or(codes.POLICY_UNAVAILABLE, f"{step.describe()}: {silence}, although {node} "
                                    "is active (no goal? an error? see its log)")
        label = await switcher.wait_for_restart(step.skill, wait_s, self.stop)
        if label is None:
            return self._stopped_or(codes.POLICY_UNAVAILABLE, f"{step.describe()}: {silence}; {node} did not "
                                    f"come back within {wait_s:g} s")
        self.graph.log(f"{node} is back ({label}): restarting {step.describe()}")
        return None
