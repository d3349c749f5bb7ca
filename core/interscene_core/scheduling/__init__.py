"""The rule-based action scheduler, ROS-free: text instructions, expansion into executable steps
and the per-step rules (completion, time-out, re-planning, falls). The scheduler node
(interscene_scheduler) is a thin ROS shell over this package.

World frame (origin on the floor at the room centre, +z up), metres, simulation seconds.
"""

from . import codes
from .codes import InstructionError, error_name
from ..standing_targets import GETUP_STEP_OUT, STANDING_ROOT_HEIGHT
from .expansion import (RETRY_GETUP_BELOW, RETRY_RETREAT, anchored_to_feet, expand, getup_again, recover_step,
                        resume_after_fall, retry_interaction, seat_after, standing_point)
from .machine import (ACTION_RULES, CONTINUE, FELL, REPLAN, STALLED, SUCCEEDED, TIMED_OUT, ActionRule, Decision,
                      StepProgress, StepRules, evaluate, path_deviation, policy_silence_reason,
                      start_progress, time_limit)
from .skills import (ALL_SKILLS, RECOVER_SKILL, STAND_SKILL, checkpoint_dir, deployable_skills,
                     has_checkpoint, skill_for)
from .steps import DEFAULT_WAIT_S, USER_ACTIONS, ExecStep, Seat, Step
from .text_instructions import parse_text_instruction

__all__ = [
    "ACTION_RULES", "ALL_SKILLS", "ActionRule", "CONTINUE", "DEFAULT_WAIT_S", "Decision", "ExecStep",
    "FELL", "GETUP_STEP_OUT", "InstructionError", "RECOVER_SKILL", "REPLAN", "RETRY_GETUP_BELOW", "RETRY_RETREAT", "STALLED",
    "STANDING_ROOT_HEIGHT", "STAND_SKILL", "SUCCEEDED", "Seat", "Step", "StepProgress", "StepRules",
    "TIMED_OUT", "USER_ACTIONS", "anchored_to_feet", "checkpoint_dir", "codes", "deployable_skills",
    "error_name", "evaluate", "expand", "getup_again", "has_checkpoint", "parse_text_instruction", "path_deviation",
    "policy_silence_reason", "recover_step", "resume_after_fall", "retry_interaction", "seat_after",
    "skill_for", "standing_point", "start_progress", "time_limit",
]
