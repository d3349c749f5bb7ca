"""Convex collision hulls of a furniture mesh (CoACD), cached on disk by a hash of the mesh.

MuJoCo collides convex shapes only, so each item's object-frame mesh (metres) is decomposed
with CoACD into at most ``max_convex_hull`` convex pieces. The result is cached under
``<cache_dir>/<key>.npz`` where ``key`` hashes the vertices (rounded to 10 um), the faces, the
CoACD parameters and version, so re-running the preparation costs nothing and a changed mesh
or setting recomputes.

:func:`check_hulls` compares the hulls with the visual mesh by the same vertical ray casts as
surfaces.py: the hull top at the sit target against the seat height, and the fractions of the
footprint where the hulls stick out above the mesh (overfill) or sink below it (underfill).
"""

from __future__ import annotations

import hashlib
import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .surfaces import RAY_SPACING, SURFACE_TOLERANCE, cast_down, grid_points

COACD_PARAMS = {
    "threshold": 0.08, "max_convex_hull": 16, "preprocess_mode": "auto",
    "preprocess_resolution": 40, "resolution": 1000, "mcts_iterations": 60,
    "decimate": True, "max_ch_vertex": 64, "seed": 0,
}
"""CoACD settings for seats and beds: concavity threshold 0.08, <= 16 hulls of <= 64 vertices."""
OBSTACLE_COACD_PARAMS = {**COACD_PARAMS, "threshold": 0.1, "max_convex_hull": 8,
                         "preprocess_resolution": 30, "mcts_iterations": 30, "resolution": 500}
"""Cheaper settings for obstacles (tables): nobody sits on them, a coarser shape will do."""
REFINED_COACD_PARAMS = {**COACD_PARAMS, "threshold": 0.04, "max_convex_hull": 32, "preprocess_resolution": 60}
"""Finer settings, tried when the first hulls fail :func:`needs_refinement` (up to ~4x slower)."""
REFINE_SEAT_TOP_ERROR = 0.03
REFINE_SEAT_OVERFILL = 0.4
HULL_TOLERANCE = 0.03
"""Height difference (m) beyond which a hull counts as sticking out above / sinking below."""


@dataclass(frozen=True, eq=False)
class ConvexHulls:
    """Convex pieces in the object frame (m): ``hulls`` is a tuple of (vertices (N, 3),
    faces (M, 3)). ``seconds`` / ``cpu_seconds`` are the CoACD wall and process CPU times when
    it ran (kept in the cache file, so they are the same on a cache hit)."""

    hulls: tuple[tuple[np.ndarray, np.ndarray], ...]
    key: str
    seconds: float
    cpu_seconds: float | None
    from_cache: bool


def coacd_version() -> str:
    from importlib.metadata import version
    return version("coacd")


def mesh_key(vertices, faces, params: dict | None = None) -> str:
    """Hex digest identifying a mesh and the CoACD settings (and version) used on it."""
    params = COACD_PARAMS if params is None else params
    digest = hashlib.sha256()
    digest.update(np.round(np.asarray(vertices, dtype=float), 5).astype("<f8").tobytes())
    digest.update(np.asarray(faces, dtype="<i8").tobytes())
    digest.update(json.dumps({"coacd": coacd_version(), **params}, sort_keys=True).encode())
    return digest.hexdigest()[:32]


def _load(path: Path, key: str) -> ConvexHulls:
    with np.load(path) as data:
        count = int(data["count"])
        hulls = tuple((data[f"v{i}"], data[f"f{i}"]) for i in range(count))
        cpu = float(data["cpu_seconds"]) if "cpu_seconds" in data else None
        return ConvexHulls(hulls, key, float(data["seconds"]), cpu, True)


def decompose(vertices, faces, cache_dir: str | Path, params: dict | None = None) -> ConvexHulls:
    """Convex decomposition of an object-frame mesh, from the cache when present."""
    params = COACD_PARAMS if params is None else params
    key = mesh_key(vertices, faces, params)
    path = Path(cache_dir) / f"{key}.npz"
    if path.is_file():
        return _load(path, key)
    import coacd
    coacd.set_log_level("error")
    start, start_cpu = time.perf_counter(), time.process_time()
    parts = coacd.run_coacd(coacd.Mesh(np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)),
                            **params)
    seconds, cpu_seconds = time.perf_counter() - start, time.process_time() - start_cpu
    hulls = tuple((np.asarray(v, dtype=float), np.asarray(f, dtype=np.int64)) for v, f in parts)
    if not hulls:
        raise RuntimeError("CoACD returned no convex hulls")
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"v{i}": v for i, (v, _) in enumerate(hulls)} | {f"f{i}": f for i, (_, f) in enumerate(hulls)}
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, count=len(hulls), seconds=seconds, cpu_seconds=cpu_seconds, **arrays)
    tmp.replace(path)
    return ConvexHulls(hulls, key, seconds, cpu_seconds, False)


def merged(hulls) -> tuple[np.ndarray, np.ndarray]:
    """All hulls as one triangle soup (vertices, faces)."""
    vertices, faces, offset = [], [], 0
    for v, f in hulls:
        vertices.append(v)
        faces.append(f + offset)
        offset += len(v)
    return np.vstack(vertices), np.vstack(faces)


@dataclass(frozen=True)
class HullCheck:
    """Hulls against the visual mesh (m, fractions of the ray grid over the footprint)."""

    hull_count: int
    seat_top_error: float | None
    overfill_fraction: float
    underfill_fraction: float
    seat_overfill_fraction: float | None

    def as_dict(self) -> dict:
        rounded = lambda value: None if value is None else round(value, 4)  # noqa: E731
        return {"hull_count": self.hull_count, "seat_top_error_m": rounded(self.seat_top_error),
                "overfill_fraction": rounded(self.overfill_fraction),
                "underfill_fraction": rounded(self.underfill_fraction),
                "seat_overfill_fraction": rounded(self.seat_overfill_fraction)}


def needs_refinement(check: "HullCheck") -> bool:
    """Whether hulls sit more than REFINE_SEAT_TOP_ERROR (m) off the seat at the sit target or
    stick out above more than REFINE_SEAT_OVERFILL of the seat surface. (CoACD's concavity
    threshold is relative to the object's size, so big sofas and beds get the coarsest hulls.)"""
    return (check.seat_top_error is not None and abs(check.seat_top_error) > REFINE_SEAT_TOP_ERROR) or \
        (check.seat_overfill_fraction is not None and check.seat_overfill_fraction > REFINE_SEAT_OVERFILL)


def check_hulls(vertices, faces, hulls, seat_height: float | None = None,
                sit_xy=None, spacing: float = RAY_SPACING) -> HullCheck:
    """Compare first-hit heights of vertical rays on the mesh and on the hulls.

    ``seat_top_error`` = hull top - ``seat_height`` at ``sit_xy`` (None if either is None or
    the hulls are missed there); ``seat_overfill_fraction`` is the overfill among the rays
    whose mesh hit lies on the seat surface (within 2.5 cm of ``seat_height``).
    """
    v = np.asarray(vertices, dtype=float)
    hv, hf = merged(hulls)
    bounds = np.vstack([np.minimum(v.min(axis=0), hv.min(axis=0)), np.maximum(v.max(axis=0), hv.max(axis=0))])
    xy, top = grid_points(bounds, spacing), bounds[1, 2] + 0.1
    mesh_hits, hull_hits = cast_down(v, faces, xy, top, spacing), cast_down(hv, hf, xy, top, spacing)
    mesh_z, hull_z = np.nan_to_num(mesh_hits.z, nan=0.0), np.nan_to_num(hull_hits.z, nan=0.0)
    overfill = float(np.mean(hull_z > mesh_z + HULL_TOLERANCE))
    underfill = float(np.mean(hull_z < mesh_z - HULL_TOLERANCE))
    seat_error, seat_overfill = None, None
    if seat_height is not None:
        on_seat = np.abs(mesh_hits.z - seat_height) <= SURFACE_TOLERANCE
        if on_seat.any():
            seat_overfill = float(np.mean(hull_z[on_seat] > mesh_z[on_seat] + HULL_TOLERANCE))
    if seat_height is not None and sit_xy is not None:
        at_seat = cast_down(hv, hf, np.asarray([sit_xy], dtype=float), top, spacing).z[0]
        seat_error = None if np.isnan(at_seat) else float(at_seat - seat_height)
    return HullCheck(len(hulls), seat_error, overfill, underfill, seat_overfill)
