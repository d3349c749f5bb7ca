"""Procedural furniture built from boxes, and the registry of asset resolvers.

Object frame (every geometry here): origin on the floor at the centre of the footprint, +z up,
**+x = the facing direction**, the way a person seated on the object faces; backrests,
headboards and sofa backs are on -x, +y is the seated person's left. Lengths in metres.

A scene object names its geometry through its ``asset`` string, ``<prefix>`` or
``<prefix>:<id>``. The prefix picks an :class:`AssetResolver` from a registry;
``primitive`` (built in, no id) builds the furniture below from the object's dimensions.
A furniture library registers its own prefix with :func:`register_asset_resolver`.

World placement (:func:`place_furniture`) turns an object-frame geometry and a floor pose
(x, y in m, yaw in rad about +z) into an :class:`ObjectInfo` in the world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import MappingProxyType
from typing import Callable, Mapping, Protocol

import numpy as np

SIT_TARGET_HEIGHT = 0.10
"""Height (m) of the sit and lie targets above the seat / lying surface (over its centre, but for
a bed's sit target: BED_SIT_INSET).
The paper places the sit target 10 cm above the seat; the authors' released code uses 5 cm."""

APPROACH_DISTANCE = 0.6
"""Distance (m) from an object's front face (+x side) to its approach point."""

BED_SIT_INSET = 0.30
"""Distance (m) from a bed's foot end (its front face, +x) back to its sit target: a person sits
on the end of a bed, where its approach point is, and lies over the middle of the mattress (the
lie target). About where a sofa's sit target is behind its front edge (0.35 m on a 0.9 m sofa)."""

CATEGORY_AFFORDANCES: Mapping[str, frozenset[str]] = MappingProxyType({
    "chair": frozenset({"sit"}),
    "stool": frozenset({"sit"}),
    "sofa": frozenset({"sit", "lie"}),
    "bed": frozenset({"sit", "lie"}),
    "table": frozenset(),
    "box": frozenset(),
})
"""Interactions each category affords; tables and boxes are obstacles."""

CATEGORIES = tuple(CATEGORY_AFFORDANCES)


@dataclass(frozen=True)
class DimensionSpec:
    """One dimension key of a category: default and inclusive valid range, in metres."""

    default: float
    low: float
    high: float
    help: str


@dataclass(frozen=True)
class BoxPart:
    """A box in the object frame: centre and half-sizes (m), axis-aligned with the object."""

    name: str
    center: tuple[float, float, float]
    half_size: tuple[float, float, float]


@dataclass(frozen=True)
class FurnitureGeometry:
    """Furniture in its object frame (see module docstring).

    ``seat_height`` is the height (m) of the seat or lying surface, None for obstacles.
    ``sit_target`` / ``lie_target`` are object-frame points (m), None where not afforded.
    """

    parts: tuple[BoxPart, ...]
    seat_height: float | None = None
    sit_target: tuple[float, float, float] | None = None
    lie_target: tuple[float, float, float] | None = None

    @property
    def bbox_min(self) -> np.ndarray:
        return np.min([np.subtract(p.center, p.half_size) for p in self.parts], axis=0)

    @property
    def bbox_max(self) -> np.ndarray:
        return np.max([np.add(p.center, p.half_size) for p in self.parts], axis=0)

    def bbox_corners(self) -> np.ndarray:
        """(8, 3) corners; corner k takes the max x if k & 4, max y if k & 2, max z if k & 1."""
        lo, hi = self.bbox_min, self.bbox_max
        return np.array([[hi[0] if k & 4 else lo[0], hi[1] if k & 2 else lo[1],
                          hi[2] if k & 1 else lo[2]] for k in range(8)])

    def footprint(self) -> np.ndarray:
        """(4, 2) counter-clockwise rectangle: the bounding box projected on the floor."""
        (x0, y0, _), (x1, y1, _) = self.bbox_min, self.bbox_max
        return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])

    def approach_point(self) -> np.ndarray:
        """(2,) floor point APPROACH_DISTANCE in front of the front face, on the x axis."""
        return np.array([self.bbox_max[0] + APPROACH_DISTANCE, 0.0])


class AssetResolver(Protocol):
    """Turns (category, asset id, dimensions) into a :class:`FurnitureGeometry`."""

    def dimension_specs(self, category: str) -> Mapping[str, DimensionSpec]:
        """Dimension keys this resolver accepts for ``category``; raise ValueError if unsupported."""

    def build(self, category: str, asset_id: str | None,
              dimensions: Mapping[str, float]) -> FurnitureGeometry:
        """Geometry for validated, default-filled ``dimensions``; raise ValueError on a bad id."""


_RESOLVERS: dict[str, AssetResolver] = {}


def register_asset_resolver(prefix: str, resolver: AssetResolver, replace: bool = False) -> None:
    """Make ``<prefix>`` / ``<prefix>:<id>`` asset strings resolve through ``resolver``."""
    if not prefix.isidentifier():
        raise ValueError(f"asset prefix {prefix!r} must be an identifier")
    if prefix in _RESOLVERS and not replace:
        raise ValueError(f"asset prefix {prefix!r} is already registered")
    _RESOLVERS[prefix] = resolver


def resolve_asset(asset: str) -> tuple[AssetResolver, str | None]:
    """Split ``asset`` into its resolver and id (None without ``:``); ValueError if unknown."""
    prefix, sep, asset_id = asset.partition(":")
    if prefix not in _RESOLVERS:
        raise ValueError(f"unknown asset prefix {prefix!r} (known: {', '.join(sorted(_RESOLVERS))})")
    return _RESOLVERS[prefix], (asset_id if sep else None)


def _box(name: str, x0: float, x1: float, y0: float, y1: float, z0: float, z1: float) -> BoxPart:
    return BoxPart(name, ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2),
                   ((x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2))


def _legs(depth: float, width: float, top: float, leg: float) -> list[BoxPart]:
    """Four square legs of side ``leg`` under the corners of a depth x width top, floor to ``top``."""
    parts = []
    for xname, x0 in (("front", depth / 2 - leg), ("back", -depth / 2)):
        for yname, y0 in (("left", width / 2 - leg), ("right", -width / 2)):
            parts.append(_box(f"leg_{xname}_{yname}", x0, x0 + leg, y0, y0 + leg, 0.0, top))
    return parts


def _surface_target(x: float, height: float) -> tuple[float, float, float]:
    return (x, 0.0, height + SIT_TARGET_HEIGHT)


# Fixed part sizes (m) of the primitive furniture.
SEAT_THICKNESS, LEG_SIDE, CHAIR_BACK_THICKNESS = 0.05, 0.04, 0.04
SOFA_BACK_THICKNESS, SOFA_ARM_WIDTH = 0.20, 0.15
HEADBOARD_THICKNESS, MATTRESS_THICKNESS = 0.06, 0.20
TABLE_TOP_THICKNESS, TABLE_LEG_SIDE = 0.04, 0.05


def build_chair(
        seat_height: float, seat_width: float, seat_depth: float, backrest_height: float,
) -> FurnitureGeometry:
    """Seat slab, four legs, backrest standing on the rear edge of the seat (-x)."""
    h, w, d, bt = seat_height, seat_width, seat_depth, CHAIR_BACK_THICKNESS
    parts = [_box("seat", -d / 2, d / 2, -w / 2, w / 2, h - SEAT_THICKNESS, h),
             *_legs(d, w, h - SEAT_THICKNESS, LEG_SIDE),
             _box("backrest", -d / 2, -d / 2 + bt, -w / 2, w / 2, h, h + backrest_height)]
    return FurnitureGeometry(tuple(parts), h, sit_target=_surface_target(bt / 2, h))


def build_stool(seat_height: float, seat_width: float, seat_depth: float) -> FurnitureGeometry:
    """Seat slab on four legs."""
    h, w, d = seat_height, seat_width, seat_depth
    parts = [_box("seat", -d / 2, d / 2, -w / 2, w / 2, h - SEAT_THICKNESS, h),
             *_legs(d, w, h - SEAT_THICKNESS, LEG_SIDE)]
    return FurnitureGeometry(tuple(parts), h, sit_target=_surface_target(0.0, h))


def build_sofa(
        seat_height: float, width: float, depth: float, backrest_height: float, armrest_height: float,
) -> FurnitureGeometry:
    """Seat cushion between two armrests (+y left, -y right), backrest along the -x side."""
    h, w, d, bt, aw = seat_height, width, depth, SOFA_BACK_THICKNESS, SOFA_ARM_WIDTH
    parts = (_box("seat", -d / 2 + bt, d / 2, -w / 2 + aw, w / 2 - aw, 0.0, h),
             _box("backrest", -d / 2, -d / 2 + bt, -w / 2, w / 2, 0.0, h + backrest_height),
             _box("armrest_left", -d / 2 + bt, d / 2, w / 2 - aw, w / 2, 0.0, h + armrest_height),
             _box("armrest_right", -d / 2 + bt, d / 2, -w / 2, -w / 2 + aw, 0.0, h + armrest_height))
    target = _surface_target(bt / 2, h)
    return FurnitureGeometry(parts, h, sit_target=target, lie_target=target)


def build_bed(
        mattress_height: float, length: float, width: float, headboard_height: float,
) -> FurnitureGeometry:
    """Frame and mattress along x, headboard at the head end (-x); the bed faces its foot end. The
    sit target is BED_SIT_INSET behind the foot end, the lie target over the mattress centre."""
    h, half, w, ht = mattress_height, length / 2, width, HEADBOARD_THICKNESS
    parts = (_box("frame", -half + ht, half, -w / 2, w / 2, 0.0, h - MATTRESS_THICKNESS),
             _box("mattress", -half + ht, half, -w / 2, w / 2, h - MATTRESS_THICKNESS, h),
             _box("headboard", -half, -half + ht, -w / 2, w / 2, 0.0, h + headboard_height))
    return FurnitureGeometry(parts, h, sit_target=_surface_target(half - BED_SIT_INSET, h),
                             lie_target=_surface_target(ht / 2, h))


def build_table(height: float, width: float, depth: float) -> FurnitureGeometry:
    """Table top on four legs (an obstacle)."""
    top = height - TABLE_TOP_THICKNESS
    parts = [_box("top", -depth / 2, depth / 2, -width / 2, width / 2, top, height),
             *_legs(depth, width, top, TABLE_LEG_SIDE)]
    return FurnitureGeometry(tuple(parts))


def build_box(size_x: float, size_y: float, height: float) -> FurnitureGeometry:
    """A single solid box (an obstacle)."""
    return FurnitureGeometry((_box("body", -size_x / 2, size_x / 2, -size_y / 2, size_y / 2,
                                   0.0, height),))


PRIMITIVE_DIMENSIONS: Mapping[str, Mapping[str, DimensionSpec]] = MappingProxyType({
    "chair": {"seat_height": DimensionSpec(0.45, 0.30, 0.80, "floor to seat top"),
              "seat_width": DimensionSpec(0.48, 0.35, 0.80, "seat extent along y"),
              "seat_depth": DimensionSpec(0.46, 0.35, 0.80, "seat extent along x (the whole chair)"),
              "backrest_height": DimensionSpec(0.45, 0.20, 0.80, "backrest above the seat top")},
    "stool": {"seat_height": DimensionSpec(0.45, 0.30, 0.80, "floor to seat top"),
              "seat_width": DimensionSpec(0.40, 0.25, 0.70, "seat extent along y"),
              "seat_depth": DimensionSpec(0.40, 0.25, 0.70, "seat extent along x")},
    "sofa": {"seat_height": DimensionSpec(0.42, 0.30, 0.60, "floor to cushion top"),
             "width": DimensionSpec(2.00, 1.60, 3.00, "extent along y, armrests included"),
             "depth": DimensionSpec(0.90, 0.70, 1.20, "extent along x, backrest included"),
             "backrest_height": DimensionSpec(0.40, 0.20, 0.70, "backrest above the cushion top"),
             "armrest_height": DimensionSpec(0.20, 0.10, 0.40, "armrests above the cushion top")},
    "bed": {"mattress_height": DimensionSpec(0.50, 0.35, 0.75, "floor to mattress top"),
            "length": DimensionSpec(2.00, 1.80, 2.40, "extent along x, headboard included"),
            "width": DimensionSpec(1.40, 0.90, 2.00, "extent along y"),
            "headboard_height": DimensionSpec(0.50, 0.20, 1.00, "headboard above the mattress top")},
    "table": {"height": DimensionSpec(0.75, 0.40, 1.10, "floor to table top"),
              "width": DimensionSpec(1.20, 0.40, 3.00, "extent along y"),
              "depth": DimensionSpec(0.80, 0.40, 2.00, "extent along x")},
    "box": {"size_x": DimensionSpec(0.50, 0.10, 3.00, "extent along x"),
            "size_y": DimensionSpec(0.50, 0.10, 3.00, "extent along y"),
            "height": DimensionSpec(0.50, 0.05, 2.50, "extent along z")},
})

PRIMITIVE_BUILDERS: Mapping[str, Callable[..., FurnitureGeometry]] = MappingProxyType({
    "chair": build_chair, "stool": build_stool, "sofa": build_sofa,
    "bed": build_bed, "table": build_table, "box": build_box,
})


class PrimitiveResolver:
    """The ``primitive`` asset: the procedural box furniture of this module (takes no id)."""

    def dimension_specs(self, category: str) -> Mapping[str, DimensionSpec]:
        if category not in PRIMITIVE_DIMENSIONS:
            raise ValueError(f"primitive furniture has no category {category!r}")
        return PRIMITIVE_DIMENSIONS[category]

    def build(self, category: str, asset_id: str | None,
              dimensions: Mapping[str, float]) -> FurnitureGeometry:
        if asset_id is not None:
            raise ValueError("the 'primitive' asset takes no id (write just 'primitive')")
        return PRIMITIVE_BUILDERS[category](**dimensions)


register_asset_resolver("primitive", PrimitiveResolver())


def _frozen(array) -> np.ndarray:
    out = np.array(array, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True, eq=False)
class ObjectInfo:
    """A placed object in the world frame (m; yaw in rad about +z, counter-clockwise).

    ``position`` is the object-frame origin (3,), ``facing`` the unit xy (2,) of object +x,
    ``bbox_corners`` (8, 3) ordered as :meth:`FurnitureGeometry.bbox_corners`, ``footprint``
    (4, 2) counter-clockwise, ``approach_point`` (2,). Targets are (3,) or None.
    """

    name: str
    category: str
    asset: str
    position: np.ndarray
    yaw_rad: float
    facing: np.ndarray
    bbox_corners: np.ndarray
    footprint: np.ndarray
    seat_height: float | None
    sit_target: np.ndarray | None
    lie_target: np.ndarray | None
    approach_point: np.ndarray
    affordances: frozenset[str]
    geometry: FurnitureGeometry


def yaw_rotation(yaw_rad: float) -> np.ndarray:
    """3x3 rotation about +z by ``yaw_rad`` (counter-clockwise seen from above)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def place_furniture(name: str, category: str, asset: str, geometry: FurnitureGeometry,
                    x: float, y: float, yaw_rad: float) -> ObjectInfo:
    """World-frame :class:`ObjectInfo` of ``geometry`` with its origin at (x, y, 0), yawed."""
    rot, offset = yaw_rotation(yaw_rad), np.array([x, y, 0.0])

    def to_world(points) -> np.ndarray:
        return np.asarray(points, dtype=float) @ rot.T + offset

    def flat(points2d) -> np.ndarray:
        pts = np.asarray(points2d, dtype=float)
        return to_world(np.column_stack([pts, np.zeros(len(pts))]))[:, :2]

    def target(point):
        return None if point is None else _frozen(to_world([point])[0])

    return ObjectInfo(
        name=name, category=category, asset=asset, position=_frozen(offset), yaw_rad=yaw_rad,
        facing=_frozen(rot[:2, 0]), bbox_corners=_frozen(to_world(geometry.bbox_corners())),
        footprint=_frozen(flat(geometry.footprint())), seat_height=geometry.seat_height,
        sit_target=target(geometry.sit_target), lie_target=target(geometry.lie_target),
        approach_point=_frozen(flat([geometry.approach_point()])[0]),
        affordances=CATEGORY_AFFORDANCES.get(category, frozenset()), geometry=geometry)


def convex_polygons_overlap(a: np.ndarray, b: np.ndarray, tolerance: float = 1e-6) -> bool:
    """Whether two convex (N, 2) polygons overlap by more than ``tolerance`` (touching is not)."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for normal in np.column_stack([-edges[:, 1], edges[:, 0]]):
            normal = normal / np.linalg.norm(normal)
            pa, pb = a @ normal, b @ normal
            if pa.max() <= pb.min() + tolerance or pb.max() <= pa.min() + tolerance:
                return False
    return True


def point_polygon_distance(point, polygon: np.ndarray) -> float:
    """Distance (m) from an xy point to a counter-clockwise convex polygon; 0 inside it."""
    p = np.asarray(point, dtype=float)
    starts, edges = polygon, np.roll(polygon, -1, axis=0) - polygon
    cross = edges[:, 0] * (p[1] - starts[:, 1]) - edges[:, 1] * (p[0] - starts[:, 0])
    if np.all(cross >= 0):
        return 0.0
    t = np.clip(np.einsum("ij,ij->i", p - starts, edges) / np.einsum("ij,ij->i", edges, edges), 0, 1)
    return float(np.min(np.linalg.norm(starts + t[:, None] * edges - p, axis=1)))
