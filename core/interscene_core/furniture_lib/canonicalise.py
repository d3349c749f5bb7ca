"""Put a furniture mesh in the object frame of scene/furniture.py, scaled to given dimensions.

Object frame: origin on the floor at the centre of the footprint (the bounding box projected on
the floor), +z up, **+x = the facing direction** (the way a seated person faces; backrests and
headboards on -x), +y = the seated person's left. Metres.

A model's own axes are named by signed axis strings (``"+z"``, ``"-x"``, ...): ``front`` is the
model axis the furniture faces along, ``up`` the vertical one. Sweet Home 3D models are
``front="+z", up="+y"`` (OBJ Y-up, front towards the viewer), so the map is
x_obj -> +y, y_obj -> +z, z_obj -> +x.

Dimensions are given in the object frame: ``size_x`` (depth, front to back), ``size_y``
(width, left to right), ``size_z`` (height). Scaling is per axis, as Sweet Home 3D does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

SH3D_FRONT, SH3D_UP = "+z", "+y"


def axis_vector(axis: str) -> np.ndarray:
    """Unit vector of a signed axis string such as ``"+z"`` or ``"-x"``."""
    if len(axis) != 2 or axis[0] not in "+-" or axis[1] not in "xyz":
        raise ValueError(f"axis must look like '+x' or '-z', got {axis!r}")
    vector = np.zeros(3)
    vector["xyz".index(axis[1])] = 1.0 if axis[0] == "+" else -1.0
    return vector


def model_to_object_rotation(front: str, up: str) -> np.ndarray:
    """3x3 rotation R with R @ v_model = v_object: ``front`` -> +x, ``up`` -> +z."""
    f, u = axis_vector(front), axis_vector(up)
    if abs(f @ u) > 0.5:
        raise ValueError(f"front {front!r} and up {up!r} must be different axes")
    left = np.cross(u, f)
    return np.vstack([f, left, u])


@dataclass(frozen=True)
class CanonicalMesh:
    """Triangles in the object frame (m). ``scale`` (3,) is the per-axis factor applied along
    object x, y, z (object-frame metres per model unit); ``faces`` index ``vertices``."""

    vertices: np.ndarray
    faces: np.ndarray
    scale: np.ndarray

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3): min and max corner."""
        return np.vstack([self.vertices.min(axis=0), self.vertices.max(axis=0)])

    @property
    def anisotropy(self) -> float:
        """max / min per-axis scale: 1.0 for a uniform scale."""
        return float(self.scale.max() / self.scale.min())


def canonicalise(vertices, faces, size_xyz, front: str = SH3D_FRONT, up: str = SH3D_UP,
                 model_rotation=None) -> CanonicalMesh:
    """Rotate model-axis ``vertices`` into the object frame and scale their bounding box to
    ``size_xyz`` = (size_x, size_y, size_z) in m; origin at the floor centre of the footprint.

    ``model_rotation`` (9 numbers, row-major, as Sweet Home 3D's ``modelRotation``) is applied
    to the model vertices first.
    """
    v = np.asarray(vertices, dtype=float)
    if model_rotation is not None:
        v = v @ np.asarray(model_rotation, dtype=float).reshape(3, 3).T
    v = v @ model_to_object_rotation(front, up).T
    lo, hi = v.min(axis=0), v.max(axis=0)
    extent = hi - lo
    if np.any(extent <= 0):
        raise ValueError(f"degenerate mesh: extent {extent} in the object frame")
    size = np.asarray(size_xyz, dtype=float)
    if size.shape != (3,) or np.any(size <= 0):
        raise ValueError(f"size_xyz must be 3 positive lengths, got {size_xyz}")
    scale = size / extent
    centre = np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])
    return CanonicalMesh((v - centre) * scale, np.asarray(faces, dtype=np.int64), scale)


def backrest_offset(mesh: CanonicalMesh, seat_height: float, clearance: float = 0.15) -> float | None:
    """Mean x (m) of the surface above ``seat_height + clearance``, as a fraction of the half
    depth: negative when the backrest / headboard is on -x (as the object frame wants), None
    when nothing rises that high (stools, flat beds)."""
    tri = mesh.vertices[mesh.faces]
    centres, areas = tri.mean(axis=1), 0.5 * np.linalg.norm(
        np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    high = centres[:, 2] > seat_height + clearance
    if areas[high].sum() <= 0:
        return None
    half_depth = (mesh.bounds[1, 0] - mesh.bounds[0, 0]) / 2
    return float(np.average(centres[high, 0], weights=areas[high]) / half_depth)
