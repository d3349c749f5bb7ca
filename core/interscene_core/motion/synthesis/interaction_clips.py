"""Synthesised interaction clips: walk in → turn → sit / lie down, and seated / lying → walk away.

Frames and units: clips are built in the furniture's object frame (see `keyposes`) and then
expressed in the character's *start frame* (origin on the floor under the root at frame 0, +x
along its heading then), so every clip starts at the origin facing +x; the furniture's pose in
that frame is the clip's `InteractionObject`. Metres, radians, seconds; quaternions (w, x, y, z).

Kinds (`motion.clip.CLIP_KINDS`): "sit" (walk in, turn, sit down, stay seated), "getup" (seated,
stand up, walk away), "lie" (walk in, turn, sit on the edge, lie down, stay lying) and
"getup_lying" (lying, sit up on the edge, stand up, walk away). Annotations (half-open frame
ranges): "walk", "turn", "sit_down", "seated", "stand_up", "lie_down", "lying", "sit_up".
The furniture is rebuilt from `import_info["furniture"]` (asset string + dimensions).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ...rotations import heading_angle, quat_mul, wrap_angle
from ...scene.furniture import FurnitureGeometry, resolve_asset
from ..clip import InteractionObject, MotionClip, clip_from_qpos
from .ik import FOOT_BOX_HALF
from .keyposes import feet_side_by_side, fit_rise, seated, sit_down_poses, stand_up_poses, standing
from .locomotion import GaitParams, PlanarPath, turn_in_place, walk
from .lying import lie_down_poses, lying_spot
from .seat_fit import TOE_HEIGHTS, SeatFit, SeatSpot, boxes_in_spot, fit_seated_pose
from .track import FrameTrack, concatenate, hold, transition

KINDS = ("sit", "getup", "lie", "getup_lying")
FPS = 30.0
SOURCE = "synthesised: interscene_core.motion.synthesis"
TURN_CLEARANCE = 0.25  # m in front of the stand point where the walk ends and the turn begins


@dataclass(frozen=True)
class InteractionSpec:
    """Everything a clip is generated from (all lengths m, angles rad).

    `approach_angle`: direction from the stand point to the walk's far end, relative to the
    way the seated person faces (0 = straight ahead of the seat). `path_bend`: heading offset
    of the path at its far end (a curved approach). `seat_offset`: lateral shift of the seat
    spot along the seat (sofas, bed sides). `lie_side`: ±1, which side the body lies towards.
    """

    kind: str
    category: str
    dimensions: dict[str, float]
    asset: str = "primitive"
    approach_angle: float = 0.0
    walk_distance: float = 2.0
    path_bend: float = 0.0
    seat_offset: float = 0.0
    lie_side: int = 1
    seated_time: float = 1.2
    gait: GaitParams = field(default_factory=GaitParams)
    fps: float = FPS

    def geometry(self) -> FurnitureGeometry:
        resolver, asset_id = resolve_asset(self.asset)
        return resolver.build(self.category, asset_id, self.dimensions)


def _seat_spot(spec: InteractionSpec, geometry: FurnitureGeometry) -> tuple[SeatSpot, float]:
    """Where to sit (seat frame) and the preferred root x in it."""
    if spec.kind in ("lie", "getup_lying"):
        return lying_spot(spec, geometry)
    spot = SeatSpot(0.0, spec.seat_offset, 0.0)
    target = geometry.sit_target
    return spot, (target[0] if target is not None else 0.0)


def _walk_in(spec: InteractionSpec, stand) -> tuple[FrameTrack, FrameTrack]:
    """Walk from the far point to the stand point, then turn to face the seat's front."""
    yaw = float(heading_angle(stand.root_quat))
    stand_xy = np.asarray(stand.root_pos[:2], float)
    # Turn TURN_CLEARANCE in front of the stand point, away from the furniture, stepping back to it.
    end = stand_xy + TURN_CLEARANCE * np.array([np.cos(yaw), np.sin(yaw)])
    direction = yaw + spec.approach_angle
    start = end + spec.walk_distance * np.array([np.cos(direction), np.sin(direction)])
    arrive = np.arctan2(*(end - start)[::-1])
    start_heading = arrive + spec.path_bend
    start_pose = standing(feet_side_by_side(start - FOOT_BOX_HALF[0] * 0.3 * np.array(
        [np.cos(start_heading), np.sin(start_heading)]), start_heading), start_heading, forward_shift=0.0)
    path = PlanarPath(start_pose.root_pos[:2], start_heading, end, arrive)
    walking = walk(start_pose, path, spec.fps, spec.gait)
    turning = turn_in_place(walking.last_pose(), stand.feet, stand_xy, yaw, stand.root_pos[2], spec.fps,
                            spec.gait)
    return walking, turning


def _walk_away(spec: InteractionSpec, stand_track: FrameTrack) -> FrameTrack:
    start = stand_track.last_pose()
    yaw = float(heading_angle(start.root_quat))
    direction = yaw + spec.approach_angle
    p0 = np.asarray(start.root_pos[:2], float)
    p1 = p0 + spec.walk_distance * np.array([np.cos(direction), np.sin(direction)])
    return walk(start, PlanarPath(p0, yaw, p1, direction + spec.path_bend), spec.fps, spec.gait)


SIT_DOWN_SECONDS = ((0.9, 0.6), (0.4,), (0.3, 0.3))
"""s between the sit-down's keys, in groups that each start and end at rest: standing → lowering →
touchdown (the pelvis comes to rest on the seat), → tucked, → feet halfway forward → seated."""


def _sit_down(spec, fit: SeatFit, poses, stand_track: FrameTrack) -> FrameTrack:
    """From the end of `stand_track` through `sit_down_poses` (`poses`, whose standing pose the
    turn ended on) to seated on `fit`."""
    _, lowering, touchdown, tucked, feet_forward = poses
    groups = ([stand_track.last_pose(), lowering, touchdown], [touchdown, tucked], [tucked, feet_forward, seated(fit)])
    return concatenate([transition(keys, list(seconds), spec.fps) for keys, seconds in zip(groups, SIT_DOWN_SECONDS)])


def _stand_up(spec, fit: SeatFit, start) -> FrameTrack:
    """Draw the feet back and slide forward (`fit_rise`), lean, rise: `keyposes.stand_up_poses`."""
    lifting, tucked, lean, seat_off, stand = stand_up_poses(fit, fit_rise(spec.geometry(), fit))
    return concatenate([transition([start, lifting, tucked], [0.3, 0.3], spec.fps),
                        transition([tucked, lean, seat_off, stand], [0.5, 0.35, 0.75], spec.fps)])


def build_object_frame_track(spec: InteractionSpec) -> tuple[FrameTrack, dict[str, tuple[int, int]], dict]:
    """The clip's frames in the object frame, its annotations and generation facts."""
    if spec.kind not in KINDS:
        raise ValueError(f"unknown interaction kind {spec.kind!r}; choose one of {KINDS}")
    geometry = spec.geometry()
    spot, target_x = _seat_spot(spec, geometry)
    # Sitting on the edge before lying down (and after sitting up) keeps the feet on the floor; a
    # sit or get-up clip's feet may hang from a high seat so that the pelvis stays over the target.
    fit = fit_seated_pose(geometry, spot, target_x,
                          toe_heights=TOE_HEIGHTS if spec.kind in ("sit", "getup") else np.array([0.0]))
    if not fit.feasible:
        raise ValueError(f"no seated pose fits {spec.category} {spec.dimensions} (best overlap "
                         f"{fit.overlap:.3f} m)")
    segments: list[tuple[str, FrameTrack]] = []
    if spec.kind in ("sit", "lie"):
        poses = sit_down_poses(fit, fit_rise(geometry, fit))
        walking, turning = _walk_in(spec, poses[0])
        sitting = _sit_down(spec, fit, poses, turning)
        segments += [("walk", walking), ("turn", turning), ("sit_down", sitting)]
        if spec.kind == "sit":
            segments.append(("seated", hold(sitting.last_pose(), spec.seated_time, spec.fps)))
        else:
            recline, lie = lie_down_poses(spec, geometry, fit, sitting.last_pose())
            segments.append(("lie_down", transition([sitting.last_pose(), recline, lie], [0.9, 1.0], spec.fps)))
            segments.append(("lying", hold(lie, spec.seated_time, spec.fps)))
    else:
        sit = seated(fit)
        if spec.kind == "getup_lying":
            recline, lie = lie_down_poses(spec, geometry, fit, sit)
            segments.append(("lying", hold(lie, spec.seated_time, spec.fps)))
            segments.append(("sit_up", transition([lie, recline, sit], [1.0, 1.0], spec.fps)))
        else:
            segments.append(("seated", hold(sit, spec.seated_time, spec.fps)))
        rising = _stand_up(spec, fit, sit)
        segments += [("stand_up", rising), ("walk", _walk_away(spec, rising))]
    track = concatenate([s for _, s in segments])
    annotations, end = {}, 0
    for i, (label, segment) in enumerate(segments):  # neighbours share their boundary frame
        begin = 0 if i == 0 else end - 1
        end = begin + segment.num_frames
        annotations[label] = (begin, end)
    facts = {"seat_fit": {k: (round(v, 5) if isinstance(v, float) else v)
                          for k, v in asdict(fit).items() if k != "spot"},
             "seat_spot": asdict(fit.spot)}
    return track, annotations, facts


def to_start_frame(qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
    """qpos expressed in the start frame; also the start frame's origin (3,) and yaw in the old frame."""
    origin = np.array([qpos[0, 0], qpos[0, 1], 0.0])
    yaw0 = float(heading_angle(qpos[0, 3:7]))
    c, s = np.cos(-yaw0), np.sin(-yaw0)
    rel = qpos[:, :3] - origin
    out = np.array(qpos, dtype=float)
    out[:, 0], out[:, 1] = c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1]
    out[:, 2] = rel[:, 2]
    out[:, 3:7] = quat_mul(np.array([np.cos(-yaw0 / 2), 0.0, 0.0, np.sin(-yaw0 / 2)]), qpos[:, 3:7])
    return out, origin, yaw0


def interaction_dimensions(spec: InteractionSpec, geometry: FurnitureGeometry) -> dict[str, float]:
    """Builder dimensions plus seat_height and the bounding-box width (y), depth (x), height (z)."""
    extent = geometry.bbox_max - geometry.bbox_min
    dims = {k: float(v) for k, v in spec.dimensions.items()}
    dims.update({"seat_height": float(geometry.seat_height), "width": float(extent[1]),
                 "depth": float(extent[0]), "height": float(extent[2])})
    return dims


def build_clip(name: str, spec: InteractionSpec) -> MotionClip:
    """Synthesise the clip described by `spec` (see module doc)."""
    track, annotations, facts = build_object_frame_track(spec)
    qpos, origin, yaw0 = to_start_frame(track.qpos())
    c, s = np.cos(-yaw0), np.sin(-yaw0)
    obj = InteractionObject(
        category=spec.category, dimensions=interaction_dimensions(spec, spec.geometry()),
        x=float(c * -origin[0] - s * -origin[1]), y=float(s * -origin[0] + c * -origin[1]),
        yaw=float(wrap_angle(-yaw0)))
    spec_info = {k: v for k, v in asdict(spec).items() if k not in ("dimensions", "gait", "asset", "category")}
    info = {"furniture": {"asset": spec.asset, "dimensions": dict(spec.dimensions)},
            "spec": spec_info, "gait": asdict(spec.gait), **facts}
    return clip_from_qpos(name, qpos, spec.fps, kind=spec.kind, loop=False, source=SOURCE,
                          licence="generated data", credit="", interaction=obj,
                          annotations=annotations, import_info=info)


__all__ = ["FPS", "KINDS", "InteractionSpec", "build_clip", "build_object_frame_track", "boxes_in_spot",
           "to_start_frame"]
