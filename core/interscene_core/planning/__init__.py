"""Collision-free planar paths for the character's root, and their timing.

World frame (origin at the room centre on the floor, +z up), xy in metres, headings in rad about
+z (0 = facing +x), times in s. The character's root is a disc of CHARACTER_RADIUS (0.3 m):
:class:`FreeSpace` inflates furniture footprints and shrinks the room by it. :func:`plan_path`
plans with a back end from :data:`PLANNERS` ("rrtstar" default, "rrtconnect": OMPL; "astar":
the paper's 5 cm grid A*; "visibility": the exact reference), shortcuts and rounds the path and
checks it exactly; :func:`time_path` times it and :func:`future_targets` gives the
trajectory-following goal (10 points 0.1 s apart). Errors are PlanPath.srv's codes.
"""

from .free_space import FreeSpace
from .grid_astar import GridMap, solve_astar
from .ompl_planner import OMPL_PLANNERS, solve_ompl
from .planners import PLANNERS, grid_for, plan_path, register_planner, visibility_graph_for
from .result import (ERROR_NAMES, ESCAPE_RADIUS, GOAL_OCCUPIED, INVALID_PLANNER, NO_VALID_PATH, NONE,
                     OUTSIDE_MAP, START_OCCUPIED, TIMEOUT, UNKNOWN, UNKNOWN_SCENE, PlannerOutcome, PlannerSettings,
                     PlanResult, polyline_length)
from .smoothing import densify, postprocess, round_corners, shortcut
from .trajectory import TimedTrajectory, future_targets, time_path
from .visibility_graph import VisibilityGraph

__all__ = [
    "ERROR_NAMES", "ESCAPE_RADIUS", "GOAL_OCCUPIED", "INVALID_PLANNER", "NO_VALID_PATH", "NONE", "OMPL_PLANNERS",
    "OUTSIDE_MAP", "PLANNERS", "START_OCCUPIED", "TIMEOUT", "UNKNOWN", "UNKNOWN_SCENE", "FreeSpace",
    "GridMap", "PlanResult", "PlannerOutcome", "PlannerSettings", "TimedTrajectory", "VisibilityGraph",
    "densify", "future_targets", "grid_for", "plan_path", "polyline_length", "postprocess",
    "register_planner", "round_corners", "shortcut", "solve_astar", "solve_ompl", "time_path",
    "visibility_graph_for",
]
