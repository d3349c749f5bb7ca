"""The two step types of the scheduler: what a user asks for, and what the scheduler executes.

World frame throughout (origin on the floor at the room centre, +z up), metres and seconds.

* :class:`Step` is one user step of an instruction, e.g. ``sit chair_1`` or ``walk_to 2 1.5``.
* :class:`ExecStep` is one executable step after expansion (expansion.py): it names the policy
  skill that runs it, its root target, and for a follow step the path goal (planned at run time)
  or the timed path itself.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..planning import TimedTrajectory

USER_ACTIONS = ("sit", "lie", "getup", "walk_to", "follow", "wait")
"""Actions an instruction may contain (the InstructionStep.ACTION_* constants)."""

OBJECT_ACTIONS = ("sit", "lie", "getup")
DEFAULT_WAIT_S = 5.0
"""s of a wait step whose duration is 0 / not given."""


@dataclass(frozen=True)
class Step:
    """One instruction step as the user wrote it.

    ``target``: object name (sit / lie / getup; None for getup = the object the character is on).
    ``point``: walk_to goal, world xy (m). ``waypoints``: follow, a user path of world xy points
    (m). ``duration_s``: wait, s (None = DEFAULT_WAIT_S).
    """

    action: str
    target: str | None = None
    point: tuple[float, float] | None = None
    waypoints: tuple[tuple[float, float], ...] = ()
    duration_s: float | None = None

    def __str__(self) -> str:
        if self.action == "walk_to" and self.point is not None:
            return f"walk_to {self.point[0]:g} {self.point[1]:g}"
        if self.action == "follow":
            return "follow " + ", ".join(f"{x:g} {y:g}" for x, y in self.waypoints)
        if self.action == "wait":
            return f"wait {self.duration_s if self.duration_s is not None else DEFAULT_WAIT_S:g}"
        return f"{self.action} {self.target}" if self.target else self.action

    @classmethod
    def from_plan_step(cls, plan_step) -> "Step":
        """From a scene file's :class:`interscene_core.scene.PlanStep`."""
        return cls(plan_step.action, target=plan_step.target, point=plan_step.point,
                   duration_s=plan_step.duration_s)


@dataclass(frozen=True)
class Seat:
    """Where the character is when not standing: on ``object_name``, ``posture`` "sit" or "lie"."""

    object_name: str
    posture: str


@dataclass(frozen=True, eq=False)
class ExecStep:
    """One executable step.

    ``action``: sit, lie, getup, follow, wait, tuck or recover. ``skill``: the policy that runs it
    (skills.py). ``source_index``: the instruction step it serves (-1 for a recovery);
    ``inserted``: added by expansion, not written by the user. ``target`` (3,): the root target
    (sit / lie target, getup standing point, recover standing height; for follow the path end at
    z = 0). ``goal_xy`` (2,): where a follow step's path must end (planned at run time);
    ``waypoints`` (K, 2): a user path (timed, not planned). ``path``: the timed path of a follow
    step once planned. ``duration_s``: wait, tuck. ``skippable``: a follow step that is left out when its
    path cannot be planned, instead of failing the instruction (the retreat of a retry).
    """

    action: str
    skill: str
    source_index: int
    inserted: bool = False
    object_name: str | None = None
    target: np.ndarray | None = None
    goal_xy: np.ndarray | None = None
    waypoints: np.ndarray | None = None
    duration_s: float | None = None
    path: TimedTrajectory | None = None
    skippable: bool = False

    @property
    def needs_path(self) -> bool:
        return self.action == "follow"

    def with_path(self, path: TimedTrajectory) -> "ExecStep":
        """This step following ``path``; its target becomes the path's end (z = 0)."""
        end = np.append(np.asarray(path.positions[-1], dtype=float), 0.0)
        return dataclasses.replace(self, path=path, target=end)

    def describe(self) -> str:
        """A short text for logs and status: "follow to (1.60, 1.57) for chair_1", "sit chair_1"."""
        if self.action == "follow":
            goal = self.goal_xy if self.goal_xy is not None else self.waypoints[-1]
            towards = f" for {self.object_name}" if self.object_name else ""
            return f"follow to ({goal[0]:.2f}, {goal[1]:.2f}){towards}"
        if self.action == "wait":
            return f"wait {self.duration_s:g} s ({self.skill})"
        if self.action == "recover":
            return "recover (get up after a fall)"
        return f"{self.action} {self.object_name}"


def finite_xy(values, what: str) -> tuple[float, float]:
    """(x, y) floats from a 2-sequence; ValueError naming ``what`` if not two finite numbers."""
    try:
        x, y = (float(v) for v in values)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be two numbers (x y, m), got {values!r}") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{what} must be finite, got ({x}, {y})")
    return x, y
