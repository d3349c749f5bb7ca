"""Key poses of the interaction clips: standing, sitting down / standing up, seated, lying.

Frames and units: the furniture's object frame (origin on the floor at the footprint centre,
+x = the way a seated person faces, +z up), metres, radians; quaternions (w, x, y, z); DoFs in
`humanoid.DOF_NAMES` order. Legs on supported feet are solved by `ik.solve_legs`, so a key pose's
DoFs always agree with its `feet`.

Decisions (see docs/interaction-clips.md): the pelvis stays upright in seated poses and its lower
sphere rests `SeatFit.gap` above the seat; the trunk leans forward 0.08 rad when seated and up to
0.75 rad (pelvis 0.3 + abdomen) in the lowering / rising poses; the hands rest on the thighs while
seated. Lying is on the back with the pelvis tipped 80° (not 90°, so its heading stays defined,
pointing to the feet), trunk and head straightened so pelvis, torso and head spheres touch the surface.
"""

from __future__ import annotations

import numpy as np

from ...humanoid import BODIES, DOF_NAMES, NUM_DOF
from .ik import (SHIN_LENGTH, SIDES, THIGH_LENGTH, FootPlacement, foot_targets, max_root_height, rot_y, rot_z,
                 solve_legs)
from .seat_fit import SeatFit
from .track import KeyPose
from ...rotations import quat_from_matrix

_BODY = {b.name: b for b in BODIES}
STANDING_REACH = 0.997 * (THIGH_LENGTH + SHIN_LENGTH)  # m hip-ankle when standing (knee ≈ 8°)

ARM_PRESETS: dict[str, dict[str, float]] = {
    "relaxed": {"right_shoulder_x": -0.08, "left_shoulder_x": 0.08, "right_elbow": -0.2, "left_elbow": -0.2},
    "hands_on_thighs": {"right_shoulder_x": 0.05, "left_shoulder_x": -0.05, "right_shoulder_y": -0.45,
                        "left_shoulder_y": -0.45, "right_elbow": -0.75, "left_elbow": -0.75},
    "reach_forward": {"right_shoulder_x": -0.05, "left_shoulder_x": 0.05, "right_shoulder_y": -0.9,
                      "left_shoulder_y": -0.9, "right_elbow": -0.35, "left_elbow": -0.35},
    "lying": {"right_shoulder_x": -0.05, "left_shoulder_x": 0.05, "right_shoulder_y": 0.05,
              "left_shoulder_y": 0.05, "right_elbow": -0.35, "left_elbow": -0.35},
}


def upper_body(arms: str = "relaxed", abdomen_pitch: float = 0.0, neck_pitch: float = 0.0) -> np.ndarray:
    """DoFs (28,) with the arm preset and trunk pitches (rad, + = forward); legs zero."""
    dof = np.zeros(NUM_DOF)
    for name, value in {**ARM_PRESETS[arms], "abdomen_y": abdomen_pitch, "neck_y": neck_pitch}.items():
        dof[DOF_NAMES.index(name)] = value
    return dof


def yaw_pitch_quat(yaw: float, pitch: float = 0.0) -> np.ndarray:
    """Root quaternion of a pelvis yawed `yaw` then pitched `pitch` about its own y (+ = forward)."""
    return quat_from_matrix(rot_z(yaw) @ rot_y(pitch))


def posed(root_pos, root_quat, dof, feet: dict[str, FootPlacement]) -> KeyPose:
    """Key pose with the legs of `feet` solved by IK."""
    root_pos = np.asarray(root_pos, float)
    targets = {side: foot_targets(np.array([p.toe]), np.array([p.yaw]), np.array([p.pitch]))
               for side, p in feet.items()}
    solved, _ = solve_legs(root_pos[None], np.asarray(root_quat)[None], np.asarray(dof)[None], targets)
    return KeyPose(root_pos, np.asarray(root_quat, float), solved[0], dict(feet))


def standing_height(root_xy, yaw: float, feet: dict[str, FootPlacement], reach: float = STANDING_REACH) -> float:
    """Root height (m) at which the upright pelvis at `root_xy` just reaches both feet."""
    heights = []
    for side, p in feet.items():
        ankle, _ = foot_targets(np.array([p.toe]), np.array([p.yaw]), np.array([p.pitch]))
        heights.append(max_root_height(np.asarray(root_xy, float)[None], np.array([yaw]), ankle, side, reach)[0])
    return float(min(heights))


def standing(feet: dict[str, FootPlacement], yaw: float, arms: str = "relaxed",
             forward_shift: float = 0.03) -> KeyPose:
    """Upright standing over the feet: root above their mid-point, `forward_shift` m ahead of the ankles."""
    ankles = [foot_targets(np.array([p.toe]), np.array([p.yaw]), np.array([p.pitch]))[0][0] for p in feet.values()]
    xy = np.mean(ankles, axis=0)[:2] + forward_shift * np.array([np.cos(yaw), np.sin(yaw)])
    z = standing_height(xy, yaw, feet)
    return posed((xy[0], xy[1], z), yaw_pitch_quat(yaw), upper_body(arms), feet)


def seat_feet(fit: SeatFit) -> dict[str, FootPlacement]:
    """Foot placements (object frame) of a seat fit."""
    out = {}
    for side, sign in (("right", -1.0), ("left", 1.0)):
        toe = fit.spot.to_object(np.array([fit.toe_x, sign * fit.foot_y, 0.0]))
        out[side] = FootPlacement(tuple(float(v) for v in toe), fit.spot.yaw, fit.heel_pitch)
    return out


def seated(fit: SeatFit, lean: float = 0.08) -> KeyPose:
    """The seated pose of `fit`: upright pelvis on the seat, trunk leaning `lean`, hands on thighs."""
    root = fit.spot.to_object(np.array([fit.root_x, 0.0, fit.root_z]))
    return posed(root, yaw_pitch_quat(fit.spot.yaw), upper_body("hands_on_thighs", lean), seat_feet(fit))


def sit_transition_poses(fit: SeatFit, stand: KeyPose) -> tuple[KeyPose, KeyPose]:
    """(lowering, touchdown) poses between `stand` and seated on `fit` (same feet).

    Lowering: pelvis 40 % of the way back and down, pitched 0.3 rad forward, abdomen 0.45 rad,
    arms forward. Touchdown: pelvis at its seated spot 2.5 cm higher, trunk 0.45 rad forward.
    """
    feet = seat_feet(fit)
    seat_root = fit.spot.to_object(np.array([fit.root_x, 0.0, fit.root_z]))
    stand_root = np.asarray(stand.root_pos)
    lowering_root = stand_root + np.array([0.55, 0.55, 0.45]) * (seat_root - stand_root)
    lowering_root[2] = max(lowering_root[2], fit.seat_height + 0.14)
    # The pelvis must not reach the seat's front edge lower than its surface.
    lowering = posed(lowering_root, yaw_pitch_quat(fit.spot.yaw, 0.3),
                     upper_body("reach_forward", 0.45, -0.35), feet)
    touchdown = posed(seat_root + np.array([0.0, 0.0, 0.025]), yaw_pitch_quat(fit.spot.yaw, 0.2),
                      upper_body("reach_forward", 0.25, -0.25), feet)
    return lowering, touchdown


def stand_up_poses(fit: SeatFit, stand: KeyPose) -> tuple[KeyPose, KeyPose]:
    """(lean forward on the seat, seat-off) poses between seated on `fit` and `stand`."""
    feet = seat_feet(fit)
    seat_root = fit.spot.to_object(np.array([fit.root_x, 0.0, fit.root_z]))
    forward = np.array([np.cos(fit.spot.yaw), np.sin(fit.spot.yaw), 0.0])
    lean = posed(seat_root + 0.02 * forward + np.array([0.0, 0.0, 0.004]), yaw_pitch_quat(fit.spot.yaw, 0.3),
                 upper_body("reach_forward", 0.45, -0.35), feet)
    stand_root = np.asarray(stand.root_pos)
    off_root = seat_root + np.array([0.4, 0.4, 0.0]) * (stand_root - seat_root)
    off_root[2] = max(fit.root_z + 0.06, seat_root[2] + 0.3 * (stand_root[2] - seat_root[2]))
    seat_off = posed(off_root, yaw_pitch_quat(fit.spot.yaw, 0.35), upper_body("reach_forward", 0.4, -0.3), feet)
    return lean, seat_off


def feet_side_by_side(center_xy, yaw: float, half_width: float = 0.095) -> dict[str, FootPlacement]:
    """Flat feet, box centres `half_width` to either side of `center_xy`, facing `yaw`."""
    from .locomotion import placement_at

    lateral = np.array([-np.sin(yaw), np.cos(yaw)])
    return {side: placement_at(np.asarray(center_xy, float) + sign * half_width * lateral, yaw)
            for side, sign in (("right", -1.0), ("left", 1.0))}


__all__ = ["ARM_PRESETS", "SIDES", "feet_side_by_side", "posed", "seat_feet", "seated",
           "sit_transition_poses", "stand_up_poses", "standing", "standing_height", "upper_body",
           "yaw_pitch_quat"]
