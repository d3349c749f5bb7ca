"""The front door: ``plan_path(free, start, goal, settings)`` with checks, escape and smoothing.

Order of checks (world xy, m): non-finite or outside the room interior -> OUTSIDE_MAP; unknown
planner or bad time budget -> INVALID_PLANNER; start not free -> escape to the nearest free point
within ``settings.escape_radius`` (the character just stood up from a chair) or START_OCCUPIED;
goal not free -> GOAL_OCCUPIED. Then the back end from :data:`PLANNERS` plans from the (escaped)
start, its path is shortcut and its corners rounded (:func:`smoothing.postprocess`), and the
final path is checked exactly once more (UNKNOWN if that ever failed).

When a sampling planner finds nothing within its budget, the cached 5 cm grid tells TIMEOUT
(start and goal are connected on the grid) from NO_VALID_PATH (they are not).
"""

from __future__ import annotations

import math
import time
import weakref
from typing import Callable

import numpy as np

from .free_space import FreeSpace
from .grid_astar import GridMap, solve_astar
from .ompl_planner import solve_ompl
from .result import (GOAL_OCCUPIED, INVALID_PLANNER, NO_VALID_PATH, NONE, OUTSIDE_MAP, START_OCCUPIED,
                     TIMEOUT, UNKNOWN, PlannerOutcome, PlannerSettings, PlanResult)
from .smoothing import postprocess
from .visibility_graph import VisibilityGraph

Backend = Callable[[FreeSpace, np.ndarray, np.ndarray, PlannerSettings], PlannerOutcome]

_GRIDS: "weakref.WeakKeyDictionary[FreeSpace, GridMap]" = weakref.WeakKeyDictionary()
_VISIBILITY: "weakref.WeakKeyDictionary[FreeSpace, VisibilityGraph]" = weakref.WeakKeyDictionary()


def grid_for(free: FreeSpace) -> GridMap:
    """The 5 cm grid of ``free``, built on first use and cached while ``free`` lives."""
    if free not in _GRIDS:
        _GRIDS[free] = GridMap(free)
    return _GRIDS[free]


def visibility_graph_for(free: FreeSpace) -> VisibilityGraph:
    """The visibility graph of ``free``, built on first use and cached while ``free`` lives."""
    if free not in _VISIBILITY:
        _VISIBILITY[free] = VisibilityGraph(free)
    return _VISIBILITY[free]


def _ompl_backend(name: str) -> Backend:
    def backend(free, start, goal, settings):
        return solve_ompl(free, start, goal, name, settings.time_budget_s, settings.seed,
                          settings.max_iterations)
    return backend


PLANNERS: dict[str, Backend] = {
    "rrtstar": _ompl_backend("rrtstar"),
    "rrtconnect": _ompl_backend("rrtconnect"),
    "astar": lambda free, start, goal, s: solve_astar(grid_for(free), start, goal, s.time_budget_s),
    "visibility": lambda free, start, goal, s: visibility_graph_for(free).solve(start, goal),
}
"""Planner id (PlanPath.planner_id) -> back end. "visibility" is the exact reference."""


def register_planner(name: str, backend: Backend, replace: bool = False) -> None:
    """Add a back end under ``name`` (a planner id requests can name)."""
    if name in PLANNERS and not replace:
        raise ValueError(f"planner {name!r} is already registered")
    PLANNERS[name] = backend


def _fail(code: int, message: str, planner: str, t0: float) -> PlanResult:
    return PlanResult(code, message, planner, planning_time_s=time.perf_counter() - t0)


def _where(point) -> str:
    return f"({point[0]:.3f}, {point[1]:.3f})"


def plan_path(free: FreeSpace, start, goal, settings: PlannerSettings = PlannerSettings()) -> PlanResult:
    """Plan a collision-free root path from ``start`` to ``goal`` ((2,) world xy, m)."""
    t0 = time.perf_counter()
    name = settings.planner
    start = np.asarray(start, dtype=float).reshape(-1)[:2]
    goal = np.asarray(goal, dtype=float).reshape(-1)[:2]
    for label, point in (("start", start), ("goal", goal)):
        if point.shape != (2,) or not np.all(np.isfinite(point)):
            return _fail(OUTSIDE_MAP, f"{label} is not a finite xy point", name, t0)
        if not free.in_room(point):
            return _fail(OUTSIDE_MAP, f"{label} {_where(point)} is outside the room "
                         f"(+-{free.half_x:g} x +-{free.half_y:g} m)", name, t0)
    if name not in PLANNERS:
        return _fail(INVALID_PLANNER, f"unknown planner {name!r} (known: {', '.join(PLANNERS)})", name, t0)
    if not (math.isfinite(settings.time_budget_s) and settings.time_budget_s >= 0):
        return _fail(INVALID_PLANNER, f"time budget must be >= 0 s, got {settings.time_budget_s}", name, t0)
    plan_start, escape = start, None
    if not free.is_free(start):
        blocker = free.blocking_object(start)
        escape = free.nearest_free(start, settings.escape_radius) if settings.escape_radius > 0 else None
        if escape is None:
            return _fail(START_OCCUPIED, f"start {_where(start)} is within {free.radius:g} m of {blocker!r} "
                         f"and no free point is within {settings.escape_radius:g} m", name, t0)
        plan_start = escape
    if not free.is_free(goal):
        return _fail(GOAL_OCCUPIED, f"goal {_where(goal)} is within {free.radius:g} m of "
                     f"{free.blocking_object(goal)!r}", name, t0)
    outcome = PLANNERS[name](free, plan_start, goal, settings)
    if outcome.error_code == TIMEOUT and name != "astar" and not grid_for(free).connected(plan_start, goal):
        outcome = PlannerOutcome(NO_VALID_PATH, message=f"{outcome.message}; start and goal are not "
                                 "connected on the 5 cm grid either", iterations=outcome.iterations)
    if outcome.error_code != NONE:
        return PlanResult(outcome.error_code, outcome.message, name, raw_path=outcome.path,
                          start_escape=escape, planning_time_s=time.perf_counter() - t0,
                          iterations=outcome.iterations)
    final, simplified, smoothed = postprocess(outcome.path, free, settings.smooth, settings.max_fillet_cut)
    if not free.path_free(final):
        return _fail(UNKNOWN, f"{name} returned a path that is not collision-free", name, t0)
    message = ""
    if escape is not None:
        final = np.vstack([start, final])
        message = (f"start {_where(start)} was within {free.radius:g} m of {blocker!r}: the path first "
                   f"moves {np.linalg.norm(escape - start):.3f} m to the free point {_where(escape)}")
    return PlanResult(NONE, message, name, path=final, raw_path=outcome.path, simplified_path=simplified,
                      smoothed=smoothed, start_escape=escape, planning_time_s=time.perf_counter() - t0,
                      iterations=outcome.iterations)
