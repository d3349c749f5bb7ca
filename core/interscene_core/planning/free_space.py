"""Free space of the character's root on the floor: footprints inflated by the body radius.

World frame, metres. The character's root is a disc of radius ``radius`` (default
CHARACTER_RADIUS = 0.3 m). A root point ``p`` is free when it keeps ``radius`` from every
furniture footprint (convex counter-clockwise polygons, distance measured to the polygon, 0
inside it) and from the room boundary (the interior [-size_x/2, size_x/2] x [-size_y/2, size_y/2]
shrunk by ``radius``). This is exactly the rule the scene format uses for approach points.

Pure numpy, no shapely: a point is blocked by a polygon when its distance to the polygon is
< radius; a straight root motion a -> b is free when the segment keeps that distance everywhere
(checked exactly: endpoint distances, polygon vertices to the segment, edge crossings).
All functions take one point (2,) or many (M, 2) and answer per point / per segment.
"""

from __future__ import annotations

import math

import numpy as np

from interscene_core.scene import CHARACTER_RADIUS, Scene

from .result import ESCAPE_RADIUS

TOLERANCE = 1e-9
"""m: a point exactly ``radius`` away from a footprint counts as free (scene-format rule)."""

_CHUNK = 4096  # points per vectorised block (keeps temporaries in cache)


class FreeSpace:
    """Convex footprints inflated by ``radius`` inside a room interior shrunk by ``radius``.

    ``polygons``: sequence of (K_i, 2) counter-clockwise convex polygons (world xy, m);
    ``names``: one label per polygon (for messages); ``half_x`` / ``half_y``: half the room
    interior size (m), centred on the origin.
    """

    def __init__(self, polygons, names, half_x: float, half_y: float,
                 radius: float = CHARACTER_RADIUS, label: str = ""):
        self.polygons = tuple(np.asarray(p, dtype=float).reshape(-1, 2) for p in polygons)
        self.names = tuple(names)
        if len(self.names) != len(self.polygons):
            raise ValueError("one name per polygon expected")
        self.half_x, self.half_y, self.radius, self.label = float(half_x), float(half_y), float(radius), label
        counts = [len(p) for p in self.polygons]
        self._offsets = np.cumsum([0] + counts[:-1]).astype(np.intp)
        if self.polygons:
            self._starts = np.concatenate(self.polygons)
            self._edges = np.concatenate([np.roll(p, -1, axis=0) - p for p in self.polygons])
        else:
            self._starts = self._edges = np.zeros((0, 2))
        self._edge_len2 = np.maximum(np.einsum("ij,ij->i", self._edges, self._edges), 1e-300)
        boxes = [(p.min(axis=0) - self.radius, p.max(axis=0) + self.radius) for p in self.polygons]
        # Plain-Python copies for the scalar checks OMPL calls once per sample / motion.
        self._box_list = [(float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])) for lo, hi in boxes]
        self._poly_list = [[(float(x), float(y)) for x, y in p] for p in self.polygons]

    @classmethod
    def from_scene(cls, scene: Scene, radius: float = CHARACTER_RADIUS,
                   exclude: tuple[str, ...] = ()) -> "FreeSpace":
        """Free space of ``scene``: every object footprint except those named in ``exclude``."""
        infos = [i for i in scene.object_infos.values() if i.name not in exclude]
        return cls([i.footprint for i in infos], [i.name for i in infos],
                   scene.room.size_x / 2, scene.room.size_y / 2, radius, label=scene.name)

    # --- bounds ---------------------------------------------------------------------------------
    @property
    def bounds(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the shrunk interior: where a free root can be (m)."""
        hx, hy = self.half_x - self.radius, self.half_y - self.radius
        return -hx, hx, -hy, hy

    def in_room(self, xy) -> np.ndarray:
        """Whether points lie in the room interior at all (the map); no clearance asked."""
        p = np.asarray(xy, dtype=float)
        return (np.abs(p[..., 0]) <= self.half_x) & (np.abs(p[..., 1]) <= self.half_y)

    # --- points ---------------------------------------------------------------------------------
    def _edge_distances(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M, E) squared point-to-edge distances and (M, E) 'left of edge' flags for points (M, 2)."""
        rx = p[:, 0, None] - self._starts[None, :, 0]
        ry = p[:, 1, None] - self._starts[None, :, 1]
        ex, ey = self._edges[None, :, 0], self._edges[None, :, 1]
        t = np.clip((rx * ex + ry * ey) / self._edge_len2, 0.0, 1.0)
        qx, qy = rx - t * ex, ry - t * ey
        return qx * qx + qy * qy, ex * ry - ey * rx >= 0.0

    def polygon_distances(self, xy) -> np.ndarray:
        """(M, P) signed distance (m) from M points to each of the P footprints: > 0 outside,
        < 0 inside (minus the depth to its boundary)."""
        flat = np.asarray(xy, dtype=float).reshape(-1, 2)
        out = np.empty((len(flat), len(self.polygons)))
        for lo in range(0, len(flat), _CHUNK):
            dist2, left = self._edge_distances(flat[lo:lo + _CHUNK])
            per_poly = np.sqrt(np.minimum.reduceat(dist2, self._offsets, axis=1))
            inside = np.logical_and.reduceat(left, self._offsets, axis=1)
            out[lo:lo + _CHUNK] = np.where(inside, -per_poly, per_poly)
        return out

    def obstacle_distance(self, xy) -> np.ndarray:
        """Signed distance (m) from points to the nearest footprint (see :meth:`polygon_distances`);
        +inf without footprints."""
        p = np.asarray(xy, dtype=float)
        if not self.polygons:
            return np.full(p.shape[:-1], np.inf)
        return self.polygon_distances(p).min(axis=1).reshape(p.shape[:-1])

    def wall_distance(self, xy) -> np.ndarray:
        """Distance (m) from points to the room boundary: > 0 inside the interior, < 0 outside."""
        p = np.asarray(xy, dtype=float)
        return np.minimum(self.half_x - np.abs(p[..., 0]), self.half_y - np.abs(p[..., 1]))

    def clearance(self, xy) -> np.ndarray:
        """Margin (m) of the body disc at root points: distance to the nearest footprint or wall
        minus ``radius``. >= 0 free, < 0 the disc overlaps something by that much."""
        return np.minimum(self.obstacle_distance(xy), self.wall_distance(xy)) - self.radius

    def is_free(self, xy) -> np.ndarray:
        """Whether root points are free (bool per point; NaN is never free)."""
        return self.clearance(xy) >= -TOLERANCE

    def is_free_xy(self, x: float, y: float) -> bool:
        """Fast scalar form of :meth:`is_free` (OMPL's validity callback calls it per sample)."""
        limit = self.radius - TOLERANCE
        if not (abs(x) <= self.half_x - limit and abs(y) <= self.half_y - limit):
            return False
        for (blx, bly, bhx, bhy), poly in zip(self._box_list, self._poly_list):
            if blx < x < bhx and bly < y < bhy and _point_polygon_distance(x, y, poly) < limit:
                return False
        return True

    def blocking_object(self, xy) -> str:
        """Name of what blocks root point ``xy`` most ("wall" for the room boundary; "" if free)."""
        p = np.asarray(xy, dtype=float).reshape(1, 2)
        if self.is_free(p)[0]:
            return ""
        wall = float(self.wall_distance(p)[0])
        if not self.polygons:
            return "wall"
        per_polygon = self.polygon_distances(p)[0]
        k = int(np.argmin(per_polygon))
        return self.names[k] if per_polygon[k] < wall else "wall"

    # --- segments -------------------------------------------------------------------------------
    def segment_free(self, a, b) -> np.ndarray:
        """Whether straight root motions a -> b are free everywhere (exact; bool per segment).

        ``a``, ``b``: (2,) or (M, 2). A segment is free when both endpoints are free, it crosses
        no footprint edge and no footprint vertex comes closer than ``radius`` to it; the room
        part needs free endpoints only (the shrunk interior is convex).
        """
        a, b = np.broadcast_arrays(np.asarray(a, dtype=float), np.asarray(b, dtype=float))
        shape = a.shape[:-1]
        a, b = a.reshape(-1, 2), b.reshape(-1, 2)
        ok = self.is_free(a) & self.is_free(b)
        if self.polygons:
            for lo in range(0, len(a), _CHUNK):
                sl = slice(lo, lo + _CHUNK)
                ok[sl] &= self._segments_clear_of_polygons(a[sl], b[sl])
        return ok.reshape(shape)

    def _segments_clear_of_polygons(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        dx, dy = (b[:, 0] - a[:, 0])[:, None], (b[:, 1] - a[:, 1])[:, None]     # (M, 1)
        len2 = np.maximum(dx * dx + dy * dy, 1e-300)
        sx, sy = self._starts[None, :, 0], self._starts[None, :, 1]          # (1, E)
        ex, ey = self._edges[None, :, 0], self._edges[None, :, 1]
        rx, ry = sx - a[:, 0, None], sy - a[:, 1, None]                      # vertices relative to a
        t = np.clip((rx * dx + ry * dy) / len2, 0.0, 1.0)
        vx, vy = rx - t * dx, ry - t * dy
        vertex_ok = (vx * vx + vy * vy).min(axis=1) >= (self.radius - TOLERANCE) ** 2
        # Proper crossing of segment a-b with edge s-(s+e): each straddles the other's line.
        side_s = dx * ry - dy * rx
        side_e = dx * (ry + ey) - dy * (rx + ex)
        side_a = ex * (-ry) - ey * (-rx)
        side_b = ex * (b[:, 1, None] - sy) - ey * (b[:, 0, None] - sx)
        collinear = (side_a == 0) & (side_b == 0)     # overlaps there put a vertex on a-b (vertex_ok)
        crosses = ((side_s * side_e) <= 0) & ((side_a * side_b) <= 0) & ~collinear
        return vertex_ok & ~crosses.any(axis=1)

    def segment_free_xy(self, ax: float, ay: float, bx: float, by: float) -> bool:
        """Fast scalar form of :meth:`segment_free` for one motion (OMPL's motion validator)."""
        if not (self.is_free_xy(ax, ay) and self.is_free_xy(bx, by)):
            return False
        lo_x, hi_x, lo_y, hi_y = min(ax, bx), max(ax, bx), min(ay, by), max(ay, by)
        for (blx, bly, bhx, bhy), poly in zip(self._box_list, self._poly_list):
            if hi_x <= blx or lo_x >= bhx or hi_y <= bly or lo_y >= bhy:
                continue
            if not _segment_clear_of_polygon(ax, ay, bx, by, poly, self.radius):
                return False
        return True

    def path_free(self, points) -> bool:
        """Whether every segment of a polyline (K, 2) is free (a single point: whether it is)."""
        p = np.asarray(points, dtype=float).reshape(-1, 2)
        if len(p) == 1:
            return bool(self.is_free(p)[0])
        return bool(np.all(self.segment_free(p[:-1], p[1:])))

    # --- escape ---------------------------------------------------------------------------------
    def nearest_free(self, xy, max_distance: float = ESCAPE_RADIUS, step: float = 0.005) -> np.ndarray | None:
        """The free point nearest to ``xy`` within ``max_distance`` (m), or None.

        Candidates: ``xy`` pushed straight out of each nearby inflated footprint (the exact answer
        when one footprint blocks) and rings of points every ``step`` m around ``xy``.
        """
        p = np.asarray(xy, dtype=float).reshape(2)
        if self.is_free(p):
            return p.copy()
        lo_x, hi_x, lo_y, hi_y = self.bounds
        pushed = [np.clip(self._pushed_out(p, poly), [lo_x, lo_y], [hi_x, hi_y]) for poly in self.polygons]
        best, best_distance = self._nearest_free_of(p, np.reshape(pushed, (-1, 2)), max_distance)
        radii = np.arange(step, max_distance + 1e-12, step)
        for first in range(0, len(radii), 16):                  # ring bands, nearest first
            if radii[first] > best_distance:
                break
            rings = []
            for radius in radii[first:first + 16]:
                count = max(8, int(math.ceil(2 * math.pi * radius / step)))
                angles = np.linspace(0, 2 * math.pi, count, endpoint=False)
                rings.append(p + radius * np.column_stack([np.cos(angles), np.sin(angles)]))
            point, distance = self._nearest_free_of(p, np.vstack(rings), max_distance)
            if distance < best_distance:
                best, best_distance = point, distance
        return best

    def _nearest_free_of(self, p: np.ndarray, points: np.ndarray, max_distance: float):
        """(the free point of ``points`` (N, 2) nearest to ``p`` within ``max_distance``, its
        distance), or (None, inf); ties go to the earlier point."""
        dist = np.linalg.norm(points - p, axis=1)
        keep = dist <= max_distance + 1e-12
        points, dist = points[keep], dist[keep]
        order = np.argsort(dist, kind="stable")
        free = self.is_free(points[order]) if len(order) else np.zeros(0, dtype=bool)
        if not free.any():
            return None, math.inf
        k = order[int(np.argmax(free))]
        return points[k].copy(), float(dist[k])

    def _pushed_out(self, p: np.ndarray, poly: np.ndarray) -> np.ndarray:
        """``p`` moved along the direction away from ``poly``'s nearest boundary point to ``radius``."""
        starts, edges = poly, np.roll(poly, -1, axis=0) - poly
        t = np.clip(np.einsum("ij,ij->i", p - starts, edges) / np.einsum("ij,ij->i", edges, edges), 0, 1)
        nearest = starts + t[:, None] * edges
        k = int(np.argmin(np.linalg.norm(nearest - p, axis=1)))
        away = p - nearest[k]
        inside = np.all(edges[:, 0] * (p[1] - starts[:, 1]) - edges[:, 1] * (p[0] - starts[:, 0]) >= 0)
        norm = float(np.linalg.norm(away))
        if inside or norm < 1e-12:                                # through the nearest edge's normal
            away = np.array([edges[k, 1], -edges[k, 0]])
            norm = float(np.linalg.norm(away))
        return nearest[k] + away / norm * (self.radius + 1e-6)


def _point_polygon_distance(x: float, y: float, poly: list) -> float:
    """Distance (m) from (x, y) to a convex CCW polygon [(x, y), ...], 0 inside; plain Python."""
    inside, best = True, math.inf
    n = len(poly)
    for i in range(n):
        sx, sy = poly[i]
        ex, ey = poly[(i + 1) % n][0] - sx, poly[(i + 1) % n][1] - sy
        rx, ry = x - sx, y - sy
        if ex * ry - ey * rx < 0:
            inside = False
        t = min(1.0, max(0.0, (rx * ex + ry * ey) / (ex * ex + ey * ey)))
        best = min(best, math.hypot(rx - t * ex, ry - t * ey))
    return 0.0 if inside else best


def _segment_clear_of_polygon(ax: float, ay: float, bx: float, by: float, poly: list,
                              radius: float) -> bool:
    """Whether segment a-b keeps ``radius`` from a convex polygon whose distance from a and b is
    already >= radius: no vertex closer than ``radius`` and no edge crossing. Plain Python."""
    dx, dy = bx - ax, by - ay
    len2 = max(dx * dx + dy * dy, 1e-300)
    limit = (radius - TOLERANCE) ** 2
    n = len(poly)
    for i in range(n):
        sx, sy = poly[i]
        rx, ry = sx - ax, sy - ay
        t = min(1.0, max(0.0, (rx * dx + ry * dy) / len2))
        if (rx - t * dx) ** 2 + (ry - t * dy) ** 2 < limit:
            return False
        qx, qy = poly[(i + 1) % n]
        ex, ey = qx - sx, qy - sy
        side_a, side_b = ex * (ay - sy) - ey * (ax - sx), ex * (by - sy) - ey * (bx - sx)
        if side_a == 0 and side_b == 0:
            continue
        if side_a * side_b <= 0 and (dx * ry - dy * rx) * (dx * (qy - ay) - dy * (qx - ax)) <= 0:
            return False
    return True
