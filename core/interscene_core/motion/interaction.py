"""Checks of clips that interact with furniture (imported or synthesised): the one implementation.

Frames and units: world frame of the clip (+z up, floor z = 0), metres, radians. The interaction
object's pose is stored in the clip's start frame (see `clip.InteractionObject`);
`object_world_pose` places it in the world. The furniture is rebuilt from the clip
(`clip_geometry`: `import_info["furniture"]` = {"asset", "dimensions"} resolved by
`scene.furniture.resolve_asset`), or given by the caller as a compiled MuJoCo model.

Measures (`check_interaction`; `kinematic_checks.check_clip` adds them to the feet and joint-limit
checks of every clip with an interaction object):

* furniture_penetration ≤ MAX_FURNITURE_PENETRATION: deepest overlap of a character geom with a
  furniture geom over all frames — MuJoCo collision queries (mj_kinematics + mj_collision, contact
  distance < 0). Furniture geoms are every geom that is neither the character's nor a plane (the
  floor, whose penetration is the feet check's). Measured when the clip records its furniture or
  a model is given;
* seat_gap ≤ MAX_SEAT_GAP: largest |pelvis lowest point − seat surface| over the "seated" frames;
* lying_gap ≤ MAX_LYING_GAP: largest |lowest point of the pelvis, torso and head spheres − surface|
  over the "lying" frames (the back rests on the surface).

The surface is the rebuilt furniture's `seat_height`, else `interaction.dimensions["seat_height"]`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..humanoid import BODIES, BODY_NAMES
from ..rotations import heading_angle, quat_rotate, wrap_angle
from ..scene.furniture import FurnitureGeometry, resolve_asset
from .clip import MotionClip
from .kinematic_checks import CheckResult

MAX_FURNITURE_PENETRATION = 0.02  # m
MAX_SEAT_GAP = 0.02  # m, largest |gap| over the seated frames
MAX_LYING_GAP = 0.02  # m, largest |gap| over the lying frames
SEATED, LYING = "seated", "lying"
BACK_BODIES = ("pelvis", "torso", "head")


def object_world_pose(clip: MotionClip) -> tuple[float, float, float]:
    """World (x, y, yaw) of the clip's interaction object (raises if the clip has none)."""
    if clip.interaction is None:
        raise ValueError(f"clip {clip.name!r} has no interaction object")
    yaw0 = float(heading_angle(clip.root_quat[0]))
    c, s = np.cos(yaw0), np.sin(yaw0)
    obj = clip.interaction
    x = clip.root_pos[0, 0] + c * obj.x - s * obj.y
    y = clip.root_pos[0, 1] + s * obj.x + c * obj.y
    yaw = wrap_angle(yaw0 + obj.yaw)
    return float(x), float(y), float(yaw)


def _lowest_sphere_point(clip: MotionClip, body_names) -> np.ndarray:
    """(T,) height of the lowest point of the sphere geoms of `body_names`, m."""
    lowest = np.full(clip.num_frames, np.inf)
    for body_name in body_names:
        body = next(b for b in BODIES if b.name == body_name)
        i = BODY_NAMES.index(body_name)
        for geom in body.geoms:
            if geom.kind != "sphere":
                continue
            centre = clip.body_pos[:, i] + quat_rotate(clip.body_quat[:, i], np.asarray(geom.pos, float))
            lowest = np.minimum(lowest, centre[:, 2] - geom.size[0])
    return lowest


def pelvis_bottom_height(clip: MotionClip) -> np.ndarray:
    """(T,) height of the lowest point of the pelvis spheres, m."""
    return _lowest_sphere_point(clip, ("pelvis",))


def back_lowest_height(clip: MotionClip) -> np.ndarray:
    """(T,) lowest point of the pelvis, torso and head spheres, m."""
    return _lowest_sphere_point(clip, BACK_BODIES)


def clip_geometry(clip: MotionClip) -> FurnitureGeometry:
    """The furniture of `clip` rebuilt from `import_info["furniture"]` and its category."""
    info = clip.import_info.get("furniture")
    if clip.interaction is None or info is None:
        raise ValueError(f"clip {clip.name!r} records no furniture (interaction / import_info['furniture'])")
    resolver, asset_id = resolve_asset(info["asset"])
    category = clip.interaction.category
    keys = resolver.dimension_specs(category)
    return resolver.build(category, asset_id, {k: float(v) for k, v in info["dimensions"].items() if k in keys})


def surface_height(clip: MotionClip, geometry: FurnitureGeometry | None = None) -> float | None:
    """Height (m) of the surface the clip sits or lies on: `geometry`'s (e.g. `clip_geometry`)
    seat height, else the recorded `interaction.dimensions` ("seat_height", for beds
    "mattress_height"); None when neither says."""
    surface = geometry.seat_height if geometry is not None else None
    if surface is None and clip.interaction is not None:
        dims = clip.interaction.dimensions
        surface = dims.get("seat_height", dims.get("mattress_height"))
    return None if surface is None else float(surface)


def build_check_model(geometry: FurnitureGeometry, x: float, y: float, yaw: float, floor: bool = True):
    """Compiled MuJoCo model: floor plane, our humanoid, the furniture's boxes ("furniture/<part>")
    on a static body "furniture" at (x, y, 0) yawed `yaw` (rad). Raises ValueError for furniture
    without box parts (mesh items: their hulls are not added here)."""
    import mujoco

    if not geometry.parts:
        raise ValueError("the furniture has no box parts to check against (mesh hulls are not supported)")

    from ..humanoid import add_humanoid, configure_physics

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
    """Per-frame deepest overlap between character geoms and furniture geoms (module doc).

    `model`: compiled MuJoCo model holding our humanoid (`humanoid.add_humanoid`) and the furniture,
    placed where the clip's interaction object is (e.g. `build_check_model`).
    """
    import mujoco

    from ..state import CharacterIndex

    index = CharacterIndex.from_model(model)
    character = np.isin(model.geom_bodyid, index.body_ids)
    furniture = ~character & (model.geom_type != mujoco.mjtGeom.mjGEOM_PLANE)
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
                pair[frame] = f"{model.geom(mine).name or mine}/{model.geom(theirs).name or theirs}"
    return PenetrationProfile(depth, pair)


def _surface_gap(measure: str, heights: np.ndarray, surface: float, span: tuple[int, int],
                 limit: float) -> CheckResult:
    start, stop = span
    gaps = heights[start:stop] - surface
    worst = int(np.argmax(np.abs(gaps)))
    return CheckResult(measure, float(abs(gaps[worst])), limit, "m", bool(abs(gaps[worst]) <= limit),
                       f"(frame {start + worst}, signed {gaps[worst]:+.4f} m)")


def check_interaction(clip: MotionClip, furniture_model=None,
                      geometry: FurnitureGeometry | None = None) -> list[CheckResult]:
    """The measures of the module doc that apply to `clip`.

    Furniture: `furniture_model` (compiled, with our humanoid, placed as `object_world_pose` says)
    if given, else a model built from `geometry`, else from `clip_geometry(clip)` when the clip
    records its furniture.
    """
    if geometry is None and clip.interaction is not None and "furniture" in clip.import_info:
        geometry = clip_geometry(clip)
    model = furniture_model
    if model is None and geometry is not None:
        model = build_check_model(geometry, *object_world_pose(clip))
    results = []
    if model is not None:
        profile = penetration_profile(clip, model)
        worst = int(np.argmax(profile.depth))
        depth = float(profile.depth[worst])
        results.append(CheckResult("furniture_penetration", depth, MAX_FURNITURE_PENETRATION, "m",
                                   depth <= MAX_FURNITURE_PENETRATION,
                                   f"(frame {worst}, {profile.pair[worst] or 'no contact'})"))
    surface = surface_height(clip, geometry)
    if surface is not None and SEATED in clip.annotations:
        results.append(_surface_gap("seat_gap", pelvis_bottom_height(clip), surface,
                                    clip.annotations[SEATED], MAX_SEAT_GAP))
    if surface is not None and LYING in clip.annotations:
        results.append(_surface_gap("lying_gap", back_lowest_height(clip), surface,
                                    clip.annotations[LYING], MAX_LYING_GAP))
    return results
