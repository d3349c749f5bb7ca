"""The YAML scene format: parsing into frozen dataclasses, validation and plan steps.

World frame: origin on the floor at the room centre, +z up; x, y in metres; yaw in degrees
(keys end in ``_deg``) about +z, counter-clockwise seen from above, 0 = facing +x. The room
interior spans [-size_x/2, size_x/2] x [-size_y/2, size_y/2]; walls stand outside it.
The full field-by-field description is docs/scene-format.md.

Every problem raises :class:`SceneError` naming the file, the field path
(``objects[2].pose.yaw_deg``) and the reason.
"""

from __future__ import annotations

import importlib.resources
import math
import pathlib
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Mapping, NoReturn

import yaml

from .furniture import (CATEGORIES, ObjectInfo, convex_polygons_overlap, place_furniture,
                        point_polygon_distance, resolve_asset)
from .errors import SceneError
from .start import StartOn, StartOnError, resolve_start_on

CHARACTER_RADIUS = 0.3
"""Clearance radius (m) of a standing character: start poses, approach points and walk_to
points must keep this distance from every footprint and from the room boundary."""

ACTIONS = ("sit", "lie", "getup", "walk_to", "wait")
_OBJECT_ACTIONS = ("sit", "lie", "getup")


class PlanError(ValueError):
    """A plan step that cannot be executed; ``step_index`` is its 0-based position."""

    def __init__(self, step_index: int, reason: str):
        super().__init__(f"step {step_index}: {reason}")
        self.step_index, self.reason = step_index, reason


@dataclass(frozen=True)
class Walls:
    """Walls around the room interior: height and thickness in m."""

    height: float = 2.5
    thickness: float = 0.1


@dataclass(frozen=True)
class Room:
    """Room interior extent (m) along world x and y, centred on the origin; walls optional."""

    size_x: float
    size_y: float
    walls: Walls | None = None

    def contains(self, x: float, y: float, margin: float = 0.0) -> bool:
        """Whether (x, y) lies inside the interior by at least ``margin`` m."""
        return abs(x) <= self.size_x / 2 - margin and abs(y) <= self.size_y / 2 - margin


@dataclass(frozen=True)
class Pose2D:
    """A floor pose in the world frame: x, y in m, yaw in degrees about +z."""

    x: float
    y: float
    yaw_deg: float = 0.0

    @property
    def yaw_rad(self) -> float:
        return math.radians(self.yaw_deg)


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One furniture item or obstacle as written, with its dimensions filled with defaults."""

    name: str
    category: str
    asset: str
    dimensions: Mapping[str, float]
    pose: Pose2D


@dataclass(frozen=True)
class PlanStep:
    """One plan step: ``action`` plus an object ``target`` (sit/lie/getup), a world ``point``
    (x, y) in m (walk_to) or a ``duration_s`` in s (wait, standing still)."""

    action: str
    target: str | None = None
    point: tuple[float, float] | None = None
    duration_s: float | None = None

    def __str__(self) -> str:
        if self.target is not None:
            return f"{self.action} {self.target}"
        if self.point is not None:
            return f"{self.action} {self.point[0]:g} {self.point[1]:g}"
        return f"{self.action} {self.duration_s:g}"


@dataclass(frozen=True, eq=False)
class Scene:
    """A validated scene. ``object_infos`` maps object name to its world-frame geometry."""

    name: str
    description: str
    room: Room
    objects: tuple[SceneObject, ...]
    character: Pose2D
    plans: Mapping[str, tuple[PlanStep, ...]]
    source: str
    object_infos: Mapping[str, ObjectInfo] = field(repr=False)
    start_on: StartOn | None = None  # None: standing at `character`


def parse_plan_step(text: str) -> PlanStep:
    """Parse ``"sit chair_1"``, ``"getup sofa_1"``, ``"walk_to 2.0 1.5"``, ``"wait 10"``.

    Raises ValueError with the reason. Object names are not checked here (see check_plan).
    """
    tokens = text.split()
    if not tokens:
        raise ValueError("empty step")
    action, args = tokens[0], tokens[1:]
    if action not in ACTIONS:
        raise ValueError(f"unknown action {action!r} (expected one of {', '.join(ACTIONS)})")
    expected = {"walk_to": 2, "wait": 1}.get(action, 1)
    if len(args) != expected:
        what = {"walk_to": "2 numbers (x y, m)", "wait": "1 number (seconds)"}.get(action, "1 object name")
        raise ValueError(f"{action!r} takes {what}, got {len(args)} argument(s)")
    if action in _OBJECT_ACTIONS:
        return PlanStep(action, target=args[0])
    try:
        numbers = [float(a) for a in args]
    except ValueError:
        raise ValueError(f"{action!r} arguments must be numbers, got {' '.join(args)!r}") from None
    if not all(math.isfinite(v) for v in numbers):
        raise ValueError(f"{action!r} arguments must be finite")
    if action == "walk_to":
        return PlanStep(action, point=(numbers[0], numbers[1]))
    if numbers[0] <= 0:
        raise ValueError(f"'wait' needs a positive duration, got {numbers[0]:g}")
    return PlanStep(action, duration_s=numbers[0])


def check_plan(scene: Scene, steps, on_object: str | None = None) -> None:
    """Check that ``steps`` can run in ``scene``; raise PlanError naming the first bad step.

    The character starts standing, or on the object named ``on_object``, and is always either
    standing or on one object. sit/lie need a standing character and an object of a category
    that affords the action; getup needs the character on that same object; walk_to and wait
    need a standing character; walk_to points must keep CHARACTER_RADIUS from every footprint
    and from the room edge.
    """
    for index, step in enumerate(steps):
        if step.action in _OBJECT_ACTIONS:
            info = scene.object_infos.get(step.target)
            if info is None:
                raise PlanError(index, f"unknown object {step.target!r}")
            if step.action == "getup":
                if on_object != step.target:
                    where = "standing" if on_object is None else f"on {on_object!r}"
                    raise PlanError(index, f"cannot get up from {step.target!r}: the character is {where}")
                on_object = None
                continue
            if step.action not in info.affordances:
                raise PlanError(index, f"{info.name!r} ({info.category}) does not afford {step.action!r}")
        if on_object is not None:
            raise PlanError(index, f"the character is still on {on_object!r}; add 'getup {on_object}' first")
        if step.action in ("sit", "lie"):
            on_object = step.target
        elif step.action == "walk_to":
            _check_clear_point(scene.room, scene.object_infos.values(), step.point, index)


def _check_clear_point(room: Room, infos, point, index: int) -> None:
    if not room.contains(*point, margin=CHARACTER_RADIUS):
        raise PlanError(index, f"point {point} is outside the room "
                        f"(or within {CHARACTER_RADIUS} m of its edge)")
    for info in infos:
        if point_polygon_distance(point, info.footprint) < CHARACTER_RADIUS:
            raise PlanError(index, f"point {point} is within {CHARACTER_RADIUS} m of {info.name!r}")


class _Reader:
    """Typed access to the YAML tree; every failure becomes a SceneError with the field path."""

    def __init__(self, source: str):
        self.source = source

    def fail(self, path: str, reason: str) -> NoReturn:
        raise SceneError(self.source, path, reason)

    def mapping(self, value: Any, path: str, required: tuple = (), optional: tuple = ()) -> dict:
        if not isinstance(value, dict):
            self.fail(path, f"expected a mapping, got {type(value).__name__}")
        for key in value:
            if key not in required and key not in optional:
                allowed = ", ".join((*required, *optional)) or "none"
                self.fail(_join(path, key), f"unknown key (allowed: {allowed})")
        for key in required:
            if key not in value:
                self.fail(_join(path, key), "required key is missing")
        return value

    def number(self, value: Any, path: str, low: float | None = None, high: float | None = None) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
            self.fail(path, f"expected a finite number, got {value!r}")
        if (low is not None and value < low) or (high is not None and value > high):
            self.fail(path, f"{value!r} is outside the valid range [{low}, {high}]")
        return float(value)

    def string(self, value: Any, path: str, identifier: bool = False) -> str:
        if not isinstance(value, str):
            self.fail(path, f"expected a string, got {type(value).__name__}")
        if identifier and not value.isidentifier():
            self.fail(path, f"{value!r} must be a name of letters, digits and '_' "
                      "(not starting with a digit)")
        return value


def _join(path: str, key: Any) -> str:
    return f"{path}.{key}" if path else str(key)


def _read_pose(r: _Reader, value: Any, path: str) -> Pose2D:
    value = r.mapping(value, path, required=("x", "y"), optional=("yaw_deg",))
    return Pose2D(r.number(value["x"], f"{path}.x"), r.number(value["y"], f"{path}.y"),
                  r.number(value.get("yaw_deg", 0.0), f"{path}.yaw_deg", -360.0, 360.0))


def _read_start_on(r: _Reader, value: Any, infos: Mapping[str, ObjectInfo]) -> StartOn | None:
    if value is None:
        return None
    value = r.mapping(value, "start_on", required=("object",), optional=("posture",))
    name = r.string(value["object"], "start_on.object")
    posture = r.string(value["posture"], "start_on.posture") if "posture" in value else None
    try:
        return resolve_start_on(infos, name, posture)
    except StartOnError as error:
        r.fail("start_on", error.reason)


def _read_room(r: _Reader, value: Any) -> Room:
    value = r.mapping(value, "room", required=("size_x", "size_y"), optional=("walls",))
    walls = None
    if value.get("walls") is not None:
        w = r.mapping(value["walls"], "room.walls", optional=("height", "thickness"))
        walls = Walls(r.number(w.get("height", Walls.height), "room.walls.height", 0.5, 5.0),
                      r.number(w.get("thickness", Walls.thickness), "room.walls.thickness", 0.01, 1.0))
    return Room(r.number(value["size_x"], "room.size_x", 2.0, 30.0),
                r.number(value["size_y"], "room.size_y", 2.0, 30.0), walls)


def _read_object(r: _Reader, value: Any, path: str) -> tuple[SceneObject, ObjectInfo]:
    value = r.mapping(value, path, required=("name", "category", "pose"),
                      optional=("asset", "dimensions"))
    name = r.string(value["name"], f"{path}.name", identifier=True)
    category = r.string(value["category"], f"{path}.category")
    if category not in CATEGORIES:
        r.fail(f"{path}.category", f"unknown category {category!r} (expected one of {', '.join(CATEGORIES)})")
    asset = r.string(value.get("asset", "primitive"), f"{path}.asset")
    try:
        resolver, asset_id = resolve_asset(asset)
        specs = resolver.dimension_specs(category)
    except ValueError as error:
        r.fail(f"{path}.asset", str(error))
    given = r.mapping(value.get("dimensions", {}), f"{path}.dimensions", optional=tuple(specs))
    dimensions = {key: r.number(given[key], f"{path}.dimensions.{key}", spec.low, spec.high)
                  if key in given else spec.default for key, spec in specs.items()}
    pose = _read_pose(r, value["pose"], f"{path}.pose")
    try:
        geometry = resolver.build(category, asset_id, dimensions)
    except ValueError as error:
        r.fail(f"{path}.asset", str(error))
    info = place_furniture(name, category, asset, geometry, pose.x, pose.y, pose.yaw_rad)
    return SceneObject(name, category, asset, MappingProxyType(dimensions), pose), info


def _check_layout(r: _Reader, room: Room, infos: list[ObjectInfo], character: Pose2D) -> None:
    limit = "the walls" if room.walls else "the room edge"
    for i, info in enumerate(infos):
        path = f"objects[{i}]"
        if not all(room.contains(x, y, margin=-1e-6) for x, y in info.footprint):
            r.fail(f"{path}.pose", f"{info.name!r} overlaps {limit} (footprint leaves the room interior)")
        for j in range(i):
            if convex_polygons_overlap(infos[j].footprint, info.footprint):
                r.fail(f"{path}.pose", f"{info.name!r} overlaps objects[{j}] {infos[j].name!r}")
    if not room.contains(character.x, character.y, margin=CHARACTER_RADIUS):
        r.fail("character", f"start is within {CHARACTER_RADIUS} m of {limit}")
    for i, info in enumerate(infos):
        if point_polygon_distance((character.x, character.y), info.footprint) < CHARACTER_RADIUS:
            r.fail("character", f"start is within {CHARACTER_RADIUS} m of objects[{i}] {info.name!r}")
        if not info.affordances:
            continue
        point = tuple(info.approach_point)
        blocked = not room.contains(*point, margin=CHARACTER_RADIUS) or any(
            point_polygon_distance(point, other.footprint) < CHARACTER_RADIUS for other in infos)
        if blocked:
            r.fail(f"objects[{i}].pose", f"no free space in front of {info.name!r}: its approach point "
                   f"({point[0]:.2f}, {point[1]:.2f}) is within {CHARACTER_RADIUS} m of an object or {limit}")


def parse_scene(data: Any, source: str = "<string>") -> Scene:
    """Validate a YAML document (text, or the already-loaded tree) into a :class:`Scene`."""
    r = _Reader(source)
    if isinstance(data, str):
        try:
            data = yaml.safe_load(data)
        except yaml.YAMLError as error:
            r.fail("(document)", f"invalid YAML: {error}")
    top = r.mapping(data, "", required=("name", "room", "objects", "character"),
                    optional=("description", "plans", "start_on"))
    name = r.string(top["name"], "name", identifier=True)
    description = r.string(top.get("description", ""), "description")
    room = _read_room(r, top["room"])
    if not isinstance(top["objects"], list):
        r.fail("objects", f"expected a list, got {type(top['objects']).__name__}")
    objects, infos = [], []
    for i, value in enumerate(top["objects"]):
        obj, info = _read_object(r, value, f"objects[{i}]")
        for j, earlier in enumerate(objects):
            if earlier.name == obj.name:
                r.fail(f"objects[{i}].name", f"duplicate name {obj.name!r} (also objects[{j}])")
        objects.append(obj)
        infos.append(info)
    character = _read_pose(r, top["character"], "character")
    _check_layout(r, room, infos, character)
    start_on = _read_start_on(r, top.get("start_on"), {i.name: i for i in infos})
    plans_raw = top.get("plans", {})
    if not isinstance(plans_raw, dict):
        r.fail("plans", f"expected a mapping of plan name to steps, got {type(plans_raw).__name__}")
    plans = {}
    for plan_name, steps in plans_raw.items():
        path = f"plans.{plan_name}"
        r.string(plan_name, path, identifier=True)
        if not isinstance(steps, list) or not steps:
            r.fail(path, "expected a non-empty list of steps")
        parsed = []
        for k, text in enumerate(steps):
            text = r.string(text, f"{path}[{k}]")
            try:
                parsed.append(parse_plan_step(text))
            except ValueError as error:
                r.fail(f"{path}[{k}]", str(error))
        plans[plan_name] = tuple(parsed)
    scene = Scene(name=name, description=description, room=room,
                  objects=tuple(objects), character=character, plans=MappingProxyType(plans),
                  source=source, object_infos=MappingProxyType({i.name: i for i in infos}), start_on=start_on)
    for plan_name, steps in plans.items():
        try:
            check_plan(scene, steps, start_on.object_name if start_on else None)
        except PlanError as error:
            r.fail(f"plans.{plan_name}[{error.step_index}]", f"{steps[error.step_index]}: {error.reason}")
    return scene


def load_scene(path: str | pathlib.Path) -> Scene:
    """Read and validate a scene file; the file name appears in every SceneError."""
    path = pathlib.Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as error:
        raise SceneError(str(path), "(file)", f"cannot read: {error.strerror or error}") from None
    return parse_scene(text, source=str(path))


def _bundled_dir() -> pathlib.Path:
    return pathlib.Path(str(importlib.resources.files("interscene_core").joinpath("scenes")))


def bundled_scene_names() -> list[str]:
    """Names of the scenes shipped with the package (``living_room``, ...)."""
    return sorted(p.stem for p in _bundled_dir().glob("*.yaml"))


def resolve_scene_file(scene: str) -> str:
    """A bundled scene name ("living_room") or a path to a YAML file → the file path.

    Anything ending in .yaml / .yml or containing a "/" is taken as a path; otherwise KeyError for an
    unknown bundled name (listing the known ones)."""
    if scene.endswith((".yaml", ".yml")) or "/" in scene:
        return scene
    return str(scene_path(scene))


def scene_path(name: str) -> pathlib.Path:
    """Path of the bundled scene ``name``; KeyError listing the known names otherwise."""
    path = _bundled_dir() / f"{name}.yaml"
    if not path.is_file():
        raise KeyError(f"no bundled scene {name!r} (known: {', '.join(bundled_scene_names())})")
    return path
