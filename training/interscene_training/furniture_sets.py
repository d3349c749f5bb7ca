"""Which furniture a task trains or is evaluated on, from one comma-separated specification.

Entries (object frame of every item: origin on the floor at the footprint centre, +x its facing,
+z up, metres):

* ``procedural``: `count` box-built objects of the split, categories in turn, dimensions uniform in
  their valid ranges (`object_pool.sample_primitive_objects`): the default;
* ``library``: every item of the furniture library (``data/furniture``, built by
  ``python -m interscene_core.furniture_lib.prepare``) in the split and the categories, meshes
  and the library's procedural fill alike;
* ``lib:<item id>``: one library item, whatever its split (e.g. for held-out evaluation);
* ``<category>:<mesh file>``: a user's OBJ / GLB / STL in metres, +x its front, +z up, imported
  with its convex decomposition into ``data/furniture_user`` (cached by content);
* ``scene:<scene>/<object>``: one object of a scene (a bundled scene name or a scene file, then
  the object's name), with exactly the collision geometry the scene graph simulates: box parts
  for primitive assets, the library item's hulls for library assets. It lets a scene's failure be
  reproduced and measured in the training environment (its split is the scene's, not ours).

Several entries add up: ``procedural,library`` trains on both. Unknown items, categories or files
raise ValueError naming the entry.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from interscene_core.scene.furniture import CATEGORIES

from .object_pool import PoolObject, sample_primitive_objects

USER_LIBRARY_DIR = Path("data/furniture_user")


def _library(directory=None):
    from interscene_core.furniture_lib import FurnitureLibrary  # meshes only when asked for

    return FurnitureLibrary(directory)


def _library_object(library, item_id: str) -> PoolObject:
    item = library.item(item_id)
    return PoolObject(item["category"], dict(item.get("dims", {})), library.geometry(item_id))


def _mesh_file_object(category: str, path: Path) -> PoolObject:
    import trimesh

    from interscene_core.furniture_lib import import_mesh

    if not path.is_file():
        raise ValueError(f"furniture '{category}:{path}': no such mesh file")
    mesh = trimesh.load(str(path), force="mesh")
    size = np.asarray(mesh.bounds[1]) - np.asarray(mesh.bounds[0])
    USER_LIBRARY_DIR.mkdir(parents=True, exist_ok=True)
    record = import_mesh(path, category, tuple(float(v) for v in size), USER_LIBRARY_DIR)
    return _library_object(_library(USER_LIBRARY_DIR), record["id"])


def _scene_object(entry: str) -> PoolObject:
    from interscene_core.scene.format import load_scene, resolve_scene_file

    scene_name, sep, object_name = entry[len("scene:"):].rpartition("/")
    if not sep or not scene_name or not object_name:
        raise ValueError(f"furniture {entry!r}: expected 'scene:<scene>/<object>'")
    try:
        scene = load_scene(resolve_scene_file(scene_name))
    except KeyError as error:
        raise ValueError(f"furniture {entry!r}: {error.args[0]}") from None
    by_name = {obj.name: obj for obj in scene.objects}
    if object_name not in by_name:
        raise ValueError(f"furniture {entry!r}: scene {scene_name!r} has no object {object_name!r} "
                         f"(it has: {', '.join(sorted(by_name))})")
    return PoolObject(by_name[object_name].category, dict(by_name[object_name].dimensions),
                      scene.object_infos[object_name].geometry)


def furniture_objects(spec: str, categories: tuple[str, ...], count: int, split: str) -> list[PoolObject]:
    """The objects of `spec` (see the module docstring) for `categories` and `split`."""
    entries = [e.strip() for e in spec.split(",") if e.strip()] or ["procedural"]
    objects: list[PoolObject] = []
    library = None
    for entry in entries:
        if entry == "procedural":
            objects += sample_primitive_objects(categories, count, split)
        elif entry == "library":
            library = library or _library()
            ids = [i for c in categories for i in library.ids(c, split)]
            if not ids:
                raise ValueError(f"furniture 'library': no {'/'.join(categories)} items in the {split} "
                                 f"split of {library.library_dir}")
            objects += [_library_object(library, i) for i in ids]
        elif entry.startswith("lib:"):
            library = library or _library()
            objects.append(_library_object(library, entry[4:]))
        elif entry.startswith("scene:"):
            objects.append(_scene_object(entry))
        elif ":" in entry and entry.split(":", 1)[0] in CATEGORIES:
            category, path = entry.split(":", 1)
            objects.append(_mesh_file_object(category, Path(path)))
        else:
            raise ValueError(f"furniture entry {entry!r}: expected 'procedural', 'library', "
                             f"'lib:<item id>', '<category>:<mesh file>' or 'scene:<scene>/<object>' (categories: {', '.join(CATEGORIES)})")
    return objects
