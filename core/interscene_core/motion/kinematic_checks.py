"""Kinematic plausibility of a clip: feet vs the floor, foot sliding, joint limits (+ furniture,
see `interaction`).

Everything is measured on the clip's own forward kinematics (world frame, floor at z = 0, m, s).

* Sole height: the lowest of the 8 corners of a foot's collision box.
* Contact slip: horizontal speed (m/s) of the foot's pivot from frame t to t + 1: of the box
  corners within PIVOT_BAND of the lowest one, the one that moves least. A foot that rolls over its
  heel or toe edge without slipping has ~0 slip, unlike its body origin.
* Planted: sole height ≤ PLANTED_MAX_HEIGHT and the foot body origin's horizontal speed
  ≤ PLANTED_MAX_SPEED ("low and slow"). Sliding = mean contact slip over planted frames.
* Rising tips back (clips with a "stand_up" range): how far the capture point lies behind the
  heels at worst from the moment the pelvis leaves the seat to the end of the range
  (`balance.seat_off_balance`); 0 when it stays over or ahead of them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..humanoid import BODIES, DOF_NAMES, FOOT_BODIES, FOOT_BODY_IDS, DOF_RANGE_HIGH, DOF_RANGE_LOW
from ..rotations import quat_rotate
from .clip import MotionClip, forward_kinematics

PLANTED_MAX_HEIGHT = 0.02  # m
PIVOT_BAND = 0.005  # m
PLANTED_MAX_SPEED = 0.2  # m/s, foot origin, horizontal
SUPPORT_MAX_SPEED = 1.0  # m/s, lowest body point, horizontal (grounding)
MAX_FOOT_PENETRATION = 0.01  # m below the floor
MAX_PLANTED_SLIDING = 0.02  # m/s
JOINT_LIMIT_TOLERANCE = 1e-6  # rad
MAX_RISE_TIP_BACK = 0.0  # m the capture point may lie behind the heels while rising
MAX_SIT_DROP = 0.08
"""m the pelvis may still be above the seat when, sitting down, the capture point passes behind
the heels (the height a character following the clip drops into the seat)."""


def _foot_box_corners() -> np.ndarray:
    """(8, 3) corners of the foot collision box in the foot body frame (same for both feet)."""
    body = next(b for b in BODIES if b.name == FOOT_BODIES[0])
    box = next(g for g in body.geoms if g.kind == "box")
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    return np.asarray(box.pos) + signs * np.asarray(box.size)


_FOOT_CORNERS = _foot_box_corners()


def foot_corners(body_pos: np.ndarray, body_quat: np.ndarray) -> np.ndarray:
    """World corners (T, 2, 8, 3) of both foot boxes (FOOT_BODIES order)."""
    pos = body_pos[:, FOOT_BODY_IDS, None, :]
    quat = body_quat[:, FOOT_BODY_IDS, None, :]
    return pos + quat_rotate(quat, np.broadcast_to(_FOOT_CORNERS, pos.shape[:2] + _FOOT_CORNERS.shape))


def sole_heights(body_pos: np.ndarray, body_quat: np.ndarray) -> np.ndarray:
    """(T, 2) lowest foot-box corner height, m."""
    return foot_corners(body_pos, body_quat)[..., 2].min(axis=-1)


def foot_origin_speed(body_pos: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) horizontal speed of the foot body origins, m/s (forward differences, last repeated)."""
    xy = body_pos[:, FOOT_BODY_IDS, :2]
    if len(xy) < 2:
        return np.zeros(xy.shape[:2])
    speed = np.linalg.norm(np.diff(xy, axis=0), axis=-1) * fps
    return np.concatenate((speed, speed[-1:]))


def contact_slip_steps(body_pos: np.ndarray, body_quat: np.ndarray) -> np.ndarray:
    """(T-1, 2, 2) horizontal displacement (m) of each foot's pivot from frame t to t + 1.

    The pivot is, of the box corners within PIVOT_BAND of the lowest one at frame t, the one that
    moves least: a foot rolling over its heel or toe edge has a still pivot, a sliding one has not.
    """
    corners = foot_corners(body_pos, body_quat)
    heights = corners[..., 2]
    near_lowest = heights[:-1] <= heights[:-1].min(axis=-1, keepdims=True) + PIVOT_BAND
    step = corners[1:, ..., :2] - corners[:-1, ..., :2]
    distance = np.where(near_lowest, np.linalg.norm(step, axis=-1), np.inf)
    pivot = distance.argmin(axis=-1)[..., None, None]
    return np.take_along_axis(step, pivot, axis=2)[:, :, 0]


def contact_slip(body_pos: np.ndarray, body_quat: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) pivot speed (m/s): from frame t to t + 1 (the last frame repeats the one before)."""
    if len(body_pos) < 2:
        return np.zeros((len(body_pos), 2))
    speed = np.linalg.norm(contact_slip_steps(body_pos, body_quat), axis=-1) * fps
    return np.concatenate((speed, speed[-1:]))


def planted_mask(body_pos: np.ndarray, body_quat: np.ndarray, fps: float) -> np.ndarray:
    """(T, 2) bool: sole ≤ PLANTED_MAX_HEIGHT and foot origin speed ≤ PLANTED_MAX_SPEED."""
    return ((sole_heights(body_pos, body_quat) <= PLANTED_MAX_HEIGHT)
            & (foot_origin_speed(body_pos, fps) <= PLANTED_MAX_SPEED))


def _geom_points() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every collision geom as points with a radius: (body index, point in body frame, radius).

    Spheres: their centre; capsules: both end points; boxes: their 8 corners (radius 0).
    """
    bodies, points, radii = [], [], []
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    for index, body in enumerate(BODIES):
        for geom in body.geoms:
            if geom.kind == "sphere":
                new, radius = [np.asarray(geom.pos)], geom.size[0]
            elif geom.kind == "capsule":
                new, radius = [np.asarray(geom.fromto[:3]), np.asarray(geom.fromto[3:])], geom.size[0]
            else:
                new, radius = list(np.asarray(geom.pos) + signs * np.asarray(geom.size)), 0.0
            bodies += [index] * len(new)
            points += new
            radii += [radius] * len(new)
    return np.array(bodies), np.array(points), np.array(radii)


_GEOM_BODY, _GEOM_POINT, _GEOM_RADIUS = _geom_points()


def lowest_body_points(body_pos: np.ndarray, body_quat: np.ndarray) -> np.ndarray:
    """(T, 3) world position of the lowest point of all the character's collision geoms."""
    world = body_pos[:, _GEOM_BODY] + quat_rotate(body_quat[:, _GEOM_BODY], _GEOM_POINT)
    world[..., 2] -= _GEOM_RADIUS
    lowest = world[..., 2].argmin(axis=-1)
    return world[np.arange(len(world)), lowest]


def grounding_shift(qpos: np.ndarray, fps: float) -> float:
    """Height (m) to add to the root so that the body rests on z = 0 on average while supported.

    Per frame the lowest point of all collision geoms is taken (for locomotion: the bottom of the
    stance foot box); "supported" frames are those where that point moves horizontally at most
    SUPPORT_MAX_SPEED (flight phases and the switch from one foot to the other move faster).
    Without supported frames the lowest point of the clip is put on the floor.
    """
    body_pos, body_quat = forward_kinematics(qpos)
    lowest = lowest_body_points(body_pos, body_quat)
    if len(lowest) < 2:
        return -float(lowest[:, 2].min())
    speed = np.linalg.norm(np.diff(lowest[:, :2], axis=0), axis=-1) * fps
    supported = np.concatenate((speed, speed[-1:])) <= SUPPORT_MAX_SPEED
    return -float(lowest[supported, 2].mean() if supported.any() else lowest[:, 2].min())


@dataclass
class CheckResult:
    """One measure: its value, the limit and whether the clip passes (`value` in `unit`)."""

    measure: str
    value: float
    limit: float
    unit: str
    passed: bool
    detail: str = ""


@dataclass
class ClipReport:
    clip: str
    results: list[CheckResult] = field(default_factory=list)

    @property
    def passed(self) -> bool:
        return all(r.passed for r in self.results)

    def failures(self) -> list[str]:
        return [f"{self.clip}: {r.measure} = {r.value:.4g} {r.unit} (limit {r.limit:g}) {r.detail}".strip()
                for r in self.results if not r.passed]

    def as_dict(self) -> dict:
        return {"passed": self.passed, "results": [asdict(r) for r in self.results]}


def check_feet_and_limits(clip: MotionClip) -> list[CheckResult]:
    """Foot penetration, planted-foot sliding and joint limits (see module doc)."""
    heights = sole_heights(clip.body_pos, clip.body_quat)
    low_frame, low_foot = np.unravel_index(np.argmin(heights), heights.shape)
    penetration = max(0.0, -float(heights.min()))
    planted = planted_mask(clip.body_pos, clip.body_quat, clip.fps)
    slip = contact_slip(clip.body_pos, clip.body_quat, clip.fps)
    sliding = float(slip[planted].mean()) if planted.any() else 0.0
    excess = np.maximum(DOF_RANGE_LOW - clip.dof_pos, 0.0) + np.maximum(clip.dof_pos - DOF_RANGE_HIGH, 0.0)
    worst_frame, worst_dof = np.unravel_index(np.argmax(excess), excess.shape)
    return [
        CheckResult("foot_penetration", penetration, MAX_FOOT_PENETRATION, "m",
                    penetration <= MAX_FOOT_PENETRATION,
                    f"({FOOT_BODIES[low_foot]}, frame {low_frame})"),
        CheckResult("planted_foot_sliding", sliding, MAX_PLANTED_SLIDING, "m/s",
                    sliding <= MAX_PLANTED_SLIDING,
                    f"(mean over {int(planted.sum())} planted foot-frames of {heights.size})"),
        CheckResult("joint_limit_excess", float(excess.max()), JOINT_LIMIT_TOLERANCE, "rad",
                    float(excess.max()) <= JOINT_LIMIT_TOLERANCE,
                    f"({DOF_NAMES[worst_dof]}, frame {worst_frame})"),
    ]


def check_rise_balance(clip: MotionClip) -> list[CheckResult]:
    """The rise of the clip's "stand_up" range does not tip back: the capture point stays at most
    MAX_RISE_TIP_BACK behind the heels after lift-off (no result when the root never rises)."""
    from .balance import seat_off_balance  # imported here: balance builds a MuJoCo model

    balance = seat_off_balance(clip.qpos, clip.fps, clip.annotations["stand_up"])
    if balance is None:
        return []
    behind = max(0.0, -balance["heel_margin"])
    return [CheckResult("rise_tip_back", behind, MAX_RISE_TIP_BACK, "m", behind <= MAX_RISE_TIP_BACK,
                        f"(lift-off frame {balance['lift_off_frame']}, CoM {balance['com_ahead']:+.3f} m "
                        f"ahead of the feet's centre)")]


def check_sit_down_balance(clip: MotionClip) -> list[CheckResult]:
    """The sit-down of the clip's "sit_down" range keeps its balance until the pelvis is at most
    MAX_SIT_DROP above the seat (`balance.balance_lost_height`; no result without a seat height)."""
    from .balance import balance_lost_height  # imported here: balance builds a MuJoCo model
    from .interaction import pelvis_bottom_height, surface_height

    surface = surface_height(clip)
    if surface is None:
        return []
    drop = balance_lost_height(clip.qpos, clip.fps, clip.annotations["sit_down"], pelvis_bottom_height(clip), surface)
    return [CheckResult("sit_drop", drop, MAX_SIT_DROP, "m", drop <= MAX_SIT_DROP,
                        "(pelvis above the seat when the capture point passes behind the heels)")]


def check_clip(clip: MotionClip, furniture_model=None) -> ClipReport:
    """All checks for `clip`: feet and joint limits, plus the furniture checks of
    `interaction.check_interaction` when the clip has an interaction object or `furniture_model`
    is given.

    `furniture_model` is a compiled MuJoCo model holding the furniture *and* our humanoid (built
    with `humanoid.add_humanoid`), the furniture placed in the world where the clip's interaction
    object is (see `interaction.object_world_pose`). Without it the furniture is rebuilt from the
    clip's `import_info["furniture"]` when recorded (`interaction.clip_geometry`).
    """
    report = ClipReport(clip.name, check_feet_and_limits(clip))
    if "stand_up" in clip.annotations:
        report.results.extend(check_rise_balance(clip))
    if "sit_down" in clip.annotations:
        report.results.extend(check_sit_down_balance(clip))
    if furniture_model is not None or clip.interaction is not None:
        from .interaction import check_interaction  # imported here: interaction imports CheckResult

        report.results.extend(check_interaction(clip, furniture_model))
    return report
