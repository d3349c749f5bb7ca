"""`ros2 run interscene_scheduler planner`: serves PlanPath (collision-free root paths).

Loads the scene named by the `scene` config (bundled name or YAML file) at start-up and every
bundled scene a request names on first use (cached). For each request it plans in the scene's
free space (footprints inflated by the 0.3 m body radius; interscene_core.planning), times the
path at the requested walking speed and answers a nav_msgs/Path in "world": one pose every
`dt` s of the timed trajectory, each pose's header.stamp = its time offset from the start
(the path header's stamp is 0), orientation = heading of travel (quaternion x, y, z, w).
Errors are PlanPath's codes with a reason in error_msg; a bad request never stops the node.
The last successful path is also published, latched, on PLANNED_PATH for RViz.

Planning runs inside the service callback (at most `max_time_budget` s); this node does nothing
else, so a single-threaded executor is enough.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PoseStamped
from interscene_msgs.srv import PlanPath
from nav_msgs.msg import Path
from rclpy.node import Node

from interscene_core import graph_names as names
from interscene_core.config import option
from interscene_core.planning import (ESCAPE_RADIUS, INVALID_PLANNER, PLANNERS, UNKNOWN, UNKNOWN_SCENE,
                                      FreeSpace, PlannerSettings, PlanResult, plan_path, time_path)
from interscene_core.planning.trajectory import START_ACCELERATION, STOP_DECELERATION
from interscene_core.scene import SceneError, bundled_scene_names, load_scene, resolve_scene_file, scene_path
from interscene_sim.ros_common import LATCHED_QOS, apply_ros_parameters, run_scene_node

SPEED_RANGE = (0.05, 5.0)                          # m/s a request may ask for


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """Path planner node of InterScene: serves PlanPath in a scene's free space."""

    scene: str = option("living_room", "bundled scene name or path to a scene YAML file")
    planner: str = option("rrtstar", "planner used when a request's planner_id is empty",
                          choices=tuple(PLANNERS))
    time_budget: float = option(1.0, "s of planning when a request's time_budget is 0")
    max_time_budget: float = option(5.0, "s: the longest time_budget a request may ask for")
    max_iterations: int = option(1500, "RRT* iteration cap (0 = plan for the whole budget)")
    seed: int = option(1, "OMPL RNG seed (> 0: reproducible answers; 0: unseeded)")
    speed: float = option(1.0, "m/s walking speed when a request's speed is 0")
    dt: float = option(0.1, "s between the poses of the timed path")
    slow_corners: bool = option(True, "slow down at sharp corners of the timed path")
    start_acceleration: float = option(START_ACCELERATION, "m/s^2: the timed path ramps up from the request's "
                                       "start_speed at this rate (0 = no ramp: full speed from the first pose)")
    stop_deceleration: float = option(STOP_DECELERATION, "m/s^2: the timed path slows to rest at its end at "
                                      "this rate (0 = no ramp: it arrives at walking speed)")
    escape_radius: float = option(ESCAPE_RADIUS, "m a start inside an inflated footprint may move to free space")


def check_config(config: PlannerConfig) -> None:
    """Raise ValueError naming the first unusable setting."""
    low, high = SPEED_RANGE
    problems = [
        (config.max_time_budget > 0, f"max_time_budget must be > 0 s, got {config.max_time_budget}"),
        (0 < config.time_budget <= config.max_time_budget,
         f"time_budget must be in (0, max_time_budget], got {config.time_budget}"),
        (low <= config.speed <= high, f"speed must be in [{low:g}, {high:g}] m/s, got {config.speed}"),
        (0 < config.dt <= 1.0, f"dt must be in (0, 1] s, got {config.dt}"),
        (config.max_iterations >= 0, f"max_iterations must be >= 0, got {config.max_iterations}"),
        (config.escape_radius >= 0, f"escape_radius must be >= 0 m, got {config.escape_radius}"),
        (math.isfinite(config.start_acceleration) and config.start_acceleration >= 0,
         f"start_acceleration must be >= 0 m/s^2, got {config.start_acceleration}"),
        (math.isfinite(config.stop_deceleration) and config.stop_deceleration >= 0,
         f"stop_deceleration must be >= 0 m/s^2, got {config.stop_deceleration}"),
    ]
    for ok, message in problems:
        if not ok:
            raise ValueError(message)


def time_msg(seconds: float) -> Time:
    nanoseconds = int(round(seconds * 1e9))
    return Time(sec=nanoseconds // 1_000_000_000, nanosec=nanoseconds % 1_000_000_000)


def path_msg(times: np.ndarray, positions: np.ndarray, headings: np.ndarray) -> Path:
    """nav_msgs/Path in "world": pose k at positions[k] (z = 0), stamp = times[k] s, yaw headings[k]."""
    msg = Path()
    msg.header.frame_id = names.WORLD_FRAME
    for t, (x, y), yaw in zip(times, positions, headings):
        pose = PoseStamped()
        pose.header.frame_id = names.WORLD_FRAME
        pose.header.stamp = time_msg(float(t))
        pose.pose.position.x, pose.pose.position.y = float(x), float(y)
        pose.pose.orientation.z, pose.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        msg.poses.append(pose)
    return msg


class PlannerNode(Node):
    def __init__(self, config: PlannerConfig, explicit: set[str] = frozenset(), context=None):
        super().__init__("interscene_planner", context=context)
        self.config = apply_ros_parameters(self, config, explicit)
        check_config(self.config)
        scene = load_scene(resolve_scene_file(self.config.scene))
        self.default_scene = scene.name
        self.free_spaces: dict[str, FreeSpace] = {scene.name: FreeSpace.from_scene(scene)}
        self.requests = 0
        self.pub_path = self.create_publisher(Path, names.PLANNED_PATH, LATCHED_QOS)
        self.create_service(PlanPath, names.PLAN_PATH, self.on_plan)
        self.get_logger().info(f"planning in scene '{scene.name}' ({self.config.scene}), "
                               f"default planner {self.config.planner}")

    def free_space(self, name: str) -> FreeSpace | None:
        """The free space of scene ``name`` ("" = the node's scene); None when unknown."""
        name = name or self.default_scene
        if name not in self.free_spaces:
            if name not in bundled_scene_names():
                return None
            self.free_spaces[name] = FreeSpace.from_scene(load_scene(scene_path(name)))
        return self.free_spaces[name]

    def on_plan(self, request: PlanPath.Request, response: PlanPath.Response) -> PlanPath.Response:
        self.requests += 1
        t0 = time.perf_counter()
        response.path.header.frame_id = names.WORLD_FRAME
        try:
            self.answer(request, response)
        except (SceneError, OSError) as error:
            response.error_code, response.error_msg = UNKNOWN_SCENE, f"cannot load scene: {error}"
        except Exception as error:  # noqa: BLE001 (a bad request must never stop the node)
            response.error_code = UNKNOWN
            response.error_msg = f"internal error: {type(error).__name__}: {error}"
        if response.error_code:
            response.path.poses, response.length = [], 0.0
        response.planning_time = time.perf_counter() - t0
        start, goal = request.start, request.goal
        summary = (f"plan {request.scene or self.default_scene} ({start.x:.2f}, {start.y:.2f}) -> "
                   f"({goal.x:.2f}, {goal.y:.2f}) with {request.planner_id or self.config.planner}: code "
                   f"{response.error_code}, {response.length:.2f} m, {response.planning_time * 1e3:.0f} ms")
        if response.error_code:  # rclpy wants one severity per logging call site
            self.get_logger().warning(f"{summary} ({response.error_msg})")
        else:
            self.get_logger().info(summary + (f" ({response.error_msg})" if response.error_msg else ""))
        return response

    def answer(self, request: PlanPath.Request, response: PlanPath.Response) -> None:
        free = self.free_space(request.scene)
        if free is None:
            known = ", ".join(sorted(set(bundled_scene_names()) | set(self.free_spaces)))
            response.error_code = UNKNOWN_SCENE
            response.error_msg = f"unknown scene {request.scene!r} (known: {known})"
            return
        budget, speed, start_speed = float(request.time_budget), float(request.speed), float(request.start_speed)
        problem = self.check_parameters(budget, speed, start_speed)
        if problem:
            response.error_code, response.error_msg = INVALID_PLANNER, problem
            return
        settings = PlannerSettings(
            planner=request.planner_id or self.config.planner,
            time_budget_s=budget or self.config.time_budget, seed=self.config.seed,
            max_iterations=self.config.max_iterations, escape_radius=self.config.escape_radius)
        result: PlanResult = plan_path(free, (request.start.x, request.start.y),
                                       (request.goal.x, request.goal.y), settings)
        response.error_code, response.error_msg = result.error_code, result.error_msg
        if not result.ok:
            return
        traj = time_path(result.path, speed or self.config.speed, self.config.dt, self.config.slow_corners,
                         start_speed=start_speed if self.config.start_acceleration > 0 else None,
                         start_acceleration=self.config.start_acceleration,
                         stop_deceleration=self.config.stop_deceleration or None)
        response.path = path_msg(traj.times, traj.positions, traj.headings)
        response.length = result.length
        self.pub_path.publish(response.path)

    def check_parameters(self, budget: float, speed: float, start_speed: float) -> str:
        """Why a request's time budget, speed or start speed is unusable ("" when all are fine)."""
        if not (math.isfinite(budget) and 0 <= budget <= self.config.max_time_budget):
            limit = self.config.max_time_budget
            return f"time_budget must be in [0, {limit:g}] s (0 = default), got {budget}"
        low, high = SPEED_RANGE
        if not (math.isfinite(speed) and (speed == 0 or low <= speed <= high)):
            return f"speed must be 0 (default) or in [{low:g}, {high:g}] m/s, got {speed}"
        if not (math.isfinite(start_speed) and 0 <= start_speed <= high):
            return f"start_speed must be in [0, {high:g}] m/s (0 = from rest), got {start_speed}"
        return ""


def main(argv: list[str] | None = None) -> int:
    return run_scene_node(PlannerNode, PlannerConfig, "ros2 run interscene_scheduler planner", argv)


if __name__ == "__main__":
    sys.exit(main())
