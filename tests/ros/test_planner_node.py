"""The planner node in-process: PlanPath answers (good, bad, unknown scene) and the latched path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graph_harness import InProcessGraph, call_service, rclpy, wait_until  # noqa: F401 (skips without ROS)

from interscene_msgs.srv import PlanPath  # noqa: E402
from nav_msgs.msg import Path  # noqa: E402
from rclpy.node import Node  # noqa: E402

from interscene_core import graph_names as names  # noqa: E402
from interscene_core import planning  # noqa: E402
from interscene_core.scene import load_scene, scene_path  # noqa: E402
from interscene_scheduler.planner_node import PlannerConfig, PlannerNode  # noqa: E402
from interscene_sim.ros_common import LATCHED_QOS  # noqa: E402

CODE = PlanPath.Request            # the error-code constants live in the request part of the .srv
OFFICE_CHAIR_1 = (-2.0, 0.57)     # approach points in the office scene
OFFICE_CHAIR_2 = (1.86, 0.58)


class Client(Node):
    def __init__(self, context):
        super().__init__("planner_client", context=context)
        self.plan = self.create_client(PlanPath, names.PLAN_PATH)


@pytest.fixture
def graph():
    graph = InProcessGraph()
    yield graph
    graph.close()


@pytest.fixture
def planner(graph):
    node = graph.add(PlannerNode(PlannerConfig(scene="office", max_iterations=300),
                                 {"scene", "max_iterations"}, context=graph.context))
    client = graph.add(Client(graph.context))
    return node, client


def request(start, goal, **fields) -> PlanPath.Request:
    req = PlanPath.Request()
    req.start.x, req.start.y = map(float, start)
    req.goal.x, req.goal.y = map(float, goal)
    for key, value in fields.items():
        setattr(req, key, value)
    return req


def stamps(path: Path) -> np.ndarray:
    return np.array([p.header.stamp.sec + 1e-9 * p.header.stamp.nanosec for p in path.poses])


def test_service_codes_are_the_core_codes():
    for name in ("NONE", "UNKNOWN", "INVALID_PLANNER", "TIMEOUT", "START_OCCUPIED", "GOAL_OCCUPIED",
                 "NO_VALID_PATH", "UNKNOWN_SCENE", "OUTSIDE_MAP"):
        assert getattr(PlanPath.Request, name) == getattr(planning, name)


def test_good_request_gets_a_timed_collision_free_path(graph, planner):
    node, client = planner
    answer = call_service(client, client.plan, request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, speed=1.0), 15.0)
    assert answer.error_code == CODE.NONE, answer.error_msg
    assert answer.path.header.frame_id == "world" and answer.path.poses
    xy = np.array([[p.pose.position.x, p.pose.position.y] for p in answer.path.poses])
    np.testing.assert_allclose(xy[[0, -1]], [OFFICE_CHAIR_1, OFFICE_CHAIR_2], atol=1e-9)
    t = stamps(answer.path)
    assert t[0] == 0.0 and np.all(np.diff(t)[:-1] == pytest.approx(0.1, abs=1e-6))
    direct = math.dist(OFFICE_CHAIR_1, OFFICE_CHAIR_2)
    assert direct < answer.length < 1.2 * direct          # stool_1 stands in between
    assert t[-1] >= answer.length / 1.0 - 1e-6            # never faster than the requested 1 m/s
    # start_speed 0 (from rest): the path ramps up at 1.5 m/s^2, so after 0.6 s it is at most
    # 1.5 * 0.6^2 / 2 = 0.27 m along.
    assert np.linalg.norm(xy[6] - xy[0]) <= 0.27 + 2e-3 and np.linalg.norm(xy[6] - xy[0]) > 0.2
    free = planning.FreeSpace.from_scene(load_scene(scene_path("office")))
    assert free.is_free(xy).all()
    q = answer.path.poses[len(xy) // 2].pose.orientation
    assert math.isclose(q.z * q.z + q.w * q.w, 1.0, rel_tol=1e-9)
    # The same path is latched for late subscribers (RViz).
    received = []
    late = graph.add(Node("late_viewer", context=graph.context))
    late.create_subscription(Path, names.PLANNED_PATH, received.append, LATCHED_QOS)
    assert wait_until(lambda: received, 5.0)
    assert len(received[-1].poses) == len(answer.path.poses)


def test_bad_requests_get_coded_errors_and_the_node_keeps_serving(planner):
    node, client = planner
    cases = [
        (request((math.nan, 0.0), OFFICE_CHAIR_2), CODE.OUTSIDE_MAP),
        (request(OFFICE_CHAIR_1, (9.0, 0.0)), CODE.OUTSIDE_MAP),
        (request(OFFICE_CHAIR_1, (0.0, 0.4)), CODE.GOAL_OCCUPIED),        # on stool_1
        (request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, planner_id="prm"), CODE.INVALID_PLANNER),
        (request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, speed=-1.0), CODE.INVALID_PLANNER),
        (request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, time_budget=math.inf), CODE.INVALID_PLANNER),
        (request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, start_speed=-0.5), CODE.INVALID_PLANNER),
        (request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, start_speed=math.nan), CODE.INVALID_PLANNER),
        (request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, scene="kitchen"), CODE.UNKNOWN_SCENE),
    ]
    for req, code in cases:
        answer = call_service(client, client.plan, req, 15.0)
        assert answer.error_code == code, (req, answer.error_msg)
        assert answer.error_msg and not answer.path.poses and answer.length == 0.0
    answer = call_service(client, client.plan, request(OFFICE_CHAIR_1, OFFICE_CHAIR_2, planner_id="astar"), 15.0)
    assert answer.error_code == CODE.NONE
    assert node.requests == len(cases) + 1


def test_other_bundled_scene_is_loaded_and_cached_by_name(planner):
    node, client = planner
    living_sofa, living_stool = (-1.2, 1.45), (1.0, -1.6)
    req = request(living_sofa, living_stool, scene="living_room", planner_id="visibility")
    answer = call_service(client, client.plan, req, 15.0)
    assert answer.error_code == CODE.NONE, answer.error_msg
    assert "living_room" in node.free_spaces
    cached = node.free_spaces["living_room"]
    call_service(client, client.plan, req, 15.0)
    assert node.free_spaces["living_room"] is cached
