"""OMPL back end: RRT* (optimising, default) or RRTConnect in R^2 over a :class:`FreeSpace`.

State space: ``RealVectorStateSpace(2)`` = world xy of the root (m), bounded by the room interior
shrunk by the body radius. Validity: :meth:`FreeSpace.is_free_xy`. Motions are checked exactly
(segment vs inflated footprints, :meth:`FreeSpace.segment_free_xy`) by a Python motion validator;
the state-validity resolution is still set to 2.5 cm of travel for any OMPL code that
interpolates. After solving, ``simplifySolution`` (vertex reduction, shortcuts, B-spline) runs.

Determinism: ``seed > 0`` re-seeds OMPL's RNG before the setup is built, so with the same seed,
scene and query the same samples are drawn; RRT* then gives the same path whenever its
iteration cap (not the wall-clock budget) ends the search. RRTConnect stops at its first
solution and is reproducible whenever it finds one within the budget.
"""

from __future__ import annotations

import time

import numpy as np
from ompl import base as ob
from ompl import geometric as og
from ompl import util as ou

from .free_space import FreeSpace
from .result import NONE, TIMEOUT, PlannerOutcome

ou.setLogLevel(ou.LOG_WARN)  # OMPL prints an INFO block per solve otherwise

MOTION_CHECK_STEP = 0.025
"""m of travel between interpolated validity checks (for OMPL code that does not use the exact
motion validator); half the 5 cm smallest feature the free space must resolve."""

DEFAULT_BUDGET_S = {"rrtstar": 1.0, "rrtconnect": 0.5}
SIMPLIFY_BUDGET_S = 0.2

_PLANNER_CLASSES = {"rrtstar": og.RRTstar, "rrtconnect": og.RRTConnect}
OMPL_PLANNERS = tuple(_PLANNER_CLASSES)


class _ExactMotionValidator(ob.MotionValidator):
    """Straight motion a -> b is valid when the whole segment is free (exact, no sampling)."""

    def __init__(self, si: ob.SpaceInformation, free: FreeSpace):
        super().__init__(si)
        self._free = free
        self.checks = 0

    def checkMotion(self, s1, s2, *last_valid) -> bool:  # noqa: N802 (OMPL's name)
        self.checks += 1
        return self._free.segment_free_xy(s1[0], s1[1], s2[0], s2[1])


def seed_ompl(seed: int) -> None:
    """Seed OMPL's RNG seed generator (silently: OMPL logs an error when RNGs already exist,
    yet the re-seed does take effect for every RNG created afterwards)."""
    level = ou.getLogLevel()
    ou.setLogLevel(ou.LOG_NONE)
    try:
        ou.RNG.setSeed(int(seed))
    finally:
        ou.setLogLevel(level)


def solve_ompl(free: FreeSpace, start, goal, planner: str = "rrtstar", time_budget_s: float = 0.0,
               seed: int = 1, max_iterations: int = 0) -> PlannerOutcome:
    """Plan from ``start`` to ``goal`` (both free, (2,) m) with OMPL's ``planner``.

    Returns NONE with the simplified path (K, 2), or TIMEOUT when no exact solution was found
    within ``time_budget_s`` (0 = DEFAULT_BUDGET_S[planner]). ``max_iterations`` > 0 also ends
    RRT* after that many iterations (the path found so far is kept).
    """
    if planner not in _PLANNER_CLASSES:
        raise KeyError(f"unknown OMPL planner {planner!r} (known: {', '.join(OMPL_PLANNERS)})")
    budget = time_budget_s if time_budget_s > 0 else DEFAULT_BUDGET_S[planner]
    if seed > 0:
        seed_ompl(seed)
    space = ob.RealVectorStateSpace(2)
    bounds = ob.RealVectorBounds(2)
    x_min, x_max, y_min, y_max = free.bounds
    bounds.setLow(0, x_min)
    bounds.setHigh(0, x_max)
    bounds.setLow(1, y_min)
    bounds.setHigh(1, y_max)
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    setup.setStateValidityChecker(lambda state: free.is_free_xy(state[0], state[1]))
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(MOTION_CHECK_STEP / max(space.getMaximumExtent(), 1e-9))
    validator = _ExactMotionValidator(info, free)
    info.setMotionValidator(validator)
    start_state, goal_state = space.allocState(), space.allocState()
    for state, xy in ((start_state, start), (goal_state, goal)):
        state[0], state[1] = float(xy[0]), float(xy[1])
    setup.setStartAndGoalStates(start_state, goal_state)
    algorithm = _PLANNER_CLASSES[planner](info)
    setup.setPlanner(algorithm)

    deadline = time.monotonic() + budget
    if planner == "rrtstar" and max_iterations > 0:
        def done() -> bool:
            return algorithm.numIterations() >= max_iterations or time.monotonic() >= deadline
    else:
        def done() -> bool:
            return time.monotonic() >= deadline
    setup.solve(ob.PlannerTerminationCondition(done))
    iterations = algorithm.numIterations() if planner == "rrtstar" else 0
    if not setup.haveExactSolutionPath():
        return PlannerOutcome(TIMEOUT, message=f"{planner} found no path within {budget:.3g} s",
                              iterations=iterations)
    setup.simplifySolution(SIMPLIFY_BUDGET_S)
    states = setup.getSolutionPath().getStates()
    path = np.array([[s[0], s[1]] for s in states], dtype=float)
    path[0], path[-1] = start, goal
    return PlannerOutcome(NONE, path, iterations=iterations)


__all__ = ["DEFAULT_BUDGET_S", "MOTION_CHECK_STEP", "OMPL_PLANNERS", "seed_ompl",
           "solve_ompl"]
