"""Checks for clips that interact with furniture: pelvis-to-seat gap and furniture penetration.

Frames: world, +z up, m, rad. The interaction object's pose is stored in the clip's start frame
(see `clip.InteractionObject`); `object_world_pose` places it in the world.
"""

from __future__ import annotations

import numpy as np

from ..humanoid import BODIES, BODY_NAMES
from ..rotations import heading_angle, quat_rotate
from .clip import MotionClip

MAX_SEAT_GAP = 0.03  # m, |mean gap| between the pelvis' lowest point and the seat surface
MAX_FURNITURE_PENETRATION = 0.01  # m
SEATED_ANNOTATION = "seated"


def object_world_pose(clip: MotionClip) -> tuple[float, float, float]:
    """World (x, y, yaw) of the clip's interaction object (raises if the clip has none)."""
    if clip.interaction is None:
        raise ValueError(f"clip {clip.name!r} has no interaction object")
    yaw0 = float(heading_angle(clip.root_quat[0]))
    c, s = np.cos(yaw0), np.sin(yaw0)
    obj = clip.interaction
    x = clip.root_pos[0, 0] + c * obj.x - s * obj.y
    y = clip.root_pos[0, 1] + s * obj.x + c * obj.y
    yaw = (yaw0 + obj.yaw + np.pi) % (2.0 * np.pi) - np.pi
    return float(x), float(y), float(yaw)


def pelvis_bottom_height(clip: MotionClip) -> np.ndarray:
    """(T,) height of the lowest point of the pelvis spheres, m."""
    pelvis = next(b for b in BODIES if b.name == "pelvis")
    centres = np.array([g.pos for g in pelvis.geoms])  # spheres, pelvis frame
    radii = np.array([g.size[0] for g in pelvis.geoms])
    index = BODY_NAMES.index("pelvis")
    quat = np.broadcast_to(clip.body_quat[:, index, None, :], (clip.num_frames, len(radii), 4))
    local = np.broadcast_to(centres, quat.shape[:2] + (3,))
    world = clip.body_pos[:, index, None, :] + quat_rotate(quat, local)
    return (world[..., 2] - radii).min(axis=-1)


def furniture_penetration(clip: MotionClip, model) -> tuple[float, int]:
    """(deepest penetration m, its frame) between the character and non-plane, non-character geoms.

    `model`: compiled MuJoCo model with the furniture and our humanoid (see `check_clip`).
    """
    import mujoco

    from ..state import CharacterIndex

    index = CharacterIndex.from_model(model)
    character_bodies = set(int(b) for b in index.body_ids)
    data = mujoco.MjData(model)
    deepest, deepest_frame = 0.0, 0
    q = index.root_qpos_adr
    for frame in range(clip.num_frames):
        data.qpos[q:q + 3] = clip.root_pos[frame]
        data.qpos[q + 3:q + 7] = clip.root_quat[frame]
        data.qpos[index.dof_qpos_adr] = clip.dof_pos[frame]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for contact in data.contact[:data.ncon]:
            g1, g2 = int(contact.geom1), int(contact.geom2)
            mine = [int(model.geom_bodyid[g]) in character_bodies for g in (g1, g2)]
            planes = [model.geom_type[g] == mujoco.mjtGeom.mjGEOM_PLANE for g in (g1, g2)]
            if mine[0] != mine[1] and not any(planes) and -contact.dist > deepest:
                deepest, deepest_frame = float(-contact.dist), frame
    return deepest, deepest_frame


def check_interaction(clip: MotionClip, furniture_model=None) -> list:
    """Seat gap (needs `interaction.dimensions['seat_height']` and a 'seated' annotation) and, with
    `furniture_model`, furniture penetration. Returns kinematic_checks.CheckResult entries."""
    from .kinematic_checks import CheckResult

    results = []
    seat_height = None if clip.interaction is None else clip.interaction.dimensions.get("seat_height")
    if seat_height is not None and SEATED_ANNOTATION in clip.annotations:
        start, stop = clip.annotations[SEATED_ANNOTATION]
        gap = float(np.mean(pelvis_bottom_height(clip)[start:stop]) - seat_height)
        results.append(CheckResult("pelvis_seat_gap", gap, MAX_SEAT_GAP, "m",
                                   abs(gap) <= MAX_SEAT_GAP, f"(mean over frames {start}..{stop - 1})"))
    if furniture_model is not None:
        depth, frame = furniture_penetration(clip, furniture_model)
        results.append(CheckResult("furniture_penetration", depth, MAX_FURNITURE_PENETRATION, "m",
                                   depth <= MAX_FURNITURE_PENETRATION, f"(frame {frame})"))
    return results
