"""Error codes of the scheduler, the numbers of ``interscene_msgs/action/ExecuteInstruction``.

nav2 style: 0 = success, 300..399 path planning (the PlanPath.srv codes of
:mod:`interscene_core.planning`, passed through unchanged), 400..499 scheduler. Tests check that the
numbers here and in the .action file agree. Every failure carries a code *and* a human-readable
reason.
"""

from __future__ import annotations

from ..planning import ERROR_NAMES as PLANNING_ERROR_NAMES

NONE = 0
UNKNOWN = 400
MALFORMED_INSTRUCTION = 401
UNKNOWN_OBJECT = 402
UNKNOWN_ACTION = 403
ACTION_NOT_AFFORDED = 404
PLANNING_FAILED = 405          # the planner did not answer (a planner *error* keeps its 3xx code)
STEP_TIMEOUT = 406
FELL = 407
POLICY_UNAVAILABLE = 408
BUSY = 409
CANCELED = 410
SIMULATOR_UNAVAILABLE = 411

SCHEDULER_ERROR_NAMES = {
    NONE: "NONE", UNKNOWN: "UNKNOWN", MALFORMED_INSTRUCTION: "MALFORMED_INSTRUCTION",
    UNKNOWN_OBJECT: "UNKNOWN_OBJECT", UNKNOWN_ACTION: "UNKNOWN_ACTION",
    ACTION_NOT_AFFORDED: "ACTION_NOT_AFFORDED", PLANNING_FAILED: "PLANNING_FAILED",
    STEP_TIMEOUT: "STEP_TIMEOUT", FELL: "FELL", POLICY_UNAVAILABLE: "POLICY_UNAVAILABLE",
    BUSY: "BUSY", CANCELED: "CANCELED", SIMULATOR_UNAVAILABLE: "SIMULATOR_UNAVAILABLE",
}


def error_name(code: int) -> str:
    """The constant's name of a scheduler or planning code ("GOAL_OCCUPIED", "FELL", ...)."""
    return SCHEDULER_ERROR_NAMES.get(code) or PLANNING_ERROR_NAMES.get(code) or str(code)


class InstructionError(ValueError):
    """An instruction that cannot be executed: ``code`` (above), ``reason`` and, when known, the
    0-based ``step_index`` of the offending instruction step (None for the whole instruction)."""

    def __init__(self, code: int, reason: str, step_index: int | None = None):
        where = "" if step_index is None else f"step {step_index}: "
        super().__init__(f"{where}{reason}")
        self.code, self.reason, self.step_index = code, reason, step_index
