"""Executes plan steps against a running graph, watching the character through an EpisodeMonitor.

A step runner per action is looked up in a registry. Times are simulation seconds (from the states'
stamps), so the same plan behaves the same in real-time and lockstep modes.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from interscene_core.episode_checks import standing_reason
from interscene_core.scene import PlanStep

from .episode_monitor import EpisodeMonitor
from .processes import ProcessGroup

DEFAULT_WAIT_S = 5.0
WALL_TIMEOUT_FACTOR = 4.0
WALL_TIMEOUT_MARGIN_S = 15.0


@dataclass
class StepResult:
    step: PlanStep
    success: bool
    duration_s: float = 0.0
    reason: str = ""
    not_run: bool = False

    @property
    def target_text(self) -> str:
        if self.step.target:
            return self.step.target
        if self.step.point is not None:
            return f"({self.step.point[0]:.2f}, {self.step.point[1]:.2f})"
        if self.step.duration_s is not None:
            return f"{self.step.duration_s:g} s"
        return "-"

    def to_json(self) -> dict:
        return {"action": self.step.action, "target": self.target_text, "success": self.success,
                "not_run": self.not_run, "duration_s": round(self.duration_s, 3), "reason": self.reason}


StepRunnerFn = Callable[[EpisodeMonitor, PlanStep, ProcessGroup], StepResult]


def run_wait_step(monitor: EpisodeMonitor, step: PlanStep, group: ProcessGroup) -> StepResult:
    """Hold the standing pose for the step's duration; fails on a fall, a sag or a dead node."""
    duration = step.duration_s if step.duration_s is not None else DEFAULT_WAIT_S
    start = monitor.state
    start_time, start_height = start.time, float(start.root_pos[2])
    failure = {"reason": ""}

    def finished() -> bool:
        dead = group.dead()
        if dead:
            failure["reason"] = f"node(s) exited: {', '.join(p.name for p in dead)}"
            return True
        reason = standing_reason(monitor.state, start_height)
        if reason:
            failure["reason"] = reason
            return True
        return monitor.state.time - start_time >= duration - 1e-9

    wall_budget = duration * WALL_TIMEOUT_FACTOR + WALL_TIMEOUT_MARGIN_S
    done = monitor.spin_until(finished, wall_budget)
    elapsed = monitor.state.time - start_time
    if not done:
        return StepResult(step, False, elapsed, f"timed out after {wall_budget:.0f} s of wall time "
                                                f"({elapsed:.2f} s simulated)")
    if failure["reason"]:
        return StepResult(step, False, elapsed, failure["reason"])
    drop_cm = (start_height - float(monitor.state.root_pos[2])) * 100.0
    return StepResult(step, True, elapsed, f"stood {elapsed:.2f} s, root moved {-drop_cm:+.1f} cm in height")


STEP_RUNNERS: dict[str, StepRunnerFn] = {"wait": run_wait_step}


def run_steps(monitor: EpisodeMonitor, steps: list[PlanStep], group: ProcessGroup) -> list[StepResult]:
    """Run steps in order; after the first failure the rest are reported as not run."""
    results: list[StepResult] = []
    for step in steps:
        if results and not results[-1].success:
            results.append(StepResult(step, False, reason="not run: an earlier step failed", not_run=True))
            continue
        runner = STEP_RUNNERS.get(step.action)
        if runner is None:
            known = ", ".join(sorted(STEP_RUNNERS))
            results.append(StepResult(step, False, reason=f"no controller for '{step.action}' yet "
                                                          f"(executable now: {known})"))
            continue
        results.append(runner(monitor, step, group))
    return results
