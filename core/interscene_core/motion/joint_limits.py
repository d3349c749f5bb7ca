"""Fitting hinge angles into the joint ranges of our humanoid (radians, DOF_NAMES order).

A 3-DoF joint is MuJoCo's hinge chain Rx(a)·Ry(b)·Rz(c) (see `conversion`). When the wanted joint
rotation needs angles outside the ranges, clipping each angle separately can be far off — near
gimbal lock (b ≈ ±90°, e.g. a hip flexed as when sitting) only a ± c matters, and another
in-range pair gives almost the same rotation. `fit_euler_into_range` searches the in-range angles
whose rotation is closest to the wanted one; `limit_dof` does that for a whole track.
"""

from __future__ import annotations

import math

import numpy as np

from ..humanoid import DOF_NAMES, DOF_OFFSETS, DOF_RANGE_HIGH, DOF_RANGE_LOW, JOINT_NAMES, JOINT_NUM_DOF
from ..rotations import normalise
from .conversion import DEFAULT_DOF_CONVENTION, dof_to_joint_quats

CONTINUITY_WEIGHT = 0.01  # pull (per rad²) towards the previous frame's fitted angles


def _joint_angle_error(target: np.ndarray, angles: np.ndarray) -> float:
    """1 - cos²(θ/2) of the rotation between `target` (4,) and Rx·Ry·Rz(angles) (cheap, smooth)."""
    cx, sx = math.cos(0.5 * angles[0]), math.sin(0.5 * angles[0])
    cy, sy = math.cos(0.5 * angles[1]), math.sin(0.5 * angles[1])
    cz, sz = math.cos(0.5 * angles[2]), math.sin(0.5 * angles[2])
    w, x, y, z = cx * cy, sx * cy, cx * sy, sx * sy  # qx ⊗ qy, then ⊗ qz below
    dot = (target[0] * (w * cz - z * sz) + target[1] * (x * cz + y * sz)
           + target[2] * (y * cz - x * sz) + target[3] * (w * sz + z * cz))
    return 1.0 - dot * dot


def fit_euler_into_range(target: np.ndarray, angles: np.ndarray, low: np.ndarray,
                         high: np.ndarray, previous: np.ndarray | None = None) -> np.ndarray:
    """Angles inside [low, high] whose rotation Rx·Ry·Rz is closest to quaternion `target`.

    With `previous` (the last frame's fitted angles), CONTINUITY_WEIGHT · ‖x - previous‖² is added
    so that consecutive frames do not land in different minima when the pose is out of reach.
    """
    from scipy.optimize import minimize

    def cost(x):
        pull = 0.0 if previous is None else CONTINUITY_WEIGHT * float(np.sum((x - previous) ** 2))
        return _joint_angle_error(target, x) + pull

    starts = [np.clip(angles, low, high)] + ([] if previous is None else [np.clip(previous, low, high)])
    best, best_cost = starts[0], cost(starts[0])
    for start in starts:
        result = minimize(cost, start, method="L-BFGS-B", bounds=list(zip(low, high)))
        if result.fun < best_cost:
            best, best_cost = np.clip(result.x, low, high), result.fun
    return best


def limit_dof(dof: np.ndarray, joint_quat: np.ndarray, convention: str = DEFAULT_DOF_CONVENTION
              ) -> tuple[np.ndarray, dict]:
    """Bring hinge angles (T, 28) into the joint ranges; report how often and how far they were out.

    1-DoF joints and the "exp_map" convention are clipped. For "euler_xyz" a 3-DoF joint outside
    its range gets the in-range angles whose rotation is closest to the wanted one `joint_quat`
    (T, 12, 4) — near gimbal lock (y ≈ ±90°) that is much closer than clipping each angle.
    The report gives, per DoF, the frames outside and the largest excess (deg), and per joint the
    largest remaining rotation error after fitting (deg).
    """
    clipped = np.clip(dof, DOF_RANGE_LOW, DOF_RANGE_HIGH)
    excess = np.abs(dof - clipped)
    outside = excess > 1e-9
    fitted = clipped.copy()
    residual_deg = {}
    for joint, (start, count) in enumerate(zip(DOF_OFFSETS, JOINT_NUM_DOF)):
        span = slice(start, start + count)
        frames = np.flatnonzero(outside[:, span].any(axis=1))
        if count == 3 and convention == "euler_xyz":
            for t in frames:
                previous = fitted[t - 1, span] if t > 0 else None
                fitted[t, span] = fit_euler_into_range(normalise(joint_quat[t, joint]), dof[t, span],
                                                       DOF_RANGE_LOW[span], DOF_RANGE_HIGH[span],
                                                       previous)
        if len(frames):
            wanted = normalise(joint_quat[frames, joint])
            got = dof_to_joint_quats(fitted[frames], convention)[:, joint]
            cos_half = np.clip(np.abs(np.sum(wanted * got, axis=-1)), 0.0, 1.0)
            residual_deg[JOINT_NAMES[joint]] = round(float(np.rad2deg(2 * np.arccos(cos_half)).max()), 3)
    per_dof = {DOF_NAMES[i]: {"frames": int(outside[:, i].sum()),
                              "max_excess_deg": round(float(np.rad2deg(excess[:, i].max())), 3)}
               for i in np.flatnonzero(outside.any(axis=0))}
    report = {"values_outside_range": int(outside.sum()),
              "frames_outside_range": int(outside.any(axis=1).sum()), "per_dof": per_dof,
              "max_rotation_error_after_fit_deg": residual_deg}
    return fitted, report
