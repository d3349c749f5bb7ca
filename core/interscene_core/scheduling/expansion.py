"""Instruction steps -> executable steps: the paper's {(k_s, w1), (k_g, w1), (k_f, h1), (k_s, w2), ...}.

World frame, metres. Rules, applied in order while tracking where the character is (standing, or a
:class:`Seat` on one object):

* ``sit X`` / ``lie X``: X must exist and afford the action. If the character is on another object,
  a getup from it is inserted; then a follow step to X's approach point (ObjectInfo.approach_point,
  in front of the object) is inserted unless the previous step already ends there; then the sit /
  lie step with the root target X.sit_target / where a lie step aims on X
  (:func:`interscene_core.lie_step_target.lie_step_target`: a bed's sit target, in front of a sofa's
  lie target). A lie on an object that also affords
  sit (sofas, beds) lies down from sitting: a sit step on X is inserted before it (none when the
  character already sits on X), so the lie policy starts seated, as it is trained
  (``--lie.seated-database``).
* ``getup [X]``: the character must be on X (or on anything, when X is omitted). Its root target is
  a standing point in front of the seat (:func:`standing_point`); the skill depends on the posture
  (skills.GETUP_SKILL_OF_POSTURE). With ``tuck_before_getup`` (``machine.StepRules``, on by default:
  the committed get-up policy is trained from tucked states; False here unless passed) a get-up
  from sitting comes after a tuck step (skill "tuck", TUCK_SECONDS; ``seated_tuck.py``: the knees
  bend to draw the feet back on a low seat), the state a get-up policy trained on a
  ``tuck-seated`` database starts from. Getting up from
  sitting, the runner moves the getup target above the character's feet when the step starts
  (:func:`anchored_to_feet`), where the get-up policy is trained to stand.
* ``walk_to p``: [getup] + a follow step whose path to ``p`` is planned at run time.
* ``follow waypoints``: [getup] + a follow step along the user's path (timed, not planned).
* ``wait d``: standing: the stand skill; seated or lying: the skill that holds that posture.

A fall (machine.py) interrupts a step: :func:`resume_after_fall` inserts a recover step and
re-expands the rest of the instruction from a standing character. A sit that stalls in front of
its seat is tried again: :func:`retry_interaction` inserts a retreat, the walk back to the
approach point and the sit again. A get-up that timed out, or one that counted as done before the
character sank back onto the seat during the next follow step (the root under
``RETRY_GETUP_BELOW``), is engaged again: :func:`getup_again` inserts its tuck and the get-up (and
the follow again).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Mapping, Sequence

import numpy as np

from ..lie_step_target import lie_step_target
from ..scene import ObjectInfo
from ..seated_tuck import TUCK_SECONDS
from ..standing_targets import STANDING_ROOT_HEIGHT, feet_standing_points, standing_points
from . import codes
from .codes import InstructionError
from .skills import GETUP_SKILL_OF_POSTURE, skill_for
from .steps import DEFAULT_WAIT_S, USER_ACTIONS, ExecStep, Seat, Step, finite_xy

RETRY_RETREAT = 0.8
"""m beyond the approach point, along the object's facing, that a retried sit walks back to first,
so that its walk to the approach point arrives facing the seat, as the sit policy is trained to
start (``--sit.approach-heading-deg``)."""

RETRY_GETUP_BELOW = STANDING_ROOT_HEIGHT - 0.2
"""m: a stalled sit that left the root lower than this (sitting on the edge, off the target, or
crouching) gets up before its retreat; the follow policy walks only from standing."""

SAME_POINT_RADIUS = 0.2
"""m: a follow step that already ends this close to an approach point makes another one unneeded."""


def standing_point(info: ObjectInfo, seat_target) -> np.ndarray:
    """(3,) getup target of `info` for a character that sat at ``seat_target``
    (:func:`interscene_core.standing_targets.standing_points`)."""
    return standing_points(np.asarray(info.bbox_corners)[None], np.asarray(info.facing)[None],
                           np.asarray(info.position)[None], np.asarray(seat_target)[None])[0]


def anchored_to_feet(step: ExecStep, info: ObjectInfo, body_pos) -> ExecStep:
    """A getup step from sitting on ``info`` with its target above the feet of the character's
    body origins ``body_pos`` (15, 3) (world, m; standing_targets.feet_standing_points: what the
    get-up policy trains on, from the state it starts in); any other step unchanged."""
    if step.action != "getup" or step.skill != GETUP_SKILL_OF_POSTURE["sit"]:
        return step
    target = feet_standing_points(np.asarray(body_pos, dtype=float)[None], np.asarray(info.bbox_corners)[None],
                                  np.asarray(info.facing)[None], np.asarray(info.position)[None])[0]
    return dataclasses.replace(step, target=target)


def tuck_step(object_name: str, source_index: int) -> ExecStep:
    """The tuck before a get-up from sitting on ``object_name`` (seated_tuck.py; no target, done
    after TUCK_SECONDS)."""
    return ExecStep("tuck", skill_for("tuck", None), source_index, inserted=True, object_name=object_name,
                    duration_s=TUCK_SECONDS)


def recover_step(root_xy, source_index: int = -1) -> ExecStep:
    """Get up after a fall where the character lies: target = standing height above ``root_xy``."""
    x, y = (float(v) for v in np.asarray(root_xy)[:2])
    return ExecStep("recover", skill_for("recover", None), source_index, inserted=True,
                    target=np.array([x, y, STANDING_ROOT_HEIGHT]))


def _seat_target(info: ObjectInfo, posture: str) -> np.ndarray:
    """(3,) world root target of a sit or lie step on `info` (and the seat a get-up from it leaves):
    its sit target, or where a lie step aims (`lie_step_target`)."""
    if posture == "sit":
        return np.asarray(info.sit_target, dtype=float)
    return lie_step_target(info.category, info.sit_target, info.lie_target, info.facing)


class _Expander:
    def __init__(self, objects: Mapping[str, ObjectInfo], seat: Seat | None, first_index: int,
                 tuck_before_getup: bool = False):
        self.objects, self.seat, self.first_index = objects, seat, first_index
        self.tuck_before_getup = tuck_before_getup
        self.out: list[ExecStep] = []

    def object(self, name: str | None, index: int) -> ObjectInfo:
        info = self.objects.get(name or "")
        if info is None:
            known = ", ".join(self.objects) or "none"
            raise InstructionError(codes.UNKNOWN_OBJECT, f"unknown object {name!r} (objects: {known})", index)
        return info

    def getup(self, index: int, inserted: bool) -> None:
        info = self.objects[self.seat.object_name]
        target = standing_point(info, _seat_target(info, self.seat.posture))
        if self.seat.posture == "sit" and self.tuck_before_getup:
            self.out.append(tuck_step(info.name, index))
        self.out.append(ExecStep("getup", skill_for("getup", self.seat), index, inserted,
                                 object_name=info.name, target=target))
        self.seat = None

    def stand_up_first(self, index: int) -> None:
        if self.seat is not None:
            self.getup(index, inserted=True)

    def follow_to(self, goal_xy, index: int, inserted: bool, object_name: str | None = None) -> None:
        goal = np.asarray(goal_xy, dtype=float)
        previous = self.out[-1] if self.out else None
        if inserted and previous is not None and previous.action == "follow":
            end = previous.goal_xy if previous.goal_xy is not None else previous.waypoints[-1]
            if math.dist(end, goal) <= SAME_POINT_RADIUS:
                return
        self.out.append(ExecStep("follow", "follow", index, inserted, object_name=object_name,
                                 goal_xy=goal, target=np.append(goal, 0.0)))

    def interact(self, step: Step, index: int, inserted: bool = False) -> None:
        info = self.object(step.target, index)
        if step.action not in info.affordances:
            affords = ", ".join(sorted(info.affordances)) or "nothing"
            raise InstructionError(codes.ACTION_NOT_AFFORDED, f"{info.name!r} ({info.category}) does not "
                                   f"afford {step.action!r} (it affords: {affords})", index)
        sitting_on_it = self.seat == Seat(info.name, "sit")
        if step.action == "lie" and "sit" in info.affordances and not sitting_on_it:
            self.interact(Step("sit", info.name), index, inserted=True)
            sitting_on_it = True
        if not (step.action == "lie" and sitting_on_it):
            self.stand_up_first(index)
            self.follow_to(info.approach_point, index, inserted=True, object_name=info.name)
        self.out.append(ExecStep(step.action, skill_for(step.action, None), index, inserted, object_name=info.name,
                                 target=_seat_target(info, step.action)))
        self.seat = Seat(info.name, step.action)

    def user_getup(self, step: Step, index: int) -> None:
        if self.seat is None:
            raise InstructionError(codes.MALFORMED_INSTRUCTION, "cannot get up: the character is standing", index)
        if step.target and step.target != self.seat.object_name:
            self.object(step.target, index)
            raise InstructionError(codes.MALFORMED_INSTRUCTION, f"cannot get up from {step.target!r}: the "
                                   f"character is on {self.seat.object_name!r}", index)
        self.getup(index, inserted=False)

    def walk_to(self, step: Step, index: int) -> None:
        try:
            point = finite_xy(step.point if step.point is not None else (), "walk_to point")
        except ValueError as error:
            raise InstructionError(codes.MALFORMED_INSTRUCTION, str(error), index) from None
        self.stand_up_first(index)
        self.follow_to(point, index, inserted=False)

    def follow(self, step: Step, index: int) -> None:
        if not step.waypoints:
            raise InstructionError(codes.MALFORMED_INSTRUCTION, "follow needs at least one waypoint", index)
        try:
            points = np.array([finite_xy(p, f"waypoint {k}") for k, p in enumerate(step.waypoints)])
        except ValueError as error:
            raise InstructionError(codes.MALFORMED_INSTRUCTION, str(error), index) from None
        self.stand_up_first(index)
        self.out.append(ExecStep("follow", "follow", index, waypoints=points, target=np.append(points[-1], 0.0)))

    def wait(self, step: Step, index: int) -> None:
        duration = DEFAULT_WAIT_S if step.duration_s in (None, 0) else float(step.duration_s)
        if not (math.isfinite(duration) and duration > 0):
            raise InstructionError(codes.MALFORMED_INSTRUCTION,
                                   f"wait needs a positive finite duration (s), got {step.duration_s}", index)
        target, name = None, None
        if self.seat is not None:
            name = self.seat.object_name
            target = _seat_target(self.objects[name], self.seat.posture)
        self.out.append(ExecStep("wait", skill_for("wait", self.seat), index, object_name=name,
                                 target=target, duration_s=duration))


_RULES = {"sit": _Expander.interact, "lie": _Expander.interact, "getup": _Expander.user_getup,
          "walk_to": _Expander.walk_to, "follow": _Expander.follow, "wait": _Expander.wait}
assert set(_RULES) == set(USER_ACTIONS)


def expand(steps: Sequence[Step], objects: Mapping[str, ObjectInfo], seat: Seat | None = None,
           first_index: int = 0, tuck_before_getup: bool = False) -> list[ExecStep]:
    """The executable steps of ``steps`` for a character at ``seat`` (None = standing).

    ``objects``: the scene's ObjectInfo by name. ``first_index`` is added to source indices (used
    when re-expanding the tail of an instruction). ``tuck_before_getup``: a tuck step before each
    get-up from sitting (:func:`tuck_step`). Raises :class:`InstructionError` (code, reason,
    instruction step index) for the first step that cannot run; walk_to points are not checked
    against the furniture here: the planner answers that with its own code.
    """
    if not steps:
        raise InstructionError(codes.MALFORMED_INSTRUCTION, "the instruction has no steps")
    expander = _Expander(objects, seat, first_index, tuck_before_getup)
    for offset, step in enumerate(steps):
        rule = _RULES.get(step.action)
        if rule is None:
            raise InstructionError(codes.UNKNOWN_ACTION, f"unknown action {step.action!r} "
                                   f"(known: {', '.join(USER_ACTIONS)})", first_index + offset)
        rule(expander, step, first_index + offset)
    return expander.out


def seat_after(exec_steps: Sequence[ExecStep], seat: Seat | None = None) -> Seat | None:
    """Where a character that starts at ``seat`` is once ``exec_steps`` have all succeeded
    (None = standing)."""
    for step in exec_steps:
        if step.action in ("sit", "lie"):
            seat = Seat(step.object_name, step.action)
        elif step.action in ("getup", "recover", "follow"):
            seat = None
    return seat


def resume_after_fall(steps: Sequence[Step], objects: Mapping[str, ObjectInfo],
                      exec_steps: Sequence[ExecStep], index: int, root_xy,
                      tuck_before_getup: bool = False) -> list[ExecStep]:
    """The step list after ``exec_steps[index]`` ended in a fall at ``root_xy``.

    Keeps the steps up to and including the interrupted one, inserts a recover step, then
    re-expands the instruction from the interrupted step's instruction step for a standing
    character (so a sit gets its follow step, re-planned from where the character got up). Getup
    steps at the start of that tail are dropped: recovering already stood the character up.
    """
    source = exec_steps[index].source_index
    tail = list(steps[source:])
    while tail and tail[0].action == "getup":
        tail.pop(0)
        source += 1
    resumed = expand(tail, objects, None, source, tuck_before_getup) if tail else []
    return list(exec_steps[:index + 1]) + [recover_step(root_xy, exec_steps[index].source_index)] + resumed


def getup_again(exec_steps: Sequence[ExecStep], at: int, getup: ExecStep, tuck_before_getup: bool = False,
                then: ExecStep | None = None) -> list[ExecStep]:
    """``exec_steps`` with a copy of the getup step ``getup`` inserted at position ``at`` (marked
    inserted), after a tuck step where it gets up from sitting and ``tuck_before_getup`` (the tuck
    ends at once for a perched root, machine.py), and before a copy of ``then`` where given (the
    interrupted follow step, planned again from where the character stands). The runner anchors
    the get-up's target to the feet again when it starts (:func:`anchored_to_feet`)."""
    if getup.action != "getup":
        raise ValueError(f"getup_again needs a getup step, got {getup.describe()}")
    again = [dataclasses.replace(getup, inserted=True)]
    if tuck_before_getup and getup.skill == GETUP_SKILL_OF_POSTURE["sit"]:
        again.insert(0, tuck_step(getup.object_name, getup.source_index))
    if then is not None:
        again.append(dataclasses.replace(then, inserted=True, path=None))
    return list(exec_steps[:at]) + again + list(exec_steps[at:])


def retry_interaction(exec_steps: Sequence[ExecStep], index: int, info: ObjectInfo, root_height: float,
                      retreat: float = RETRY_RETREAT, tuck_before_getup: bool = False) -> list[ExecStep]:
    """The step list after the sit ``exec_steps[index]`` on ``info`` stalled with the root
    ``root_height`` m high: keeps the steps up to and including it, then a getup from ``info``
    (after a tuck, with ``tuck_before_getup``) where the root is below ``RETRY_GETUP_BELOW``, a follow step to ``retreat`` m beyond the
    approach point along the object's facing (skippable: left out where no path there can be
    planned), a follow step to the approach point and the same sit again, then the rest unchanged."""
    step = exec_steps[index]
    getup = []
    if root_height < RETRY_GETUP_BELOW:
        seat = Seat(info.name, "sit")
        getup = [tuck_step(info.name, step.source_index)] if tuck_before_getup else []
        getup += [ExecStep("getup", skill_for("getup", seat), step.source_index, inserted=True, object_name=info.name,
                          target=standing_point(info, _seat_target(info, "sit")))]
    approach = np.asarray(info.approach_point, dtype=float)
    back = approach + retreat * np.asarray(info.facing, dtype=float)[:2]
    follows = [ExecStep("follow", "follow", step.source_index, inserted=True, object_name=info.name,
                        goal_xy=goal, target=np.append(goal, 0.0), skippable=skippable)
               for goal, skippable in ((back, True), (approach, False))]
    again = dataclasses.replace(step, inserted=True)
    return list(exec_steps[:index + 1]) + getup + follows + [again] + list(exec_steps[index + 1:])
