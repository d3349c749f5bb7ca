"""Root path planning: free-space geometry, every planner in every bundled scene, errors, timing."""

import itertools
import math
import pathlib
import re

import numpy as np
import pytest

from interscene_core import planning
from interscene_core.planning import (GOAL_OCCUPIED, INVALID_PLANNER, NO_VALID_PATH, NONE, OUTSIDE_MAP,
                                      PLANNERS, START_OCCUPIED, TIMEOUT, FreeSpace, PlannerSettings,
                                      densify, future_targets, plan_path, round_corners, shortcut,
                                      time_path, visibility_graph_for)
from interscene_core.scene import bundled_scene_names, load_scene, scene_path

REPO = pathlib.Path(__file__).resolve().parents[2]
UNIT_BOX = [[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]]
FAST = {"rrtstar": dict(max_iterations=300), "rrtconnect": {}, "astar": {}, "visibility": {}}


@pytest.fixture(scope="module")
def box_room():
    """A 1 x 1 m box at the origin in a 6 x 6 m room, radius 0.3 m."""
    return FreeSpace([UNIT_BOX], ["box"], 3.0, 3.0, radius=0.3)


@pytest.fixture(scope="module")
def scenes():
    return {name: load_scene(scene_path(name)) for name in bundled_scene_names()}


@pytest.fixture(scope="module")
def free_spaces(scenes):
    return {name: FreeSpace.from_scene(scene) for name, scene in scenes.items()}


def approach_pairs(scene):
    points = [info.approach_point for info in scene.object_infos.values() if info.affordances]
    return list(itertools.combinations(points, 2))


# --- geometry, hand-derived ---------------------------------------------------------------------
def test_inflated_box_blocks_within_radius(box_room):
    assert not box_room.is_free([0.79, 0.0])          # 0.29 m from the face
    assert box_room.is_free([0.81, 0.0])              # 0.31 m
    corner = 0.5 + 0.3 / math.sqrt(2)                 # round inflated corner: 0.3 m along the diagonal
    assert box_room.is_free([corner + 0.001] * 2) and not box_room.is_free([corner - 0.001] * 2)
    np.testing.assert_allclose(box_room.clearance([[0.79, 0.0], [0.0, 0.0], [0.0, 2.0]]),
                               [-0.01, -0.8, 0.7], atol=1e-12)   # inside: minus depth minus radius
    assert box_room.is_free_xy(0.81, 0.0) and not box_room.is_free_xy(0.79, 0.0)


def test_room_boundary_is_shrunk_by_the_radius(box_room):
    assert box_room.is_free([2.69, 0.0]) and not box_room.is_free([2.71, 0.0])
    assert box_room.bounds == (-2.7, 2.7, -2.7, 2.7)
    assert not box_room.is_free([math.nan, 0.0]) and not box_room.is_free_xy(math.nan, 0.0)


def test_segments_against_the_inflated_box(box_room):
    a = np.array([[-2.0, 0.81], [-2.0, 0.79], [-2.0, -2.0], [0.0, -2.0], [1.0, 0.5], [0.0, 0.7]])
    b = np.array([[2.0, 0.81], [2.0, 0.79], [2.0, 2.0], [0.0, 2.0], [2.0, 0.5], [0.0, 2.0]])
    # grazing above, 1 cm too low, through two corners, straight through the middle (every vertex
    # 0.5 m away: only the edge crossing blocks it), collinear with the top edge line but 0.5 m
    # beyond the corner, and starting inside the inflated zone
    np.testing.assert_array_equal(box_room.segment_free(a, b), [True, False, False, False, True, False])
    for p, q, expected in zip(a, b, box_room.segment_free(a, b)):
        assert box_room.segment_free_xy(*p, *q) == expected


def test_segment_check_is_exact_against_dense_sampling(free_spaces):
    free = free_spaces["living_room"]
    rng = np.random.default_rng(7)
    a = rng.uniform(-3.7, 3.7, (400, 2)) * [1, 0.73]
    b = a + rng.normal(0, 1.0, (400, 2))
    exact = free.segment_free(a, b)
    t = np.linspace(0, 1, 1001)[:, None]
    for p, q, ok in zip(a, b, exact):
        worst = free.clearance(p + t * (q - p)).min()
        assert (worst >= -1e-9) if ok else (worst < 1e-3), (p, q, worst)
        assert free.segment_free_xy(*p, *q) == ok
    assert 50 < exact.sum() < 350                      # both outcomes are exercised


def test_nearest_free_pushes_out_of_the_box(box_room):
    np.testing.assert_allclose(box_room.nearest_free([0.6, 0.1]), [0.8, 0.1], atol=2e-6)
    assert box_room.nearest_free([0.0, 0.0], max_distance=0.5) is None   # 0.8 m deep


# --- planning in the bundled scenes ---------------------------------------------------------------
@pytest.mark.parametrize("planner", sorted(PLANNERS))
def test_every_approach_pair_gets_a_collision_free_path(planner, scenes, free_spaces):
    for name, scene in scenes.items():
        free = free_spaces[name]
        for start, goal in approach_pairs(scene):
            result = plan_path(free, start, goal, PlannerSettings(planner=planner, **FAST[planner]))
            assert result.error_code == NONE, (name, start, goal, result.error_msg)
            np.testing.assert_allclose(result.path[[0, -1]], [start, goal])
            assert free.is_free(densify(result.path, 0.005)).all(), (name, start, goal)
            assert free.path_free(result.path)
            reference = visibility_graph_for(free).solve(start, goal).path
            assert result.length >= planning.polyline_length(reference) * (1 - 1e-3) - 1e-9   # tan(h)/h


def test_planners_agree_on_feasibility(free_spaces):
    free = free_spaces["living_room"]
    pocket = np.array([3.7, -2.7])                     # free, but walled in by stool_2 and the corner
    assert free.is_free(pocket)
    rng = np.random.default_rng(3)
    candidates = rng.uniform([-3.7, -2.7], [3.7, 2.7], (200, 2))
    goals = [pocket] + list(candidates[free.is_free(candidates)][:5])
    start = np.array([0.0, -1.0])
    for goal in goals:
        codes = {p: plan_path(free, start, goal, PlannerSettings(planner=p, time_budget_s=0.3,
                                                                   **FAST[p])).error_code
                 for p in PLANNERS}
        expected = NO_VALID_PATH if goal is pocket else NONE
        assert set(codes.values()) == {expected}, (goal, codes)


def test_start_and_goal_errors(box_room):
    settings = PlannerSettings(planner="rrtconnect")
    far = [-2.0, -2.0]
    shallow_escape = settings.replace(escape_radius=0.5)
    assert plan_path(box_room, [0.0, 0.0], far, shallow_escape).error_code == START_OCCUPIED   # 0.8 m deep
    assert plan_path(box_room, [0.0, 0.0], far, settings).ok                   # the default escapes 1.2 m
    assert plan_path(box_room, far, [0.7, 0.0], settings).error_code == GOAL_OCCUPIED
    assert plan_path(box_room, far, [3.5, 0.0], settings).error_code == OUTSIDE_MAP
    assert plan_path(box_room, [math.nan, 0.0], far, settings).error_code == OUTSIDE_MAP
    assert plan_path(box_room, far, [2.0, math.inf], settings).error_code == OUTSIDE_MAP
    assert plan_path(box_room, far, [2.0, 2.0], settings.replace(planner="prm")).error_code == INVALID_PLANNER
    bad_budget = settings.replace(time_budget_s=-1.0)
    assert plan_path(box_room, far, [2.0, 2.0], bad_budget).error_code == INVALID_PLANNER


def test_every_seat_and_lie_target_of_the_bundled_scenes_escapes(scenes, free_spaces):
    """A character still over the seat after a get-up gets a path: free space is 0.48-0.66 m from
    the sit targets, and the first default, 0.5 m, ended plans there with START_OCCUPIED."""
    settings = PlannerSettings(planner="astar")
    for name, scene in scenes.items():
        free = free_spaces[name]
        for info in scene.object_infos.values():
            for target in (info.sit_target, info.lie_target):
                if target is not None:
                    start = np.asarray(target, dtype=float)[:2]
                    escape = free.nearest_free(start, settings.escape_radius)
                    assert not free.is_free(start) and escape is not None, (name, info.name)
    chair = scenes["living_room"].object_infos["chair_1"]        # where a plan stopped so
    result = plan_path(free_spaces["living_room"], np.asarray(chair.sit_target)[:2], chair.approach_point, settings)
    assert result.ok and 0.5 < result.escape_distance <= settings.escape_radius
    assert free_spaces["living_room"].path_free(result.path[1:])


def test_start_inside_an_inflated_footprint_escapes(box_room):
    start, goal = np.array([0.7, 0.1]), np.array([-2.0, 0.0])    # 0.2 m from the box face
    result = plan_path(box_room, start, goal, PlannerSettings(planner="astar"))
    assert result.ok and "0.100 m" in result.error_msg
    np.testing.assert_allclose(result.path[0], start)
    np.testing.assert_allclose(result.start_escape, [0.8, 0.1], atol=2e-6)
    assert math.isclose(result.escape_distance, 0.1, abs_tol=1e-5)
    assert box_room.path_free(result.path[1:]) and not box_room.is_free(result.path[0])
    no_escape = PlannerSettings(planner="astar", escape_radius=0.0)
    assert plan_path(box_room, start, goal, no_escape).error_code == START_OCCUPIED


def test_error_codes_match_the_service_definition():
    text = (REPO / "ros_ws/src/interscene_msgs/srv/PlanPath.srv").read_text()
    declared = {m[0]: int(m[1]) for m in re.findall(r"uint16 (\w+) = (\d+)", text)}
    assert declared and all(getattr(planning, name) == value for name, value in declared.items())


def test_seeded_planning_is_reproducible(free_spaces):
    free = free_spaces["office"]
    start, goal = [-2.0, 0.57], [1.86, 0.58]
    for settings in (PlannerSettings(planner="rrtstar", max_iterations=200, seed=5),
                     PlannerSettings(planner="rrtconnect", seed=5)):
        first, second = plan_path(free, start, goal, settings), plan_path(free, start, goal, settings)
        np.testing.assert_array_equal(first.raw_path, second.raw_path)
        np.testing.assert_array_equal(first.path, second.path)


def test_rrtstar_without_time_times_out(free_spaces):
    settings = PlannerSettings(planner="rrtstar", time_budget_s=1e-9, max_iterations=0)
    result = plan_path(free_spaces["office"], [-2.0, 0.57], [1.86, 0.58], settings)
    assert result.error_code == TIMEOUT, result.error_msg


# --- smoothing and timing -------------------------------------------------------------------------
def test_shortcut_and_round_corner_in_an_empty_room():
    empty = FreeSpace([], [], 3.0, 3.0)
    np.testing.assert_allclose(shortcut([[-1, 0], [-0.5, 0.3], [0, -0.2], [1, 0]], empty), [[-1, 0], [1, 0]])
    rounded = round_corners([[-1, 0], [0, 0], [0, 1]], empty, max_cut=0.4)
    arc = rounded[1:-1]
    np.testing.assert_allclose(np.linalg.norm(arc - [-0.4, 0.4], axis=1), 0.4, atol=1e-12)
    expected = 2 - 2 * 0.4 + math.pi / 2 * 0.4        # straight parts + quarter circle (chords slightly shorter)
    assert expected - 0.002 < planning.polyline_length(rounded) < expected


def test_straight_path_timing_and_future_targets():
    traj = time_path([[0.0, 0.0], [3.0, 0.0]], speed=1.0, dt=0.1)
    assert math.isclose(traj.duration, 3.0, rel_tol=1e-9) and len(traj.times) == 31
    np.testing.assert_allclose(traj.headings, 0.0) and np.testing.assert_allclose(traj.speeds, 1.0)
    targets = future_targets(traj, 1.0)
    assert targets.shape == (10, 2)
    np.testing.assert_allclose(np.diff(targets[:, 0]), 0.1, atol=1e-9)
    np.testing.assert_allclose(targets[0], [1.0, 0.0], atol=1e-9)
    tail = future_targets(traj, 2.5)
    np.testing.assert_allclose(tail[:6, 0], [2.5, 2.6, 2.7, 2.8, 2.9, 3.0], atol=1e-9)
    np.testing.assert_allclose(tail[6:], [[3.0, 0.0]] * 4)          # holds the final point


def test_start_ramp_accelerates_from_the_start_speed():
    path = [[0.0, 0.0], [3.0, 0.0]]
    # From rest at 1.5 m/s^2: 1 m/s after 2/3 s and 1/3 m, then 8/3 m at 1 m/s.
    ramp = time_path(path, speed=1.0, dt=0.1, start_speed=0.0, start_acceleration=1.5)
    assert math.isclose(ramp.duration, 2 / 3 + 8 / 3, rel_tol=1e-4)
    for t in (0.2, 0.4, 0.6):
        assert math.isclose(ramp.position_at(t)[0], 0.75 * t * t, abs_tol=2e-3)
    np.testing.assert_allclose(ramp.position_at(1.0), [2 / 3, 0.0], atol=1e-3)
    # From 0.4 m/s: 0.4 s and 0.28 m of ramp.
    assert math.isclose(time_path(path, 1.0, start_speed=0.4).duration, 0.4 + 2.72, rel_tol=1e-4)
    # At or above the path speed there is nothing to ramp; None keeps full speed from the start.
    assert time_path(path, 1.0, start_speed=1.2).duration == time_path(path, 1.0).duration == 3.0
    with pytest.raises(ValueError, match="start_speed"):
        time_path(path, 1.0, start_speed=-0.1)
    with pytest.raises(ValueError, match="start_acceleration"):
        time_path(path, 1.0, start_speed=0.0, start_acceleration=0.0)


def test_stop_ramp_brings_the_path_to_rest_at_its_end():
    path = [[0.0, 0.0], [3.0, 0.0]]
    # At 1.5 m/s^2 a 1 m/s path slows over its last 1/3 m, which takes 2/3 s instead of 1/3 s.
    stop = time_path(path, speed=1.0, dt=0.1, stop_deceleration=1.5)
    assert math.isclose(stop.duration, 8 / 3 + 2 / 3, rel_tol=1e-3)
    assert stop.speeds[-1] == pytest.approx(0.0, abs=1e-9)
    # Position 2/3 - 0.75 (t_stop - t)^2 from the end during the ramp: 0.2 s before the end, 0.03 m short.
    assert math.isclose(stop.position_at(stop.duration - 0.2)[0], 3.0 - 0.75 * 0.2 ** 2, abs_tol=2e-3)
    np.testing.assert_allclose(stop.position_at(2.0), [2.0, 0.0], atol=1e-6)  # full speed before the ramp
    # Both ramps on a path too short to reach full speed: a triangle, peak sqrt(1.5 * 0.4) at the middle.
    short = time_path([[0.0, 0.0], [0.4, 0.0]], 1.0, start_speed=0.0, stop_deceleration=1.5)
    assert math.isclose(short.duration, 2 * math.sqrt(2 * 0.2 / 1.5), rel_tol=2e-2)
    assert max(short.speeds) <= math.sqrt(1.5 * 0.4) + 1e-6
    with pytest.raises(ValueError, match="stop_deceleration"):
        time_path(path, 1.0, stop_deceleration=0.0)
    with pytest.raises(ValueError, match="stop_deceleration"):
        time_path(path, 1.0, stop_deceleration=math.inf)


def test_corner_slowdown_halves_speed_at_a_right_angle():
    path = [[0.0, 0.0], [2.0, 0.0], [2.0, 2.0]]
    plain = time_path(path, speed=1.0, slow_corners=False)
    slowed = time_path(path, speed=1.0, slow_corners=True, corner_window=0.6)
    assert math.isclose(plain.duration, 4.0, rel_tol=1e-9)
    # speed 1 - (pi/2)(1 - |s - 2| / 0.3) / pi over |s - 2| < 0.3: 2 * integral = 0.6 * 2 ln 2 s
    assert math.isclose(slowed.duration, 4.0 - 0.6 + 0.6 * 2 * math.log(2), rel_tol=1e-3)
    at_corner = np.argmin(np.linalg.norm(slowed.positions - [2.0, 0.0], axis=1))
    assert slowed.speeds[at_corner] < 0.6
    np.testing.assert_allclose(slowed.headings[[0, -1]], [0.0, math.pi / 2])
