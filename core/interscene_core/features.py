"""Observation features shared by training and the policy nodes: pure, vectorised numpy functions.

Every function takes world-frame arrays with any leading batch dimensions ``...`` and returns
float64 features ``(..., size)``. Units: m, m/s, rad/s. Quaternions are (w, x, y, z). Bodies are in
BODY_NAMES order, DoFs in DOF_NAMES order (humanoid.py).

**Heading frame**: the world frame turned about +z by the inverse of the root's heading (the yaw of
the pelvis' local +x axis), so the character faces +x and +z stays up; it is *not* translated, so
positions are always taken relative to the root first. Rotating and translating the whole world
about/along z leaves every feature here unchanged (heights are measured from the floor, z = 0).

Layouts (each slice is contiguous, in this order; the ``*_LAYOUT`` tuples are the contract that
checkpoints record):

Policy character state, 223 (`policy_character_features`):
  ====================  ====  ==========================================================
  root_height             1   root (pelvis) z above the floor
  body_pos                42  the 14 non-root bodies minus the root position, heading frame
  body_rot                90  all 15 body rotations as 6D (rotated x axis, rotated z axis),
                              expressed in the heading frame
  body_lin_vel            45  all 15 body-origin linear velocities, heading frame
  body_ang_vel            45  all 15 body angular velocities, heading frame
  ====================  ====  ==========================================================

Sit goal, 29 (`sit_goal_features`):
  ====================  ====  ==========================================================
  object_bbox             24  the 8 bounding-box corners of the target object minus the root,
                              heading frame, corner-major (corner k: x, y, z)
  object_facing            2  the object's facing direction (unit xy) in the heading frame
  sit_target               3  sit target minus the root, heading frame
  ====================  ====  ==========================================================

The lie, getup and getup_lying policies see the sit goal layout too (target: the lie target, or
the standing point in front of the object).

Target goal, 3 (`target_goal_features`; the getup_floor policy, fall recovery):
  ====================  ====  ==========================================================
  target                   3  standing target (standing root height above where the
                              character fell) minus the root, heading frame
  ====================  ====  ==========================================================

Discriminator frame, 125 (`discriminator_frame`; stacked over several frames by the trainer):
  ====================  ====  ==========================================================
  root_height             1   root z above the floor
  root_rot                 6  root rotation as 6D in the heading frame
  root_lin_vel             3  root linear velocity, heading frame
  root_ang_vel             3  root angular velocity, heading frame
  joint_rot               72  the 12 joints' rotations (child body relative to parent) as 6D:
                              the rotation MuJoCo realises, Rx(a) Ry(b) Rz(c) for a 3-DoF joint's
                              hinges a, b, c, Ry(t) for a 1-DoF joint (the Isaac Gym release read
                              its spherical joints' exp-map DoFs; this is the same rotation here)
  dof_vel                 28  hinge velocities (rad/s)
  key_body_pos            12  hands and feet (KEY_BODY_NAMES order) minus the root, heading frame
  ====================  ====  ==========================================================

Follow goal, 20 (`follow_goal_features`; the trajectory-following policy, paper Sec. 3.4):
  ====================  ====  ==========================================================
  trajectory              20  the root xy targets of the next 1.0 s, FOLLOW_TARGETS (10) points
                              FOLLOW_TARGET_DT (0.1 s) apart, the first at the current time
                              (the paper's p_t .. p_t+9), minus the root xy, heading frame,
                              point-major (point k: x, y)
  ====================  ====  ==========================================================

Object state, 35 (`object_state_features`; the discriminator's object conditioning, paper Sec. 3.3):
  ====================  ====  ==========================================================
  object_pos               3  object origin minus the root, heading frame
  object_rot               6  object rotation as 6D in the heading frame
  object_facing            2  object facing direction (unit xy), heading frame
  object_bbox             24  as in the sit goal
  ====================  ====  ==========================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .humanoid import BODY_NAMES, DOF_OFFSETS, JOINT_NUM_DOF, KEY_BODY_NAMES, NUM_BODIES, NUM_DOF


@dataclass(frozen=True)
class FeatureSlice:
    """One named, contiguous slice of a feature vector."""

    name: str
    size: int
    help: str


Layout = tuple[FeatureSlice, ...]

POLICY_CHARACTER_LAYOUT: Layout = (
    FeatureSlice("root_height", 1, "root z above the floor (m)"),
    FeatureSlice("body_pos", 3 * (NUM_BODIES - 1), "non-root bodies minus root, heading frame (m)"),
    FeatureSlice("body_rot", 6 * NUM_BODIES, "body rotations as 6D, heading frame"),
    FeatureSlice("body_lin_vel", 3 * NUM_BODIES, "body linear velocities, heading frame (m/s)"),
    FeatureSlice("body_ang_vel", 3 * NUM_BODIES, "body angular velocities, heading frame (rad/s)"),
)
SIT_GOAL_LAYOUT: Layout = (
    FeatureSlice("object_bbox", 24, "object bounding-box corners minus root, heading frame (m)"),
    FeatureSlice("object_facing", 2, "object facing direction xy, heading frame"),
    FeatureSlice("sit_target", 3, "sit target minus root, heading frame (m)"),
)
TARGET_GOAL_LAYOUT: Layout = (
    FeatureSlice("target", 3, "standing target minus root, heading frame (m)"),
)
FOLLOW_TARGETS = 10
"""Future root targets of the follow goal (the paper's p_t .. p_t+9)."""
FOLLOW_TARGET_DT = 0.1
"""s between the follow goal's targets; the first is at the current time."""
FOLLOW_GOAL_LAYOUT: Layout = (
    FeatureSlice("trajectory", 2 * FOLLOW_TARGETS,
                 "root xy targets at t, t+0.1, ..., t+0.9 s minus root xy, heading frame (m)"),
)
DISCRIMINATOR_FRAME_LAYOUT: Layout = (
    FeatureSlice("root_height", 1, "root z above the floor (m)"),
    FeatureSlice("root_rot", 6, "root rotation as 6D, heading frame"),
    FeatureSlice("root_lin_vel", 3, "root linear velocity, heading frame (m/s)"),
    FeatureSlice("root_ang_vel", 3, "root angular velocity, heading frame (rad/s)"),
    FeatureSlice("joint_rot", 6 * len(JOINT_NUM_DOF), "joint rotations (child in parent) as 6D"),
    FeatureSlice("dof_vel", NUM_DOF, "hinge velocities (rad/s)"),
    FeatureSlice("key_body_pos", 3 * len(KEY_BODY_NAMES), "hands and feet minus root, heading frame (m)"),
)
OBJECT_STATE_LAYOUT: Layout = (
    FeatureSlice("object_pos", 3, "object origin minus root, heading frame (m)"),
    FeatureSlice("object_rot", 6, "object rotation as 6D, heading frame"),
    FeatureSlice("object_facing", 2, "object facing direction xy, heading frame"),
    FeatureSlice("object_bbox", 24, "object bounding-box corners minus root, heading frame (m)"),
)


def layout_size(layout: Layout) -> int:
    return sum(s.size for s in layout)


def layout_slices(layout: Layout) -> dict[str, slice]:
    """Name -> slice into the feature vector (names are unique within a layout)."""
    out, start = {}, 0
    for item in layout:
        out[item.name] = slice(start, start + item.size)
        start += item.size
    return out


def layout_to_json(layout: Layout) -> list[dict]:
    return [{"name": s.name, "size": s.size} for s in layout]


POLICY_CHARACTER_SIZE = layout_size(POLICY_CHARACTER_LAYOUT)  # 223
SIT_GOAL_SIZE = layout_size(SIT_GOAL_LAYOUT)  # 29
FOLLOW_GOAL_SIZE = layout_size(FOLLOW_GOAL_LAYOUT)  # 20
TARGET_GOAL_SIZE = layout_size(TARGET_GOAL_LAYOUT)  # 3
DISCRIMINATOR_FRAME_SIZE = layout_size(DISCRIMINATOR_FRAME_LAYOUT)  # 125
OBJECT_STATE_SIZE = layout_size(OBJECT_STATE_LAYOUT)  # 35

_KEY_BODY_IDS = np.array([BODY_NAMES.index(n) for n in KEY_BODY_NAMES])


def _joint_angle_index() -> tuple[np.ndarray, np.ndarray]:
    """(12, 3) DoF indices and 0/1 mask turning dof_pos into (a, b, c) hinge angles per joint
    (about x, y, z; a 1-DoF joint has only b, about y)."""
    index = np.zeros((len(JOINT_NUM_DOF), 3), dtype=np.int64)
    mask = np.zeros((len(JOINT_NUM_DOF), 3))
    for j, (start, count) in enumerate(zip(DOF_OFFSETS, JOINT_NUM_DOF)):
        if count == 3:
            index[j] = (start, start + 1, start + 2)
            mask[j] = 1.0
        else:  # 1-DoF hinge about y
            index[j] = (start, start, start)
            mask[j, 1] = 1.0
    return index, mask


_ANGLE_INDEX, _ANGLE_MASK = _joint_angle_index()


def quat_axes_6d(q: np.ndarray) -> np.ndarray:
    """(..., 6): the rotated local x axis then the rotated local z axis of unit quaternions (..., 4)
    (= rotations.quat_to_tan_norm, written out for speed)."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    out = np.empty(q.shape[:-1] + (6,))
    out[..., 0] = 1.0 - 2.0 * (y * y + z * z)
    out[..., 1] = 2.0 * (x * y + w * z)
    out[..., 2] = 2.0 * (x * z - w * y)
    out[..., 3] = 2.0 * (x * z + w * y)
    out[..., 4] = 2.0 * (y * z - w * x)
    out[..., 5] = 1.0 - 2.0 * (x * x + y * y)
    return out


class HeadingFrame:
    """The inverse heading rotation of a batch of root quaternions (..., 4), applied to vectors,
    6D rotations and quaternions. The heading is the yaw of the root's rotated local x axis."""

    def __init__(self, root_quat: np.ndarray):
        q = np.asarray(root_quat, dtype=np.float64)
        w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
        yaw = np.arctan2(2.0 * (x * y + w * z), 1.0 - 2.0 * (y * y + z * z))
        self.yaw = yaw
        self.cos = np.cos(yaw)
        self.sin = np.sin(yaw)

    def vectors(self, v: np.ndarray, extra_dims: int = 0) -> np.ndarray:
        """Rotate (..., [K,] 3) (or xy-only (..., 2)) world vectors into the heading frame;
        `extra_dims` = number of K axes between the batch axes and the last one."""
        v = np.asarray(v, dtype=np.float64)
        c = self.cos.reshape(self.cos.shape + (1,) * extra_dims)
        s = self.sin.reshape(self.sin.shape + (1,) * extra_dims)
        out = np.empty(np.broadcast_shapes(v.shape, c.shape + (v.shape[-1],)))
        out[..., 0] = c * v[..., 0] + s * v[..., 1]
        out[..., 1] = c * v[..., 1] - s * v[..., 0]
        out[..., 2:] = v[..., 2:]
        return out

    def rotations_6d(self, q: np.ndarray, extra_dims: int = 0) -> np.ndarray:
        """6D features (..., [K,] 6) of world quaternions (..., [K,] 4) seen in the heading frame."""
        axes = quat_axes_6d(q)
        shape = axes.shape[:-1]
        return self.vectors(axes.reshape(shape + (2, 3)), extra_dims + 1).reshape(shape + (6,))


def _flat(x: np.ndarray, trailing: int) -> np.ndarray:
    return x.reshape(x.shape[: x.ndim - trailing] + (-1,))


def policy_character_features(root_pos, root_quat, body_pos, body_quat, body_lin_vel,
                              body_ang_vel) -> np.ndarray:
    """The 223 character features (module docstring). Shapes: root_pos (..., 3), root_quat
    (..., 4), body_pos / body_lin_vel / body_ang_vel (..., 15, 3), body_quat (..., 15, 4)."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    frame = HeadingFrame(root_quat)
    rel = frame.vectors(np.asarray(body_pos)[..., 1:, :] - root_pos[..., None, :], extra_dims=1)
    return np.concatenate((
        root_pos[..., 2:3],
        _flat(rel, 2),
        _flat(frame.rotations_6d(np.asarray(body_quat, dtype=np.float64), extra_dims=1), 2),
        _flat(frame.vectors(body_lin_vel, extra_dims=1), 2),
        _flat(frame.vectors(body_ang_vel, extra_dims=1), 2),
    ), axis=-1)


def sit_goal_features(root_pos, root_quat, bbox_corners, facing_xy, target) -> np.ndarray:
    """The 29 sit-goal features: bbox_corners (..., 8, 3), facing_xy (..., 2), target (..., 3)."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    frame = HeadingFrame(root_quat)
    corners = frame.vectors(np.asarray(bbox_corners) - root_pos[..., None, :], extra_dims=1)
    facing = frame.vectors(np.asarray(facing_xy, dtype=np.float64))
    return np.concatenate((
        _flat(corners, 2), facing, frame.vectors(np.asarray(target) - root_pos),
    ), axis=-1)


def target_goal_features(root_pos, root_quat, target) -> np.ndarray:
    """The 3 target-goal features: target (..., 3) minus the root, in the heading frame."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    return HeadingFrame(root_quat).vectors(np.asarray(target, dtype=np.float64) - root_pos)


def follow_goal_features(root_pos, root_quat, future_xy) -> np.ndarray:
    """The 20 follow-goal features: future_xy (..., FOLLOW_TARGETS, 2) world root xy targets
    (e.g. `planning.future_targets` of the timed path at the state's time) minus the root xy, in
    the heading frame, flattened point-major."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    offsets = np.asarray(future_xy, dtype=np.float64) - root_pos[..., None, :2]
    return _flat(HeadingFrame(root_quat).vectors(offsets, extra_dims=1), 2)


def joint_rotations_6d(dof_pos: np.ndarray) -> np.ndarray:
    """(..., 12, 6) joint rotations from hinge angles (..., 28): the first and third columns of
    Rx(a) Ry(b) Rz(c), i.e. the child body's x and z axes in its parent's frame."""
    angles = np.asarray(dof_pos, dtype=np.float64)[..., _ANGLE_INDEX] * _ANGLE_MASK
    sa, sb, sc = np.sin(angles[..., 0]), np.sin(angles[..., 1]), np.sin(angles[..., 2])
    ca, cb, cc = np.cos(angles[..., 0]), np.cos(angles[..., 1]), np.cos(angles[..., 2])
    out = np.empty(angles.shape[:-1] + (6,))
    out[..., 0] = cb * cc
    out[..., 1] = ca * sc + sa * sb * cc
    out[..., 2] = sa * sc - ca * sb * cc
    out[..., 3] = sb
    out[..., 4] = -sa * cb
    out[..., 5] = ca * cb
    return out


def discriminator_frame(root_pos, root_quat, root_lin_vel, root_ang_vel, dof_pos, dof_vel,
                        key_body_pos) -> np.ndarray:
    """One 125-feature discriminator frame. root_lin_vel / root_ang_vel are world frame (...,3),
    dof_pos / dof_vel (..., 28), key_body_pos (..., 4, 3) world positions of KEY_BODY_NAMES."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    root_quat = np.asarray(root_quat, dtype=np.float64)
    frame = HeadingFrame(root_quat)
    keys = frame.vectors(np.asarray(key_body_pos) - root_pos[..., None, :], extra_dims=1)
    return np.concatenate((
        root_pos[..., 2:3],
        frame.rotations_6d(root_quat),
        frame.vectors(root_lin_vel),
        frame.vectors(root_ang_vel),
        _flat(joint_rotations_6d(dof_pos), 2),
        np.asarray(dof_vel, dtype=np.float64),
        _flat(keys, 2),
    ), axis=-1)


def key_body_positions(body_pos: np.ndarray) -> np.ndarray:
    """(..., 4, 3) KEY_BODY_NAMES positions picked from all body positions (..., 15, 3)."""
    return np.asarray(body_pos)[..., _KEY_BODY_IDS, :]


def object_state_features(root_pos, root_quat, object_pos, object_quat, bbox_corners,
                          facing_xy) -> np.ndarray:
    """The 35 object-state features: object_pos (..., 3), object_quat (..., 4) w,x,y,z,
    bbox_corners (..., 8, 3), facing_xy (..., 2)."""
    root_pos = np.asarray(root_pos, dtype=np.float64)
    frame = HeadingFrame(root_quat)
    corners = frame.vectors(np.asarray(bbox_corners) - root_pos[..., None, :], extra_dims=1)
    return np.concatenate((
        frame.vectors(np.asarray(object_pos) - root_pos),
        frame.rotations_6d(np.asarray(object_quat, dtype=np.float64)),
        frame.vectors(np.asarray(facing_xy, dtype=np.float64)),
        _flat(corners, 2),
    ), axis=-1)


def policy_features_from_state(state) -> np.ndarray:
    """`policy_character_features` of one `state.CharacterState` (223,)."""
    return policy_character_features(state.root_pos, state.root_quat, state.body_pos,
                                     state.body_quat, state.body_lin_vel, state.body_ang_vel)


OBSERVATION_LAYOUTS: dict[str, Layout] = {
    "sit": POLICY_CHARACTER_LAYOUT + SIT_GOAL_LAYOUT,
    "getup": POLICY_CHARACTER_LAYOUT + SIT_GOAL_LAYOUT,  # target: the standing point
    "lie": POLICY_CHARACTER_LAYOUT + SIT_GOAL_LAYOUT,  # target: the lie target
    "getup_lying": POLICY_CHARACTER_LAYOUT + SIT_GOAL_LAYOUT,  # target: the standing point
    "getup_floor": POLICY_CHARACTER_LAYOUT + TARGET_GOAL_LAYOUT,  # target: stand where it fell
    "follow": POLICY_CHARACTER_LAYOUT + FOLLOW_GOAL_LAYOUT,
}
"""Skill -> the policy's full observation layout (character state then goal), 252 for sit, lie and
the furniture get-ups, 226 for getup_floor, 243 for follow."""


def register_observation_layout(skill: str, layout: Layout) -> None:
    """Declare the observation layout of a new skill (names must be new)."""
    if skill in OBSERVATION_LAYOUTS:
        raise ValueError(f"skill '{skill}' already has an observation layout")
    OBSERVATION_LAYOUTS[skill] = tuple(layout)


def observation_layout(skill: str) -> Layout:
    """The registered policy observation layout of `skill`; ValueError naming the known skills."""
    if skill not in OBSERVATION_LAYOUTS:
        raise ValueError(f"no observation layout for skill '{skill}'; known: "
                         f"{', '.join(sorted(OBSERVATION_LAYOUTS))}")
    return OBSERVATION_LAYOUTS[skill]
