"""The scheduler's dwell rule counted in evaluation and hand-over sampling (dwell.py)."""

import numpy as np

from interscene_training.dwell import SCHEDULER_ACTION, DwellStreak, HeldSuccess


def test_streak_counts_only_unbroken_runs():
    streak = DwellStreak(2, dwell_steps=3)
    pattern = [(True, True), (True, False), (True, True), (False, True), (True, True)]
    reached = [streak.update(np.array(step)).tolist() for step in pattern]
    # env 0: 1, 2, 3 -> reached at the third step, broken at the fourth; env 1: 1, 0, 1, 2, 3
    assert reached == [[False, False], [False, False], [True, False], [False, False], [False, True]]
    streak.reset([1])
    assert streak.steps.tolist() == [1, 0]
    assert DwellStreak(1, 0).update(np.array([True])).tolist() == [True]  # at least one step


def test_held_success_is_the_getup_rule_one_second_within_fifteen():
    dt = 1.0 / 30.0
    held = HeldSuccess("getup", 3, dt)
    assert held.streak.dwell_steps == 30 and held.limit_steps == 450
    for step in range(600):
        counts = np.array([
            10 <= step < 40,  # 30 steps without a break: held
            10 <= step < 39 or 40 <= step < 69,  # 29 + 29 with a one-step break: never held
            430 <= step < 481,  # the 30th step is step 459, after the 15 s limit: not held
        ])
        held.update(step, counts)
    assert held.held.tolist() == [True, False, False]
    assert SCHEDULER_ACTION["getup_lying"] == "getup" and SCHEDULER_ACTION["getup_floor"] == "recover"
    assert HeldSuccess("sit", 1, dt).limit_steps == 600  # sit and lie: 20 s


def test_held_success_breaks_on_a_fall_where_the_rule_checks_falls():
    """getup checks falls, recover (getup_floor) does not: the same fall step breaks only the first."""
    dt = 1.0 / 30.0
    for action, expected in (("getup", False), ("recover", True)):
        held = HeldSuccess(action, 1, dt)
        for step in range(40):
            held.update(step, np.array([True]), fell=np.array([step == 20]))
        assert held.held.tolist() == [expected], action
