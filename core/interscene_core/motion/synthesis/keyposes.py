"""Key poses of the interaction clips: standing, sitting down / standing up, seated, lying.

Frames and units: the furniture's object frame (origin on the floor at the footprint centre,
+x = the way a seated person faces, +z up), metres, radians; quaternions (w, x, y, z); DoFs in
`humanoid.DOF_NAMES` order. Legs on supported feet are solved by `ik.solve_legs`, so a key pose's
DoFs always agree with its `feet`.

Decisions (see docs/interaction-clips.md): the pelvis stays upright in seated poses and its lower
sphere rests `SeatFit.gap` above the seat; the trunk leans forward 0.08 rad when seated and, sitting
down or rising, as far as brings the centre of mass over the feet (up to 1.2 rad, `stand_up_poses`;
sitting down is that rise backwards, `sit_down_poses`); the hands rest on the thighs while seated.
Lying is on the back with the pelvis tipped 80° (not 90°, so its heading stays defined, pointing to
the feet), trunk and head straightened so pelvis, torso and head spheres touch the surface.
"""

from __future__ import annotations

import numpy as np

from ...humanoid import BODIES, DOF_NAMES, NUM_DOF
from .ik import (SHIN_LENGTH, SIDES, THIGH_LENGTH, FootPlacement, foot_targets, max_root_height, rot_y, rot_z,
                 solve_legs)
from ..balance import com_ahead_of_feet
from .seat_fit import RiseFit, SeatFit, rise_candidates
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
    """Foot placements (object frame) of a seat fit (hanging `fit.toe_z` above the floor on high seats)."""
    out = {}
    for side, sign in (("right", -1.0), ("left", 1.0)):
        toe = fit.spot.to_object(np.array([fit.toe_x, sign * fit.foot_y, fit.toe_z]))
        out[side] = FootPlacement(tuple(float(v) for v in toe), fit.spot.yaw, fit.heel_pitch)
    return out


def seated(fit: SeatFit, lean: float = 0.08) -> KeyPose:
    """The seated pose of `fit`: upright pelvis on the seat, trunk leaning `lean`, hands on thighs."""
    root = fit.spot.to_object(np.array([fit.root_x, 0.0, fit.root_z]))
    return posed(root, yaw_pitch_quat(fit.spot.yaw), upper_body("hands_on_thighs", lean), seat_feet(fit))


LEAN_COM_AHEAD = -0.10
"""m: the forward lean before rising is the smallest that brings the CoM this far behind the feet's
centre (0.01 m behind the heel edge; the rise's momentum carries the capture point over the feet)."""
SEAT_OFF_COM_AHEAD = -0.04
"""m: where the CoM is when the pelvis has left the seat (about over the ankles)."""
TRUNK_LEANS = ((0.10, 0.20), (0.15, 0.25), (0.20, 0.30), (0.25, 0.35), (0.30, 0.40), (0.30, 0.45),
               (0.35, 0.50), (0.40, 0.55), (0.45, 0.60), (0.50, 0.60), (0.55, 0.60), (0.60, 0.60))
"""(pelvis pitch, abdomen pitch) rad of the forward leans tried, least first (0.3-1.2 rad in all)."""


def rise_feet(fit: SeatFit, rise: RiseFit) -> dict[str, FootPlacement]:
    """Foot placements (object frame) drawn back for rising (`fit_rise`)."""
    out = {}
    for side, sign in (("right", -1.0), ("left", 1.0)):
        toe = fit.spot.to_object(np.array([rise.toe_x, sign * fit.foot_y, 0.0]))
        out[side] = FootPlacement(tuple(float(v) for v in toe), fit.spot.yaw, rise.heel_pitch)
    return out


def _pose_qpos(pose: KeyPose) -> np.ndarray:
    return np.concatenate((pose.root_pos, pose.root_quat, pose.dof))


RISE_LEAN = (0.45, 0.55)
"""(pelvis, abdomen) pitch (rad, 1.0 in all) at which `fit_rise` asks the CoM to reach LEAN_COM_AHEAD."""


def _leaning(fit: SeatFit, rise: RiseFit, lean: tuple[float, float]) -> KeyPose:
    root = fit.spot.to_object(np.array([rise.root_x + 0.02, 0.0, rise.root_z + 0.004]))
    return posed(root, yaw_pitch_quat(fit.spot.yaw, lean[0]), upper_body("reach_forward", lean[1], -0.35),
                 rise_feet(fit, rise))


def _least_lean(fit: SeatFit, rise: RiseFit, com_ahead: float) -> tuple[tuple[float, float], KeyPose]:
    """The least lean of TRUNK_LEANS whose pose on the seat (`_leaning`) has the CoM at least
    `com_ahead` m ahead of the feet's centre (the deepest one otherwise), and that pose."""
    for lean in TRUNK_LEANS:
        pose = _leaning(fit, rise, lean)
        if com_ahead_of_feet(_pose_qpos(pose))[0] >= com_ahead:
            break
    return lean, pose


def fit_rise(geometry, fit: SeatFit) -> RiseFit:
    """The pelvis slide and feet for rising from `fit` (`seat_fit.rise_candidates`): the least
    slide at which leaning RISE_LEAN brings the CoM LEAN_COM_AHEAD ahead of the feet's centre;
    where no slide does, the candidate that brings it furthest forward."""
    candidates = rise_candidates(geometry, fit)
    ahead = []
    for rise in candidates:
        ahead.append(com_ahead_of_feet(_pose_qpos(_leaning(fit, rise, RISE_LEAN)))[0])
        if ahead[-1] >= LEAN_COM_AHEAD:
            return rise
    return candidates[int(np.argmax(ahead))]


def _seat_off(fit: SeatFit, rise: RiseFit, lean: KeyPose, stand: KeyPose, deepest: int, com_ahead: float) -> KeyPose:
    """The pose with the pelvis just off the seat between `lean` (on the seat) and `stand`: the
    root 30 % of the way up (at least 6 cm above the seat), moved forward up to 0.3 m, and a lean
    of TRUNK_LEANS up to index `deepest`, chosen to put the CoM nearest `com_ahead` m ahead of the
    feet's centre (within 1 cm: the deeper lean and the least shift)."""
    yaw, feet = fit.spot.yaw, rise_feet(fit, rise)
    lean_root, stand_root = np.asarray(lean.root_pos), np.asarray(stand.root_pos)
    off_z = max(rise.root_z + 0.06, lean_root[2] + 0.3 * (stand_root[2] - lean_root[2]))
    forward = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    candidates = []
    for k, (off_pitch, off_abdomen) in enumerate(TRUNK_LEANS[:deepest + 1]):
        for shift in np.arange(0.0, 0.301, 0.02):
            root = np.array([lean_root[0], lean_root[1], off_z]) + shift * forward
            pose = posed(root, yaw_pitch_quat(yaw, off_pitch), upper_body("reach_forward", off_abdomen, -0.3), feet)
            error = abs(com_ahead_of_feet(_pose_qpos(pose))[0] - com_ahead)
            candidates.append((round(error, 2), -k, shift, pose))
    return min(candidates, key=lambda c: c[:3])[3]


def stand_up_poses(fit: SeatFit, rise: RiseFit, arms: str = "relaxed") -> tuple[KeyPose, KeyPose, KeyPose, KeyPose,
                                                                                  KeyPose]:
    """(feet lifted halfway back, tucked, leaning forward, seat-off, standing) poses of rising from
    `fit` with the pelvis and feet of `rise` (see docs/interaction-clips.md, "Standing up"). From a
    high seat with the feet hanging (`fit.toe_z` > 0) the first pose is instead the seated legs
    slid forward with the pelvis to the rise's spot, the feet still hanging.

    Tucked: the pelvis slid forward on the seat, the feet drawn back, the trunk leaning 0.35 rad.
    Leaning: the least trunk lean of TRUNK_LEANS with the CoM at least LEAN_COM_AHEAD ahead of the
    feet's centre (the last one otherwise). Seat-off: the root 30 % of the way up (at least 6 cm
    above the seat), moved forward and the trunk lean (at most the leaning pose's) chosen to put
    the CoM nearest SEAT_OFF_COM_AHEAD ahead of the feet.
    Standing: upright over the drawn-back feet with flat soles.
    """
    yaw = fit.spot.yaw
    feet = rise_feet(fit, rise)
    seated_feet = seat_feet(fit)
    if fit.toe_z > 0.0:  # hanging feet (a high seat): slide forward with the legs as they hang
        shift = fit.spot.to_object(np.array([rise.root_x, 0.0, 0.0])) - fit.spot.to_object(np.array([fit.root_x, 0.0, 0.0]))
        lifted = {side: FootPlacement(tuple(np.asarray(p.toe) + shift), yaw, p.pitch) for side, p in seated_feet.items()}
        mid_root = fit.spot.to_object(np.array([rise.root_x, 0.0, fit.root_z]))
    else:
        lifted = {side: FootPlacement(tuple(0.5 * (np.asarray(p.toe) + np.asarray(feet[side].toe)) + (0.0, 0.0, 0.04)),
                                      yaw, 0.5 * (p.pitch + feet[side].pitch))
                  for side, p in seated_feet.items()}
        mid_root = fit.spot.to_object(np.array([0.5 * (fit.root_x + rise.root_x), 0.0, max(fit.root_z, rise.root_z)]))
    lifting = posed(mid_root, yaw_pitch_quat(yaw, 0.1), upper_body("hands_on_thighs", 0.15), lifted)
    tuck_root = fit.spot.to_object(np.array([rise.root_x, 0.0, rise.root_z]))
    tucked = posed(tuck_root, yaw_pitch_quat(yaw, 0.15), upper_body("hands_on_thighs", 0.2), feet)
    (pitch, abdomen), lean = _least_lean(fit, rise, LEAN_COM_AHEAD)
    stand = standing({side: FootPlacement(p.toe, p.yaw, 0.0) for side, p in feet.items()}, yaw, arms)
    seat_off = _seat_off(fit, rise, lean, stand, TRUNK_LEANS.index((pitch, abdomen)), SEAT_OFF_COM_AHEAD)
    return lifting, tucked, lean, seat_off, stand


SIT_TOUCHDOWN_COM_AHEAD = -0.06
"""m: sitting down, the pelvis touches the seat with the CoM at least this far ahead of the feet's
centre (2.9 cm in front of the heel edge), so the character is still balanced until it touches."""


def sit_down_poses(fit: SeatFit, rise: RiseFit, arms: str = "relaxed") -> tuple[KeyPose, KeyPose, KeyPose,
                                                                                KeyPose, KeyPose]:
    """(standing, lowering, touchdown, tucked, feet halfway forward) poses of sitting down on `fit`:
    the rise of `stand_up_poses` with the same `rise` backwards (docs/interaction-clips.md,
    "Sitting down"). Standing upright over the drawn-back feet; lowering = the rise's seat-off
    (the CoM about over the ankles, the pelvis 30 % of the way down); touchdown: the pelvis on
    the seat at the rise's slid-forward spot, leaning the least of TRUNK_LEANS that keeps the CoM
    SIT_TOUCHDOWN_COM_AHEAD ahead of the feet; tucked upright; the feet halfway to the seated
    placement, 4 cm up (`seated(fit)` follows)."""
    lifting, tucked, _, lowering, stand = stand_up_poses(fit, rise, arms)
    _, touchdown = _least_lean(fit, rise, SIT_TOUCHDOWN_COM_AHEAD)
    return stand, lowering, touchdown, tucked, lifting


def feet_side_by_side(center_xy, yaw: float, half_width: float = 0.095) -> dict[str, FootPlacement]:
    """Flat feet, box centres `half_width` to either side of `center_xy`, facing `yaw`."""
    from .locomotion import placement_at

    lateral = np.array([-np.sin(yaw), np.cos(yaw)])
    return {side: placement_at(np.asarray(center_xy, float) + sign * half_width * lateral, yaw)
            for side, sign in (("right", -1.0), ("left", 1.0))}


__all__ = ["ARM_PRESETS", "SIDES", "feet_side_by_side", "fit_rise", "posed", "rise_feet", "seat_feet", "seated",
           "sit_down_poses", "stand_up_poses", "standing", "standing_height", "upper_body",
           "yaw_pitch_quat"]
