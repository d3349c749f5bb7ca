"""Controllers: character state (+ goal) in, PD targets out. ROS-free; the policy nodes wrap them.

A controller is looked up by skill name in a registry, so nodes, the scheduler and evaluation share one
list of skills. Learned skills register a factory that loads a checkpoint; `stand` and `tuck`
(seated_tuck.py) need none.
PD targets are 28 hinge angles in rad, DOF_NAMES order (see humanoid.py).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Protocol

import numpy as np

from .actions import STANDING_POSE_TARGETS
from .seated_tuck import TuckController
from .state import CharacterState


@dataclass(frozen=True)
class Goal:
    """What a skill is asked to do, in the world frame (m). Fields unused by a skill stay None."""

    target: np.ndarray | None = None         # (3,) root target, e.g. a sit target
    object_name: str | None = None
    path_xy: np.ndarray | None = None        # (N, 2) timed path samples for trajectory following
    path_dt: float | None = None             # s between path samples
    extra: dict[str, Any] = field(default_factory=dict)


class Controller(Protocol):
    skill: str

    def reset(self) -> None:
        """Forget any internal state (e.g. observation history) before a new episode or step."""

    def pd_targets(self, state: CharacterState, goal: Goal | None) -> np.ndarray:
        """PD targets (28,) for this state; must be finite."""


class StandController:
    """Holds the upright standing pose (all hinge angles 0) under the PD controllers."""

    skill = "stand"

    def reset(self) -> None:
        pass

    def pd_targets(self, state: CharacterState, goal: Goal | None) -> np.ndarray:
        return STANDING_POSE_TARGETS.copy()


ControllerFactory = Callable[[str | None], Controller]
_REGISTRY: dict[str, ControllerFactory] = {}


def register_controller(skill: str, factory: ControllerFactory) -> None:
    """Register `factory(checkpoint_path_or_None) -> Controller` under `skill` (names are unique)."""
    if skill in _REGISTRY:
        raise ValueError(f"skill '{skill}' is already registered")
    _REGISTRY[skill] = factory


def available_skills() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def make_controller(skill: str, checkpoint: str | None = None) -> Controller:
    """The controller for `skill`; raises ValueError naming the known skills for an unknown one."""
    factory = _REGISTRY.get(skill)
    if factory is None:
        raise ValueError(f"unknown skill '{skill}'; known skills: {', '.join(available_skills())}")
    return factory(checkpoint)


def _make_stand(checkpoint: str | None) -> Controller:
    if checkpoint:
        raise ValueError("skill 'stand' takes no checkpoint")
    return StandController()


register_controller("stand", _make_stand)


def _make_tuck(checkpoint: str | None) -> Controller:
    if checkpoint:
        raise ValueError("skill 'tuck' takes no checkpoint")
    return TuckController()


register_controller("tuck", _make_tuck)


from . import learned_controllers  # noqa: E402,F401  (registers the learned skills, e.g. "sit")
