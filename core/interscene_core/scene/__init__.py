"""Scenes: the YAML format, procedural furniture and the MuJoCo scene compiler.

World frame: origin on the floor at the room centre, +z up, metres; yaw in the YAML in degrees
about +z, 0 = facing +x. Quaternions are MuJoCo's (w, x, y, z).
"""

from .compiler import CompiledScene, compile_scene, look_at_quat, start_qpos_for, yaw_quat
from .format import (ACTIONS, CHARACTER_RADIUS, PlanError, PlanStep, Pose2D, Room, Scene,
                     SceneError, SceneObject, Walls, bundled_scene_names, check_plan, load_scene,
                     parse_plan_step, parse_scene, resolve_scene_file, scene_path)
from .start import STARTING_POSTURES, StartOn, StartOnError, parse_start_on, resolve_start_on, with_start_on
from .furniture import (APPROACH_DISTANCE, CATEGORIES, CATEGORY_AFFORDANCES, SIT_TARGET_HEIGHT,
                        AssetResolver, BoxPart, DimensionSpec, FurnitureGeometry, ObjectInfo,
                        place_furniture, register_asset_resolver, resolve_asset)

__all__ = [
    "ACTIONS", "APPROACH_DISTANCE", "CATEGORIES", "CATEGORY_AFFORDANCES", "CHARACTER_RADIUS",
    "SIT_TARGET_HEIGHT", "STARTING_POSTURES", "AssetResolver", "BoxPart", "CompiledScene", "DimensionSpec",
    "FurnitureGeometry", "ObjectInfo", "PlanError", "PlanStep", "Pose2D", "Room", "Scene", "SceneError",
    "SceneObject", "StartOn", "StartOnError", "Walls", "bundled_scene_names", "check_plan", "compile_scene", "load_scene",
    "look_at_quat", "parse_plan_step", "parse_scene", "parse_start_on", "place_furniture",
    "register_asset_resolver", "resolve_asset", "resolve_scene_file", "resolve_start_on", "scene_path",
    "start_qpos_for", "with_start_on", "yaw_quat",
]
