"""Seat and lying surfaces of a canonical mesh, found by casting rays straight down.

Everything is in the object frame (origin on the floor at the footprint centre, +z up, +x the
facing direction; metres). A grid of vertical rays covers the footprint; each ray keeps its
first (highest) hit. The **seat surface** is the most common height among near-horizontal hits
in the central strip |y| <= SIT_STRIP_HALF_WIDTH (where a person sits down) between
MIN_SURFACE_HEIGHT and MAX_SURFACE_HEIGHT; the **lying surface** is the same height over the
whole footprint. The sit / lie target is SIT_TARGET_HEIGHT above the surface point nearest to
the centroid of that patch (nearest, so the target stays over the surface for an L shape); a
bed's sit target is instead above the seat-patch point nearest BED_SIT_INSET behind the patch's
front end, where one sits on the end of a bed.

The catalogue height (Sweet Home 3D's dropOnTopElevation) is compared with the ray-cast one;
the ray-cast value is kept when a surface patch of at least MIN_PATCH_AREA is found, since it
is measured on the very mesh the character meets; otherwise the catalogue value is kept.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from ..scene.furniture import BED_SIT_INSET, CATEGORY_AFFORDANCES, SIT_TARGET_HEIGHT

RAY_SPACING = 0.02
"""Grid step (m) of the vertical rays."""
SIT_STRIP_HALF_WIDTH = 0.25
"""Half width (m) of the central strip searched for the seat (capped at 35 % of the width)."""
MIN_SURFACE_HEIGHT, MAX_SURFACE_HEIGHT = 0.15, 0.95
HORIZONTAL_COS = np.cos(np.radians(30.0))
"""A hit counts as horizontal when its face normal is within 30 degrees of vertical."""
SURFACE_TOLERANCE = 0.025
"""Hits within this (m) of the surface height belong to the surface patch."""
MIN_PATCH_AREA = 0.02
"""Smallest seat patch (m^2) for the ray-cast height to be trusted."""
DISAGREEMENT_REPORT = 0.03
"""Catalogue and ray-cast heights further apart than this (m) are reported."""


@dataclass(frozen=True)
class RayGrid:
    """First hits of vertical rays: ``xy`` (N, 2) ray positions, ``z`` (N,) hit height (NaN for
    a miss) and ``normal_z`` (N,) |z| of the hit face's unit normal (NaN for a miss)."""

    xy: np.ndarray
    z: np.ndarray
    normal_z: np.ndarray
    cell_area: float


def grid_points(bounds, spacing: float = RAY_SPACING, inset: float = 0.005) -> np.ndarray:
    """(N, 2) cell centres of a ``spacing`` grid over the xy of ``bounds`` (2, 3), inset a bit."""
    (x0, y0), (x1, y1) = np.asarray(bounds)[0, :2] + inset, np.asarray(bounds)[1, :2] - inset
    xs = np.arange(x0 + spacing / 2, x1, spacing)
    ys = np.arange(y0 + spacing / 2, y1, spacing)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel()])


def cast_down(vertices, faces, xy, z_start: float, spacing: float = RAY_SPACING) -> RayGrid:
    """First hits of rays from (x, y, ``z_start``) pointing down (-z) on a triangle mesh."""
    mesh = trimesh.Trimesh(np.asarray(vertices, dtype=float), np.asarray(faces), process=False)
    xy = np.asarray(xy, dtype=float)
    origins = np.column_stack([xy, np.full(len(xy), z_start)])
    directions = np.tile([0.0, 0.0, -1.0], (len(xy), 1))
    z, normal_z = np.full(len(xy), np.nan), np.full(len(xy), np.nan)
    if len(xy):
        locations, ray_index, tri_index = mesh.ray.intersects_location(origins, directions,
                                                                        multiple_hits=False)
        z[ray_index] = locations[:, 2]
        normal_z[ray_index] = np.abs(mesh.face_normals[tri_index, 2])
    return RayGrid(xy, z, normal_z, spacing * spacing)


@dataclass(frozen=True)
class SurfaceEstimate:
    """Surface height (m) chosen and where it came from, with the two candidates compared.

    ``disagreement`` = raycast - catalogue (m) when both exist. Targets are object-frame (3,)
    tuples or None (``lie_target`` only for categories that afford lying). Areas in m^2.
    """

    seat_height: float | None
    source: str
    catalogue_height: float | None
    raycast_height: float | None
    disagreement: float | None
    sit_target: tuple[float, float, float] | None
    lie_target: tuple[float, float, float] | None
    seat_patch_area: float
    lying_patch_area: float

    @property
    def reported(self) -> bool:
        """Whether the catalogue and ray-cast heights disagree by more than DISAGREEMENT_REPORT."""
        return self.disagreement is not None and abs(self.disagreement) > DISAGREEMENT_REPORT


def dominant_height(z: np.ndarray, bin_size: float = 0.01) -> float | None:
    """Median of the heights within SURFACE_TOLERANCE of the fullest 3-bin window, or None."""
    z = z[np.isfinite(z)]
    if z.size == 0:
        return None
    edges = np.arange(MIN_SURFACE_HEIGHT, MAX_SURFACE_HEIGHT + bin_size, bin_size)
    counts, _ = np.histogram(z, bins=edges)
    smoothed = np.convolve(counts, np.ones(3), mode="same")
    peak = (edges[int(np.argmax(smoothed))] + edges[int(np.argmax(smoothed)) + 1]) / 2
    near = z[np.abs(z - peak) <= SURFACE_TOLERANCE]
    return float(np.median(near)) if near.size else None


def _patch_target(grid: RayGrid, mask: np.ndarray, height: float,
                  front_inset: float | None = None) -> tuple[tuple | None, float]:
    """Target above the patch point nearest the patch centroid (with ``front_inset``: nearest the
    point on the x axis that far behind the patch's front end, its largest x), and the patch area
    (m^2)."""
    patch = mask & (np.abs(grid.z - height) <= SURFACE_TOLERANCE)
    if not patch.any():
        return None, 0.0
    points = grid.xy[patch]
    aim = points.mean(axis=0) if front_inset is None else np.array([points[:, 0].max() - front_inset, 0.0])
    nearest = points[np.argmin(np.linalg.norm(points - aim, axis=1))]
    return (float(nearest[0]), float(nearest[1]), height + SIT_TARGET_HEIGHT), float(patch.sum() * grid.cell_area)


def estimate_surfaces(vertices, faces, category: str, catalogue_height: float | None = None,
                      spacing: float = RAY_SPACING) -> SurfaceEstimate:
    """Seat / lying surface of an object-frame mesh of ``category`` (see the module docstring)."""
    affordances = CATEGORY_AFFORDANCES.get(category, frozenset())
    if not affordances:
        return SurfaceEstimate(None, "none", catalogue_height, None, None, None, None, 0.0, 0.0)
    v = np.asarray(vertices, dtype=float)
    bounds = np.vstack([v.min(axis=0), v.max(axis=0)])
    grid = cast_down(v, faces, grid_points(bounds, spacing), bounds[1, 2] + 0.1, spacing)
    width = bounds[1, 1] - bounds[0, 1]
    half_strip = min(SIT_STRIP_HALF_WIDTH, 0.35 * width)
    usable = (grid.normal_z >= HORIZONTAL_COS) & (grid.z >= MIN_SURFACE_HEIGHT) & (grid.z <= MAX_SURFACE_HEIGHT)
    strip = usable & (np.abs(grid.xy[:, 1]) <= half_strip)
    raycast = dominant_height(grid.z[strip])
    seat_area = 0.0
    if raycast is not None:
        _, seat_area = _patch_target(grid, strip, raycast)
    if raycast is not None and seat_area >= MIN_PATCH_AREA:
        height, source = raycast, "raycast"
    elif catalogue_height is not None:
        height, source = catalogue_height, "catalogue"
    else:
        return SurfaceEstimate(None, "none", None, raycast, None, None, None, seat_area, 0.0)
    sit_target, _ = _patch_target(grid, strip, height, BED_SIT_INSET if category == "bed" else None)
    lie_target, lying_area = (None, 0.0)
    if "lie" in affordances:
        lie_target, lying_area = _patch_target(grid, usable, height)
    if sit_target is None:  # catalogue fallback with no hit at that height: centre of the strip
        sit_target = (0.0, 0.0, height + SIT_TARGET_HEIGHT)
    if "lie" in affordances and lie_target is None:
        lie_target = sit_target
    disagreement = None if raycast is None or catalogue_height is None else raycast - catalogue_height
    return SurfaceEstimate(height, source, catalogue_height, raycast, disagreement, sit_target,
                           lie_target, seat_area, lying_area)
