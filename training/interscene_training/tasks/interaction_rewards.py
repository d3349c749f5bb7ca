"""Task rewards of the interaction tasks (sit, lie), as pure functions vectorised over environments.

World frame, metres, seconds; root quaternions (w, x, y, z). The sit reward is the released sit
code's (0.7 near + 0.3 far); the lie reward changes only the near term (paper, Sec. "Learning to
Lie Down").
"""

from __future__ import annotations

import numpy as np

from interscene_core.motion.synthesis.lying import LYING_HEAD_REACH
from interscene_core.rotations import heading_angle


def sit_task_reward(root_pos, prev_root_pos, root_quat, target, object_xy, dt: float,
                    target_speed: float = 1.5, near_distance_sq: float = 0.5) -> np.ndarray:
    """0.7 near + 0.3 far, vectorised over envs (arrays (n, 3), (n, 4), object_xy (n, 2)).

    near = exp(-10 |target - root|^2) (3D); far: `far_reward`.
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    near = np.exp(-10.0 * np.sum((np.asarray(target) - root_pos) ** 2, axis=-1))
    far = far_reward(root_pos, prev_root_pos, root_quat, object_xy, dt, target_speed, near_distance_sq)
    return 0.7 * near + 0.3 * far


def far_reward(root_pos, prev_root_pos, root_quat, object_xy, dt: float, target_speed: float = 1.5,
               near_distance_sq: float = 0.5) -> np.ndarray:
    """The far term of the sit and lie rewards (released sit code), per env.

    far = 0.5 exp(-0.5 d^2) + 0.4 exp(-2 e^2) + 0.1 f, d = horizontal root-to-object-origin
    distance, e = max(0, target_speed - v) with v the root's horizontal speed towards the object
    over the last control step (the velocity term is 0 when v <= 0), f = max(0, heading .
    direction to object); far = 1 where d^2 < near_distance_sq.
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    delta = np.asarray(object_xy) - root_pos[:, :2]
    d_sq = np.sum(delta**2, axis=-1)
    direction = delta / np.maximum(np.sqrt(d_sq), 1e-9)[:, None]
    speed = np.sum(direction * (root_pos[:, :2] - np.asarray(prev_root_pos)[:, :2]), axis=-1) / dt
    velocity = np.where(speed <= 0.0, 0.0, np.exp(-2.0 * np.maximum(0.0, target_speed - speed) ** 2))
    yaw = heading_angle(root_quat)
    facing = np.maximum(0.0, direction[:, 0] * np.cos(yaw) + direction[:, 1] * np.sin(yaw))
    far = 0.5 * np.exp(-0.5 * d_sq) + 0.4 * velocity + 0.1 * facing
    return np.where(d_sq < near_distance_sq, 1.0, far)


def lie_task_reward(root_pos, prev_root_pos, root_quat, head_height, target, object_xy, dt: float,
                    target_speed: float = 1.5, near_distance_sq: float = 0.5,
                    head_xy_error=0.0) -> np.ndarray:
    """0.7 near + 0.3 far with the lie-down near term
    exp(-10 (|target - root|^2 + (target_z - head_z)^2 + head_xy_error)) (paper, "Learning to Lie
    Down": the head's target height is the target's height; `head_xy_error` (n,) m^2, 0 in the
    paper, e.g. `lying_head_error`); far: `far_reward`. head_height (n,): the head body's z (m).
    """
    root_pos = np.asarray(root_pos, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    error = np.sum((target - root_pos) ** 2, axis=-1) + (target[:, 2] - np.asarray(head_height)) ** 2
    error = error + np.asarray(head_xy_error, dtype=np.float64)
    far = far_reward(root_pos, prev_root_pos, root_quat, object_xy, dt, target_speed, near_distance_sq)
    return 0.7 * np.exp(-10.0 * error) + 0.3 * far


def lying_head_error(root_xy, head_xy, head_dirs, reach: float = LYING_HEAD_REACH) -> np.ndarray:
    """(n,) squared horizontal distance (m^2) of the head from the nearer of its lying places:
    root_xy + reach * head_dirs[:, k] for k = 0, 1. root_xy, head_xy (n, 2) world m; head_dirs
    (n, 2, 2) world unit vectors (`ObjectPool.lie_head_dirs` turned by the object's yaw)."""
    places = np.asarray(root_xy, dtype=np.float64)[:, None, :] + reach * np.asarray(head_dirs)
    squared = np.sum((np.asarray(head_xy, dtype=np.float64)[:, None, :] - places) ** 2, axis=-1)
    return squared.min(axis=1)
