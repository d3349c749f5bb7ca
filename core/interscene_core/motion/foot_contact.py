"""Foot-contact clean-up by leg inverse kinematics: planted feet hold still, no sole below z = 0.

Works on qpos (T, 35) of our humanoid (world frame, +z up, m, rad, quaternions w, x, y, z) with
the "euler_xyz" DoF convention, where MuJoCo's forward kinematics equals the chain of joint
rotations used here. The pelvis and upper body are left alone; only hips, knees and ankles change.

For each foot (definitions in `kinematic_checks`):
* horizontal: while the foot is planted at frame t, its pivot's step from t to t + 1 is cancelled
  by translating the foot (the correction accumulates over the stance); once the foot is no longer
  planted, the correction decays by RELEASE_DECAY per frame (in the air, where it is not seen);
* vertical: the foot is raised by however far its sole is below the floor.
The foot keeps its world orientation; a two-bone IK (thigh, shin) places the ankle and the hip
turns the leg by the smallest rotation onto the target. Joint-range fitting follows
(`joint_limits.limit_dof`), so a correction can be partly undone where a joint is at its limit.
"""

from __future__ import annotations

import numpy as np

from ..humanoid import BODIES, BODY_NAMES, DOF_NAMES, DOF_RANGE_HIGH, DOF_RANGE_LOW, JOINT_NAMES
from ..rotations import normalise, quat_conj, quat_from_axis_angle, quat_mul, quat_rotate
from .clip import forward_kinematics
from .conversion import (dof_to_joint_quats, euler_xyz_to_quat, joint_quats_to_dof, quat_to_euler_xyz,
                         rotation_between)
from .joint_limits import fit_euler_into_range, limit_dof
from .kinematic_checks import FOOT_BODIES, contact_slip_steps, planted_mask, sole_heights

RELEASE_DECAY = 0.6  # fraction of the horizontal correction kept per frame once a foot lifts
REFINE_ABOVE = 1e-4  # m, IK residual above which a frame is refined within the joint limits
REGULARISATION = 1e-5  # m²/rad², pull of the refinement towards its starting angles
_LEG_DOF_SUFFIXES = ("hip_x", "hip_y", "hip_z", "knee", "ankle_x", "ankle_y", "ankle_z")
_Y = np.array([0.0, 1.0, 0.0])
_SIDES = tuple(name.split("_")[0] for name in FOOT_BODIES)  # ("right", "left")


def _segment_length(body: str) -> float:
    return float(np.linalg.norm(next(b for b in BODIES if b.name == body).pos))


THIGH_LENGTH = _segment_length("right_shin")  # hip → knee, m
SHIN_LENGTH = _segment_length("right_foot")  # knee → ankle, m


def foot_corrections(body_pos: np.ndarray, body_quat: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2, 3) translation (m, world) to add to each foot (FOOT_BODIES order), see module doc."""
    planted = planted_mask(body_pos, body_quat, fps)
    steps = contact_slip_steps(body_pos, body_quat)
    offsets = np.zeros(planted.shape + (3,))
    for t in range(1, len(offsets)):
        held = planted[t - 1]
        offsets[t, :, :2] = np.where(held[:, None], offsets[t - 1, :, :2] - steps[t - 1],
                                     RELEASE_DECAY * offsets[t - 1, :, :2])
    offsets[..., 2] = np.maximum(0.0, -sole_heights(body_pos, body_quat))
    return offsets


def solve_leg(hip_pos, pelvis_quat, thigh_quat, foot_quat, target
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two-bone IK for one leg, vectorised over frames (all world frame, (T, 3) / (T, 4)).

    Returns the hip joint rotation (relative to the pelvis), the knee angle (rad, ≥ 0 bends the
    shin backwards) and the ankle rotation (relative to the shin) that put the foot origin at
    `target` (as near as the leg reaches) with the foot's world orientation `foot_quat`.
    """
    reach = np.linalg.norm(target - hip_pos, axis=-1)
    reach = np.clip(reach, abs(THIGH_LENGTH - SHIN_LENGTH) + 1e-6, THIGH_LENGTH + SHIN_LENGTH - 1e-6)
    cos_knee = (reach**2 - THIGH_LENGTH**2 - SHIN_LENGTH**2) / (2.0 * THIGH_LENGTH * SHIN_LENGTH)
    knee = np.arccos(np.clip(cos_knee, -1.0, 1.0))
    shin_in_thigh = np.stack((-SHIN_LENGTH * np.sin(knee), np.zeros_like(knee),
                              -THIGH_LENGTH - SHIN_LENGTH * np.cos(knee)), axis=-1)
    current = quat_rotate(thigh_quat, shin_in_thigh)
    new_thigh = quat_mul(rotation_between(current, target - hip_pos), thigh_quat)
    new_shin = quat_mul(new_thigh, quat_from_axis_angle(_Y, knee))
    return quat_mul(quat_conj(pelvis_quat), new_thigh), knee, quat_mul(quat_conj(new_shin), foot_quat)


def _leg_end(hip_pos, pelvis_quat, angles) -> np.ndarray:
    """Foot origin (3,) for hip Euler angles angles[:3] and knee angle angles[3] (one frame)."""
    thigh = quat_mul(pelvis_quat, euler_xyz_to_quat(angles[:3]))
    shin = np.array([-SHIN_LENGTH * np.sin(angles[3]), 0.0, -THIGH_LENGTH - SHIN_LENGTH * np.cos(angles[3])])
    return hip_pos + quat_rotate(thigh, shin)


def _refine_within_limits(hip_pos, pelvis_quat, foot_quat, target, start, low, high, ankle_span):
    """Hip (3) + knee (1) + ankle (3) angles for one frame: the foot origin as near `target` as the
    joint ranges allow (bounded least squares from `start`), then the ankle fitted to `foot_quat`."""
    from scipy.optimize import minimize


    def cost(x):
        return float(np.sum((_leg_end(hip_pos, pelvis_quat, x) - target) ** 2)
                     + REGULARISATION * np.sum((x - start) ** 2))

    leg = minimize(cost, start, method="L-BFGS-B", bounds=list(zip(low, high))).x
    shin = quat_mul(quat_mul(pelvis_quat, euler_xyz_to_quat(leg[:3])), quat_from_axis_angle(_Y, leg[3]))
    ankle_quat = quat_mul(quat_conj(shin), foot_quat)
    low_a, high_a = DOF_RANGE_LOW[ankle_span], DOF_RANGE_HIGH[ankle_span]
    ankle = quat_to_euler_xyz(ankle_quat[None], low_a, high_a)[0]
    if np.any(ankle < low_a) or np.any(ankle > high_a):
        ankle = fit_euler_into_range(normalise(ankle_quat), ankle, low_a, high_a)
    return leg, ankle


def clean_foot_contacts(qpos: np.ndarray, fps: float) -> tuple[np.ndarray, dict]:
    """qpos (T, 35) with cleaned foot contacts ("euler_xyz" DoFs) and a report of the changes.

    Where the joint ranges keep the analytic IK from reaching its target (residual above
    REFINE_ABOVE), hip, knee and ankle of that frame are refined by bounded least squares.
    """
    body_pos, body_quat = forward_kinematics(qpos)
    corrections = foot_corrections(body_pos, body_quat, fps)
    joint_quat = dof_to_joint_quats(qpos[:, 7:], "euler_xyz")
    pelvis = BODY_NAMES.index("pelvis")
    leg_dofs = {}
    for foot, side in enumerate(_SIDES):
        thigh, ankle = BODY_NAMES.index(f"{side}_thigh"), BODY_NAMES.index(f"{side}_foot")
        target = body_pos[:, ankle] + corrections[:, foot]
        hip_rot, knee, ankle_rot = solve_leg(body_pos[:, thigh], body_quat[:, pelvis],
                                             body_quat[:, thigh], body_quat[:, ankle], target)
        moved = np.linalg.norm(corrections[:, foot], axis=-1) > 1e-9
        for joint, value in ((f"{side}_hip", hip_rot), (f"{side}_knee", quat_from_axis_angle(_Y, knee)),
                             (f"{side}_ankle", ankle_rot)):
            index = JOINT_NAMES.index(joint)
            joint_quat[moved, index] = value[moved]
        leg_dofs[side] = np.array([DOF_NAMES.index(f"{side}_{n}") for n in _LEG_DOF_SUFFIXES])
    dof, limit_report = limit_dof(joint_quats_to_dof(joint_quat, "euler_xyz"), joint_quat, "euler_xyz")
    out = qpos.copy()
    for side, columns in leg_dofs.items():
        out[:, 7 + columns] = dof[:, columns]
    feet = [BODY_NAMES.index(f) for f in FOOT_BODIES]
    targets = body_pos[:, feet] + corrections
    residual = np.linalg.norm(forward_kinematics(out)[0][:, feet] - targets, axis=-1)
    refined = 0
    for foot, side in enumerate(_SIDES):
        columns = leg_dofs[side]
        thigh = BODY_NAMES.index(f"{side}_thigh")
        for t in np.flatnonzero(residual[:, foot] > REFINE_ABOVE):
            leg, ankle = _refine_within_limits(
                body_pos[t, thigh], body_quat[t, pelvis], body_quat[t, feet[foot]], targets[t, foot],
                out[t, 7 + columns[:4]], DOF_RANGE_LOW[columns[:4]], DOF_RANGE_HIGH[columns[:4]],
                slice(columns[4], columns[4] + 3))
            out[t, 7 + columns] = np.concatenate((leg, ankle))
            refined += 1
    residual = np.linalg.norm(forward_kinematics(out)[0][:, feet] - targets, axis=-1)
    report = {
        "max_horizontal_correction_m": round(float(np.linalg.norm(corrections[..., :2], axis=-1).max()), 4),
        "max_lift_m": round(float(corrections[..., 2].max()), 4),
        "max_ik_residual_m": round(float(residual.max()), 5),
        "frames_refined_at_joint_limits": refined,
        "joint_range_fit": limit_report["per_dof"],
    }
    return out, report
