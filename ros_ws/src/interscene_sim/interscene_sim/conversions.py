"""Core dataclasses ↔ ROS messages. The only place where quaternion orders meet.

CharacterState (core and message): quaternions w,x,y,z. geometry_msgs (Pose, Transform): x,y,z,w.
All positions in the world frame, m; velocities m/s and rad/s, world frame.
"""

from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, TransformStamped
from interscene_msgs.msg import CharacterState as CharacterStateMsg
from sensor_msgs.msg import JointState
from tf2_msgs.msg import TFMessage

from interscene_core.graph_names import WORLD_FRAME
from interscene_core.humanoid import BODY_NAMES, DOF_NAMES, NUM_BODIES, NUM_DOF
from interscene_core.rotations import quat_conj, quat_mul, quat_rotate
from interscene_core.state import CharacterState


def sim_time_msg(seconds: float) -> Time:
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def time_msg_seconds(stamp: Time) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def state_to_msg(state: CharacterState, fingerprint: str) -> CharacterStateMsg:
    msg = CharacterStateMsg()
    msg.header.stamp = sim_time_msg(state.time)
    msg.header.frame_id = WORLD_FRAME
    msg.step = int(state.step)
    msg.humanoid_fingerprint = fingerprint
    msg.root_pos = np.asarray(state.root_pos, dtype=np.float64)
    msg.root_quat = np.asarray(state.root_quat, dtype=np.float64)
    msg.root_lin_vel = np.asarray(state.root_lin_vel, dtype=np.float64)
    msg.root_ang_vel = np.asarray(state.root_ang_vel, dtype=np.float64)
    msg.dof_pos = np.asarray(state.dof_pos, dtype=np.float64)
    msg.dof_vel = np.asarray(state.dof_vel, dtype=np.float64)
    msg.body_pos = np.asarray(state.body_pos, dtype=np.float64).ravel()
    msg.body_quat = np.asarray(state.body_quat, dtype=np.float64).ravel()
    msg.body_lin_vel = np.asarray(state.body_lin_vel, dtype=np.float64).ravel()
    msg.body_ang_vel = np.asarray(state.body_ang_vel, dtype=np.float64).ravel()
    return msg


def msg_to_state(msg: CharacterStateMsg) -> CharacterState:
    """Message → core dataclass (arrays copied; the message's fixed sizes guarantee the shapes)."""
    return CharacterState(
        time=time_msg_seconds(msg.header.stamp),
        step=int(msg.step),
        root_pos=np.array(msg.root_pos, dtype=np.float64),
        root_quat=np.array(msg.root_quat, dtype=np.float64),
        root_lin_vel=np.array(msg.root_lin_vel, dtype=np.float64),
        root_ang_vel=np.array(msg.root_ang_vel, dtype=np.float64),
        dof_pos=np.array(msg.dof_pos, dtype=np.float64),
        dof_vel=np.array(msg.dof_vel, dtype=np.float64),
        body_pos=np.array(msg.body_pos, dtype=np.float64).reshape(NUM_BODIES, 3),
        body_quat=np.array(msg.body_quat, dtype=np.float64).reshape(NUM_BODIES, 4),
        body_lin_vel=np.array(msg.body_lin_vel, dtype=np.float64).reshape(NUM_BODIES, 3),
        body_ang_vel=np.array(msg.body_ang_vel, dtype=np.float64).reshape(NUM_BODIES, 3),
    )


def joint_state_msg(state: CharacterState, efforts: np.ndarray | None = None) -> JointState:
    """sensor_msgs/JointState of the 28 hinges (rad, rad/s; effort = actuator torque, N·m)."""
    msg = JointState()
    msg.header.stamp = sim_time_msg(state.time)
    msg.name = list(DOF_NAMES)
    msg.position = np.asarray(state.dof_pos, dtype=np.float64).tolist()
    msg.velocity = np.asarray(state.dof_vel, dtype=np.float64).tolist()
    msg.effort = [] if efforts is None else np.asarray(efforts, dtype=np.float64).tolist()
    assert len(msg.position) == NUM_DOF
    return msg


def body_tf_msg(state: CharacterState, parent_index: np.ndarray) -> TFMessage:
    """/tf of the body tree: world → pelvis, then each body relative to its parent body.

    `parent_index[i]` is the BODY_NAMES index of body i's parent, or -1 for the pelvis (parent: world).
    """
    pos = np.asarray(state.body_pos)
    quat = np.asarray(state.body_quat)
    parents = np.where(parent_index < 0, 0, parent_index)
    parent_quat_inv = quat_conj(quat[parents])
    rel_pos = quat_rotate(parent_quat_inv, pos - pos[parents])
    rel_quat = quat_mul(parent_quat_inv, quat)
    is_root = parent_index < 0
    rel_pos[is_root] = pos[is_root]
    rel_quat[is_root] = quat[is_root]
    stamp = sim_time_msg(state.time)
    transforms = []
    for i, name in enumerate(BODY_NAMES):
        t = TransformStamped()
        t.header.stamp = stamp
        t.header.frame_id = WORLD_FRAME if is_root[i] else BODY_NAMES[parent_index[i]]
        t.child_frame_id = name
        t.transform.translation.x, t.transform.translation.y, t.transform.translation.z = map(float, rel_pos[i])
        w, x, y, z = map(float, rel_quat[i])
        t.transform.rotation.x, t.transform.rotation.y, t.transform.rotation.z, t.transform.rotation.w = x, y, z, w
        transforms.append(t)
    return TFMessage(transforms=transforms)


def point_msg(xyz) -> Point:
    x, y, z = (float(v) for v in xyz)
    return Point(x=x, y=y, z=z)
