"""StepGate, the rules of gated lockstep, traced by hand step by step."""

from __future__ import annotations

import numpy as np

from interscene_core.step_gate import StepGate

A = np.full(28, 0.1)
B = np.full(28, -0.2)


def test_nothing_steps_without_a_grant_for_the_current_step():
    gate = StepGate()
    gate.offer(0, "sit", A)
    assert gate.next_step(0) == (False, None)
    assert gate.next_step(0, timed_out=True) == (False, None), "a time-out never replaces the grant"
    assert "grant" in gate.waiting_for(0)
    assert not gate.grant(3, "sit", current_step=0), "a grant for another step is ignored"
    assert gate.next_step(0) == (False, None)


def test_first_grant_after_a_reset_holds_then_the_skill_drives():
    gate = StepGate()
    gate.offer(0, "sit", A)  # an answer that came before the grant does not count after a reset
    assert gate.grant(0, "sit", current_step=0)
    go, targets = gate.next_step(0)
    assert go and targets is None
    gate.stepped()
    assert gate.pending == {} and gate.granted_step is None
    assert gate.grant(1, "sit", current_step=1)
    assert gate.next_step(1) == (False, None), "step 1 waits for sit's answer"
    assert "'sit' to answer step 1" in gate.waiting_for(1)
    gate.offer(1, "stand", B)  # another source: kept, never used for sit's step
    assert gate.next_step(1) == (False, None)
    gate.offer(1, "sit", A)
    go, targets = gate.next_step(1)
    assert go and targets is A
    assert gate.waiting_for(1) == ""


def test_answers_that_come_before_the_grant_are_used():
    gate = StepGate(granted_skill="sit", hold_next=False)
    gate.offer(5, "sit", A)
    assert gate.grant(5, "sit", current_step=5)
    go, targets = gate.next_step(5)
    assert go and targets is A


def test_an_answer_for_an_older_step_is_not_used():
    gate = StepGate(granted_skill="sit", hold_next=False)
    gate.offer(4, "sit", A)
    gate.grant(5, "sit", current_step=5)
    assert gate.next_step(5) == (False, None)
    go, targets = gate.next_step(5, timed_out=True)
    assert go and targets is None, "a missing answer holds the current targets after the time-out"


def test_a_change_of_skill_holds_one_step():
    gate = StepGate(granted_skill="follow", hold_next=False)
    gate.offer(9, "follow", A)  # the old policy answered before it was switched off
    gate.offer(9, "sit", B)     # or the new one answered a state it was not active for
    assert gate.grant(9, "sit", current_step=9)
    go, targets = gate.next_step(9)
    assert go and targets is None
    gate.stepped()
    gate.grant(10, "sit", current_step=10)
    gate.offer(10, "sit", B)
    go, targets = gate.next_step(10)
    assert go and targets is B


def test_repeated_grants_change_nothing_and_reset_starts_over():
    gate = StepGate(granted_skill="sit", hold_next=False)
    gate.grant(2, "sit", current_step=2)
    gate.grant(2, "sit", current_step=2)
    assert not gate.hold_next
    gate.offer(2, "sit", A)
    assert gate.next_step(2)[0]
    gate.stepped()
    assert not gate.grant(2, "sit", current_step=3), "a late repeat of the used grant is stale"
    gate.offer(3, "sit", A)
    gate.reset()
    assert gate.pending == {} and gate.granted_step is None and gate.hold_next
    gate.grant(0, "sit", current_step=0)
    assert gate.next_step(0) == (True, None)


def test_only_the_granted_goals_answer_drives_the_step():
    gate = StepGate(granted_skill="follow", hold_next=False)
    gate.offer(7, "follow", A, goal_id=3)  # answered with the path before the re-plan
    assert gate.grant(7, "follow", current_step=7, goal_id=4)
    assert gate.next_step(7) == (False, None), "targets of the old goal must not drive the step"
    assert "goal 4" in gate.waiting_for(7)
    gate.offer(7, "follow", B, goal_id=4)  # the policy answers the same state again with the new goal
    go, targets = gate.next_step(7)
    assert go and targets is B
    gate.stepped()
    gate.grant(8, "follow", current_step=8)  # goal 0: any goal's answer will do
    gate.offer(8, "follow", A, goal_id=9)
    assert gate.next_step(8)[0]
