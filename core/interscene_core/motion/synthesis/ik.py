"""Analytic leg inverse kinematics of our humanoid, vectorised over frames.

Frames and units: world frame, +z up, metres, radians; quaternions (w, x, y, z). A leg is the
3-DoF hip (hinges x, y, z: the thigh rotation relative to the pelvis is Rx·Ry·Rz, MuJoCo's chain,
i.e. the "euler_xyz" DoF convention of `motion.conversion`), the knee (hinge y, positive = flexed)
and the 3-DoF ankle (Rx·Ry·Rz of the foot relative to the shin).

A foot is placed by a `FootPlacement`: the point under the middle of the toe edge of the foot's
collision box, the foot's yaw and its heel-lift pitch (rotation about the toe edge; 0 = flat).
Rolling the heel up about a fixed toe point keeps the contact still, so planted feet may do it.

`solve_legs` places both ankles exactly (up to the leg's reach) with the foot orientations
requested; the knee bends towards a hint direction (default: halfway between the foot's and the
pelvis' forward axes, which shares a yaw difference between hip and ankle twist).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...humanoid import BODIES, DOF_NAMES, DOF_RANGE_HIGH, DOF_RANGE_LOW
from ...rotations import cross, normalise, quat_from_matrix, quat_to_matrix
from ..conversion import quat_to_euler_xyz

SIDES = ("right", "left")
_BODY = {b.name: b for b in BODIES}
HIP_OFFSET = {side: np.asarray(_BODY[f"{side}_thigh"].pos, dtype=float) for side in SIDES}
THIGH_LENGTH = float(np.linalg.norm(_BODY["right_shin"].pos))  # hip → knee, m
SHIN_LENGTH = float(np.linalg.norm(_BODY["right_foot"].pos))  # knee → ankle, m
_FOOT_BOX = next(g for g in _BODY["right_foot"].geoms if g.kind == "box")
FOOT_BOX_CENTER = np.asarray(_FOOT_BOX.pos, dtype=float)  # foot frame, m
FOOT_BOX_HALF = np.asarray(_FOOT_BOX.size, dtype=float)
TOE_POINT = FOOT_BOX_CENTER + FOOT_BOX_HALF * np.array([1.0, 0.0, -1.0])  # foot frame, m
SOLE_DEPTH = float(-(FOOT_BOX_CENTER[2] - FOOT_BOX_HALF[2]))  # ankle above the flat sole, m
MAX_REACH = 0.999 * (THIGH_LENGTH + SHIN_LENGTH)  # m, knee ≈ 5° at full reach
PLANNING_REACH = 0.993 * (THIGH_LENGTH + SHIN_LENGTH)  # m, what poses plan for (knee ≈ 13°)
MIN_REACH = 0.25  # m, hip-ankle distance below which the knee would pass its 160° limit

LEG_DOF_NAMES = {side: tuple(f"{side}_{n}" for n in ("hip_x", "hip_y", "hip_z", "knee",
                                                     "ankle_x", "ankle_y", "ankle_z"))
                 for side in SIDES}
LEG_DOF_INDEX = {side: np.array([DOF_NAMES.index(n) for n in names])
                 for side, names in LEG_DOF_NAMES.items()}


def rot_x(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack((np.stack((o, z, z), -1), np.stack((z, c, -s), -1), np.stack((z, s, c), -1)), -2)


def rot_y(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack((np.stack((c, z, s), -1), np.stack((z, o, z), -1), np.stack((-s, z, c), -1)), -2)


def rot_z(a) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    c, s, o, z = np.cos(a), np.sin(a), np.ones_like(a), np.zeros_like(a)
    return np.stack((np.stack((c, -s, z), -1), np.stack((s, c, z), -1), np.stack((z, z, o), -1)), -2)


@dataclass(frozen=True)
class FootPlacement:
    """A supported foot: `toe` (3,) world point under the toe-edge middle, `yaw` (rad about +z),
    `pitch` (rad ≥ 0, heel lifted about the toe edge). The sole rests on z = toe[2]."""

    toe: tuple[float, float, float]
    yaw: float
    pitch: float = 0.0

    def rotation(self) -> np.ndarray:
        return rot_z(self.yaw) @ rot_y(self.pitch)

    def ankle(self) -> np.ndarray:
        """World position (3,) of the foot body origin (the ankle joint), m."""
        return np.asarray(self.toe, dtype=float) - self.rotation() @ TOE_POINT


def foot_targets(toe: np.ndarray, yaw: np.ndarray, pitch: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Vectorised `FootPlacement`: ankle positions (T, 3) and foot rotations (T, 3, 3)."""
    rot = rot_z(yaw) @ rot_y(pitch)
    return np.asarray(toe, dtype=float) - rot @ TOE_POINT, rot


def hip_positions(root_pos: np.ndarray, root_rot: np.ndarray, side: str) -> np.ndarray:
    """World hip-joint positions (T, 3) from root positions (T, 3) and rotations (T, 3, 3)."""
    return root_pos + root_rot @ HIP_OFFSET[side]


LOCK_MARGIN = np.deg2rad(30.0)  # rad from the middle hinge's ±90° where tracking takes over
_TRACK_DAMPING = 1e-3
_TRACK_ITERATIONS = 20
_LIMIT_MARGIN = np.deg2rad(2.0)  # rad inside the joint range that tracking keeps to


def euler_xyz_jacobian(angles: np.ndarray) -> np.ndarray:
    """(3, 3) body-frame angular velocity of Rx(a)·Ry(b)·Rz(c) per unit rate of (a, b, c)."""
    a, b, c = angles
    rz_t, ry_t = rot_z(c).T, rot_y(b).T
    return np.column_stack((rz_t @ ry_t @ (1.0, 0.0, 0.0), rz_t @ (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))


def euler_xyz_tracking(rot: np.ndarray, low: np.ndarray, high: np.ndarray,
                       initial: np.ndarray | None = None) -> np.ndarray:
    """Hinge angles (T, 3) with Rx·Ry·Rz = rot (T, 3, 3), continuous through gimbal lock.

    Away from the lock (middle angle more than LOCK_MARGIN from ±90°) this is the closed form
    (`conversion.quat_to_euler_xyz`). Near it, where the first and last hinges turn about nearly
    the same axis and the closed form jumps, damped Gauss-Newton steps start from the previous
    frame's angles (or `initial` before frame 0), so the angles change only as much as needed.
    """
    from ...rotations import quat_to_exp_map

    closed = quat_to_euler_xyz(quat_from_matrix(rot), low, high)
    near = np.abs(np.cos(closed[:, 1])) < np.sin(LOCK_MARGIN)
    out = closed.copy()
    previous = None if initial is None else np.asarray(initial, dtype=float)
    inner_low, inner_high = low + _LIMIT_MARGIN, high - _LIMIT_MARGIN
    for t in range(len(rot)):
        if near[t] and previous is not None:
            x = previous.copy()
            for _ in range(_TRACK_ITERATIONS):
                current = rot_x(x[0]) @ rot_y(x[1]) @ rot_z(x[2])
                error = quat_to_exp_map(quat_from_matrix(current.T @ rot[t]))
                jac = euler_xyz_jacobian(x)
                # Angles past a limit are pulled back inside: along the lock's free direction this
                # costs no rotation error, so the solution slides away from the limit.
                outside = ((x < inner_low) | (x > inner_high)).astype(float)
                pull = np.clip(x, inner_low, inner_high) - x
                lhs = jac.T @ jac + _TRACK_DAMPING * np.eye(3) + np.diag(outside)
                x = x + np.linalg.solve(lhs, jac.T @ error + outside * pull)
            residual = quat_to_exp_map(quat_from_matrix((rot_x(x[0]) @ rot_y(x[1]) @ rot_z(x[2])).T @ rot[t]))
            if np.linalg.norm(residual) < 1e-3:  # rad; otherwise keep the closed form
                out[t] = x
        previous = out[t]
    return out


@dataclass
class LegSolution:
    dof: np.ndarray  # (T, 7) hip x, y, z, knee, ankle x, y, z (rad)
    reach_error: np.ndarray  # (T,) m the ankle stays short of (> 0) or beyond (< 0) its target


def solve_leg(root_pos: np.ndarray, root_rot: np.ndarray, side: str, ankle: np.ndarray,
              foot_rot: np.ndarray, knee_hint: np.ndarray | None = None,
              initial: np.ndarray | None = None) -> LegSolution:
    """Leg DoFs putting the ankle at `ankle` (T, 3) with foot rotation `foot_rot` (T, 3, 3).

    `root_rot` (T, 3, 3) is the pelvis rotation. `knee_hint` (T, 3) is the direction the knee
    should point (default: normalised sum of the foot's and the pelvis' forward axes).
    `initial` (7,): the leg's DoFs just before frame 0, followed continuously near gimbal lock.
    """
    root_pos, ankle = np.atleast_2d(root_pos), np.atleast_2d(ankle)
    hip = hip_positions(root_pos, root_rot, side)
    v = ankle - hip
    dist = np.linalg.norm(v, axis=-1)
    reach = np.clip(dist, MIN_REACH, MAX_REACH)
    l1, l2 = THIGH_LENGTH, SHIN_LENGTH
    cos_inner = np.clip((l1 * l1 + l2 * l2 - reach * reach) / (2 * l1 * l2), -1.0, 1.0)
    knee = np.pi - np.arccos(cos_inner)
    # The hip-to-ankle direction in the thigh frame (knee bent by `knee` about +y).
    a_local = normalise(np.stack((-l2 * np.sin(knee), np.zeros_like(knee), -l1 - l2 * np.cos(knee)), -1))
    y_local = np.broadcast_to((0.0, 1.0, 0.0), a_local.shape)
    u = normalise(v)
    if knee_hint is None:
        knee_hint = foot_rot[..., :, 0] + root_rot[..., :, 0]
    side_axis = normalise(cross(knee_hint, u))
    local = np.stack((a_local, y_local, cross(a_local, y_local)), axis=-1)
    world = np.stack((u, side_axis, cross(u, side_axis)), axis=-1)
    thigh_rot = world @ np.swapaxes(local, -1, -2)
    hip_rel = np.swapaxes(root_rot, -1, -2) @ thigh_rot
    shin_rot = thigh_rot @ rot_y(knee)
    ankle_rel = np.swapaxes(shin_rot, -1, -2) @ foot_rot
    idx = LEG_DOF_INDEX[side]
    start = (None, None) if initial is None else (initial[:3], initial[4:])
    hip_dof = euler_xyz_tracking(hip_rel, DOF_RANGE_LOW[idx[:3]], DOF_RANGE_HIGH[idx[:3]], start[0])
    ankle_dof = euler_xyz_tracking(ankle_rel, DOF_RANGE_LOW[idx[4:]], DOF_RANGE_HIGH[idx[4:]], start[1])
    return LegSolution(np.concatenate((hip_dof, knee[:, None], ankle_dof), axis=-1), dist - reach)


def solve_legs(root_pos: np.ndarray, root_quat: np.ndarray, dof: np.ndarray,
               feet: dict[str, tuple[np.ndarray, np.ndarray]], knee_hints: dict | None = None,
               track_from_dof: bool = False) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Copy of `dof` (T, 28) with the legs named in `feet` solved; also each leg's reach error.

    `feet[side]` = (ankle positions (T, 3), foot rotations (T, 3, 3)); frames are rows. With
    `track_from_dof`, the legs' angles in `dof[0]` seed the gimbal-lock tracking.
    """
    root_rot = quat_to_matrix(np.atleast_2d(root_quat))
    out = np.array(dof, dtype=float, copy=True, ndmin=2)
    errors = {}
    for side, (ankle, foot_rot) in feet.items():
        hint = None if knee_hints is None else knee_hints.get(side)
        initial = out[0, LEG_DOF_INDEX[side]] if track_from_dof else None
        solution = solve_leg(root_pos, root_rot, side, ankle, foot_rot, hint, initial)
        out[:, LEG_DOF_INDEX[side]] = solution.dof
        errors[side] = solution.reach_error
    return out, errors


def max_root_height(root_xy: np.ndarray, root_yaw: np.ndarray, ankle: np.ndarray, side: str,
                    reach: float = PLANNING_REACH) -> np.ndarray:
    """Highest root z (T,) at which an upright pelvis at `root_xy` (T, 2), yawed `root_yaw` (T,),
    still reaches `ankle` (T, 3); -inf where even the lowest would not."""
    hip_xy = root_xy + (rot_z(root_yaw)[..., :2, :2] @ HIP_OFFSET[side][:2])
    horizontal = np.linalg.norm(ankle[..., :2] - hip_xy, axis=-1)
    with np.errstate(invalid="ignore"):
        return np.where(horizontal < reach, ankle[..., 2] + np.sqrt(np.maximum(reach**2 - horizontal**2, 0.0)),
                        -np.inf)
