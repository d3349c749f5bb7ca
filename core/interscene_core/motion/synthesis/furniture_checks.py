"""Kinematic validation of interaction clips against their furniture.

Frames and units: world frame of the clip (+z up, floor z = 0), metres. The furniture is rebuilt
from the clip (`clip_geometry`: `import_info["furniture"]` = {"asset", "dimensions"} resolved by
`scene.furniture.resolve_asset`), or passed in as any `FurnitureGeometry`, and placed where the
clip's `InteractionObject` says (`motion.interaction.object_world_pose`).

Measures (limits below):
* furniture_penetration: deepest overlap of a character geom with a furniture geom over all
  frames — MuJoCo collision queries (mj_kinematics + mj_collision, contact distance < 0) on a
  model of our humanoid plus the furniture's boxes;
* seat_gap: largest |pelvis lowest point − seat surface| over the "seated" frames;
* lying_gap: largest (lowest point of the pelvis, torso and head spheres − surface) over the
  "lying" frames (the back must rest on the surface);
* the generic `kinematic_checks.check_feet_and_limits` (feet above the floor, planted-foot
  sliding, joint limits).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...humanoid import BODIES, BODY_NAMES
from ...rotations import quat_rotate
from ...scene.furniture import FurnitureGeometry, resolve_asset
from ..clip import MotionClip
from ..interaction import object_world_pose, pelvis_bottom_height
from ..kinematic_checks import CheckResult, ClipReport, check_feet_and_limits

MAX_PENETRATION = 0.02  # m
MAX_SEAT_GAP = 0.02  # m
MAX_LYING_GAP = 0.02  # m
SEATED, LYING = "seated", "lying"
BACK_BODIES = ("pelvis", "torso", "head")


def clip_geometry(clip: MotionClip) -> FurnitureGeometry:
    """The furniture of `clip` rebuilt from `import_info["furniture"]` and its category."""
    info = clip.import_info.get("furniture")
    if clip.interaction is None or info is None:
        raise ValueError(f"clip {clip.name!r} records no furniture (interaction / import_info['furniture'])")
    resolver, asset_id = resolve_asset(info["asset"])
    category = clip.interaction.category
    keys = resolver.dimension_specs(category)
    return resolver.build(category, asset_id, {k: float(v) for k, v in info["dimensions"].items() if k in keys})


def build_check_model(geometry: FurnitureGeometry, x: float, y: float, yaw: float, floor: bool = True):
    """Compiled MuJoCo model: floor plane, our humanoid, the furniture's boxes ("furniture/<part>")
    on a static body at (x, y, 0) yawed `yaw` (rad)."""
    import mujoco

    from ...humanoid import add_humanoid, configure_physics

    spec = mujoco.MjSpec()
    spec.modelname = "interaction_check"
    configure_physics(spec)
    if floor:
        spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(20.0, 20.0, 0.1),
                                rgba=(0.5, 0.55, 0.6, 1.0))
    add_humanoid(spec)
    body = spec.worldbody.add_body(name="furniture", pos=(x, y, 0.0),
                                   quat=(np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)))
    for part in geometry.parts:
        body.add_geom(name=f"furniture/{part.name}", type=mujoco.mjtGeom.mjGEOM_BOX, pos=part.center,
                      size=part.half_size, rgba=(0.6, 0.45, 0.3, 1.0))
    return spec.compile()


@dataclass
class PenetrationProfile:
    depth: np.ndarray  # (T,) deepest character-furniture overlap per frame, m (0 = none)
    pair: list[str]  # per frame "character_geom/furniture_geom" of that overlap ("" = none)


def penetration_profile(clip: MotionClip, model) -> PenetrationProfile:
    """Per-frame deepest overlap between character geoms and furniture geoms (not the floor)."""
    import mujoco

    from ...state import CharacterIndex

    index = CharacterIndex.from_model(model)
    character = np.isin(model.geom_bodyid, index.body_ids)
    furniture_body = model.body("furniture").id
    furniture = model.geom_bodyid == furniture_body
    data = mujoco.MjData(model)
    depth, pair = np.zeros(clip.num_frames), [""] * clip.num_frames
    q = index.root_qpos_adr
    for frame in range(clip.num_frames):
        data.qpos[q:q + 3] = clip.root_pos[frame]
        data.qpos[q + 3:q + 7] = clip.root_quat[frame]
        data.qpos[index.dof_qpos_adr] = clip.dof_pos[frame]
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for contact in data.contact[:data.ncon]:
            g1, g2 = int(contact.geom1), int(contact.geom2)
            if not ((character[g1] and furniture[g2]) or (character[g2] and furniture[g1])):
                continue
            if -contact.dist > depth[frame]:
                mine, theirs = (g1, g2) if character[g1] else (g2, g1)
                depth[frame] = -contact.dist
                pair[frame] = f"{model.geom(mine).name}/{model.geom(theirs).name}"
    return PenetrationProfile(depth, pair)


def back_lowest_height(clip: MotionClip) -> np.ndarray:
    """(T,) lowest point of the pelvis, torso and head spheres, m."""
    lowest = np.full(clip.num_frames, np.inf)
    for body_name in BACK_BODIES:
        body = next(b for b in BODIES if b.name == body_name)
        i = BODY_NAMES.index(body_name)
        for geom in body.geoms:
            if geom.kind != "sphere":
                continue
            centre = clip.body_pos[:, i] + quat_rotate(clip.body_quat[:, i], np.asarray(geom.pos, float))
            lowest = np.minimum(lowest, centre[:, 2] - geom.size[0])
    return lowest


def check_interaction_clip(clip: MotionClip, geometry: FurnitureGeometry | None = None) -> ClipReport:
    """All checks of the module doc for `clip` (furniture from the clip unless `geometry` is given)."""
    geometry = clip_geometry(clip) if geometry is None else geometry
    x, y, yaw = object_world_pose(clip)
    model = build_check_model(geometry, x, y, yaw)
    report = ClipReport(clip.name, check_feet_and_limits(clip))
    profile = penetration_profile(clip, model)
    worst = int(np.argmax(profile.depth))
    report.results.append(CheckResult("furniture_penetration", float(profile.depth[worst]), MAX_PENETRATION,
                                      "m", bool(profile.depth[worst] <= MAX_PENETRATION),
                                      f"(frame {worst}, {profile.pair[worst] or 'no contact'})"))
    surface = geometry.seat_height
    if SEATED in clip.annotations and surface is not None:
        start, stop = clip.annotations[SEATED]
        gaps = pelvis_bottom_height(clip)[start:stop] - surface
        worst = int(np.argmax(np.abs(gaps)))
        report.results.append(CheckResult("seat_gap", float(abs(gaps[worst])), MAX_SEAT_GAP, "m",
                                          bool(abs(gaps[worst]) <= MAX_SEAT_GAP),
                                          f"(frame {start + worst}, signed {gaps[worst]:+.4f} m)"))
    if LYING in clip.annotations and surface is not None:
        start, stop = clip.annotations[LYING]
        gaps = back_lowest_height(clip)[start:stop] - surface
        worst = int(np.argmax(np.abs(gaps)))
        report.results.append(CheckResult("lying_gap", float(abs(gaps[worst])), MAX_LYING_GAP, "m",
                                          bool(abs(gaps[worst]) <= MAX_LYING_GAP),
                                          f"(frame {start + worst}, signed {gaps[worst]:+.4f} m)"))
    return report


class InteractionCheckError(ValueError):
    """A generated clip failed a check; the message names the clip and the measures."""


def require_passing(report: ClipReport) -> None:
    """Raise InteractionCheckError listing every failed measure of `report`."""
    if not report.passed:
        raise InteractionCheckError("; ".join(report.failures()))
