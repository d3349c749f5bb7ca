"""Which policy skill runs which executable step, and where learned skills keep their checkpoints.

Skill names follow the motion-clip kinds (motion/clip.py): "stand" (hold the standing pose, no
checkpoint), "tuck" (draw the feet back before a get-up from sitting, scripted: seated_tuck.py, no
checkpoint), "sit", "lie", "getup" (seated -> standing), "getup_lying" (lying on furniture ->
standing), "follow" (trajectory following, the paper's NavCon) and "getup_floor" (get up after a
fall). Every policy node is named ``interscene_policy_<skill>`` (graph_names.policy_node_name).

Checkpoints of learned skills live in ``<policies root>/<skill>/policy.json`` + ``.safetensors``
(the folder form that ``checkpoint.load_policy`` accepts); the default root is ``policies`` in the
working directory.
"""

from __future__ import annotations

import pathlib
from typing import Callable

from .steps import Seat

STAND_SKILL = "stand"
TUCK_SKILL = "tuck"
RECOVER_SKILL = "getup_floor"
ALL_SKILLS = ("stand", "tuck", "sit", "lie", "getup", "getup_lying", "follow", "getup_floor")
"""Every skill the scheduler may ask for, in the order `plan` starts their nodes."""

CHECKPOINT_FREE_SKILLS = frozenset({STAND_SKILL, TUCK_SKILL})
DEFAULT_POLICIES_ROOT = "policies"

GETUP_SKILL_OF_POSTURE = {"sit": "getup", "lie": "getup_lying"}
"""Seat.posture -> the skill that gets the character up from it."""

POSTURE_SKILL = {"sit": "sit", "lie": "lie"}
"""Seat.posture -> the skill that holds it (used by a wait while seated or lying)."""


def _getup_skill(seat: Seat | None) -> str:
    if seat is None:
        raise ValueError("getup needs a seated or lying character")
    return GETUP_SKILL_OF_POSTURE[seat.posture]


def _wait_skill(seat: Seat | None) -> str:
    return STAND_SKILL if seat is None else POSTURE_SKILL[seat.posture]


SKILL_OF_ACTION: dict[str, Callable[[Seat | None], str]] = {
    "sit": lambda seat: "sit",
    "lie": lambda seat: "lie",
    "getup": _getup_skill,
    "tuck": lambda seat: TUCK_SKILL,
    "follow": lambda seat: "follow",
    "wait": _wait_skill,
    "recover": lambda seat: RECOVER_SKILL,
}
"""Executable action -> skill, given where the character is (None = standing) when it starts."""


def skill_for(action: str, seat: Seat | None) -> str:
    """The skill that executes ``action`` from ``seat``; KeyError naming the known actions."""
    if action not in SKILL_OF_ACTION:
        raise KeyError(f"no skill executes action {action!r} (known: {', '.join(SKILL_OF_ACTION)})")
    return SKILL_OF_ACTION[action](seat)


def checkpoint_dir(skill: str, policies_root: str | pathlib.Path = DEFAULT_POLICIES_ROOT) -> pathlib.Path:
    """The folder that holds ``policy.json`` / ``policy.safetensors`` of ``skill``."""
    return pathlib.Path(policies_root) / skill


def has_checkpoint(skill: str, policies_root: str | pathlib.Path = DEFAULT_POLICIES_ROOT) -> bool:
    """Whether both checkpoint files of ``skill`` exist (nothing is loaded or checked here)."""
    folder = checkpoint_dir(skill, policies_root)
    return (folder / "policy.json").is_file() and (folder / "policy.safetensors").is_file()


def deployable_skills(policies_root: str | pathlib.Path = DEFAULT_POLICIES_ROOT) -> tuple[str, ...]:
    """Skills a policy node can be started for: stand and tuck always, learned skills with a checkpoint."""
    return tuple(s for s in ALL_SKILLS if s in CHECKPOINT_FREE_SKILLS or has_checkpoint(s, policies_root))
