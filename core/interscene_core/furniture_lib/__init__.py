"""A furniture library from real meshes (Sweet Home 3D catalogues) and procedural boxes.

Object frame of every item (as scene/furniture.py): origin on the floor at the footprint
centre, +z up, +x the facing direction (backrest on -x), metres. Importing this package
registers the ``lib`` asset prefix, so a scene file can say ``asset: lib:<item id>``; the
library is read from :func:`default_library_dir` (``data/furniture``) on first use. Build it
with ``python -m interscene_core.furniture_lib.prepare`` (see docs/furniture-library.md).
"""

from .importer import HeldOutError, import_mesh, import_sh3f, is_held_out
from .library import (ASSET_PREFIX, SPLITS, TEST_FRACTION, FurnitureLibrary, LibraryResolver,
                      default_library_dir, register_library, split_for)
from .mesh_geometry import MeshFurnitureGeometry, MeshPart, add_mesh_geoms

register_library()

__all__ = [
    "ASSET_PREFIX", "SPLITS", "TEST_FRACTION", "FurnitureLibrary", "HeldOutError", "LibraryResolver",
    "MeshFurnitureGeometry", "MeshPart", "add_mesh_geoms", "default_library_dir", "import_mesh",
    "import_sh3f", "is_held_out", "register_library", "split_for",
]
