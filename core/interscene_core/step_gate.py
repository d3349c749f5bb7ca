"""Gated lockstep: the simulator takes a control step only when the scheduler grants it.

Plain lockstep steps once per PD target that answers the latest state. Which policy answers a
state, though, depends on wall-clock timing whenever the scheduler switches skills: the old policy
goes on answering until its deactivation arrives, and the simulator steps on its own after
`lockstep_timeout` while the new one is being configured. A trial therefore does not repeat
exactly. In gated lockstep the scheduler closes that gap. After it has evaluated state k it grants
(k, skill), and the simulator then steps with the targets that skill published for state k. The
world stands still while the scheduler plans or switches policies, so with the same seed a trial
repeats step for step.

Rules (`StepGate`, no ROS here; the simulator node feeds it messages):
* A grant counts only for the current step. Grants for other steps are stale or repeated and are
  ignored, which makes re-sending a grant safe.
* The first grant after a reset, or a grant naming another skill than the previous grant, steps at
  once holding the current targets ("hold step"). The newly active policy was not active when the
  state was published and will not answer it; its first answer comes with the next state.
* Otherwise the step waits for that skill's targets for the current step, computed with the
  granted goal (`goal_id`; 0 accepts any). A policy that answered a state and then receives a new
  goal (a re-planned path, the next step of the same skill) answers that state again, so which of
  the two messages it happened to read first does not matter. Targets that arrive before the grant
  are kept until the step; those of other sources or goals are never used.
* `timed_out`: the granted skill did not answer within the simulator's `lockstep_timeout`. The
  step then holds the current targets; only a missing policy takes this path.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class StepGate:
    """What the gated simulator may do next. Steps are `Simulator.step_count` values; targets are
    the validated, clamped 28 PD targets (rad)."""

    granted_step: int | None = None
    granted_skill: str = ""
    granted_goal: int = 0
    hold_next: bool = True
    pending: dict[str, tuple[int, int, np.ndarray]] = field(default_factory=dict)

    def reset(self) -> None:
        """After a simulator reset: no grant, no targets, the next step holds."""
        self.granted_step, self.hold_next = None, True
        self.pending.clear()

    def grant(self, step: int, skill: str, current_step: int, goal_id: int = 0) -> bool:
        """Record a grant; False (ignored) unless it is for `current_step`."""
        if step != current_step:
            return False
        if skill != self.granted_skill:
            self.hold_next = True
        self.granted_step, self.granted_skill, self.granted_goal = step, skill, goal_id
        return True

    def offer(self, step: int, source: str, targets: np.ndarray, goal_id: int = 0) -> None:
        """Keep `source`'s targets for `step` (computed with goal `goal_id`) until the step is
        taken; the latest per source."""
        self.pending[source] = (step, goal_id, targets)

    def next_step(self, current_step: int, timed_out: bool = False) -> tuple[bool, np.ndarray | None]:
        """(step now?, targets to apply first or None to hold the current ones)."""
        if self.granted_step != current_step:
            return False, None
        if self.hold_next:
            return True, None
        answer = self.pending.get(self.granted_skill)
        if answer is not None and answer[0] == current_step and self.granted_goal in (0, answer[1]):
            return True, answer[2]
        return timed_out, None

    def stepped(self) -> None:
        """The step was taken: the grant and every kept answer are used up."""
        self.granted_step, self.hold_next = None, False
        self.pending.clear()

    def waiting_for(self, current_step: int) -> str:
        """What holds the next step back, for the status topic ("" once it can be taken)."""
        if self.granted_step != current_step:
            return "waiting for the scheduler to grant the next step"
        if not self.next_step(current_step)[0]:
            return f"waiting for '{self.granted_skill}' to answer step {current_step} (goal {self.granted_goal})"
        return ""
