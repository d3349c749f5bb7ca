"""Grid A* (the paper's planner) as a baseline: 5 cm, 8-connected, on a :class:`FreeSpace`.

Grid: nodes every ``resolution`` m over the shrunk room interior, world xy = (x_min + i*res,
y_min + j*res), i along x. A node is free when it keeps sqrt(r^2 + (L/2)^2) from every footprint
(r = body radius, L = the diagonal step): for two points that far from a convex set, the straight
segment between them (length <= L) stays >= r away, so every grid edge is collision-free exactly
and needs no per-edge test. Start and goal (exact points) join the grid through free straight
segments to nearby free nodes. Costs are Euclidean (1 or sqrt 2 cells); heuristic: octile.
Pure numpy (occupancy, components) + heapq (search).
"""

from __future__ import annotations

import heapq
import math
import time

import numpy as np
from scipy import ndimage

from .free_space import FreeSpace
from .result import NO_VALID_PATH, NONE, TIMEOUT, PlannerOutcome

DEFAULT_RESOLUTION = 0.05
DEFAULT_BUDGET_S = 2.0
_NEIGHBOURS = tuple((di, dj, math.hypot(di, dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1) if di or dj)
_SQRT2_MINUS_2 = math.sqrt(2.0) - 2.0
OCTILE_OVER_EUCLID = math.sqrt(4.0 - 2.0 * math.sqrt(2.0))
"""Largest ratio of octile to Euclidean length of a vector (at 22.5 degrees): 1.0824."""


class GridMap:
    """Occupancy grid of a free space; ``free`` is (nx, ny) bool, ``labels`` its 8-connected parts."""

    def __init__(self, free_space: FreeSpace, resolution: float = DEFAULT_RESOLUTION):
        self.free_space, self.resolution = free_space, float(resolution)
        x_min, x_max, y_min, y_max = free_space.bounds
        self.origin = np.array([x_min, y_min])
        self.shape = (int(math.floor((x_max - x_min) / resolution + 1e-9)) + 1,
                      int(math.floor((y_max - y_min) / resolution + 1e-9)) + 1)
        ii, jj = np.meshgrid(np.arange(self.shape[0]), np.arange(self.shape[1]), indexing="ij")
        nodes = self.origin + resolution * np.stack([ii, jj], axis=-1).reshape(-1, 2)
        r = free_space.radius
        keep_out = math.sqrt(r * r + (resolution * math.sqrt(2.0) / 2) ** 2)
        ok = (free_space.obstacle_distance(nodes) >= keep_out) & (free_space.wall_distance(nodes) >= r - 1e-9)
        self.free = ok.reshape(self.shape)
        self.labels, self.component_count = ndimage.label(self.free, structure=np.ones((3, 3), dtype=int))
        self._free_flat = self.free.ravel().tolist()

    def node_xy(self, i: int, j: int) -> np.ndarray:
        return self.origin + self.resolution * np.array([i, j], dtype=float)

    def attach(self, point, reach_cells: int = 2) -> list[tuple[int, float]]:
        """Free nodes (flat index, distance m) within ``reach_cells`` cells of ``point`` that a free
        straight segment joins to it, nearest first."""
        p = np.asarray(point, dtype=float)
        ci, cj = np.floor((p - self.origin) / self.resolution).astype(int)
        cand = [(i, j) for i in range(ci - reach_cells + 1, ci + reach_cells + 1)
                for j in range(cj - reach_cells + 1, cj + reach_cells + 1)
                if 0 <= i < self.shape[0] and 0 <= j < self.shape[1] and self.free[i, j]]
        if not cand:
            return []
        xy = np.array([self.node_xy(i, j) for i, j in cand])
        ok = self.free_space.segment_free(np.repeat(p[None], len(xy), axis=0), xy)
        dist = np.linalg.norm(xy - p, axis=1)
        found = [(i * self.shape[1] + j, float(d)) for (i, j), d, good in zip(cand, dist, ok) if good]
        return sorted(found, key=lambda item: item[1])

    def attach_widening(self, point) -> list[tuple[int, float]]:
        for reach in (2, 4, 8):
            found = self.attach(point, reach)
            if found:
                return found
        return []

    def connected(self, start, goal) -> bool:
        """Whether start and goal join the same 8-connected free component of the grid."""
        labels = self.labels.ravel()
        a = {labels[k] for k, _ in self.attach_widening(start)}
        b = {labels[k] for k, _ in self.attach_widening(goal)}
        return bool(a & b)


def solve_astar(grid: GridMap, start, goal, time_budget_s: float = 0.0) -> PlannerOutcome:
    """A* from ``start`` to ``goal`` (free points, m) over ``grid``; the raw path is
    start, grid nodes..., goal. NO_VALID_PATH when the search exhausts, TIMEOUT past the budget."""
    budget = time_budget_s if time_budget_s > 0 else DEFAULT_BUDGET_S
    deadline = time.monotonic() + budget
    start, goal = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    nx, ny = grid.shape
    res = grid.resolution
    starts, goals = grid.attach_widening(start), dict(grid.attach_widening(goal))
    if not starts or not goals:
        which = "start" if not starts else "goal"
        return PlannerOutcome(NO_VALID_PATH, message=f"the {which} has no free straight line to the grid")
    gx, gy = (goal - grid.origin) / res
    # Octile distance to the goal point, lowered so that it stays admissible for the last,
    # Euclidean, hop from a grid node to the goal (octile <= OCTILE_OVER_EUCLID * Euclidean).
    slack = (OCTILE_OVER_EUCLID - 1.0) * max(goals.values())

    def heuristic(k: int) -> float:
        dx, dy = abs(k // ny - gx), abs(k % ny - gy)
        return res * (dx + dy + _SQRT2_MINUS_2 * min(dx, dy)) - slack

    free = grid._free_flat
    g_cost = [math.inf] * (nx * ny)
    parent = [-1] * (nx * ny)
    closed = bytearray(nx * ny)
    for k, d in starts:
        g_cost[k] = d
    heap = [(d + heuristic(k), d, k) for k, d in starts]
    heapq.heapify(heap)
    best_goal, best_cost, pops = -1, math.inf, 0
    while heap:
        f, g, k = heapq.heappop(heap)
        if f >= best_cost:
            break
        if closed[k] or g > g_cost[k]:
            continue
        closed[k] = 1
        pops += 1
        if pops % 2048 == 0 and time.monotonic() > deadline:
            return PlannerOutcome(TIMEOUT, message=f"A* stopped after {budget:.3g} s ({pops} nodes)")
        if k in goals and g + goals[k] < best_cost:
            best_goal, best_cost = k, g + goals[k]
        i, j = divmod(k, ny)
        for di, dj, step in _NEIGHBOURS:
            ni, nj = i + di, j + dj
            if 0 <= ni < nx and 0 <= nj < ny:
                n = ni * ny + nj
                if free[n] and not closed[n]:
                    cost = g + step * res
                    if cost < g_cost[n]:
                        g_cost[n], parent[n] = cost, k
                        heapq.heappush(heap, (cost + heuristic(n), cost, n))
    if best_goal < 0:
        return PlannerOutcome(NO_VALID_PATH, message=f"A* exhausted the free grid ({pops} nodes)")
    chain = []
    k = best_goal
    while k >= 0:
        chain.append(k)
        k = parent[k]
    nodes = np.array([grid.node_xy(*divmod(k, ny)) for k in reversed(chain)])
    return PlannerOutcome(NONE, np.vstack([start, nodes, goal]), iterations=pops)
