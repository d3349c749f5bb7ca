"""Turn meshes into library items: Sweet Home 3D catalogues and users' own OBJ / GLB / STL files.

Every item goes through the same steps: canonicalise (object frame, scaled to its dimensions),
find the seat / lying surface by ray casts, decompose into convex hulls (cached), check the
hulls against the mesh, and write the visual meshes. The result is one manifest record (see
library.py for the fields and the object frame).

The ``Scopia`` and ``KatorLegaz`` libraries are reserved for held-out evaluation: importing
them raises :class:`HeldOutError` unless ``held_out=True``, and their items get split "held_out".
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..scene.furniture import CATEGORIES, CATEGORY_AFFORDANCES
from . import sh3f
from .canonicalise import CanonicalMesh, backrest_offset, canonicalise
from .collision import (COACD_PARAMS, OBSTACLE_COACD_PARAMS, REFINED_COACD_PARAMS, check_hulls, decompose,
                        needs_refinement)
from .library import read_manifest, save_visual, split_for, write_manifest
from .mesh_geometry import MeshPart
from .surfaces import estimate_surfaces

HELD_OUT_LIBRARIES = ("scopia", "katorlegaz")
"""Lower-case name fragments of the libraries reserved for held-out evaluation."""
LIBRARY_TAGS = {"Blend Swap CC-0": "bscc0", "Blend Swap CC-BY": "bsccby", "Default Models catalog": "sh3d"}
VISUAL_MAX_FACES = 20000
"""Visual meshes above this many triangles are decimated (MuJoCo compiles ~25 us per face)."""
CACHE_DIR_NAME, ITEMS_DIR_NAME = "cache", "items"


class HeldOutError(PermissionError):
    """A held-out library was about to be imported without ``held_out=True``."""


def is_held_out(*names: str) -> bool:
    """Whether any of ``names`` (archive path, catalogue name) names a held-out library."""
    return any(tag in name.lower().replace("-", "").replace("_", "") for name in names for tag in HELD_OUT_LIBRARIES)


def _slug(text: str) -> str:
    text = re.sub(r"(?<=[a-z0-9])(?=[A-Z])", "_", text)
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")


def item_id_for(library: str, key: str) -> str:
    """``<library tag>_<item>``, e.g. ``bscc0_oak_chair`` for ``Blend Swap CC-0#oakChair``."""
    tag = LIBRARY_TAGS.get(library) or _slug(library)
    return f"{tag}_{_slug(key.split('#', 1)[-1])}"


def visual_parts(vertices, faces, face_material=None, material_rgba=None,
                 max_faces: int = VISUAL_MAX_FACES) -> list[MeshPart]:
    """One MeshPart per material (parts under 4 vertices join the next one); decimated so that
    the total stays near ``max_faces`` triangles."""
    import trimesh

    faces = np.asarray(faces)
    face_material = np.zeros(len(faces), dtype=int) if face_material is None else np.asarray(face_material)
    rgba = np.array([[0.7, 0.7, 0.7, 1.0]]) if material_rgba is None else np.asarray(material_rgba)
    keep = min(1.0, max_faces / len(faces))
    parts, carry = [], np.zeros(0, dtype=int)
    for material in np.unique(face_material):
        selected = np.concatenate([carry, np.flatnonzero(face_material == material)])
        used, local = np.unique(faces[selected], return_inverse=True)
        if len(used) < 4:
            carry = selected
            continue
        carry = np.zeros(0, dtype=int)
        mesh = trimesh.Trimesh(np.asarray(vertices)[used], local.reshape(-1, 3), process=True)
        if keep < 1.0 and len(mesh.faces) > 200:
            mesh = mesh.simplify_quadric_decimation(face_count=max(100, int(len(mesh.faces) * keep)))
        if len(mesh.vertices) >= 4:
            colour = tuple(float(c) for c in np.clip(rgba[material], 0.0, 1.0))
            parts.append(MeshPart(f"visual_{len(parts)}", np.asarray(mesh.vertices), np.asarray(mesh.faces), colour))
    if not parts:
        raise ValueError("mesh has no visual part with at least 4 vertices")
    return parts


def _no_worse(candidate, reference) -> bool:
    """Whether hull check ``candidate`` is at least as good as ``reference`` on both the seat-top
    error and the seat overfill."""
    return (abs(candidate.seat_top_error or 0.0) <= abs(reference.seat_top_error or 0.0)
            and (candidate.seat_overfill_fraction or 0.0) <= (reference.seat_overfill_fraction or 0.0))


def _round_or_none(value: float | None, digits: int = 4) -> float | None:
    return None if value is None else round(float(value), digits)


def _rounded(values, digits: int = 4):
    return None if values is None else [round(float(v), digits) for v in values]


def build_item(item_id: str, category: str, mesh: CanonicalMesh, library_dir: str | Path,
               catalogue_seat_height: float | None = None, face_material=None, material_rgba=None) -> dict:
    """Surfaces, hulls, checks and files of one canonical mesh; returns its manifest record
    (without split, source and licence, which the caller adds)."""
    if category not in CATEGORIES:
        raise ValueError(f"unknown category {category!r} (expected one of {', '.join(CATEGORIES)})")
    library_dir = Path(library_dir)
    surfaces = estimate_surfaces(mesh.vertices, mesh.faces, category, catalogue_seat_height)
    obstacle = not CATEGORY_AFFORDANCES.get(category)
    cache_dir = library_dir / CACHE_DIR_NAME
    hulls = decompose(mesh.vertices, mesh.faces, cache_dir, OBSTACLE_COACD_PARAMS if obstacle else COACD_PARAMS)
    sit_xy = None if surfaces.sit_target is None else surfaces.sit_target[:2]
    hull_check = check_hulls(mesh.vertices, mesh.faces, hulls.hulls, surfaces.seat_height, sit_xy)
    settings, first_attempt = "obstacle" if obstacle else "seat", None
    if not obstacle and needs_refinement(hull_check):
        refined = decompose(mesh.vertices, mesh.faces, cache_dir, REFINED_COACD_PARAMS)
        refined_check = check_hulls(mesh.vertices, mesh.faces, refined.hulls, surfaces.seat_height, sit_xy)
        first_attempt = {**hull_check.as_dict(), "coacd_seconds": round(hulls.seconds, 2)}
        if _no_worse(refined_check, hull_check):
            hulls, hull_check, settings = refined, refined_check, "seat_refined"
    backrest = None if surfaces.seat_height is None else backrest_offset(mesh, surfaces.seat_height)
    visual_path = Path(ITEMS_DIR_NAME) / item_id / "visual.npz"
    parts = visual_parts(mesh.vertices, mesh.faces, face_material, material_rgba)
    save_visual(library_dir / visual_path, parts)
    lo, hi = mesh.bounds
    corners = [[hi[0] if k & 4 else lo[0], hi[1] if k & 2 else lo[1], hi[2] if k & 1 else lo[2]] for k in range(8)]
    return {
        "id": item_id, "category": category, "kind": "mesh",
        "dims": {"size_x": round(float(hi[0] - lo[0]), 4), "size_y": round(float(hi[1] - lo[1]), 4),
                 "size_z": round(float(hi[2] - lo[2]), 4)},
        "bounds": [_rounded(lo), _rounded(hi)],
        "seat_height": _round_or_none(surfaces.seat_height),
        "sit_target": _rounded(surfaces.sit_target), "lie_target": _rounded(surfaces.lie_target),
        "facing": [1.0, 0.0], "bbox_corners": [_rounded(c) for c in corners],
        "checks": {
            "catalogue_seat_height": _round_or_none(catalogue_seat_height),
            "raycast_seat_height": _round_or_none(surfaces.raycast_height),
            "seat_source": surfaces.source,
            "seat_disagreement_m": _round_or_none(surfaces.disagreement),
            "seat_disagreement_reported": surfaces.reported,
            "seat_patch_area_m2": round(surfaces.seat_patch_area, 4),
            "lying_patch_area_m2": round(surfaces.lying_patch_area, 4),
            "backrest_offset": _round_or_none(backrest, 3),
            "backrest_on_minus_x": None if backrest is None else bool(backrest < 0),
            "scale_anisotropy": round(mesh.anisotropy, 4),
            "mesh_faces": int(len(mesh.faces)), "visual_faces": int(sum(len(p.faces) for p in parts)),
            "coacd_settings": settings, "coacd_first_attempt": first_attempt,
            "coacd_seconds": round(hulls.seconds, 2), "coacd_cpu_seconds": _round_or_none(hulls.cpu_seconds, 2),
            **hull_check.as_dict()},
        "files": {"visual": visual_path.as_posix(), "hulls": f"{CACHE_DIR_NAME}/{hulls.key}.npz"},
    }


def import_sh3f(archive: str | Path, library_dir: str | Path, held_out: bool = False,
                log=print) -> list[dict]:
    """Records of the chairs, stools, sofas, beds and tables of a ``.sh3f`` library or of the
    Sweet Home 3D jar (see sh3f.classify); raises HeldOutError for a held-out library
    unless ``held_out``."""
    catalogue = sh3f.read_catalogue(archive)
    reserved = is_held_out(Path(archive).name, catalogue.name)
    if reserved and not held_out:
        raise HeldOutError(f"{Path(archive).name} ({catalogue.name}) is reserved for held-out "
                           "evaluation; pass held_out=True (--held-out) to import it")
    records = []
    for entry in catalogue.entries:
        category, reason = sh3f.classify(entry)
        if category is None:
            continue
        item_id = item_id_for(catalogue.name, entry.key)
        obj = sh3f.read_entry_mesh(entry)
        mesh = canonicalise(obj.vertices, obj.faces,
                            (entry.depth_cm / 100, entry.width_cm / 100, entry.height_cm / 100),
                            model_rotation=entry.model_rotation)
        seat_cm = sh3f.seat_elevation_cm(entry) if category != "table" else None
        record = build_item(item_id, category, mesh, library_dir, None if seat_cm is None else seat_cm / 100,
                            obj.face_material, obj.material_rgba)
        url = sh3f.source_url(entry)
        record.update({
            "split": split_for(item_id, held_out=reserved),
            "source": {"library": catalogue.name, "archive": Path(archive).name, "key": entry.key,
                       "name": entry.name, "sh3d_category": entry.sh3d_category, "url": url,
                       "classified_because": reason},
            "licence": entry.licence, "creator": entry.creator,
            "attribution": f'"{entry.name}" by {entry.creator or "unknown"}, {catalogue.name} library '
                           f"({entry.licence})" + (f", {url}" if url else "")})
        record["checks"]["classified_because"] = reason
        records.append(record)
        checks = record["checks"]
        log(f"{item_id:28s} {category:5s} {record['split']:8s} seat {record['seat_height']} "
            f"({checks['seat_source']}, catalogue {checks['catalogue_seat_height']}) "
            f"hulls {checks['hull_count']} coacd {checks['coacd_seconds']} s")
    return records


def import_mesh(path: str | Path, category: str, dims, library_dir: str | Path, front: str = "+x",
                up: str = "+z", seat_height: float | None = None, item_id: str | None = None,
                licence: str = "unknown", creator: str = "", add_to_manifest: bool = True) -> dict:
    """Import a plain OBJ / GLB / STL (any format trimesh reads) as a library item.

    ``dims`` = (size_x, size_y, size_z) in m in the object frame (front-to-back, side-to-side,
    height); ``front`` / ``up`` name the model axes that face forward and point up
    (Sweet Home 3D style models: ``front="+z", up="+y"``). ``seat_height`` (m) plays the role
    of the catalogue height. The item is split by its id (default ``user_<file stem>``) and,
    with ``add_to_manifest``, written to the manifest (replacing an item of the same id).
    """
    import trimesh

    path = Path(path)
    loaded = trimesh.load(str(path), force="mesh")
    item_id = item_id or f"user_{_slug(path.stem)}"
    mesh = canonicalise(loaded.vertices, loaded.faces, dims, front=front, up=up)
    record = build_item(item_id, category, mesh, library_dir, seat_height)
    record.update({"split": split_for(item_id), "licence": licence, "creator": creator,
                   "source": {"library": "user", "file": path.name, "front": front, "up": up},
                   "attribution": f"{path.name} by {creator or 'unknown'} ({licence})"})
    if add_to_manifest:
        manifest = read_manifest(library_dir)
        items = [item for item in manifest["items"] if item["id"] != item_id] + [record]
        write_manifest(library_dir, items, {k: v for k, v in manifest.items() if k not in ("items", "version")})
    return record

