"""Lying on a bed or sofa: where to sit before lying down, the lying pose and the recline between.

Frames and units: the furniture's object frame (+x = facing, +z up), metres, radians;
quaternions (w, x, y, z). The lying surface is the union of the boxes whose top is at
`seat_height`. The body lies along the surface's long axis: on a surface longer along x (a bed)
the head is at -x (the headboard side) and the character first sits on the long side given by
`lie_side` (+1 = +y); on a surface longer along y (a sofa) it sits facing +x and lies with its
head towards `lie_side`·y. Lying is on the back, pelvis tipped LYING_TILT short of flat so its
heading (pointing to the feet) stays defined; the pelvis, torso and head spheres rest
LYING_GAP above the surface. Legs are straight when the body fits, knees raised with the feet
flat on the surface when it does not.
"""

from __future__ import annotations

import numpy as np

from ...humanoid import BODIES, DOF_NAMES
from ...rotations import quat_from_matrix
from ...scene.furniture import FurnitureGeometry
from .ik import FOOT_BOX_CENTER, FOOT_BOX_HALF, HIP_OFFSET, SIDES, FootPlacement, rot_y, rot_z
from .keyposes import upper_body
from .seat_fit import SURFACE_TOLERANCE, SeatFit, SeatSpot
from .track import KeyPose
from ...rotations import quat_conj, quat_mul, quat_to_exp_map, exp_map_to_quat

LYING_TILT = np.deg2rad(10.0)  # rad the pelvis stays short of lying flat
LYING_GAP = 0.004  # m between the back's spheres and the surface
HEAD_CLEARANCE = 0.77  # m from the pelvis to beyond the top of the head (+ 4 cm margin)
LYING_HEAD_REACH = 0.456  # m, horizontal pelvis-to-head distance of `lying_pose` (tested against it)
LYING_TORSO_REACH = 0.232  # m, the same for the torso body's origin (tested against it)
STRAIGHT_LEG_CLEARANCE = 0.93  # m from the pelvis to beyond the soles with straight legs
BENT_LEG_MIN = 0.42  # m from the pelvis to the toes with the knees fully raised
FOOT_RELAX = 0.45  # rad plantarflexion of the feet when lying with straight legs
_BODY = {b.name: b for b in BODIES}


def surface_box(geometry: FurnitureGeometry) -> tuple[float, float, float, float]:
    """(x0, x1, y0, y1) of the boxes whose top is the seat / lying surface (object frame)."""
    lows, highs = [], []
    for part in geometry.parts:
        if abs(part.center[2] + part.half_size[2] - geometry.seat_height) < SURFACE_TOLERANCE:
            lows.append(np.subtract(part.center, part.half_size))
            highs.append(np.add(part.center, part.half_size))
    if not lows:
        raise ValueError("the furniture has no lying surface at its seat_height")
    lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
    return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])


def lies_along_x(x0: float, x1: float, y0: float, y1: float) -> bool:
    """Whether a lying surface (x0, x1, y0, y1: its object-frame box, m) is lain on along x
    (a bed: head at -x) rather than along y (a sofa: head at +y or -y)."""
    return (x1 - x0) >= (y1 - y0)


def lying_head_directions(x0: float, x1: float, y0: float, y1: float) -> np.ndarray:
    """(2, 2) object-frame unit vectors from the pelvis to the head of the lying poses this module
    builds on that surface box: twice (-1, 0) along x, else (0, +1) and (0, -1)."""
    if lies_along_x(x0, x1, y0, y1):
        return np.array([[-1.0, 0.0], [-1.0, 0.0]])
    return np.array([[0.0, 1.0], [0.0, -1.0]])


def _layout(spec, geometry: FurnitureGeometry) -> dict:
    """Lying axis, pelvis position, leg mode and the seat spot to sit on first."""
    x0, x1, y0, y1 = surface_box(geometry)
    side = 1 if spec.lie_side >= 0 else -1
    along_x = lies_along_x(x0, x1, y0, y1)
    head_dir = lying_head_directions(x0, x1, y0, y1)[0 if side > 0 else 1]
    if along_x:  # head at -x: "head coordinate" a = -x
        a_min, a_max, lateral_dir = -x1, -x0, np.array([0.0, 1.0])
    else:  # head at side·y
        lateral_dir = np.array([1.0, 0.0])
        a_min, a_max = (y0, y1) if side > 0 else (-y1, -y0)
    target = geometry.lie_target if geometry.lie_target is not None else ((x0 + x1) / 2, (y0 + y1) / 2, 0)
    target_a = float(np.dot(head_dir, target[:2]))
    straight = a_max - HEAD_CLEARANCE >= a_min + STRAIGHT_LEG_CLEARANCE
    if straight:
        pelvis_a = float(np.clip(target_a, a_min + STRAIGHT_LEG_CLEARANCE, a_max - HEAD_CLEARANCE))
    else:
        pelvis_a = a_max - HEAD_CLEARANCE
        if pelvis_a - (a_min + 0.04) < BENT_LEG_MIN:
            raise ValueError(f"the lying surface ({a_max - a_min:.2f} m) is too short to lie on")
    centre_lateral = float(np.dot(lateral_dir, target[:2]))
    if along_x:  # sit on the long side, lie up to 0.35 m further in
        edge = y1 if side > 0 else y0
        sit_lateral = edge - side * 0.22
        lateral = sit_lateral - side * min(0.35, max(side * (sit_lateral - centre_lateral), 0.0))
        spot = SeatSpot(float(-pelvis_a), 0.0, side * np.pi / 2)
        sit_target_x = side * sit_lateral
    else:
        lateral = centre_lateral
        spot = SeatSpot(0.0, float(pelvis_a * side), 0.0)
        sit_target_x = centre_lateral
    pelvis_xy = pelvis_a * head_dir + lateral * lateral_dir
    return {"head_dir": head_dir, "lateral_dir": lateral_dir, "pelvis_xy": pelvis_xy, "straight": straight,
            "lateral": float(lateral),
            "toe_a": a_min + 0.04, "spot": spot, "sit_target_x": float(sit_target_x)}


def lying_spot(spec, geometry: FurnitureGeometry) -> tuple[SeatSpot, float]:
    """Seat spot to sit on before lying down (and after sitting up), preferred root x in it."""
    layout = _layout(spec, geometry)
    return layout["spot"], layout["sit_target_x"]


def _back_angles(surface: float, tilt: float) -> tuple[float, float, float]:
    """Root height, abdomen and neck pitch (rad) that rest pelvis, torso and head on the surface."""
    pelvis_lower = _BODY["pelvis"].geoms[0]
    torso_sphere, head_sphere = _BODY["torso"].geoms[0], _BODY["head"].geoms[0]
    pitch = -(np.pi / 2 - tilt)  # pelvis Ry angle; its local z then has world z component sin(tilt)
    root_z = surface + LYING_GAP + pelvis_lower.size[0] - pelvis_lower.pos[2] * np.sin(tilt)
    torso_z = root_z + _BODY["torso"].pos[2] * np.cos(pitch)
    torso_pitch = -np.arccos(np.clip((surface + LYING_GAP + torso_sphere.size[0] - torso_z)
                                     / torso_sphere.pos[2], -1, 1))
    head_z = torso_z + _BODY["head"].pos[2] * np.cos(torso_pitch)
    head_pitch = -np.arccos(np.clip((surface + LYING_GAP + head_sphere.size[0] - head_z)
                                    / head_sphere.pos[2], -1, 1))
    return root_z, torso_pitch - pitch, head_pitch - torso_pitch


def lying_pose(spec, geometry: FurnitureGeometry) -> KeyPose:
    """On the back along the surface's long axis (module doc)."""
    from .ik import solve_legs

    layout = _layout(spec, geometry)
    s = geometry.seat_height
    feet_yaw = float(np.arctan2(-layout["head_dir"][1], -layout["head_dir"][0]))
    root_z, abdomen, neck = _back_angles(s, LYING_TILT)
    pelvis_rot = rot_z(feet_yaw) @ rot_y(-(np.pi / 2 - LYING_TILT))
    root_quat = quat_from_matrix(pelvis_rot)
    root = np.array([*layout["pelvis_xy"], root_z])
    dof = upper_body("lying", abdomen, neck)
    feet_dir = np.array([np.cos(feet_yaw), np.sin(feet_yaw), 0.0])
    if not layout["straight"]:
        feet = {}
        for side in SIDES:
            hip = root + pelvis_rot @ HIP_OFFSET[side]
            offset = float(np.dot(hip[:2] - root[:2], layout["lateral_dir"]))
            toe_xy = (layout["toe_a"] * layout["head_dir"]
                      + (layout["lateral"] + 1.2 * offset) * layout["lateral_dir"])
            feet[side] = FootPlacement((float(toe_xy[0]), float(toe_xy[1]), float(s)), feet_yaw, 0.0)
        return KeyPose(root, root_quat, _raise_knees(KeyPose(root, root_quat, dof), feet), {})
    foot_rot = rot_z(feet_yaw) @ rot_y(-(np.pi / 2 - FOOT_RELAX))
    corners = FOOT_BOX_CENTER + FOOT_BOX_HALF * np.array(
        [[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    ankle_height = s + LYING_GAP + 0.006 - float(np.min((corners @ foot_rot.T)[:, 2]))
    targets, hints = {}, {}
    for side in SIDES:
        hip = root + pelvis_rot @ HIP_OFFSET[side]
        ankle = hip + 0.815 * feet_dir
        ankle[2] = ankle_height
        targets[side] = (ankle[None], foot_rot[None])
        hints[side] = np.array([[0.0, 0.0, 1.0]])
    legs, _ = solve_legs(root[None], root_quat[None], dof[None], targets, hints)
    return KeyPose(root, root_quat, legs[0], {})


def _raise_knees(pose: KeyPose, feet: dict[str, FootPlacement]) -> np.ndarray:
    """Leg DoFs for flat feet on the surface with the knees pointing up."""
    from .ik import foot_targets, solve_legs

    targets = {side: tuple(a for a in foot_targets(np.array([p.toe]), np.array([p.yaw]), np.array([p.pitch])))
               for side, p in feet.items()}
    hints = {side: np.array([[0.0, 0.0, 1.0]]) for side in feet}
    legs, _ = solve_legs(pose.root_pos[None], pose.root_quat[None], pose.dof[None], targets, hints)
    return legs[0]


def lie_down_poses(spec, geometry: FurnitureGeometry, fit: SeatFit, sit: KeyPose) -> tuple[KeyPose, KeyPose]:
    """(recline, lying): the recline is 40 % of the root rotation and 30 % of the way from
    sitting to lying, legs tucked up (hips 2.3 rad, knees 1.8 rad), trunk curled forward."""
    lie = lying_pose(spec, geometry)
    relative = quat_to_exp_map(quat_mul(lie.root_quat, quat_conj(sit.root_quat)))
    recline_quat = quat_mul(exp_map_to_quat(0.4 * relative), sit.root_quat)
    root = sit.root_pos + 0.3 * (lie.root_pos - sit.root_pos)
    root[2] = max(sit.root_pos[2], lie.root_pos[2]) + 0.02
    dof = upper_body("reach_forward", 0.35, 0.2)
    for side in SIDES:
        for name, value in (("hip_y", -2.3), ("knee", 1.8), ("ankle_y", 0.3)):
            dof[DOF_NAMES.index(f"{side}_{name}")] = value
    del fit
    return KeyPose(root, recline_quat, dof, {}), lie
