"""Compile a :class:`Scene` into a MuJoCo model with MjSpec.

World frame: origin on the floor at the room centre, +z up, metres. Quaternions are MuJoCo's
(w, x, y, z). Model contents:

* ``floor``: a checker-textured plane covering the room and its walls;
* walls (if the scene has them): body ``walls`` with geoms ``walls/{north,south,east,west}``
  (north = +y, east = +x), standing outside the room interior;
* one static body per scene object, named after it, its box geoms named ``<object>/<part>``;
* the humanoid (humanoid.add_humanoid), the only thing with joints, so qpos[0:7] is the root
  position and quaternion (w, x, y, z) and qpos[7:35] the 28 DoF;
* keyframe ``start``: the character standing at the scene's start pose, all DoF at 0, or, with
  ``scene.start_on``, a seated (lying) posture template placed on that object (posture_starts.py);
* cameras ``overview`` (fixed, above a corner, whole room), ``top`` (straight down, image up =
  +y) and ``follow`` (tracks the character's centre of mass with a fixed world offset).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Mapping

import mujoco
import numpy as np

from ..humanoid import CONTACT_FRICTION, DOF_NAMES, SPAWN_HEIGHT, add_humanoid, configure_physics
from .format import Pose2D, Scene, SceneError
from .furniture import ObjectInfo

OFFSCREEN_WIDTH, OFFSCREEN_HEIGHT = 1920, 1080
"""Offscreen framebuffer (pixels); renders up to this size, e.g. 1280x720, need no resize."""

CAMERA_FOVY_DEG = 60.0
TOP_CAMERA_ASPECT = 16 / 9
"""Image width / height the ``top`` and ``overview`` cameras are framed for (16:9)."""
OVERVIEW_ELEVATION_DEG = 55.0

CATEGORY_RGBA: Mapping[str, tuple[float, float, float, float]] = MappingProxyType({
    "chair": (0.60, 0.40, 0.22, 1.0), "stool": (0.50, 0.33, 0.20, 1.0),
    "sofa": (0.30, 0.40, 0.62, 1.0), "bed": (0.55, 0.38, 0.25, 1.0),
    "table": (0.66, 0.52, 0.36, 1.0), "box": (0.72, 0.58, 0.38, 1.0),
})
PART_RGBA: Mapping[str, tuple[float, float, float, float]] = MappingProxyType({
    "mattress": (0.90, 0.90, 0.86, 1.0),
})
WALL_RGBA = (0.82, 0.80, 0.76, 0.45)
DEFAULT_RGBA = (0.6, 0.6, 0.6, 1.0)


@dataclass(frozen=True, eq=False)
class CompiledScene:
    """A compiled scene: the model, its source scene, world-frame object infos, start qpos (35,)."""

    model: mujoco.MjModel
    scene: Scene
    objects: Mapping[str, ObjectInfo]
    start_qpos: np.ndarray

    def make_data(self) -> mujoco.MjData:
        """Fresh MjData reset to keyframe ``start`` with kinematics computed (mj_forward)."""
        data = mujoco.MjData(self.model)
        mujoco.mj_resetDataKeyframe(self.model, data, self.model.key("start").id)
        mujoco.mj_forward(self.model, data)
        return data


def yaw_quat(yaw_rad: float) -> np.ndarray:
    """Quaternion (w, x, y, z) of a rotation by ``yaw_rad`` about world +z."""
    return np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])


def start_qpos_for(pose: Pose2D) -> np.ndarray:
    """Character qpos (35,) standing at ``pose``: root (x, y, SPAWN_HEIGHT), yaw quat, DoF 0."""
    qpos = np.zeros(7 + len(DOF_NAMES))
    qpos[0:3] = (pose.x, pose.y, SPAWN_HEIGHT)
    qpos[3:7] = yaw_quat(pose.yaw_rad)
    return qpos


def look_at_quat(eye, target) -> np.ndarray:
    """Camera quaternion (w, x, y, z) looking from ``eye`` at ``target`` with world +z up.

    A MuJoCo camera looks along its local -z with +y up in the image.
    """
    forward = np.subtract(target, eye, dtype=float)
    forward /= np.linalg.norm(forward)
    right = np.cross(forward, (0.0, 0.0, 1.0))
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, np.column_stack([right, up, -forward]).flatten())
    return quat


def camera_image_coords(eye, quat, fovy_deg: float, aspect: float, points) -> np.ndarray:
    """Normalised image coordinates (N, 2) of world ``points`` seen by a camera at ``eye`` with
    orientation ``quat`` (w, x, y, z): (-1, -1) bottom-left to (1, 1) top-right corner of an
    image of width / height ``aspect``. Points behind the camera give NaN."""
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(quat, dtype=float))
    local = (np.asarray(points, dtype=float) - eye) @ rot.reshape(3, 3)
    depth = np.where(local[:, 2] < 0, -local[:, 2], np.nan)
    tan_half = math.tan(math.radians(fovy_deg) / 2)
    return np.column_stack([local[:, 0] / depth / (tan_half * aspect), local[:, 1] / depth / tan_half])


def overview_pose(size_x: float, size_y: float, wall_height: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Position and look-at point of the ``overview`` camera (world, m).

    The camera sits on the vertical plane through the room diagonal, beyond the (-x, -y)
    corner, looking down at OVERVIEW_ELEVATION_DEG; it takes the shortest distance (to 1 cm)
    at which, for some look-at point on the diagonal, the room's corners (floor and wall tops)
    fill at most 90 % of a TOP_CAMERA_ASPECT image.
    """
    elevation = math.radians(OVERVIEW_ELEVATION_DEG)
    near_corner = np.array([-size_x / 2, -size_y / 2, 0.0])
    horizontal = near_corner / np.linalg.norm(near_corner)
    direction = horizontal * math.cos(elevation) + np.array([0.0, 0.0, math.sin(elevation)])
    corners = [(sx * size_x / 2, sy * size_y / 2, z) for sx in (-1, 1) for sy in (-1, 1)
               for z in (0.0, wall_height)]

    def fits(distance: float, target: np.ndarray) -> bool:
        eye = target + distance * direction
        coords = camera_image_coords(eye, look_at_quat(eye, target), CAMERA_FOVY_DEG,
                                     TOP_CAMERA_ASPECT, corners)
        return bool(np.all(np.abs(coords) <= 0.9))

    best: tuple[float, np.ndarray] | None = None
    for shift in np.linspace(0.0, 0.5, 11):
        target, near, far = shift * near_corner, 0.0, 100.0
        if not fits(far, target):
            continue
        while far - near > 0.01:  # bisection: the room's image shrinks as the camera backs off
            middle = (near + far) / 2
            if fits(middle, target):
                far = middle
            else:
                near = middle
        if best is None or far < best[0]:
            best = (far, target)
    if best is None:
        raise ValueError(f"no overview camera pose fits a {size_x} x {size_y} m room")
    return best[1] + best[0] * direction, best[1]


def _add_floor(spec: mujoco.MjSpec, scene: Scene) -> None:
    spec.add_texture(name="floor_checker", type=mujoco.mjtTexture.mjTEXTURE_2D,
                     builtin=mujoco.mjtBuiltin.mjBUILTIN_CHECKER, width=512, height=512,
                     rgb1=(0.42, 0.45, 0.50), rgb2=(0.30, 0.32, 0.36))
    material = spec.add_material(name="floor", texuniform=True, texrepeat=(1.0, 1.0), reflectance=0.1)
    material.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = "floor_checker"
    margin = scene.room.walls.thickness if scene.room.walls else 0.0
    half_x, half_y = scene.room.size_x / 2 + margin, scene.room.size_y / 2 + margin
    floor = spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, material="floor",
                                    size=(half_x, half_y, 0.1))
    floor.friction = CONTACT_FRICTION


def _add_walls(spec: mujoco.MjSpec, scene: Scene) -> None:
    walls = scene.room.walls
    if walls is None:
        return
    hx, hy, t, h = scene.room.size_x / 2, scene.room.size_y / 2, walls.thickness, walls.height
    body = spec.worldbody.add_body(name="walls")
    for name, pos, half in (("north", (0.0, hy + t / 2), (hx + t, t / 2)),
                            ("south", (0.0, -hy - t / 2), (hx + t, t / 2)),
                            ("east", (hx + t / 2, 0.0), (t / 2, hy)),
                            ("west", (-hx - t / 2, 0.0), (t / 2, hy))):
        geom = body.add_geom(name=f"walls/{name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                             pos=(*pos, h / 2), size=(*half, h / 2), rgba=WALL_RGBA)
        geom.friction = CONTACT_FRICTION


def _add_furniture(spec: mujoco.MjSpec, scene: Scene) -> None:
    for index, obj in enumerate(scene.objects):
        if spec.body(obj.name) is not None:
            raise SceneError(scene.source, f"objects[{index}].name",
                             f"{obj.name!r} is already a body of the model (humanoid or walls)")
        info = scene.object_infos[obj.name]
        body = spec.worldbody.add_body(name=obj.name, pos=info.position, quat=yaw_quat(info.yaw_rad))
        for part in info.geometry.parts:
            rgba = PART_RGBA.get(part.name, CATEGORY_RGBA.get(obj.category, DEFAULT_RGBA))
            geom = body.add_geom(name=f"{obj.name}/{part.name}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                 pos=part.center, size=part.half_size, rgba=rgba)
            geom.friction = CONTACT_FRICTION
        add_meshes = getattr(info.geometry, "add_mujoco_geoms", None)  # mesh furniture (library items)
        if add_meshes is not None:
            add_meshes(spec, body, obj.name, friction=CONTACT_FRICTION)


def _add_lights_and_cameras(spec: mujoco.MjSpec, scene: Scene) -> None:
    sx, sy = scene.room.size_x, scene.room.size_y
    spec.worldbody.add_light(name="sun", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             pos=(0.0, 0.0, 6.0), dir=(0.3, 0.2, -1.0), castshadow=True,
                             diffuse=(0.6, 0.6, 0.6), ambient=(0.25, 0.25, 0.25))
    spec.worldbody.add_light(name="fill", type=mujoco.mjtLightType.mjLIGHT_DIRECTIONAL,
                             pos=(0.0, 0.0, 6.0), dir=(-0.3, -0.2, -1.0), castshadow=False,
                             diffuse=(0.3, 0.3, 0.3))
    half_fov = math.tan(math.radians(CAMERA_FOVY_DEG) / 2)
    eye, target = overview_pose(sx, sy, scene.room.walls.height if scene.room.walls else 0.0)
    spec.worldbody.add_camera(name="overview", pos=eye, fovy=CAMERA_FOVY_DEG,
                              quat=look_at_quat(eye, target))
    walls = scene.room.walls
    margin = 0.3 + (walls.thickness if walls else 0.0)
    top_height = (walls.height if walls else 0.0) + max(
        (sy / 2 + margin) / half_fov, (sx / 2 + margin) / (half_fov * TOP_CAMERA_ASPECT))
    spec.worldbody.add_camera(name="top", pos=(0.0, 0.0, top_height), fovy=CAMERA_FOVY_DEG,
                              quat=(1.0, 0.0, 0.0, 0.0))
    offset = (-2.4, -2.4, 1.2)
    spec.body("pelvis").add_camera(name="follow", mode=mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM,
                                   pos=offset, fovy=CAMERA_FOVY_DEG,
                                   quat=look_at_quat(offset, (0.0, 0.0, -0.2)))


def compile_scene(scene: Scene) -> CompiledScene:
    """Build and compile the MuJoCo model of ``scene`` (see the module docstring)."""
    spec = mujoco.MjSpec()
    spec.modelname = scene.name
    configure_physics(spec)
    spec.visual.global_.offwidth = OFFSCREEN_WIDTH
    spec.visual.global_.offheight = OFFSCREEN_HEIGHT
    spec.visual.quality.shadowsize = 4096
    _add_floor(spec, scene)
    _add_walls(spec, scene)
    add_humanoid(spec)
    _add_furniture(spec, scene)
    _add_lights_and_cameras(spec, scene)
    qpos = start_qpos_for(scene.character)
    spec.add_key(name="start", qpos=qpos)
    model = spec.compile()
    if model.nq != qpos.size or model.jnt_qposadr[model.joint("root").id] != 0:
        raise RuntimeError(f"scene {scene.name!r}: the character must own qpos[0:{qpos.size}], "
                           f"got nq = {model.nq}")
    if scene.start_on is not None:
        qpos = _start_on_furniture(model, scene)
    qpos.setflags(write=False)
    return CompiledScene(model=model, scene=scene, objects=scene.object_infos, start_qpos=qpos)


def _start_on_furniture(model: mujoco.MjModel, scene: Scene) -> np.ndarray:
    """Set keyframe ``start`` to a posture template placed on ``scene.start_on``'s object; its qpos."""
    from ..posture_starts import PostureStartError, choose_start  # it imports the scene package

    start = scene.start_on
    try:
        qpos, qvel = choose_start(model, scene.object_infos[start.object_name], start.posture)
    except PostureStartError as error:
        raise SceneError(scene.source, "start_on", str(error)) from error
    key = model.key("start").id
    model.key_qpos[key], model.key_qvel[key] = qpos, qvel
    return qpos
