"""Randomised procedural chairs, stools, sofas and beds, built from scene/furniture.py boxes.

They fill each category up to the counts the policies train and test on. Item ``proc_<category>_<nnn>``
draws its parameters from a generator seeded by sha256 of its id, so an item is the same on
every run, and its split comes from the same id hash as every other item (library.split_for).

Object frame as scene/furniture.py: origin on the floor at the footprint centre, +z up, +x the
facing direction, backrest / headboard on -x; metres. Ranges (uniform):

* chair: seat height 0.38-0.60, seat width and depth 0.40-0.60, backrest 0.25-0.60 above the
  seat; armrests (0.18-0.28 above the seat) with probability 0.3;
* stool: seat height 0.30-0.80 (low to bar stools), width and depth 0.30-0.55; a low backrest
  (0.15-0.30) with probability 0.2;
* sofa: seat height 0.32-0.50, width 0.80-2.60 (one-seat to three-seat), depth 0.75-1.10,
  backrest 0.25-0.55; armrests (0.12-0.30) with probability 0.75, else armless;
* bed: mattress height 0.35-0.70, length 1.90-2.30, width 0.90-2.00, headboard 0.20-1.00.
"""

from __future__ import annotations

import hashlib
from dataclasses import replace
from typing import Mapping

import numpy as np

from ..scene.furniture import (SOFA_BACK_THICKNESS, BoxPart, FurnitureGeometry, build_bed, build_chair,
                               build_sofa, build_stool)

PROCEDURAL_CATEGORIES = ("chair", "stool", "sofa", "bed")
ARM_THICKNESS, ARM_POST = 0.04, 0.04


def procedural_id(category: str, index: int) -> str:
    return f"proc_{category}_{index:03d}"


def _rng(item_id: str) -> np.random.Generator:
    return np.random.default_rng(int(hashlib.sha256(item_id.encode()).hexdigest()[:16], 16))


def sample_params(category: str, item_id: str) -> dict:
    """The parameters of procedural item ``item_id`` (m; booleans for optional parts)."""
    rng = _rng(item_id)
    u = lambda low, high: round(float(rng.uniform(low, high)), 3)  # noqa: E731
    if category == "chair":
        params = {"seat_height": u(0.38, 0.60), "seat_width": u(0.40, 0.60), "seat_depth": u(0.40, 0.60),
                  "backrest_height": u(0.25, 0.60), "armrests": bool(rng.random() < 0.3)}
        params["armrest_height"] = u(0.18, 0.28)
    elif category == "stool":
        params = {"seat_height": u(0.30, 0.80), "seat_width": u(0.30, 0.55), "seat_depth": u(0.30, 0.55),
                  "backrest": bool(rng.random() < 0.2)}
        params["backrest_height"] = u(0.15, 0.30)
    elif category == "sofa":
        params = {"seat_height": u(0.32, 0.50), "width": u(0.80, 2.60), "depth": u(0.75, 1.10),
                  "backrest_height": u(0.25, 0.55), "armrests": bool(rng.random() < 0.75)}
        params["armrest_height"] = u(0.12, 0.30)
    elif category == "bed":
        params = {"mattress_height": u(0.35, 0.70), "length": u(1.90, 2.30), "width": u(0.90, 2.00),
                  "headboard_height": u(0.20, 1.00)}
    else:
        raise ValueError(f"no procedural {category!r} (have {', '.join(PROCEDURAL_CATEGORIES)})")
    return params


def _box(name, x0, x1, y0, y1, z0, z1) -> BoxPart:
    return BoxPart(name, ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2),
                   ((x1 - x0) / 2, (y1 - y0) / 2, (z1 - z0) / 2))


def _chair_armrests(depth: float, width: float, seat_height: float, height: float) -> list[BoxPart]:
    """Two boards ``height`` above the seat on posts at the front corners (+y left, -y right)."""
    parts = []
    for side, sign in (("left", 1.0), ("right", -1.0)):
        y_out, y_in = sign * width / 2, sign * (width / 2 - ARM_POST)
        y0, y1 = min(y_out, y_in), max(y_out, y_in)
        top = seat_height + height
        parts.append(_box(f"armrest_{side}", -depth / 2, depth / 2, y0, y1, top - ARM_THICKNESS, top))
        parts.append(_box(f"armpost_{side}", depth / 2 - ARM_POST, depth / 2, y0, y1,
                          seat_height, top - ARM_THICKNESS))
    return parts


def build_procedural(category: str, params: Mapping) -> FurnitureGeometry:
    """Box geometry of a procedural item from its ``params`` (as :func:`sample_params` gives)."""
    p = dict(params)
    if category == "chair":
        geometry = build_chair(p["seat_height"], p["seat_width"], p["seat_depth"], p["backrest_height"])
        if p["armrests"]:
            extra = _chair_armrests(p["seat_depth"], p["seat_width"], p["seat_height"], p["armrest_height"])
            geometry = replace(geometry, parts=geometry.parts + tuple(extra))
        return geometry
    if category == "stool":
        if p["backrest"]:
            return build_chair(p["seat_height"], p["seat_width"], p["seat_depth"], p["backrest_height"])
        return build_stool(p["seat_height"], p["seat_width"], p["seat_depth"])
    if category == "sofa":
        geometry = build_sofa(p["seat_height"], p["width"], p["depth"], p["backrest_height"], p["armrest_height"])
        if p["armrests"]:
            return geometry
        h, w, d = p["seat_height"], p["width"], p["depth"]
        seat = _box("seat", -d / 2 + SOFA_BACK_THICKNESS, d / 2, -w / 2, w / 2, 0.0, h)
        kept = tuple(part for part in geometry.parts if not part.name.startswith(("armrest", "seat")))
        return replace(geometry, parts=(seat,) + kept)
    if category == "bed":
        return build_bed(p["mattress_height"], p["length"], p["width"], p["headboard_height"])
    raise ValueError(f"no procedural {category!r} (have {', '.join(PROCEDURAL_CATEGORIES)})")


def procedural_record(category: str, index: int) -> dict:
    """Manifest fields of procedural item ``index`` of ``category`` (split added by the caller)."""
    item_id = procedural_id(category, index)
    params = sample_params(category, item_id)
    geometry = build_procedural(category, params)
    lo, hi = geometry.bbox_min, geometry.bbox_max
    as_list = lambda point: None if point is None else [round(float(c), 4) for c in point]  # noqa: E731
    return {"id": item_id, "category": category, "kind": "procedural",
            "source": {"library": "procedural", "builder": "scene/furniture.py boxes"},
            "licence": "Apache-2.0 (generated by this project)", "creator": "InterScene on ROS 2",
            "dims": {"size_x": round(float(hi[0] - lo[0]), 4), "size_y": round(float(hi[1] - lo[1]), 4),
                     "size_z": round(float(hi[2] - lo[2]), 4)},
            "bounds": [as_list(lo), as_list(hi)], "seat_height": geometry.seat_height,
            "sit_target": as_list(geometry.sit_target), "lie_target": as_list(geometry.lie_target),
            "procedural": params, "checks": {"seat_source": "procedural"}}

