"""The furniture library on disk: manifest, train / test split, and the ``lib`` asset resolver.

Layout of the library directory (``data/furniture`` by default, see :func:`default_library_dir`)::

    manifest.json            every item: id, category, split, source, licence, dims, seat height,
                             targets, check results, file names (paths relative to this directory)
    items/<id>/visual.npz    visual meshes of a mesh item (object frame, m; one per colour)
    cache/<key>.npz          CoACD hulls, keyed by a hash of the mesh and the CoACD settings

Object frame of every item: origin on the floor at the footprint centre, +z up, +x the facing
direction, metres (as scene/furniture.py). ``dims`` are the bounding-box extents ``size_x``
(front to back), ``size_y`` (side to side), ``size_z`` (height).

Split: an item is in "test" when the first 8 hex digits of sha256(id), read as a fraction of
2^32, are below TEST_FRACTION, else "train"; items from the held-out libraries are
"held_out". The split depends on the id alone, so it is the same on every run and machine.

A scene file names an item as ``asset: lib:<item id>``; importing this package registers the
``lib`` prefix (:func:`register_library`).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Mapping

import numpy as np

from ..scene.furniture import CATEGORIES, DimensionSpec, FurnitureGeometry, register_asset_resolver
from .mesh_geometry import MeshFurnitureGeometry, MeshPart
from .procedural import build_procedural

MANIFEST_NAME = "manifest.json"
MANIFEST_VERSION = 2
"""2: a bed's sit target is BED_SIT_INSET behind its foot end (1: over the mattress middle). A
library prepared under another version is refused (`read_manifest`) until `prepare` runs again."""
TEST_FRACTION = 0.25
"""Share of the train / test items that go to test (the paper: 10 of 40 per category)."""
SPLITS = ("train", "test", "held_out")
ASSET_PREFIX = "lib"


def split_for(item_id: str, held_out: bool = False) -> str:
    """The fixed split of ``item_id``: "held_out" for held-out sources, else by hash of the id."""
    if held_out:
        return "held_out"
    fraction = int(hashlib.sha256(item_id.encode()).hexdigest()[:8], 16) / 2**32
    return "test" if fraction < TEST_FRACTION else "train"


def default_library_dir() -> Path:
    """``$INTERSCENE_FURNITURE_DIR``, else ``$INTERSCENE_ROOT/data/furniture``, else
    ``data/furniture`` in the repository this package lives in."""
    if os.environ.get("INTERSCENE_FURNITURE_DIR"):
        return Path(os.environ["INTERSCENE_FURNITURE_DIR"])
    if os.environ.get("INTERSCENE_ROOT"):
        return Path(os.environ["INTERSCENE_ROOT"]) / "data" / "furniture"
    return Path(__file__).resolve().parents[3] / "data" / "furniture"


def read_manifest(library_dir: str | Path, check_version: bool = True) -> dict:
    """The manifest of ``library_dir``; an empty one when there is none yet. ValueError when it
    was written under another MANIFEST_VERSION, unless ``check_version`` is False."""
    path = Path(library_dir) / MANIFEST_NAME
    if not path.is_file():
        return {"version": MANIFEST_VERSION, "items": []}
    manifest = json.loads(path.read_text(encoding="utf-8"))
    if check_version and manifest.get("version") != MANIFEST_VERSION:
        raise ValueError(f"furniture library {path}: manifest version {manifest.get('version')!r}, this "
                         f"code reads version {MANIFEST_VERSION} (what changed: library.MANIFEST_VERSION); "
                         f"prepare it again: python -m interscene_core.furniture_lib.prepare --data-dir <data dir>")
    return manifest


def write_manifest(library_dir: str | Path, items: list[dict], extra: Mapping | None = None) -> Path:
    """Write ``items`` (sorted by category then id) to ``<library_dir>/manifest.json``."""
    ids = [item["id"] for item in items]
    duplicates = sorted({i for i in ids if ids.count(i) > 1})
    if duplicates:
        raise ValueError(f"duplicate item ids: {', '.join(duplicates)}")
    manifest = {"version": MANIFEST_VERSION,
                "frame": "object frame: origin on the floor at the footprint centre, +z up, "
                         "+x = facing direction, metres",
                "split_rule": f"test if int(sha256(id)[:8], 16) / 2**32 < {TEST_FRACTION}, else train; "
                              "held-out libraries: held_out",
                **(extra or {}),
                "items": sorted(items, key=lambda item: (item["category"], item["id"]))}
    path = Path(library_dir) / MANIFEST_NAME
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(manifest, indent=1, sort_keys=False) + "\n", encoding="utf-8")
    tmp.replace(path)
    return path


def save_visual(path: Path, parts: list[MeshPart]) -> None:
    """Store visual meshes (object frame, m) as ``v<i>``, ``f<i>``, ``rgba`` (K, 4), ``names``."""
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {f"v{i}": p.vertices.astype(np.float32) for i, p in enumerate(parts)}
    arrays |= {f"f{i}": p.faces.astype(np.int32) for i, p in enumerate(parts)}
    np.savez_compressed(path, rgba=np.array([p.rgba for p in parts]), names=np.array([p.name for p in parts]),
                        **arrays)


def load_visual(path: Path) -> tuple[MeshPart, ...]:
    with np.load(path) as data:
        return tuple(MeshPart(str(name), data[f"v{i}"].astype(float), data[f"f{i}"].astype(np.int64),
                              tuple(float(c) for c in data["rgba"][i]))
                     for i, name in enumerate(data["names"]))


def load_hulls(path: Path) -> tuple[MeshPart, ...]:
    with np.load(path) as data:
        return tuple(MeshPart(f"hull_{i}", data[f"v{i}"], data[f"f{i}"]) for i in range(int(data["count"])))


class FurnitureLibrary:
    """Read access to a prepared library directory (manifest plus mesh files)."""

    def __init__(self, library_dir: str | Path | None = None):
        self.library_dir = Path(library_dir) if library_dir is not None else default_library_dir()
        self._items = {item["id"]: item for item in read_manifest(self.library_dir)["items"]}
        self._geometries: dict[str, FurnitureGeometry] = {}

    @property
    def items(self) -> Mapping[str, dict]:
        return self._items

    def ids(self, category: str | None = None, split: str | None = None) -> list[str]:
        """Item ids, optionally of one category and / or split, sorted."""
        return sorted(i for i, item in self._items.items()
                      if (category is None or item["category"] == category)
                      and (split is None or item["split"] == split))

    def item(self, item_id: str) -> dict:
        if item_id not in self._items:
            if not self._items:
                raise ValueError(f"no library item {item_id!r}: {self.library_dir / MANIFEST_NAME} has no items "
                                 "(build it with python -m interscene_core.furniture_lib.prepare)")
            raise ValueError(f"no library item {item_id!r} in {self.library_dir / MANIFEST_NAME} "
                             f"({len(self._items)} items, e.g. {', '.join(self.ids()[:8])})")
        return self._items[item_id]

    def geometry(self, item_id: str) -> FurnitureGeometry:
        """The object-frame geometry of an item (boxes for procedural items, meshes otherwise);
        loaded once, then kept in memory."""
        if item_id not in self._geometries:
            self._geometries[item_id] = self._load_geometry(self.item(item_id))
        return self._geometries[item_id]

    def _load_geometry(self, item: dict) -> FurnitureGeometry:
        if item["kind"] == "procedural":
            return build_procedural(item["category"], item["procedural"])
        files = item["files"]
        target = lambda key: None if item.get(key) is None else tuple(item[key])  # noqa: E731
        return MeshFurnitureGeometry(
            parts=(), seat_height=item["seat_height"], sit_target=target("sit_target"),
            lie_target=target("lie_target"), visual=load_visual(self.library_dir / files["visual"]),
            hulls=load_hulls(self.library_dir / files["hulls"]),
            bounds=np.array(item["bounds"], dtype=float), item_id=item["id"])


class LibraryResolver:
    """The ``lib`` asset: ``lib:<item id>`` builds that library item (its dimensions are fixed,
    so it accepts no ``dimensions`` keys)."""

    def __init__(self, library_dir: str | Path | None = None):
        self._library_dir = library_dir
        self._library: FurnitureLibrary | None = None

    @property
    def library(self) -> FurnitureLibrary:
        if self._library is None:
            self._library = FurnitureLibrary(self._library_dir)
        return self._library

    def dimension_specs(self, category: str) -> Mapping[str, DimensionSpec]:
        if category not in CATEGORIES:
            raise ValueError(f"the furniture library has no category {category!r}")
        return {}

    def build(self, category: str, asset_id: str | None,
              dimensions: Mapping[str, float]) -> FurnitureGeometry:
        if not asset_id:
            raise ValueError(f"the '{ASSET_PREFIX}' asset needs an item id: '{ASSET_PREFIX}:<item id>'")
        item = self.library.item(asset_id)
        if item["category"] != category:
            raise ValueError(f"library item {asset_id!r} is a {item['category']}, not a {category}")
        return self.library.geometry(asset_id)


def register_library(library_dir: str | Path | None = None) -> LibraryResolver:
    """(Re-)register the ``lib`` prefix for the library at ``library_dir`` (default: the
    default library directory, read on first use)."""
    resolver = LibraryResolver(library_dir)
    register_asset_resolver(ASSET_PREFIX, resolver, replace=True)
    return resolver
