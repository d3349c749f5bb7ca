"""Planning requests, results and coded errors shared by every planner and the planner node.

Error codes are the numbers of ``interscene_msgs/srv/PlanPath`` (nav2 style: 0 = success,
300.. = path planning); tests check that both agree. Points are world-frame xy in metres.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

NONE = 0
UNKNOWN = 300
INVALID_PLANNER = 301
TIMEOUT = 302
START_OCCUPIED = 303
GOAL_OCCUPIED = 304
NO_VALID_PATH = 305
UNKNOWN_SCENE = 306
OUTSIDE_MAP = 307

ERROR_NAMES = {NONE: "NONE", UNKNOWN: "UNKNOWN", INVALID_PLANNER: "INVALID_PLANNER", TIMEOUT: "TIMEOUT",
               START_OCCUPIED: "START_OCCUPIED", GOAL_OCCUPIED: "GOAL_OCCUPIED",
               NO_VALID_PATH: "NO_VALID_PATH", UNKNOWN_SCENE: "UNKNOWN_SCENE", OUTSIDE_MAP: "OUTSIDE_MAP"}


def _no_points() -> np.ndarray:
    return np.zeros((0, 2))


ESCAPE_RADIUS = 1.2
"""m: how far a start inside an inflated footprint may move to free space. A character that has
just stood up from a seat (or failed to) still has its root near the seat target: from the bundled
scenes' sit targets free space is 0.48-0.66 m away, from the bed's lie target 1.10 m."""


@dataclass(frozen=True)
class PlannerSettings:
    """How to plan one path. ``time_budget_s`` 0 = the planner's default budget."""

    planner: str = "rrtstar"
    time_budget_s: float = 0.0
    seed: int = 1                # OMPL RNG seed (> 0: reproducible when the iteration cap ends RRT*)
    max_iterations: int = 1500   # RRT* iteration cap (0 = run for the whole time budget)
    escape_radius: float = ESCAPE_RADIUS  # m: a start inside an inflated footprint moves at most this
    smooth: bool = True          # round the corners of the shortcut path where that stays free
    max_fillet_cut: float = 0.4  # m: longest cut-back of a corner fillet along each segment

    def replace(self, **changes) -> "PlannerSettings":
        return dataclasses.replace(self, **changes)


@dataclass(frozen=True)
class PlannerOutcome:
    """What a planner back end returns: a code, its raw path (K, 2) and a message."""

    error_code: int
    path: np.ndarray = field(default_factory=_no_points)
    message: str = ""
    iterations: int = 0


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planned path (or why not).

    ``path`` (K, 2) is the final polyline from the requested start to the goal; when the start
    had to escape an inflated footprint, ``path[0]`` is the requested start and ``path[1]`` the
    escape point (``start_escape``), and only ``path[1:]`` is collision-free by construction.
    ``raw_path`` is the back end's output, ``simplified_path`` the shortcut one; ``smoothed``
    tells whether ``path`` has rounded corners (False: it fell back to ``simplified_path``).
    """

    error_code: int
    error_msg: str = ""
    planner: str = ""
    path: np.ndarray = field(default_factory=_no_points)
    raw_path: np.ndarray = field(default_factory=_no_points)
    simplified_path: np.ndarray = field(default_factory=_no_points)
    smoothed: bool = False
    start_escape: np.ndarray | None = None
    planning_time_s: float = 0.0
    iterations: int = 0

    @property
    def ok(self) -> bool:
        return self.error_code == NONE

    @property
    def error_name(self) -> str:
        return ERROR_NAMES.get(self.error_code, str(self.error_code))

    @property
    def length(self) -> float:
        """m along ``path``."""
        return polyline_length(self.path)

    @property
    def raw_length(self) -> float:
        return polyline_length(self.raw_path)

    @property
    def escape_distance(self) -> float:
        """m the start moved to reach free space (0 without an escape)."""
        return 0.0 if self.start_escape is None else float(np.linalg.norm(self.start_escape - self.path[0]))


def polyline_length(points) -> float:
    """Length (m) of a polyline (K, 2); 0 for fewer than two points."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0
