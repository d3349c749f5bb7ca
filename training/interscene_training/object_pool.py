"""Training models: the humanoid on a floor plus one movable piece of furniture.

Every model of a pool has the same size signature (same bodies, geoms, DoF), so one `MjData` per
environment works with any of them and an environment can switch objects at reset for free. The
object is a mocap body named ``object`` (its pose is ``data.mocap_pos[0]`` / ``mocap_quat[0]``,
world frame, quaternion w, x, y, z) with `max_parts` geom slots: the boxes of box furniture or the
convex collision hulls of mesh furniture (`MeshFurnitureGeometry`; its visual meshes are left out);
slots an object does not use are zero-size, invisible boxes that collide with nothing.

Object frame (furniture.py): origin on the floor at the footprint centre, +x the facing direction.
The humanoid is the first body tree: bodies 1..15 in BODY_NAMES order, qpos[0:35], qvel[0:34].
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from interscene_core.humanoid import CONTACT_FRICTION, PhysicsConfig, add_humanoid, configure_physics
from interscene_core.furniture_lib.mesh_geometry import MeshPart
from interscene_core.motion.synthesis.lying import lying_head_directions, surface_box
from interscene_core.scene.furniture import (PRIMITIVE_BUILDERS, PRIMITIVE_DIMENSIONS,
                                             FurnitureGeometry)

OBJECT_BODY = "object"
SPLIT_SEEDS = {"train": 1000, "test": 2000}
"""Procedural objects of the two splits come from disjoint random streams of dimensions."""


@dataclass(frozen=True)
class PoolObject:
    """One object of a pool, in its object frame (m)."""

    category: str
    dimensions: dict[str, float]
    geometry: FurnitureGeometry


@dataclass(frozen=True, eq=False)
class ObjectPool:
    """Models and object-frame geometry arrays (M objects) for vectorised world transforms.

    bbox_corners (M, 8, 3) ordered as `FurnitureGeometry.bbox_corners`; sit_target / lie_target
    (M, 3), NaN where the object affords no sitting / lying; footprint (M, 4, 2) counter-clockwise;
    lie_head_dirs (M, 2, 2): the unit vectors from the pelvis to the head of the lie clips' lying
    pose on that object (`synthesis.lying.lying_head_directions`), NaN where it affords no lying.
    """

    objects: tuple[PoolObject, ...]
    models: tuple[mujoco.MjModel, ...]
    bbox_corners: np.ndarray
    sit_target: np.ndarray
    footprint: np.ndarray
    lie_target: np.ndarray | None = None
    lie_head_dirs: np.ndarray | None = None

    def __post_init__(self):
        if self.lie_target is None:
            object.__setattr__(self, "lie_target", np.full(self.sit_target.shape, np.nan))
        if self.lie_head_dirs is None:
            object.__setattr__(self, "lie_head_dirs", np.full((len(self.sit_target), 2, 2), np.nan))

    def target(self, posture: str) -> np.ndarray:
        """(M, 3) object-frame targets of `posture` ("sit" or "lie"), NaN where not afforded."""
        if posture not in ("sit", "lie"):
            raise ValueError(f"unknown posture {posture!r} (sit or lie)")
        return self.sit_target if posture == "sit" else self.lie_target

    def __len__(self) -> int:
        return len(self.objects)


def sample_primitive_objects(categories: tuple[str, ...], count: int, split: str) -> list[PoolObject]:
    """`count` procedural objects, categories in turn, dimensions uniform in their valid ranges.

    The same (categories, count, split) always gives the same objects; "train" and "test" differ.
    """
    if split not in SPLIT_SEEDS:
        raise ValueError(f"split must be one of {sorted(SPLIT_SEEDS)}, got {split!r}")
    rng = np.random.default_rng(SPLIT_SEEDS[split])
    objects = []
    for i in range(count):
        category = categories[i % len(categories)]
        specs = PRIMITIVE_DIMENSIONS[category]
        dims = {k: float(rng.uniform(s.low, s.high)) for k, s in specs.items()}
        objects.append(PoolObject(category, dims, PRIMITIVE_BUILDERS[category](**dims)))
    return objects


def collision_parts(geometry: FurnitureGeometry | None) -> tuple:
    """The colliding parts of `geometry`: its boxes, or a mesh furniture's convex hulls."""
    if geometry is None:
        return ()
    return tuple(geometry.parts) or tuple(getattr(geometry, "hulls", ()))


def build_training_model(geometry: FurnitureGeometry | None, max_parts: int,
                         physics: PhysicsConfig = PhysicsConfig()) -> mujoco.MjModel:
    """Floor + humanoid + the mocap object body with `max_parts` slots (None = all unused)."""
    parts = collision_parts(geometry)
    if len(parts) > max_parts:
        raise ValueError(f"object has {len(parts)} parts, more than max_parts={max_parts}")
    spec = mujoco.MjSpec()
    spec.modelname = "interscene_training"
    configure_physics(spec, physics)
    floor = spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=(50, 50, 0.1))
    floor.friction = CONTACT_FRICTION
    add_humanoid(spec)
    body = spec.worldbody.add_body(name=OBJECT_BODY, mocap=True)
    for slot in range(max_parts):
        name = f"{OBJECT_BODY}/part{slot}"
        if slot < len(parts) and isinstance(parts[slot], MeshPart):
            hull = parts[slot]
            mesh = spec.add_mesh(name=name, uservert=np.asarray(hull.vertices, dtype=float).ravel().tolist(),
                                 userface=np.asarray(hull.faces, dtype=np.int64).ravel().tolist())
            mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
            geom = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name)
            geom.friction = CONTACT_FRICTION
            geom.rgba = (0.6, 0.4, 0.22, 1.0)
            continue
        geom = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_BOX)
        geom.friction = CONTACT_FRICTION
        if slot < len(parts):
            geom.pos = parts[slot].center
            geom.size = parts[slot].half_size
            geom.rgba = (0.6, 0.4, 0.22, 1.0)
        else:
            geom.size = (1e-3, 1e-3, 1e-3)
            geom.contype = 0
            geom.conaffinity = 0
            geom.rgba = (0.0, 0.0, 0.0, 0.0)
    return spec.compile()


def build_pool(objects: list[PoolObject], physics: PhysicsConfig = PhysicsConfig()) -> ObjectPool:
    """Compile one training model per object (all with the same size signature)."""
    if not objects:
        raise ValueError("an object pool needs at least one object")
    max_parts = max(len(collision_parts(o.geometry)) for o in objects)
    models = tuple(build_training_model(o.geometry, max_parts, physics) for o in objects)
    nan3 = (np.nan, np.nan, np.nan)
    return ObjectPool(
        objects=tuple(objects), models=models,
        bbox_corners=np.stack([o.geometry.bbox_corners() for o in objects]),
        sit_target=np.array([o.geometry.sit_target or nan3 for o in objects], dtype=float),
        footprint=np.stack([o.geometry.footprint() for o in objects]),
        lie_target=np.array([getattr(o.geometry, "lie_target", None) or nan3 for o in objects], dtype=float),
        lie_head_dirs=np.stack([lie_head_directions(o.geometry) for o in objects]),
    )


def lie_head_directions(geometry: FurnitureGeometry) -> np.ndarray:
    """(2, 2) object-frame pelvis-to-head directions of lying on `geometry` (NaN where it affords
    no lying): by its lying surface's box, or by its footprint where it has no box parts (meshes)."""
    if getattr(geometry, "lie_target", None) is None:
        return np.full((2, 2), np.nan)
    try:
        box = surface_box(geometry)
    except ValueError:  # no box part at the seat height: a mesh item
        corners = np.asarray(geometry.footprint())
        box = (*(float(v) for v in (corners[:, 0].min(), corners[:, 0].max())),
               *(float(v) for v in (corners[:, 1].min(), corners[:, 1].max())))
    return lying_head_directions(*box)


def empty_pool(physics: PhysicsConfig = PhysicsConfig()) -> ObjectPool:
    """A pool of one model whose object has no parts (tasks without furniture)."""
    model = build_training_model(None, 1, physics)
    return ObjectPool(objects=(), models=(model,), bbox_corners=np.zeros((1, 8, 3)),
                      sit_target=np.full((1, 3), np.nan), footprint=np.zeros((1, 4, 2)))


def yaw_to_quat(yaw: np.ndarray) -> np.ndarray:
    """(..., 4) w, x, y, z quaternions of rotations by `yaw` rad about +z."""
    half = 0.5 * np.asarray(yaw, dtype=float)
    zeros = np.zeros_like(half)
    return np.stack((np.cos(half), zeros, zeros, np.sin(half)), axis=-1)


def object_to_world(points: np.ndarray, position: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Object-frame points (n, K, 3) or (n, 3) -> world, for objects at `position` (n, 3), `yaw` (n,)."""
    points = np.asarray(points, dtype=float)
    c, s = np.cos(yaw), np.sin(yaw)
    if points.ndim == 3:
        c, s, position = c[:, None], s[:, None], position[:, None, :]
    out = np.empty(points.shape)
    out[..., 0] = c * points[..., 0] - s * points[..., 1]
    out[..., 1] = s * points[..., 0] + c * points[..., 1]
    out[..., 2] = points[..., 2]
    return out + position
