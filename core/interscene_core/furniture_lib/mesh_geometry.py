"""Mesh furniture as a FurnitureGeometry, and the MuJoCo geoms that stand for it.

A :class:`MeshFurnitureGeometry` is a :class:`~interscene_core.scene.furniture.FurnitureGeometry`
without box parts: it carries visual meshes (one per material colour) and convex collision
hulls, all in the object frame (origin on the floor at the footprint centre, +z up, +x the
facing direction; metres). Its bounding box, footprint, seat height and targets behave like
those of the box furniture, so ObjectInfo (and what the policies observe: the 8 box corners
and the facing vector) is the same for both kinds.

:func:`add_mesh_geoms` adds the meshes to a MuJoCo body of an MjSpec: visual meshes as geoms
in group VISUAL_GROUP that do not collide, hulls as colliding geoms in group COLLISION_GROUP
(hidden by default in MuJoCo viewers, which show groups 0-2). Geom names are
``<prefix>/<part name>``, mesh asset names the same.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..scene.furniture import FurnitureGeometry

VISUAL_GROUP, COLLISION_GROUP = 1, 3
HULL_RGBA = (0.9, 0.3, 0.2, 0.35)


@dataclass(frozen=True, eq=False)
class MeshPart:
    """A triangle mesh in the object frame: vertices (N, 3) m, faces (M, 3), colour rgba."""

    name: str
    vertices: np.ndarray
    faces: np.ndarray
    rgba: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)


@dataclass(frozen=True, eq=False)
class MeshFurnitureGeometry(FurnitureGeometry):
    """Furniture made of meshes (``parts`` is empty). ``bounds`` (2, 3) is the min / max
    corner of the visual meshes; ``item_id`` names the library item."""

    visual: tuple[MeshPart, ...] = ()
    hulls: tuple[MeshPart, ...] = ()
    bounds: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    item_id: str = ""

    @property
    def bbox_min(self) -> np.ndarray:
        return np.asarray(self.bounds[0], dtype=float)

    @property
    def bbox_max(self) -> np.ndarray:
        return np.asarray(self.bounds[1], dtype=float)

    def add_mujoco_geoms(self, spec, body, prefix: str, friction=None, show_hulls: bool = False) -> list:
        """The scene compiler's hook: :func:`add_mesh_geoms` of this geometry."""
        return add_mesh_geoms(spec, body, prefix, self, friction=friction, show_hulls=show_hulls)


def add_mesh_geoms(spec, body, prefix: str, geometry: MeshFurnitureGeometry,
                   friction=None, show_hulls: bool = False) -> list:
    """Add the visual meshes and collision hulls of ``geometry`` to ``body`` of ``spec``.

    Mesh assets are named like their geoms, ``<prefix>/<part>``; mesh inertia is the shell
    kind (static furniture needs none, and open visual meshes have no volume). ``friction``
    (sliding, torsional, rolling) applies to the hulls; ``show_hulls`` puts them in the visible
    group. Returns the added geoms.
    """
    import mujoco

    geoms = []
    for part, collides in [(p, False) for p in geometry.visual] + [(p, True) for p in geometry.hulls]:
        name = f"{prefix}/{part.name}"
        mesh = spec.add_mesh(name=name, uservert=np.asarray(part.vertices, dtype=float).ravel().tolist(),
                             userface=np.asarray(part.faces, dtype=np.int64).ravel().tolist())
        mesh.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        geom = body.add_geom(name=name, type=mujoco.mjtGeom.mjGEOM_MESH, meshname=name,
                             rgba=HULL_RGBA if collides else part.rgba)
        if collides:
            geom.group = VISUAL_GROUP if show_hulls else COLLISION_GROUP
            if friction is not None:
                geom.friction = friction
        else:
            geom.group, geom.contype, geom.conaffinity = VISUAL_GROUP, 0, 0
            geom.density = 0.0  # visual only: no mass (and MuJoCo skips its inertia)
        geoms.append(geom)
    return geoms
