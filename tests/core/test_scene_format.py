"""Scene YAML format: bundled scenes, plan-step grammar, validation errors, geometry helpers."""

import math
import pathlib
import re

import numpy as np
import pytest
from scipy import ndimage

from interscene_core.scene import (CHARACTER_RADIUS, BoxPart, FurnitureGeometry, PlanError,
                                   PlanStep, SceneError, bundled_scene_names, check_plan, load_scene,
                                   parse_plan_step, parse_scene, scene_path)
from interscene_core.scene import furniture
from interscene_core.scene.furniture import convex_polygons_overlap, point_polygon_distance

BASE_SCENE = """\
name: test_room
description: a small room
room:
  size_x: 6.0
  size_y: 5.0
  walls: {height: 2.5, thickness: 0.1}
objects:
  - name: chair_1
    category: chair
    asset: primitive
    dimensions: {seat_height: 0.45}
    pose: {x: 1.0, y: 1.0, yaw_deg: 90}
  - name: sofa_1
    category: sofa
    asset: primitive
    pose: {x: -1.5, y: 1.5, yaw_deg: -90}
  - name: table_1
    category: table
    asset: primitive
    pose: {x: 1.5, y: -1.5, yaw_deg: 0}
character: {x: 0.0, y: -1.0, yaw_deg: 0}
plans:
  p: [sit chair_1, getup chair_1, lie sofa_1, getup sofa_1, walk_to 0.0 0.0, wait 2]
"""

# (id, text to replace in BASE_SCENE, replacement, expected field path, expected reason fragment)
BROKEN = [
    ("unknown_top_key", "description: a small room", "colour: red", "colour", "unknown key"),
    ("missing_room", "room:\n  size_x: 6.0\n  size_y: 5.0\n  walls: {height: 2.5, thickness: 0.1}\n",
     "", "room", "required key is missing"),
    ("room_size_type", "size_x: 6.0", "size_x: wide", "room.size_x", "expected a finite number"),
    ("room_size_range", "size_x: 6.0", "size_x: 1.0", "room.size_x", "outside the valid range"),
    ("walls_unknown_key", "{height: 2.5, thickness: 0.1}", "{height: 2.5, colour: 1}",
     "room.walls.colour", "unknown key"),
    ("yaw_type", "yaw_deg: -90}", "yaw_deg: ninety}", "objects[1].pose.yaw_deg", "expected a finite number"),
    ("yaw_range", "yaw_deg: -90}", "yaw_deg: 720}", "objects[1].pose.yaw_deg", "outside the valid range"),
    ("pose_missing_x", "{x: -1.5, y: 1.5, yaw_deg: -90}", "{y: 1.5}", "objects[1].pose.x", "required"),
    ("unknown_category", "category: chair", "category: lamp", "objects[0].category", "unknown category"),
    ("unknown_asset_prefix", "asset: primitive\n    dimensions: {seat_height: 0.45}",
     "asset: ikea:billy", "objects[0].asset", "unknown asset prefix 'ikea'"),
    ("primitive_with_id", "asset: primitive\n    dimensions: {seat_height: 0.45}",
     "asset: primitive:oak", "objects[0].asset", "takes no id"),
    ("unknown_dimension", "{seat_height: 0.45}", "{length: 2.0}", "objects[0].dimensions.length",
     "unknown key"),
    ("dimension_range", "{seat_height: 0.45}", "{seat_height: 0.95}", "objects[0].dimensions.seat_height",
     "outside the valid range [0.3, 0.8]"),
    ("dimension_bool", "{seat_height: 0.45}", "{seat_height: true}", "objects[0].dimensions.seat_height",
     "expected a finite number"),
    ("duplicate_name", "name: sofa_1", "name: chair_1", "objects[1].name", "duplicate name 'chair_1'"),
    ("bad_name", "name: chair_1\n", "name: chair 1\n", "objects[0].name", "must be a name"),
    ("objects_overlap", "{x: 1.5, y: -1.5, yaw_deg: 0}", "{x: 1.2, y: 1.0, yaw_deg: 0}", "objects[2].pose",
     "overlaps objects[0] 'chair_1'"),
    ("object_in_wall", "{x: 1.5, y: -1.5, yaw_deg: 0}", "{x: 2.8, y: -1.5, yaw_deg: 0}", "objects[2].pose",
     "overlaps the walls"),
    ("character_on_object", "character: {x: 0.0, y: -1.0, yaw_deg: 0}", "character: {x: 1.3, y: -1.5}",
     "character", "within 0.3 m of objects[2] 'table_1'"),
    ("character_outside", "character: {x: 0.0, y: -1.0, yaw_deg: 0}", "character: {x: 0.0, y: 2.4}",
     "character", "within 0.3 m of the walls"),
    ("no_space_in_front", "{x: 1.0, y: 1.0, yaw_deg: 90}", "{x: 1.0, y: 1.8, yaw_deg: 90}", "objects[0].pose",
     "no free space in front of 'chair_1'"),
    ("unknown_action", "[sit chair_1,", "[jump chair_1,", "plans.p[0]", "unknown action 'jump'"),
    ("unknown_object", "[sit chair_1,", "[sit chair_9,", "plans.p[0]", "unknown object 'chair_9'"),
    ("not_afforded", "[sit chair_1, getup chair_1,", "[lie chair_1, getup chair_1,", "plans.p[0]",
     "'chair_1' (chair) does not afford 'lie'"),
    ("getup_while_standing", "[sit chair_1, getup chair_1,", "[getup chair_1,", "plans.p[0]",
     "cannot get up from 'chair_1': the character is standing"),
    ("getup_other_object", "getup chair_1, lie sofa_1", "getup sofa_1, lie sofa_1", "plans.p[1]",
     "cannot get up from 'sofa_1': the character is on 'chair_1'"),
    ("sit_while_seated", "getup chair_1, lie sofa_1", "lie sofa_1", "plans.p[1]", "still on 'chair_1'"),
    ("walk_while_seated", "getup sofa_1, walk_to", "walk_to", "plans.p[3]", "still on 'sofa_1'"),
    ("walk_to_outside", "walk_to 0.0 0.0", "walk_to 5.0 0.0", "plans.p[4]", "outside the room"),
    ("walk_to_into_object", "walk_to 0.0 0.0", "walk_to -1.5 1.5", "plans.p[4]", "within 0.3 m of 'sofa_1'"),
    ("walk_to_arity", "walk_to 0.0 0.0", "walk_to 1.0", "plans.p[4]", "takes 2 numbers"),
    ("wait_negative", "wait 2]", "wait -1]", "plans.p[5]", "positive duration"),
    ("step_not_string", "wait 2]", "7]", "plans.p[5]", "expected a string, got int"),
    ("empty_plan", "p: [sit chair_1, getup chair_1, lie sofa_1, getup sofa_1, walk_to 0.0 0.0, wait 2]",
     "p: []", "plans.p", "non-empty list"),
    ("plans_not_mapping", "  p: [sit", "  - [sit", "plans", "expected a mapping"),
    ("invalid_yaml", "objects:\n", "objects: [\n", "(document)", "invalid YAML"),
]


def _write(tmp_path, text):
    path = tmp_path / "broken_scene.yaml"
    path.write_text(text)
    return path


def test_base_scene_is_valid(tmp_path):
    scene = load_scene(_write(tmp_path, BASE_SCENE))
    assert [o.name for o in scene.objects] == ["chair_1", "sofa_1", "table_1"]
    assert scene.objects[0].dimensions["seat_height"] == 0.45
    assert scene.objects[0].dimensions["seat_width"] == 0.48  # default filled in
    assert scene.character.yaw_deg == 0.0 and scene.room.walls.thickness == 0.1
    assert [str(s) for s in scene.plans["p"]] == ["sit chair_1", "getup chair_1", "lie sofa_1",
                                                 "getup sofa_1", "walk_to 0 0", "wait 2"]


@pytest.mark.parametrize("old, new, field_path, reason", [case[1:] for case in BROKEN],
                         ids=[case[0] for case in BROKEN])
def test_broken_scene_names_file_field_and_reason(tmp_path, old, new, field_path, reason):
    assert old in BASE_SCENE
    path = _write(tmp_path, BASE_SCENE.replace(old, new, 1))
    with pytest.raises(SceneError) as caught:
        load_scene(path)
    error = caught.value
    assert str(error).startswith(f"{path}: {field_path}: "), str(error)
    assert str(error).count(str(path)) == 1, str(error)
    assert error.field_path == field_path
    if reason is not None:
        assert reason in error.reason


def test_missing_file_is_a_scene_error(tmp_path):
    with pytest.raises(SceneError, match="nowhere.yaml: \\(file\\): cannot read"):
        load_scene(tmp_path / "nowhere.yaml")


@pytest.mark.parametrize("text, expected", [
    ("sit chair_1", PlanStep("sit", target="chair_1")),
    ("  lie   bed_1 ", PlanStep("lie", target="bed_1")),
    ("getup sofa_1", PlanStep("getup", target="sofa_1")),
    ("walk_to 2.0 -1.5", PlanStep("walk_to", point=(2.0, -1.5))),
    ("wait 10", PlanStep("wait", duration_s=10.0)),
])
def test_parse_plan_step(text, expected):
    assert parse_plan_step(text) == expected
    assert parse_plan_step(str(expected)) == expected


@pytest.mark.parametrize("text, reason", [
    ("", "empty step"), ("dance", "unknown action"), ("sit", "takes 1 object name"),
    ("sit a b", "takes 1 object name"), ("walk_to 1", "takes 2 numbers"), ("walk_to x 1", "must be numbers"),
    ("walk_to nan 1", "finite"), ("wait 0", "positive duration"), ("wait", "takes 1 number"),
])
def test_parse_plan_step_rejects(text, reason):
    with pytest.raises(ValueError, match=reason):
        parse_plan_step(text)


def test_bundled_scenes_have_the_paper_shape():
    names = bundled_scene_names()
    assert {"living_room", "office", "bedroom_suite"} <= set(names)
    for name in names:
        scene = load_scene(scene_path(name))
        interactable = [i for i in scene.object_infos.values() if i.affordances]
        assert 5 <= len(interactable) <= 6, name
        assert len(interactable) < len(scene.objects), f"{name} has no obstacles"
        assert sum(1 for p in scene.plans if p.startswith("plan_")) == 3, name
        assert 6.0 <= max(scene.room.size_x, scene.room.size_y) <= 8.0
    stand_still = load_scene(scene_path("living_room")).plans["stand_still"]
    assert stand_still == (PlanStep("wait", duration_s=10.0),)


def test_unknown_bundled_scene():
    with pytest.raises(KeyError, match="living_room"):
        scene_path("castle")


def _free_grid(scene, clearance, cell=0.05):
    """Cells whose centre is at least ``clearance`` from every object box and the walls.

    Distances to each object use its own frame (position, yaw, bounding box), independently of
    the footprint polygons the validator uses.
    """
    room = scene.room
    xs = np.arange(-room.size_x / 2 + cell / 2, room.size_x / 2, cell)
    ys = np.arange(-room.size_y / 2 + cell / 2, room.size_y / 2, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = (np.abs(gx) <= room.size_x / 2 - clearance) & (np.abs(gy) <= room.size_y / 2 - clearance)
    for info in scene.object_infos.values():
        c, s = math.cos(info.yaw_rad), math.sin(info.yaw_rad)
        dx, dy = gx - info.position[0], gy - info.position[1]
        local_x, local_y = c * dx + s * dy, -s * dx + c * dy
        lo, hi = info.geometry.bbox_min, info.geometry.bbox_max
        out_x = np.maximum(np.maximum(lo[0] - local_x, local_x - hi[0]), 0)
        out_y = np.maximum(np.maximum(lo[1] - local_y, local_y - hi[1]), 0)
        free &= np.hypot(out_x, out_y) >= clearance
    cell_of = lambda p: (int((p[0] + room.size_x / 2) / cell), int((p[1] + room.size_y / 2) / cell))
    return free, cell_of


@pytest.mark.parametrize("name", ["living_room", "office", "bedroom_suite"])
def test_bundled_scene_is_walkable_with_0_8_m_corridors(name):
    scene = load_scene(scene_path(name))
    free, cell_of = _free_grid(scene, clearance=0.4)
    labels, _ = ndimage.label(free)
    start = labels[cell_of((scene.character.x, scene.character.y))]
    assert start > 0
    goals = {i.name: i.approach_point for i in scene.object_infos.values() if i.affordances}
    goals.update({f"{plan}[{k}]": step.point for plan, steps in scene.plans.items()
                  for k, step in enumerate(steps) if step.action == "walk_to"})
    unreachable = [g for g, point in goals.items() if labels[cell_of(point)] != start]
    assert not unreachable


class _FixedChairLibrary:
    """A stand-in furniture library: one fixed 0.5 m cube-ish seat per id, no dimensions."""

    def dimension_specs(self, category):
        if category != "stool":
            raise ValueError("only stools")
        return {}

    def build(self, category, asset_id, dimensions):
        if asset_id != "cube":
            raise ValueError(f"no item {asset_id!r}")
        return FurnitureGeometry((BoxPart("body", (0.0, 0.0, 0.25), (0.25, 0.25, 0.25)),),
                                 seat_height=0.5, sit_target=(0.0, 0.0, 0.6))


def test_asset_resolver_registry_is_the_extension_point(tmp_path, monkeypatch):
    monkeypatch.setitem(furniture._RESOLVERS, "testlib", _FixedChairLibrary())
    text = BASE_SCENE.replace("category: chair\n    asset: primitive\n    dimensions: {seat_height: 0.45}",
                              "category: stool\n    asset: testlib:cube")
    scene = load_scene(_write(tmp_path, text))
    info = scene.object_infos["chair_1"]
    assert info.asset == "testlib:cube"
    np.testing.assert_allclose(info.sit_target, (1.0, 1.0, 0.6))
    with pytest.raises(SceneError, match=r"objects\[0\].asset: no item 'sphere'"):
        load_scene(_write(tmp_path, text.replace("testlib:cube", "testlib:sphere")))


def test_convex_polygons_overlap_and_touch():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert convex_polygons_overlap(square, square + 0.5)
    assert not convex_polygons_overlap(square, square + [1.0, 0.0])  # sharing an edge
    diamond = np.array([[1.5, 0.5], [2.0, 0.0], [2.5, 0.5], [2.0, 1.0]])
    assert not convex_polygons_overlap(square, diamond)
    assert convex_polygons_overlap(square, diamond - [0.6, 0.0])


def test_point_polygon_distance():
    square = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    assert point_polygon_distance((0.5, 0.5), square) == 0.0
    assert point_polygon_distance((1.5, 0.5), square) == pytest.approx(0.5)
    assert point_polygon_distance((2.0, 2.0), square) == pytest.approx(math.sqrt(2))
    assert CHARACTER_RADIUS == 0.3


def test_parse_scene_from_text_uses_the_given_source():
    with pytest.raises(SceneError, match="^inline: room.size_y: "):
        parse_scene(BASE_SCENE.replace("size_y: 5.0", "size_y: -5"), source="inline")


def test_docs_list_the_primitive_dimensions_as_the_code_does():
    docs = (pathlib.Path(__file__).parents[2] / "docs" / "scene-format.md").read_text()
    rows = set(re.findall(r"^\| (\w+) \| `(\w+)` \| ([\d.]+) \| ([\d.]+) – ([\d.]+) \|", docs, re.M))
    expected = {(category, key, f"{s.default:.2f}", f"{s.low:.2f}", f"{s.high:.2f}")
                for category, specs in furniture.PRIMITIVE_DIMENSIONS.items() for key, s in specs.items()}
    assert rows == expected


def test_docs_example_is_a_valid_scene():
    docs = (pathlib.Path(__file__).parents[2] / "docs" / "scene-format.md").read_text()
    example = re.search(r"## Example\n\n```yaml\n(.*?)```", docs, re.S).group(1)
    scene = parse_scene(example, source="scene-format.md")
    assert [o.name for o in scene.objects] == ["chair_1", "sofa_1", "table_1"]


def test_check_plan_from_a_seated_start(tmp_path):
    scene = load_scene(_write(tmp_path, BASE_SCENE))
    check_plan(scene, [parse_plan_step("getup sofa_1"), parse_plan_step("wait 1")], on_object="sofa_1")
    with pytest.raises(PlanError) as caught:
        check_plan(scene, [parse_plan_step("sit chair_1")], on_object="sofa_1")
    assert caught.value.step_index == 0 and "still on 'sofa_1'" in caught.value.reason
