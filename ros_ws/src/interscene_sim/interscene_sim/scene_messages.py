"""A compiled scene → SceneDescription and a MarkerArray of its static geometry (world frame, m, rad).

Markers are built from the compiled MuJoCo model itself (every geom of a non-character body), so what
RViz / Foxglove show is exactly what the physics collides with. Each object that affords sitting
gets a green sphere at its sit target (namespace ``sit_targets``) and each one that affords lying
a blue sphere where the scheduler's lie step aims (``lie_targets``,
:func:`interscene_core.lie_step_target.lie_step_target`; on a bed that is its sit target).
"""

from __future__ import annotations

import mujoco
import numpy as np
from geometry_msgs.msg import Pose2D
from interscene_msgs.msg import SceneDescription, SceneObject
from visualization_msgs.msg import Marker, MarkerArray

from interscene_core.graph_names import WORLD_FRAME
from interscene_core.humanoid import BODY_NAMES
from interscene_core.lie_step_target import lie_step_target
from interscene_core.scene import CompiledScene

from .conversions import point_msg

_GEOM_MARKER = {
    mujoco.mjtGeom.mjGEOM_BOX: Marker.CUBE,
    mujoco.mjtGeom.mjGEOM_SPHERE: Marker.SPHERE,
    mujoco.mjtGeom.mjGEOM_CYLINDER: Marker.CYLINDER,
    mujoco.mjtGeom.mjGEOM_CAPSULE: Marker.CYLINDER,
}


def scene_description_msg(compiled: CompiledScene) -> SceneDescription:
    scene = compiled.scene
    msg = SceneDescription()
    msg.header.frame_id = WORLD_FRAME
    msg.name = scene.name
    msg.source_file = scene.source
    msg.room_size_x = float(scene.room.size_x)
    msg.room_size_y = float(scene.room.size_y)
    msg.character_start = Pose2D(x=float(scene.character.x), y=float(scene.character.y),
                                 theta=float(scene.character.yaw_rad))
    if scene.start_on is not None:
        msg.start_on_object, msg.start_on_posture = scene.start_on.object_name, scene.start_on.posture
    msg.plan_names = list(scene.plans)
    msg.objects = [scene_object_msg(info) for info in compiled.objects.values()]
    return msg


def scene_object_msg(info) -> SceneObject:
    msg = SceneObject()
    msg.name = info.name
    msg.category = info.category
    msg.asset = info.asset
    msg.interactable = bool(info.affordances)
    msg.pose = Pose2D(x=float(info.position[0]), y=float(info.position[1]), theta=float(info.yaw_rad))
    extent = np.asarray(info.geometry.bbox_max) - np.asarray(info.geometry.bbox_min)
    msg.size.x, msg.size.y, msg.size.z = (float(v) for v in extent)
    msg.bbox_corners = [point_msg(c) for c in info.bbox_corners]
    msg.facing.x, msg.facing.y, msg.facing.z = float(info.facing[0]), float(info.facing[1]), 0.0
    msg.has_sit_target = info.sit_target is not None
    if info.sit_target is not None:
        msg.sit_target = point_msg(info.sit_target)
    msg.has_lie_target = info.lie_target is not None
    if info.lie_target is not None:
        msg.lie_target = point_msg(info.lie_target)
    msg.footprint = [point_msg((x, y, 0.0)) for x, y in info.footprint]
    return msg


def scene_markers_msg(compiled: CompiledScene) -> MarkerArray:
    """One marker per static geom (boxes, spheres, cylinders; planes skipped), plus object labels and targets."""
    model = compiled.model
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    character_bodies = {model.body(name).id for name in BODY_NAMES}
    markers = []
    for geom_id in range(model.ngeom):
        marker_type = _GEOM_MARKER.get(int(model.geom_type[geom_id]))
        if marker_type is None or int(model.geom_bodyid[geom_id]) in character_bodies:
            continue
        marker = _base_marker("geoms", len(markers), marker_type)
        size = model.geom_size[geom_id]
        if marker_type == Marker.CUBE:
            scale = 2.0 * size
        elif marker_type == Marker.SPHERE:
            scale = np.full(3, 2.0 * size[0])
        else:
            scale = np.array([2.0 * size[0], 2.0 * size[0], 2.0 * size[1]])
        marker.scale.x, marker.scale.y, marker.scale.z = (float(v) for v in scale)
        marker.pose.position = point_msg(data.geom_xpos[geom_id])
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, data.geom_xmat[geom_id])
        marker.pose.orientation.w, marker.pose.orientation.x = float(quat[0]), float(quat[1])
        marker.pose.orientation.y, marker.pose.orientation.z = float(quat[2]), float(quat[3])
        r, g, b, a = (float(v) for v in model.geom_rgba[geom_id])
        marker.color.r, marker.color.g, marker.color.b, marker.color.a = r, g, b, a
        markers.append(marker)
    for info in compiled.objects.values():
        label = _base_marker("labels", len(markers), Marker.TEXT_VIEW_FACING)
        top = float(np.max(info.bbox_corners[:, 2]))
        label.pose.position = point_msg((info.position[0], info.position[1], top + 0.25))
        label.scale.z = 0.2
        label.color.r = label.color.g = label.color.b = label.color.a = 1.0
        label.text = info.name
        markers.append(label)
        lie_step = None
        if info.lie_target is not None:
            lie_step = lie_step_target(info.category, info.sit_target, info.lie_target, info.facing)
        for namespace, target, rgb in (("sit_targets", info.sit_target, (0.0, 1.0, 0.0)),
                                       ("lie_targets", lie_step, (0.2, 0.4, 1.0))):
            if target is None:
                continue
            dot = _base_marker(namespace, len(markers), Marker.SPHERE)
            dot.pose.position = point_msg(target)
            dot.scale.x = dot.scale.y = dot.scale.z = 0.08
            dot.color.r, dot.color.g, dot.color.b = rgb
            dot.color.a = 1.0
            markers.append(dot)
    return MarkerArray(markers=markers)


def _base_marker(namespace: str, marker_id: int, marker_type: int) -> Marker:
    marker = Marker()
    marker.header.frame_id = WORLD_FRAME
    marker.ns = namespace
    marker.id = marker_id
    marker.type = marker_type
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    marker.frame_locked = True
    return marker

