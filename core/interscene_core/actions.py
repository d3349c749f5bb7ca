"""Policy action ↔ PD target mapping (pure functions of arrays, no simulator needed).

Actions are 28 numbers in [-1, 1] (clamped here), in DOF_NAMES order. A PD target is a hinge
angle in radians, the setpoint of that DoF's position actuator:

    target = PD_OFFSET + PD_SCALE · clip(action, -1, 1)

3-DoF joints: offset 0, scale = min(1.2 × the largest |limit| of the joint's three axes, π), the
same for all three axes. 1-DoF joints (knees, elbows): offset = middle of the range, scale =
0.7 × range width. Targets may therefore lie outside the joint range; MuJoCo clamps the control
to the range (ctrlrange), and `validate_pd_targets` clamps before anything is sent.
"""

from __future__ import annotations

import numpy as np

from .humanoid import DOF_NAMES, DOF_OFFSETS, DOF_RANGE_HIGH, DOF_RANGE_LOW, JOINT_NUM_DOF, NUM_DOF


def _pd_offset_and_scale() -> tuple[np.ndarray, np.ndarray]:
    offset = np.zeros(NUM_DOF)
    scale = np.zeros(NUM_DOF)
    for start, count in zip(DOF_OFFSETS, JOINT_NUM_DOF):
        dofs = slice(start, start + count)
        low, high = DOF_RANGE_LOW[dofs], DOF_RANGE_HIGH[dofs]
        if count == 3:
            largest_limit = max(np.abs(low).max(), np.abs(high).max())
            scale[dofs] = min(1.2 * largest_limit, np.pi)
        else:
            offset[dofs] = 0.5 * (low + high)
            scale[dofs] = 0.7 * (high - low)
    offset.flags.writeable = False
    scale.flags.writeable = False
    return offset, scale


PD_OFFSET, PD_SCALE = _pd_offset_and_scale()

STANDING_POSE_TARGETS = np.zeros(NUM_DOF)
"""All hinge angles zero: the upright standing pose the model is built in (radians)."""
STANDING_POSE_TARGETS.flags.writeable = False


def action_to_pd_target(actions: np.ndarray) -> np.ndarray:
    """Map actions (..., 28), clamped to [-1, 1], to PD targets (..., 28) in radians."""
    actions = np.clip(np.asarray(actions, dtype=np.float64), -1.0, 1.0)
    return PD_OFFSET + PD_SCALE * actions


def pd_target_to_action(targets: np.ndarray) -> np.ndarray:
    """Inverse of `action_to_pd_target` (not clamped: targets beyond the reach give |a| > 1).

    Every target inside the joint ranges maps to an action inside [-1, 1].
    """
    return (np.asarray(targets, dtype=np.float64) - PD_OFFSET) / PD_SCALE


def clamp_to_joint_ranges(targets: np.ndarray) -> np.ndarray:
    """Clip PD targets (..., 28) in radians to [DOF_RANGE_LOW, DOF_RANGE_HIGH]."""
    return np.clip(np.asarray(targets, dtype=np.float64), DOF_RANGE_LOW, DOF_RANGE_HIGH)


def validate_pd_targets(targets) -> tuple[bool, np.ndarray | None, str]:
    """Check one vector of 28 PD targets (radians, DOF_NAMES order) before it drives the robot.

    Returns (ok, clamped, reason). Rejected input (wrong size, not numeric, NaN/inf) gives
    (False, None, why). Accepted input gives (True, targets clamped to the joint ranges, note), where
    the note is "" if nothing was clamped, else says which DoFs were clamped.
    """
    try:
        values = np.asarray(targets, dtype=np.float64)
    except (TypeError, ValueError) as error:
        return False, None, f"PD targets are not numeric: {error}"
    if values.shape != (NUM_DOF,):
        return False, None, f"expected {NUM_DOF} PD targets, got shape {values.shape}"
    bad = ~np.isfinite(values)
    if bad.any():
        names = ", ".join(DOF_NAMES[i] for i in np.flatnonzero(bad))
        return False, None, f"non-finite PD targets for: {names}"
    clamped = clamp_to_joint_ranges(values)
    changed = np.flatnonzero(clamped != values)
    if changed.size == 0:
        return True, clamped, ""
    names = ", ".join(DOF_NAMES[i] for i in changed)
    return True, clamped, f"clamped {changed.size} target(s) to joint range: {names}"
