"""Controllers backed by trained policies (checkpoint.load_policy + features), registered by skill.

Importing this module registers the factory of every skill in `GOAL_BUILDERS` with
`controllers.register_controller`; the factory takes the path of a policy checkpoint
(``<stem>.json`` / ``.safetensors`` or the stem) and refuses a checkpoint of another skill or one
that does not match this build (checkpoint.PolicyMismatchError).

The sit controller reads, from `controllers.Goal` (world frame, m):
  * ``target`` (3,): the sit target (e.g. ObjectInfo.sit_target);
  * ``extra["object"]``: the target's `scene.ObjectInfo` (its bbox_corners and facing), or
    ``extra["bbox_corners"]`` (8, 3) and ``extra["facing"]`` (2,) directly.
The getup controller reads the same, with ``target`` the standing point above the feet of the
state it starts from (`standing_targets.feet_standing_points`, what the scheduler's getup step
from sitting carries). The lie controller
reads the same with ``target`` the lie target (ObjectInfo.lie_target), getup_lying with the
standing point of the object the character lies on (the scheduler takes the lie target as the
seat point).
The getup_floor controller (fall recovery) reads only ``target`` (3,): the standing root height
above where the character fell (`scheduling.expansion.recover_step`); its goal is
`features.target_goal_features`. A getup_floor checkpoint may instead be a floor-rise checkpoint
(`floor_rise`: keyframes that lift the character, then the follow policy to stand), which ignores
the goal.
The follow controller reads ``path_xy`` (N, 2) (the timed root path, world m) with its sample
times: ``extra["path_times"]`` (N,) s from the path's start (the policy node fills them from the
PolicyGoal's pose stamps), else ``k * path_dt``; and ``extra["path_start_time"]`` (simulation s at
which the first sample is due; 0 if absent). Its goal is `features.follow_goal_features` of
`planning.future_targets(path, state.time - path_start_time)`: the 10 root xy targets of the next
1.0 s, as the follow training task computes them.
Inference is numpy, batch 1: features -> normalise -> MLP -> action mean -> PD targets (28, rad).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from .checkpoint import Policy, load_policy
from .controllers import Goal, available_skills, register_controller
from .floor_rise import FloorRiseController, is_floor_rise
from .features import (FOLLOW_TARGET_DT, FOLLOW_TARGETS, follow_goal_features,
                       policy_features_from_state, sit_goal_features, target_goal_features)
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


def target_goal(state: CharacterState, goal: Goal | None) -> np.ndarray:
    """The 3 target-goal features of `goal` (its ``target``, world m) for `state`."""
    if goal is None or goal.target is None:
        raise ValueError("the getup_floor controller needs a goal with a target (where to stand, world m)")
    return target_goal_features(state.root_pos, state.root_quat, np.asarray(goal.target, dtype=float))


def goal_trajectory(goal: Goal):
    """The timed path of a follow `goal` (a `planning.TimedTrajectory`) and the simulation time (s)
    its first sample is due."""
    # Imported here: the planning package pulls in scipy, MuJoCo and the scene compiler (~1 s),
    # which every importer of the controller registry would otherwise pay.
    from .planning.trajectory import TimedTrajectory

    if goal.path_xy is None or len(goal.path_xy) == 0:
        raise ValueError("the follow controller needs a goal with path_xy (the timed root path, world m)")
    xy = np.asarray(goal.path_xy, dtype=float).reshape(-1, 2)
    times = goal.extra.get("path_times")
    if times is None:
        if len(xy) > 1 and not goal.path_dt:
            raise ValueError("the follow goal needs extra['path_times'] or path_dt for its path samples")
        times = np.arange(len(xy)) * (goal.path_dt or 0.0)
    times = np.asarray(times, dtype=float)
    if times.shape != (len(xy),) or not (np.all(np.isfinite(xy)) and np.all(np.diff(times) > 0)):
        raise ValueError("the follow path needs finite points with one strictly increasing time each")
    zeros = np.zeros(len(xy))
    dt = float(np.median(np.diff(times))) if len(xy) > 1 else FOLLOW_TARGET_DT
    return (TimedTrajectory(times, xy, zeros, zeros, dt),
            float(goal.extra.get("path_start_time", 0.0) or 0.0))


def follow_goal(state: CharacterState, goal: Goal | None) -> np.ndarray:
    """The 20 follow-goal features of `goal` for `state` (see module docstring for the goal fields)."""
    if goal is None:
        raise ValueError("the follow controller needs a goal with path_xy (the timed root path, world m)")
    from .planning.trajectory import future_targets

    path, start = goal_trajectory(goal)
    targets = future_targets(path, state.time - start, FOLLOW_TARGETS, FOLLOW_TARGET_DT)
    return follow_goal_features(state.root_pos, state.root_quat, targets)


GoalBuilder = Callable[[CharacterState, Goal | None], np.ndarray]
GOAL_BUILDERS: dict[str, GoalBuilder] = {"sit": sit_goal, "getup": sit_goal, "lie": sit_goal,
                                         "getup_lying": sit_goal, "getup_floor": target_goal,
                                         "follow": follow_goal}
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
        if skill == "getup_floor" and is_floor_rise(checkpoint):
            return FloorRiseController(checkpoint)
        return LearnedController(load_policy(checkpoint, skill=skill), GOAL_BUILDERS[skill])

    return make


for _skill in GOAL_BUILDERS:
    if _skill not in available_skills():
        register_controller(_skill, _factory(_skill))
