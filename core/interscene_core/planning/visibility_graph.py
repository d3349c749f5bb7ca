"""Shortest root paths in a :class:`FreeSpace` by a visibility graph: the reference planner.

The inflated footprints have round corners (radius r around each footprint corner). Each corner
arc is replaced by its circumscribed tangent chain with steps of at most ``2 * ARC_HALF_STEP``
of arc: vertices at r / cos(h) from the footprint corner, so every vertex lies just outside the
inflated shape and adjacent vertices are joined by tangents of the arc. Edges are the free
straight segments (exact :meth:`FreeSpace.segment_free`) that are tangent to the vertex's own
chain at both ends (the only edges a shortest path uses). Dijkstra then gives a path that is
feasible and longer than the exact optimum only by the chain's excess over the arcs it wraps
(a factor tan(h)/h = 1.0006 for h = 2.5 deg on those parts; on the bundled scenes' approach-point
pairs it differs by at most 0.007 % from the same graph with 0.25 deg steps). World xy in metres.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

from .free_space import FreeSpace
from .result import NO_VALID_PATH, NONE, PlannerOutcome

ARC_HALF_STEP = math.radians(2.5)


def _corner_chain(poly: np.ndarray, radius: float) -> np.ndarray:
    """Circumscribed tangent vertices around a CCW convex polygon inflated by ``radius`` (M, 2)."""
    points = []
    n = len(poly)
    for k in range(n):
        corner, before, after = poly[k], poly[k - 1], poly[(k + 1) % n]
        e_in, e_out = corner - before, after - corner
        a0 = math.atan2(-e_in[0], e_in[1])         # outward normal of the incoming edge (CCW: right)
        a1 = math.atan2(-e_out[0], e_out[1])
        sweep = (a1 - a0) % (2 * math.pi)
        steps = max(1, int(math.ceil(sweep / (2 * ARC_HALF_STEP))))
        h = sweep / (2 * steps)
        angles = a0 + h * (2 * np.arange(steps) + 1)
        points.append(corner + radius / math.cos(h) * np.column_stack([np.cos(angles), np.sin(angles)]))
    return np.vstack(points)


def _tangent_at(v: np.ndarray, prev: np.ndarray, nxt: np.ndarray, w: np.ndarray) -> np.ndarray:
    """Whether the lines v -> w keep the chain neighbours prev and next of v on one side."""
    d = w - v
    c1 = d[:, 0] * (prev[:, 1] - v[:, 1]) - d[:, 1] * (prev[:, 0] - v[:, 0])
    c2 = d[:, 0] * (nxt[:, 1] - v[:, 1]) - d[:, 1] * (nxt[:, 0] - v[:, 0])
    return c1 * c2 >= -1e-12


class VisibilityGraph:
    """The reduced visibility graph of a free space, built once; :meth:`solve` per query."""

    def __init__(self, free: FreeSpace):
        self.free = free
        chains = [_corner_chain(p, free.radius * (1 + 1e-9)) for p in free.polygons]
        vertices = np.vstack(chains) if chains else np.zeros((0, 2))
        prev = np.vstack([np.roll(c, 1, axis=0) for c in chains]) if chains else vertices
        nxt = np.vstack([np.roll(c, -1, axis=0) for c in chains]) if chains else vertices
        keep = free.is_free(vertices) if len(vertices) else np.zeros(0, dtype=bool)
        self.vertices, self._prev, self._next = vertices[keep], prev[keep], nxt[keep]
        i, j = np.triu_indices(len(self.vertices), k=1)
        v, w = self.vertices[i], self.vertices[j]
        tangent = (_tangent_at(v, self._prev[i], self._next[i], w)
                   & _tangent_at(w, self._prev[j], self._next[j], v))
        i, j = i[tangent], j[tangent]
        visible = free.segment_free(self.vertices[i], self.vertices[j]) if len(i) else np.zeros(0, bool)
        self._i, self._j = i[visible], j[visible]
        self._w = np.linalg.norm(self.vertices[self._i] - self.vertices[self._j], axis=1)

    @property
    def edge_count(self) -> int:
        return len(self._i)

    def _links(self, point: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vertices reachable from ``point`` by a free segment tangent at the vertex, and lengths."""
        n = len(self.vertices)
        if n == 0:
            return np.zeros(0, dtype=int), np.zeros(0)
        p = np.repeat(point[None], n, axis=0)
        ok = _tangent_at(self.vertices, self._prev, self._next, p)
        idx = np.flatnonzero(ok)
        idx = idx[self.free.segment_free(p[idx], self.vertices[idx])]
        return idx, np.linalg.norm(self.vertices[idx] - point, axis=1)

    def solve(self, start, goal) -> PlannerOutcome:
        """Shortest path (K, 2) from ``start`` to ``goal`` (free points, m)."""
        start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
        if self.free.segment_free(start, goal):
            return PlannerOutcome(NONE, np.vstack([start, goal]))
        n = len(self.vertices)
        s_idx, s_len = self._links(start)
        g_idx, g_len = self._links(goal)
        rows = np.concatenate([self._i, np.full(len(s_idx), n), np.full(len(g_idx), n + 1)])
        cols = np.concatenate([self._j, s_idx, g_idx])
        weights = np.concatenate([self._w, s_len, g_len])
        graph = coo_matrix((weights, (rows, cols)), shape=(n + 2, n + 2)).tocsr()
        dist, pred = dijkstra(graph, directed=False, indices=n, return_predecessors=True)
        if not math.isfinite(dist[n + 1]):
            return PlannerOutcome(NO_VALID_PATH, message="start and goal are not connected")
        chain, k = [], n + 1
        while k != n:
            chain.append(k)
            k = pred[k]
        points = [start] + [self.vertices[k] for k in reversed(chain[1:])] + [goal]
        return PlannerOutcome(NONE, np.array(points))
