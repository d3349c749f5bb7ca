"""Dwell without a break: the scheduler's step rule (`scheduling.machine`: inside for ``dwell_s``)
counted per environment over control steps, for evaluation (`evaluate.HeldSuccess`) and for the
hand-over states of `sample-seated --handover-seconds`."""

from __future__ import annotations

import numpy as np

from interscene_core.scheduling.machine import ACTION_RULES, StepRules


class DwellStreak:
    """(n,) consecutive steps that counted, per environment; `update` says which reached
    `dwell_steps` (at least 1) this step."""

    def __init__(self, n: int, dwell_steps: int):
        self.dwell_steps = max(int(dwell_steps), 1)
        self.steps = np.zeros(n, dtype=np.int64)

    def update(self, counts: np.ndarray) -> np.ndarray:
        self.steps = np.where(counts, self.steps + 1, 0)
        return self.steps >= self.dwell_steps

    def reset(self, env_ids) -> None:
        self.steps[env_ids] = 0


SCHEDULER_ACTION = {"sit": "sit", "lie": "lie", "getup": "getup", "getup_lying": "getup", "getup_floor": "recover"}
"""Training task -> the scheduler action whose rule `HeldSuccess` applies."""


class HeldSuccess:
    """Per trial, whether the scheduler's rule of `action` was met: steps that count (inside the
    radius, and upright or lying where `rule` asks: the caller's part; not fallen where the rule
    checks falls) without a break for the rule's dwell, reached within its time limit (s; 15 for
    getup, 20 for sit and lie), at `dt` s per step."""

    def __init__(self, action: str, trials: int, dt: float):
        self.rule = ACTION_RULES[action]
        self.streak = DwellStreak(trials, int(round(self.rule.dwell_s / dt)))
        self.limit_steps = int(round(self.rule.time_limit_s(None, StepRules()) / dt))
        self.held = np.zeros(trials, dtype=bool)

    def update(self, step: int, counts: np.ndarray, fell: np.ndarray | None = None) -> None:
        """`step`: 0-based index of the control step just taken; `counts`, `fell`: (trials,) bool."""
        if fell is not None and self.rule.checks_fall:
            counts = counts & ~fell
        reached = self.streak.update(counts)
        if step < self.limit_steps:
            self.held |= reached
