"""Fit a seated pose to any box furniture: a vectorised search in the sagittal plane.

Frames and units: metres, radians. The *seat frame* is a floor frame placed in the furniture's
object frame by a `SeatSpot` (x, y, yaw with yaw a multiple of 90°, so the furniture's boxes stay
axis-aligned in it); the sitter faces its +x. In the sagittal (x, z) plane the search places
the hips (pelvis upright, its lower sphere's bottom `gap` above the seat surface), the toe point on
the floor (or, on seats too high for the feet to reach the floor from the seat's middle, hanging
`toe_z` above it) and the heel lift, solves the two-bone leg, and measures the overlap of the thigh and
shin capsules, the foot box and the pelvis/torso/head spheres with the furniture boxes that cross
the body's planes (y = 0 for the trunk, the leg band for the legs). Among candidates whose
overlap is within `max_overlap`, it prefers (weights below) the root near the sit target, a small
gap, feet on the floor (hanging costs `DANGLE_COST` + `DANGLE_COST_PER_M` per metre, so they hang
only when reaching the floor would put the pelvis at least ~10 cm further from the target, as on
a bar stool, rather than perching on the front edge), flat feet, shins slightly forward and
knees near 90°. The standing pose on the same toe
points (flat feet, vertical shins), where sitting down starts and standing up ends, must be clear too. MuJoCo's 3-D collision check of the
finished clip (`interaction`) is the final word.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...humanoid import BODIES
from ...scene.furniture import FurnitureGeometry
from .ik import HIP_OFFSET, PLANNING_REACH, SHIN_LENGTH, THIGH_LENGTH, TOE_POINT, FOOT_BOX_CENTER, FOOT_BOX_HALF

_BODY = {b.name: b for b in BODIES}
_PELVIS_LOWER, _PELVIS_UPPER = _BODY["pelvis"].geoms
PELVIS_BOTTOM_BELOW_ROOT = _PELVIS_LOWER.size[0] - _PELVIS_LOWER.pos[2]  # 0.02 m
TORSO_OFFSET = _BODY["torso"].pos[2]
_TORSO_SPHERE = _BODY["torso"].geoms[0]
_HEAD_OFFSET, _HEAD_SPHERE = _BODY["head"].pos[2], _BODY["head"].geoms[0]
_THIGH, _SHIN = _BODY["right_thigh"].geoms[0], _BODY["right_shin"].geoms[0]
SURFACE_TOLERANCE = 1e-3  # m, a box whose top is this close to seat_height is part of the seat


@dataclass(frozen=True)
class SeatSpot:
    """Seat frame in the object frame: origin (x, y) on the floor (m), yaw (rad, multiple of π/2)."""

    x: float
    y: float
    yaw: float

    def to_object(self, points) -> np.ndarray:
        """Seat-frame points (..., 3) → object frame."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        p = np.asarray(points, dtype=float)
        return np.stack((self.x + c * p[..., 0] - s * p[..., 1], self.y + s * p[..., 0] + c * p[..., 1],
                         p[..., 2]), axis=-1)


def boxes_in_spot(geometry: FurnitureGeometry, spot: SeatSpot) -> tuple[np.ndarray, np.ndarray]:
    """Box centres (N, 3) and half-sizes (N, 3) in the seat frame."""
    quarter = int(round(spot.yaw / (np.pi / 2)))
    if not np.isclose(quarter * np.pi / 2, spot.yaw, atol=1e-9):
        raise ValueError(f"seat spot yaw {spot.yaw} rad is not a multiple of 90°")
    c, s = np.cos(-spot.yaw), np.sin(-spot.yaw)
    centers = np.array([p.center for p in geometry.parts], dtype=float)
    halves = np.array([p.half_size for p in geometry.parts], dtype=float)
    rel = centers - (spot.x, spot.y, 0.0)
    centers = np.column_stack((c * rel[:, 0] - s * rel[:, 1], s * rel[:, 0] + c * rel[:, 1], rel[:, 2]))
    if quarter % 2:
        halves = halves[:, [1, 0, 2]]
    return centers, halves


def plane_rectangles(centers, halves, y_low: float, y_high: float) -> np.ndarray:
    """(R, 4) rectangles (cx, cz, hx, hz) of the boxes whose y-extent meets [y_low, y_high]."""
    keep = (centers[:, 1] - halves[:, 1] < y_high) & (centers[:, 1] + halves[:, 1] > y_low)
    return np.column_stack((centers[keep, 0], centers[keep, 2], halves[keep, 0], halves[keep, 2]))


def rectangle_sdf(points: np.ndarray, rects: np.ndarray) -> np.ndarray:
    """Signed distance (...,) from (..., 2) points to the nearest rectangle (negative inside)."""
    if len(rects) == 0:
        return np.full(points.shape[:-1], np.inf)
    q = np.abs(points[..., None, :] - rects[:, :2]) - rects[:, 2:]
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return np.min(outside + inside, axis=-1)


def _capsule_overlap(start, direction, s0, s1, radius, rects, samples=14) -> np.ndarray:
    s = np.linspace(s0, s1, samples)
    pts = start[..., None, :] + s[:, None] * direction[..., None, :]
    return radius - np.min(rectangle_sdf(pts, rects), axis=-1)


@dataclass(frozen=True)
class SeatFit:
    """A seated pose in the seat frame: root (x, z), pelvis `gap` above the seat, toe point x and
    half-width of the feet, heel lift (rad), knee angle (rad), estimated overlap (m), toe point
    height `toe_z` (0: on the floor; > 0: the feet hang)."""

    spot: SeatSpot
    seat_height: float
    root_x: float
    root_z: float
    gap: float
    toe_x: float
    foot_y: float
    heel_pitch: float
    knee: float
    overlap: float
    feasible: bool
    toe_z: float = 0.0


DANGLE_COST = 0.3
DANGLE_COST_PER_M = 2.0
TOE_HEIGHTS = np.arange(0.0, 0.401, 0.05)
"""m: toe point heights of the seat search (0 = on the floor)."""


def fit_seated_pose(geometry: FurnitureGeometry, spot: SeatSpot, target_x: float,
                    foot_y: float = float(HIP_OFFSET["left"][1]), trunk_lean: float = 0.08, max_overlap: float = 0.015,
                    toe_heights: np.ndarray = TOE_HEIGHTS) -> SeatFit:
    """Best seated pose on `geometry` at `spot`; `target_x` = preferred root x (seat frame);
    `toe_heights` (m) the toe point heights tried ((0,): feet on the floor).

    Two passes: a coarse grid over root x, gap, heel pitch, toe distance and toe height, then a
    finer grid around the coarse optimum.
    """
    context, front = _context(geometry, spot, foot_y, trunk_lean, target_x, max_overlap)
    coarse = _search(context, np.arange(front - 0.34, front - 0.015, 0.02), GAPS,
                     np.deg2rad(np.arange(0.0, 49.0, 12.0)), np.arange(0.22, 0.83, 0.04), toe_heights)
    x0, p0, t0, z0 = coarse["x_h"], coarse["pitch"], coarse["toe_dx"], coarse["toe_z"]
    fine = _search(context, np.clip(np.arange(x0 - 0.02, x0 + 0.021, 0.01), None, front - 0.015), GAPS,
                   np.clip(np.deg2rad(np.arange(-8.0, 8.1, 4.0)) + p0, 0.0, np.deg2rad(48.0)),
                   np.arange(t0 - 0.04, t0 + 0.041, 0.01),
                   np.array([0.0]) if z0 == 0 else np.clip(np.arange(z0 - 0.02, z0 + 0.021, 0.01), 0.01, None))
    best = fine if (fine["feasible"], -fine["cost"]) >= (coarse["feasible"], -coarse["cost"]) else coarse
    return SeatFit(spot, float(context[0]), best["x_h"], best["root_z"], best["gap"], best["x_h"] + best["toe_dx"],
                   foot_y, best["pitch"], best["knee"], best["overlap"], best["feasible"], best["toe_z"])


GAPS = np.array([0.004, 0.01, 0.016])  # m, pelvis bottom above the seat


def _context(geometry: FurnitureGeometry, spot: SeatSpot, foot_y: float, trunk_lean: float, target_x: float,
             max_overlap: float) -> tuple[tuple, float]:
    """(the search context: seat height, trunk and leg rectangles, ...; the seat's front edge x)."""
    h = geometry.seat_height
    if h is None:
        raise ValueError("this furniture has no seat surface (seat_height is None)")
    centers, halves = boxes_in_spot(geometry, spot)
    trunk = plane_rectangles(centers, halves, -0.12, 0.12)
    legs = plane_rectangles(centers, halves, HIP_OFFSET["left"][1] - _THIGH.size[0],
                            foot_y + FOOT_BOX_HALF[1] + 0.01)
    support = trunk[np.abs(trunk[:, 1] + trunk[:, 3] - h) < SURFACE_TOLERANCE]
    if len(support) == 0:
        raise ValueError(f"no seat surface at {h} m crosses the seat frame's centre line")
    front = float(np.max(support[:, 0] + support[:, 2]))
    return (h, trunk, legs, trunk_lean, target_x, max_overlap), front


def _search(context, xs, gaps, pitches, toe_dxs, toe_zs=(0.0,)) -> dict:
    """The lowest-cost candidate of the grid (`_candidates`), or the least overlapping one when
    none is feasible."""
    c = _candidates(context, xs, gaps, pitches, toe_dxs, toe_zs)
    if c["feasible"].any():
        best = int(np.argmin(np.where(c["feasible"], c["cost"], np.inf)))
    else:
        best = int(np.argmin(np.where(c["valid"], c["overlap"], np.inf)))
    return {"x_h": float(c["x_h"][best]), "root_z": float(c["root_z"][best]), "gap": float(c["gap"][best]),
            "pitch": float(c["pitch"][best]), "toe_dx": float(c["toe_dx"][best]), "knee": float(c["knee"][best]),
            "toe_z": float(c["toe_z"][best]),
            "overlap": float(c["overlap"][best]), "feasible": bool(c["feasible"][best]),
            "cost": float(c["cost"][best]) if c["feasible"][best] else float("inf")}


def _candidates(context, xs, gaps, pitches, toe_dxs, toe_zs=(0.0,)) -> dict[str, np.ndarray]:
    """Every grid candidate (hip x, gap, heel pitch, toe distance ahead of the hip, toe height)
    with its leg solution, estimated overlap, validity (reach, joint limits), feasibility and cost."""
    h, trunk, legs, trunk_lean, target_x, max_overlap = context
    x_h, gap, pitch, toe_dx, toe_z = (a.ravel() for a in np.meshgrid(
        xs, gaps, np.unique(pitches), toe_dxs, np.unique(toe_zs), indexing="ij"))
    hip = np.stack((x_h, h + PELVIS_BOTTOM_BELOW_ROOT + gap), axis=-1)
    toe = np.stack((x_h + toe_dx, toe_z), axis=-1)
    c, s = np.cos(pitch), np.sin(pitch)  # foot pitch about y: x → (c, -s), z → (s, c)
    tx, tz = TOE_POINT[0], TOE_POINT[2]
    ankle = toe - np.stack((c * tx + s * tz, -s * tx + c * tz), axis=-1)
    v = ankle - hip
    d = np.linalg.norm(v, axis=-1)
    l1, l2 = THIGH_LENGTH, SHIN_LENGTH
    reachable = (d < PLANNING_REACH) & (d > 0.3)
    d = np.clip(d, 0.3, PLANNING_REACH)
    knee = np.pi - np.arccos(np.clip((l1**2 + l2**2 - d**2) / (2 * l1 * l2), -1, 1))
    delta = np.arccos(np.clip((l1**2 + d**2 - l2**2) / (2 * l1 * d), -1, 1))
    thigh_angle = np.arctan2(v[:, 1], v[:, 0]) + delta  # knee forward of the hip-ankle line
    u1 = np.stack((np.cos(thigh_angle), np.sin(thigh_angle)), axis=-1)
    knee_pos = hip + l1 * u1
    u2 = (ankle - knee_pos) / np.linalg.norm(ankle - knee_pos, axis=-1, keepdims=True)
    shin_pitch = np.arctan2(-u2[:, 0], -u2[:, 1])  # Ry angle of the shin (0 = vertical)
    ankle_y = pitch - shin_pitch
    hip_y = -(thigh_angle + np.pi / 2)  # Ry angle of the thigh relative to an upright pelvis
    limits_ok = (np.abs(ankle_y) < np.deg2rad(50)) & (hip_y > np.deg2rad(-135)) & (knee < np.deg2rad(150))
    overlap = np.maximum(
        _capsule_overlap(hip, u1, -_THIGH.fromto[2], -_THIGH.fromto[5], _THIGH.size[0], legs),
        _capsule_overlap(knee_pos, u2, -_SHIN.fromto[2], -_SHIN.fromto[5], _SHIN.size[0], legs))
    corners = FOOT_BOX_CENTER[[0, 2]] + FOOT_BOX_HALF[[0, 2]] * np.array(
        [[-1, -1], [0, -1], [1, -1], [1, 0], [1, 1], [0, 1], [-1, 1], [-1, 0]], float)
    fx = c[:, None] * corners[:, 0] + s[:, None] * corners[:, 1]
    fz = -s[:, None] * corners[:, 0] + c[:, None] * corners[:, 1]
    foot_pts = ankle[:, None, :] + np.stack((fx, fz), axis=-1)
    overlap = np.maximum(overlap, -np.min(rectangle_sdf(foot_pts, legs), axis=-1))
    # Standing up ends on the same toe points (on the floor) with flat feet and vertical shins: keep
    # those clear too.
    flat_ankle = np.stack((toe[:, 0], np.zeros_like(toe_z)), axis=-1) - np.array([TOE_POINT[0], TOE_POINT[2]])
    flat_foot = flat_ankle[:, None, :] + corners
    overlap = np.maximum(overlap, -np.min(rectangle_sdf(flat_foot, legs), axis=-1))
    overlap = np.maximum(overlap, _capsule_overlap(flat_ankle, np.array([0.0, 1.0]), 0.06,
                                                   -_SHIN.fromto[5], _SHIN.size[0], legs))
    lean = np.array([np.sin(trunk_lean), np.cos(trunk_lean)])
    for centre_height, along, radius in (
            (_PELVIS_LOWER.pos[2], 0.0, _PELVIS_LOWER.size[0]), (_PELVIS_UPPER.pos[2], 0.0, _PELVIS_UPPER.size[0]),
            (TORSO_OFFSET, _TORSO_SPHERE.pos[2], _TORSO_SPHERE.size[0]),
            (TORSO_OFFSET, _HEAD_OFFSET + _HEAD_SPHERE.pos[2], _HEAD_SPHERE.size[0])):
        centre = hip + np.array([0.0, centre_height]) + along * lean
        overlap = np.maximum(overlap, radius - rectangle_sdf(centre, trunk))
    cost = (4.0 * np.abs(x_h - target_x) + 5.0 * gap + 0.6 * pitch + 0.8 * np.abs(shin_pitch + 0.15)
            + 0.3 * np.abs(knee - 1.6) + 20.0 * np.maximum(overlap, 0.0)
            + np.where(toe_z > 0.0, DANGLE_COST + DANGLE_COST_PER_M * toe_z, 0.0))
    valid = reachable & limits_ok
    feasible = valid & (overlap <= max_overlap)
    return {"x_h": x_h, "root_z": hip[:, 1], "gap": gap, "pitch": pitch, "toe_dx": toe_dx, "toe_z": toe_z, "knee": knee,
            "shin_pitch": shin_pitch, "overlap": overlap, "valid": valid, "feasible": feasible, "cost": cost}


@dataclass(frozen=True)
class RiseFit:
    """Where a seated person puts the pelvis and feet before standing up, in the seat frame: root
    (x, z), toe point x and heel lift (rad) of both feet, knee angle (rad), estimated overlap (m)."""

    root_x: float
    root_z: float
    toe_x: float
    heel_pitch: float
    knee: float
    overlap: float


RISE_MAX_KNEE = np.deg2rad(125.0)
"""rad: the most the knees bend when the feet are drawn back under the seat before rising."""
RISE_FRONT_MARGIN = 0.07
"""m: the root stays this far behind the seat's front edge when the pelvis slides forward, so the
pelvis sphere still rests on the seat."""


def rise_candidates(geometry: FurnitureGeometry, fit: SeatFit, max_overlap: float = 0.015) -> list[RiseFit]:
    """Where the pelvis and feet can go before rising from `fit`, least sliding first.

    Standing up is balanced only if the centre of mass comes over the feet when the pelvis leaves
    the seat; from the seated pose the feet are ~0.4 m ahead of it. People draw the feet back and,
    on deep seats, slide forward first. For every slide of the pelvis (0.01 m steps, up to
    RISE_FRONT_MARGIN short of the seat's front edge, the pelvis up to 3 cm above the seat as the
    weight moves onto the feet), the clear candidate (the seat fit's overlap test, the standing
    pose on the same toe points included) with the knees at most RISE_MAX_KNEE, the heels lifted
    at most 12° and the toes nearest the hips, no further ahead of them than seated (ties: flatter
    feet, a lower pelvis); on a deep seat slid forward the feet may step forward too. Which slide is
    needed is the balance's to say (`keyposes.fit_rise`). Just the seated fit when none is clear;
    when its feet hang, the perch on the front edge that a seat fit with the feet on the floor
    finds (ValueError if there is none: the feet must come down somewhere).
    """
    context, front = _context(geometry, fit.spot, fit.foot_y, 0.3, fit.root_x, max_overlap)
    # From hanging feet the pelvis may slide as far as the seat fit itself goes (1.5 cm short of
    # the edge), where the feet reach the floor.
    margin = 0.015 if fit.toe_z > 0 else RISE_FRONT_MARGIN
    xs = np.arange(fit.root_x, max(fit.root_x, front - margin) + 1e-9, 0.01)
    c = _candidates(context, xs, np.array([fit.gap, 0.02, 0.03]), np.deg2rad(np.array([0.0, 6.0, 12.0])),
                    np.arange(0.10, fit.toe_x - fit.root_x + 1e-9, 0.01))
    ok = c["feasible"] & (c["knee"] <= RISE_MAX_KNEE)
    score = c["toe_dx"] + 0.02 * c["pitch"] + 0.5 * c["gap"]
    out = []
    for x in xs:
        mine = ok & np.isclose(c["x_h"], x)
        if mine.any():
            best = int(np.argmin(np.where(mine, score, np.inf)))
            out.append(RiseFit(float(c["x_h"][best]), float(c["root_z"][best]),
                               float(c["x_h"][best] + c["toe_dx"][best]), float(c["pitch"][best]),
                               float(c["knee"][best]), float(c["overlap"][best])))
    if not out and fit.toe_z > 0:  # perch on the front edge as a seat fit with the feet down would
        perch = fit_seated_pose(geometry, fit.spot, front, fit.foot_y, max_overlap=max_overlap,
                                toe_heights=np.array([0.0]))
        if not perch.feasible:
            raise ValueError(f"no clear place to put the hanging feet down before rising from a "
                             f"{fit.seat_height:.2f} m seat")
        out = [RiseFit(perch.root_x, perch.root_z, perch.toe_x, perch.heel_pitch, perch.knee, perch.overlap)]
    return out or [RiseFit(fit.root_x, fit.root_z, fit.toe_x, fit.heel_pitch, fit.knee, fit.overlap)]
