"""Where a character that gets up from a seat should stand: the get-up target, shared by the
get-up training task and the scheduler (world frame, metres, vectorised over n objects).

Getting up from sitting (:func:`feet_standing_points`, the paper's "computed online according to
the states of foot bodies"): the target lies above the midpoint of the two feet (ankle body
origins) of the state the get-up starts from, at STANDING_ROOT_HEIGHT: the root height of the
standing pose, whose root is right above its ankles' midpoint. So the character stands up where
its feet are. Along the object's facing the point is moved out to at least FEET_TARGET_MIN_AHEAD
ahead of the start root (so the seated state is never within the success radius) and
FEET_TARGET_MIN_OUT in front of the object's front face (the bounding-box side its facing points
to), and in to at most FEET_TARGET_MAX_OUT in front of it (feet stretched far out).

Getting up from lying (:func:`standing_points`): the feet rest on the sofa, so the target lies
GETUP_STEP_OUT in front of the front face, level sideways with the seat point the character
lay at. A get-up (or a recovery)
counts only when the character is also *upright*: its head at least UPRIGHT_HEAD_HEIGHT high; a
lie-down only when it is *lying*: its head at most LYING_HEAD_CLEARANCE above the lie target.
"""

from __future__ import annotations

import numpy as np

from .humanoid import FOOT_BODY_IDS, ROOT_BODY_ID, SPAWN_HEIGHT

STANDING_ROOT_HEIGHT = SPAWN_HEIGHT
"""m: root height of the standing targets (the stand controller settles ~1 cm lower)."""

GETUP_STEP_OUT = 0.25
"""m from the object's front face to the get-up-from-lying target."""

FEET_TARGET_MIN_AHEAD = 0.25
"""m: the least a feet-based get-up target lies ahead of the start root along the facing. Sitting on
the front edge of a high stool with the feet below puts the root ~0.1 m under the standing height
with the head ~1.2 m (upright by UPRIGHT_HEAD_HEIGHT); with only a front-face margin of 0.2 m,
3.1 % of 256 training-database starts (a 0.77 m stool) were upright at the target before moving."""

FEET_TARGET_MIN_OUT = 0.10
FEET_TARGET_MAX_OUT = 0.55
"""m: the range in front of the front face a feet-based get-up target is kept in (the feet
midpoints of the test database's states lie 0.06-0.52 m in front of it, of the hand-over states
0.02-0.55 m, 5th-95th percentile). Standing up where it sat, the get-up checkpoint of
`runs/getup_hold2` held its root a median 0.06 m in front of the front face (0.10 m behind to
0.27 m in front, 5th-95th percentile, 256 test trials): a minimum of 0.25 m instead of 0.10 m
halved the held successes counted on the same 256 training-database rollouts of a later
checkpoint (6.6 % against 14.5 %)."""

UPRIGHT_HEAD_HEIGHT = 1.20
"""m: the lowest head (body origin) height of an upright character, 0.15 m below the standing pose's
1.35 m. The root can reach the get-up target with the body arched against a backrest (head
~0.9-1.0 m); that is not standing."""


LYING_HEAD_CLEARANCE = 0.2
"""m: the highest a lying character's head (body origin) may be above the lie target's height. Lying
in the lie clips, it rests ~1 cm above it; sitting on a sofa's edge at the same point (the lie
target is the sit target there) puts it ~0.7 m above, which is not lying."""


def _front_extent(corners_xy: np.ndarray, facing: np.ndarray, origin_xy: np.ndarray) -> np.ndarray:
    """(n,) m from each object's origin to its front face along its facing."""
    return np.max(np.einsum("nkj,nj->nk", corners_xy - origin_xy[:, None, :], facing), axis=1)


def standing_points(bbox_corners, facing, origin, seat_xy) -> np.ndarray:
    """(n, 3) get-up targets for objects with world bbox corners (n, 8, 3), unit facing (n, 2),
    origin (n, 2+) and the seat points (n, 2+) the characters sat on (only xy is used)."""
    facing = np.asarray(facing, dtype=float)
    origin = np.asarray(origin, dtype=float)[..., :2]
    left = np.stack((-facing[..., 1], facing[..., 0]), axis=-1)
    front = _front_extent(np.asarray(bbox_corners, dtype=float)[..., :2], facing, origin)
    lateral = np.einsum("nj,nj->n", np.asarray(seat_xy, dtype=float)[..., :2] - origin, left)
    xy = origin + facing * (front + GETUP_STEP_OUT)[:, None] + left * lateral[:, None]
    return np.concatenate((xy, np.full((len(xy), 1), STANDING_ROOT_HEIGHT)), axis=1)




def feet_standing_points(body_pos, bbox_corners, facing, origin) -> np.ndarray:
    """(n, 3) get-up targets from sitting for start states with body origins (n, 15, 3) (world,
    BODY_NAMES order): above the midpoint of the feet, moved along the facing to at least
    FEET_TARGET_MIN_AHEAD ahead of the root (pelvis) and FEET_TARGET_MIN_OUT in front of the front
    face of the objects (world bbox corners (n, 8, 3), unit facing (n, 2), origin (n, 2+)), then
    to at most FEET_TARGET_MAX_OUT in front of it."""
    body_xy = np.asarray(body_pos, dtype=float)[..., :2]
    facing = np.asarray(facing, dtype=float)
    origin = np.asarray(origin, dtype=float)[..., :2]
    middle = body_xy[:, FOOT_BODY_IDS].mean(axis=1)
    front = _front_extent(np.asarray(bbox_corners, dtype=float)[..., :2], facing, origin)
    along = np.einsum("nj,nj->n", middle - origin, facing)
    root_along = np.einsum("nj,nj->n", body_xy[:, ROOT_BODY_ID] - origin, facing)
    moved = np.maximum.reduce([along, root_along + FEET_TARGET_MIN_AHEAD, front + FEET_TARGET_MIN_OUT])
    moved = np.minimum(moved, front + FEET_TARGET_MAX_OUT)
    xy = middle + facing * (moved - along)[:, None]
    return np.concatenate((xy, np.full((len(xy), 1), STANDING_ROOT_HEIGHT)), axis=1)
