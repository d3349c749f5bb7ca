"""interscene_msgs <-> the scheduler's ROS-free types (interscene_core.scheduling).

World frame, m, s. InstructionStep: ``waypoints`` hold the walk_to goal (one point) or a follow
path; ``duration`` the wait (0 = default). PolicyGoal and nav_msgs/Path: pose header stamps are
time offsets (s) from the path's start, orientation = heading about +z (x, y, z, w).
"""

from __future__ import annotations

import math
from typing import Mapping

import numpy as np
from geometry_msgs.msg import Point
from interscene_msgs.msg import Instruction, InstructionStep, PlanStepResult, PolicyGoal
from nav_msgs.msg import Path

from interscene_core import graph_names as names
from interscene_core.planning import TimedTrajectory
from interscene_core.scene import ObjectInfo
from interscene_core.scheduling import ExecStep, InstructionError, Step, codes, parse_text_instruction
from interscene_sim.conversions import point_msg, sim_time_msg, time_msg_seconds

from .planner_node import path_msg


def steps_from_instruction(msg: Instruction, objects: Mapping[str, ObjectInfo]) -> list[Step]:
    """The user steps of an Instruction: its ``steps`` if any, else its parsed ``text``.
    Raises InstructionError (MALFORMED_INSTRUCTION for an empty or ill-formed step)."""
    if msg.steps:
        return [step_from_msg(step, index) for index, step in enumerate(msg.steps)]
    if msg.text.strip():
        return parse_text_instruction(msg.text, objects)
    raise InstructionError(codes.MALFORMED_INSTRUCTION, "the instruction has neither steps nor text")


def _xy(point: Point) -> tuple[float, float]:
    return float(point.x), float(point.y)


def step_from_msg(msg: InstructionStep, index: int) -> Step:
    """One InstructionStep -> Step; the action and values are checked later, by expansion."""
    waypoints = tuple(_xy(p) for p in msg.waypoints)
    if msg.action == InstructionStep.ACTION_WALK_TO:
        if len(waypoints) != 1:
            raise InstructionError(codes.MALFORMED_INSTRUCTION, f"walk_to needs exactly one waypoint "
                                   f"(the goal), got {len(waypoints)}", index)
        return Step("walk_to", point=waypoints[0])
    if msg.action == InstructionStep.ACTION_FOLLOW:
        return Step("follow", waypoints=waypoints)
    if msg.action == InstructionStep.ACTION_WAIT:
        return Step("wait", duration_s=float(msg.duration) or None)
    return Step(msg.action, target=msg.target or None)


def step_to_msg(step: Step) -> InstructionStep:
    msg = InstructionStep(action=step.action, target=step.target or "")
    if step.point is not None:
        msg.waypoints = [point_msg((*step.point, 0.0))]
    msg.waypoints += [point_msg((x, y, 0.0)) for x, y in step.waypoints]
    msg.duration = float(step.duration_s or 0.0)
    return msg


def exec_step_to_msg(step: ExecStep) -> InstructionStep:
    """An executable step as an InstructionStep: follow steps carry their goal (or the user path)
    as waypoints and the object they approach as target; a recovery has action "recover"."""
    msg = InstructionStep(action=step.action, target=step.object_name or "")
    if step.goal_xy is not None:
        msg.waypoints = [point_msg((*step.goal_xy, 0.0))]
    elif step.waypoints is not None:
        msg.waypoints = [point_msg((x, y, 0.0)) for x, y in step.waypoints]
    msg.duration = float(step.duration_s or 0.0)
    return msg


def instruction_from_steps(steps: list[Step], instruction_id: str = "", text: str = "") -> Instruction:
    msg = Instruction(id=instruction_id, text=text)
    msg.header.frame_id = names.WORLD_FRAME
    msg.steps = [step_to_msg(s) for s in steps]
    return msg


def trajectory_from_path(msg: Path, dt: float = 0.1) -> TimedTrajectory:
    """A timed path (poses stamped with time offsets) -> TimedTrajectory; ValueError if empty or
    not strictly increasing in time."""
    if not msg.poses:
        raise ValueError("empty path")
    times = np.array([time_msg_seconds(p.header.stamp) for p in msg.poses])
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses])
    if not (np.all(np.isfinite(xy)) and np.all(np.diff(times) > 0)):
        raise ValueError("path poses must be finite with strictly increasing stamps")
    yaw = np.array([2.0 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in msg.poses])
    steps = np.diff(times)
    speeds = np.append(np.linalg.norm(np.diff(xy, axis=0), axis=1) / steps, 0.0) if len(xy) > 1 else np.zeros(1)
    return TimedTrajectory(times - times[0], xy, yaw, speeds, float(np.median(steps)) if len(steps) else dt)


def policy_goal_msg(step: ExecStep, instruction_id: str, step_index: int, now: float,
                    path_start_time: float | None) -> PolicyGoal:
    """The goal for ``step.skill`` published at sim time ``now`` (s)."""
    msg = PolicyGoal(instruction_id=instruction_id, step_index=step_index, skill=step.skill,
                     object_name=step.object_name or "")
    msg.header.stamp = sim_time_msg(now)
    msg.header.frame_id = names.WORLD_FRAME
    if step.target is not None:
        msg.has_target = True
        msg.target = point_msg(step.target)
    if step.path is not None:
        msg.path = path_msg(step.path.times, step.path.positions, step.path.headings)
        msg.path_start_time = float(path_start_time if path_start_time is not None else now)
    return msg


def step_result_msg(step: ExecStep, success: bool, duration_s: float, final_error: float,
                    code: int, reason: str) -> PlanStepResult:
    """One executed step's outcome. A step that never ran: success False, code 0, reason "not run: ..."."""
    return PlanStepResult(step=exec_step_to_msg(step), success=success, duration=float(duration_s),
                          final_error=float(final_error), error_code=int(code), reason=reason)
