"""Controllers backed by trained policies (checkpoint.load_policy + features), registered by skill.

Importing this module registers the factory of every skill in `GOAL_BUILDERS` with
`controllers.register_controller`; the factory takes the path of a policy checkpoint
(``<stem>.json`` / ``.safetensors`` or the stem) and refuses a checkpoint of another skill or one
that does not match this build (checkpoint.PolicyMismatchError).

The sit controller reads, from `controllers.Goal` (world frame, m):
  * ``target`` (3,): the sit target (e.g. ObjectInfo.sit_target);
  * ``extra["object"]``: the target's `scene.ObjectInfo` (its bbox_corners and facing), or
    ``extra["bbox_corners"]`` (8, 3) and ``extra["facing"]`` (2,) directly.
Inference is numpy, batch 1: features -> normalise -> MLP -> action mean -> PD targets (28, rad).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .checkpoint import Policy, load_policy
from .controllers import Goal, available_skills, register_controller
from .features import policy_features_from_state, sit_goal_features
from .state import CharacterState


def sit_goal(state: CharacterState, goal: Goal | None) -> np.ndarray:
    """The 29 sit-goal features of `goal` for `state` (see module docstring for the goal fields)."""
    if goal is None or goal.target is None:
        raise ValueError("the sit controller needs a goal with a target (the sit target, world m)")
    obj = goal.extra.get("object")
    corners = goal.extra.get("bbox_corners", None if obj is None else obj.bbox_corners)
    facing = goal.extra.get("facing", None if obj is None else obj.facing)
    if corners is None or facing is None:
        raise ValueError("the sit goal needs extra['object'] (an ObjectInfo) or extra['bbox_corners'] "
                         "(8, 3) and extra['facing'] (2,)")
    return sit_goal_features(state.root_pos, state.root_quat, np.asarray(corners, dtype=float),
                             np.asarray(facing, dtype=float)[:2], np.asarray(goal.target, dtype=float))


GoalBuilder = Callable[[CharacterState, Goal | None], np.ndarray]
GOAL_BUILDERS: dict[str, GoalBuilder] = {"sit": sit_goal}
"""Skill -> goal features of a learned policy (its observation is character features + these)."""


class LearnedController:
    """A trained policy for one skill: state + goal -> PD targets."""

    def __init__(self, policy: Policy, goal_builder: GoalBuilder):
        self.policy = policy
        self.skill = policy.skill
        self._goal_builder = goal_builder

    def reset(self) -> None:
        """Stateless (the policies read no history)."""

    def observation(self, state: CharacterState, goal: Goal | None) -> np.ndarray:
        return np.concatenate((policy_features_from_state(state), self._goal_builder(state, goal)))

    def pd_targets(self, state: CharacterState, goal: Goal | None) -> np.ndarray:
        targets = self.policy.pd_targets(self.observation(state, goal))
        if not np.all(np.isfinite(targets)):
            raise ValueError(f"policy '{self.skill}' produced non-finite PD targets")
        return targets


def _factory(skill: str):
    def make(checkpoint: str | None) -> LearnedController:
        if not checkpoint:
            raise ValueError(f"skill '{skill}' needs a policy checkpoint path")
        return LearnedController(load_policy(checkpoint, skill=skill), GOAL_BUILDERS[skill])

    return make


for _skill in GOAL_BUILDERS:
    if _skill not in available_skills():
        register_controller(_skill, _factory(_skill))
