"""Checks on character states shared by training, evaluation and the scheduler (ROS-free).

Heights are world z in m (the floor is z = 0). The fall rule is the one of the reference release: any body
other than the feet below 0.20 m, or the head below 0.30 m.
"""

from __future__ import annotations

import numpy as np

from .humanoid import BODY_NAMES, FOOT_BODIES, HEAD_BODY_ID
from .rotations import quat_rotate
from .state import CharacterState

FALL_BODY_HEIGHT = 0.20
FALL_HEAD_HEIGHT = 0.30
_NON_FOOT = np.array([name not in FOOT_BODIES for name in BODY_NAMES])
_NON_FOOT_NON_HEAD = _NON_FOOT & (np.arange(len(BODY_NAMES)) != HEAD_BODY_ID)


def fallen_mask(body_heights: np.ndarray) -> np.ndarray:
    """(..., 15) body heights → (...) bool: the fall rule, vectorised over leading dimensions."""
    heights = np.asarray(body_heights)
    low_body = np.any(heights[..., _NON_FOOT_NON_HEAD] < FALL_BODY_HEIGHT, axis=-1)
    low_head = heights[..., HEAD_BODY_ID] < FALL_HEAD_HEIGHT
    return low_body | low_head


def fall_reason(state: CharacterState) -> str:
    """"" when the character has not fallen, else which body broke the rule and how low it was."""
    heights = np.asarray(state.body_pos)[:, 2]
    if heights[HEAD_BODY_ID] < FALL_HEAD_HEIGHT:
        return f"fell: head at {heights[HEAD_BODY_ID]:.2f} m (< {FALL_HEAD_HEIGHT:.2f} m)"
    for i in np.flatnonzero(_NON_FOOT_NON_HEAD):
        if heights[i] < FALL_BODY_HEIGHT:
            return f"fell: {BODY_NAMES[i]} at {heights[i]:.2f} m (< {FALL_BODY_HEIGHT:.2f} m)"
    return ""


def upright_tilt_deg(state: CharacterState) -> float:
    """Angle between the pelvis' local +z axis and world +z, degrees (0 = upright)."""
    up = quat_rotate(np.asarray(state.root_quat), np.array([0.0, 0.0, 1.0]))
    return float(np.degrees(np.arccos(np.clip(up[2], -1.0, 1.0))))


def standing_reason(state: CharacterState, start_root_height: float, max_drop: float = 0.05,
                    max_tilt_deg: float = 30.0) -> str:
    """"" while the character stands (not fallen, root within `max_drop` m of its start height and
    the pelvis tilted less than `max_tilt_deg`), else the reason it does not."""
    reason = fall_reason(state)
    if reason:
        return reason
    drop = start_root_height - float(state.root_pos[2])
    if drop > max_drop:
        return f"root {drop * 100:.1f} cm below its start height (> {max_drop * 100:.0f} cm)"
    tilt = upright_tilt_deg(state)
    if tilt > max_tilt_deg:
        return f"pelvis tilted {tilt:.0f} deg (> {max_tilt_deg:.0f} deg)"
    return ""
