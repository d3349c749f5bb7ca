"""Sweet Home 3D furniture catalogues (.sh3f libraries and the application jar) and OBJ reading.

A ``.sh3f`` file is a zip holding ``PluginFurnitureCatalog.properties`` and, per item,
``<lib>/<item>/<item>.obj`` (+ ``.mtl``, textures, licence files). The Sweet Home 3D jar is a
zip too; its catalogue is ``com/eteks/sweethome3d/io/DefaultFurnitureCatalog.properties``.

Catalogue semantics (checked on the BlendSwap and jar catalogues):

* ``width`` / ``depth`` / ``height`` (cm) are the extents the model's bounding box is scaled
  to, along the OBJ's x, z and y axes (OBJ files are Y-up; the front of a model faces +z).
* ``dropOnTopElevation`` is in cm above the floor (e.g. 42.1 for a 105 cm armchair): where an
  object dropped on the piece lands, i.e. the seat or mattress top for seats and beds.
  ``-1`` means "nothing can be dropped on it"; a missing value means the top (= height).
* ``modelRotation`` is a row-major 3x3 matrix applied to the OBJ vertices before scaling.
* ``license`` / ``creator`` per item, falling back to the catalogue-wide ``license``.

:func:`classify` maps an entry to this project's categories (see docs/furniture-library.md).
"""

from __future__ import annotations

import re
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

PLUGIN_PROPERTIES = "PluginFurnitureCatalog.properties"
JAR_PROPERTIES = "com/eteks/sweethome3d/io/DefaultFurnitureCatalog.properties"
NO_DROP_ON_TOP = -1.0


def parse_properties(text: str) -> dict[str, str]:
    """Parse a Java ``.properties`` text (continuation lines, ``\\uXXXX`` and ``\\x`` escapes,
    ``=``, ``:`` or whitespace separators, ``#`` / ``!`` comments) into a dict."""
    logical, pending = [], ""
    for raw in text.splitlines():
        line = pending + raw.lstrip() if pending else raw.lstrip()
        trailing = len(line) - len(line.rstrip("\\"))
        if trailing % 2 == 1:
            pending = line[:-1]
            continue
        pending = ""
        if line and line[0] not in "#!":
            logical.append(line)
    if pending:
        logical.append(pending)
    result = {}
    for line in logical:
        key, value = _split_key_value(line)
        result[_unescape(key)] = _unescape(value)
    return result


def _split_key_value(line: str) -> tuple[str, str]:
    index = 0
    while index < len(line):
        char = line[index]
        if char == "\\":
            index += 2
            continue
        if char in "=: \t\f":
            break
        index += 1
    key, rest = line[:index], line[index:].lstrip(" \t\f")
    if rest[:1] in ("=", ":"):
        rest = rest[1:].lstrip(" \t\f")
    return key, rest


_ESCAPE = re.compile(r"\\(u[0-9a-fA-F]{4}|.)")
_SIMPLE_ESCAPES = {"t": "\t", "n": "\n", "r": "\r", "f": "\f"}


def _unescape(text: str) -> str:
    def replace(match: re.Match) -> str:
        code = match.group(1)
        if code[0] == "u" and len(code) == 5:
            return chr(int(code[1:], 16))
        return _SIMPLE_ESCAPES.get(code, code)
    return _ESCAPE.sub(replace, text)


@dataclass(frozen=True)
class CatalogueEntry:
    """One catalogue item. Lengths in cm as in the catalogue; ``model`` is the path inside the zip."""

    archive: str
    library: str
    key: str
    name: str
    sh3d_category: str
    tags: tuple[str, ...]
    model: str
    width_cm: float
    depth_cm: float
    height_cm: float
    drop_on_top_cm: float | None
    model_rotation: tuple[float, ...] | None
    creator: str
    licence: str
    extra: dict = field(default_factory=dict, compare=False, repr=False)

    @property
    def model_dir(self) -> str:
        return self.model.rsplit("/", 1)[0]


@dataclass(frozen=True)
class Catalogue:
    """A parsed catalogue: its id, name, licence and entries (in catalogue order)."""

    archive: str
    catalogue_id: str
    name: str
    licence: str
    entries: tuple[CatalogueEntry, ...]


def _optional_float(value: str | None) -> float | None:
    return None if value is None or value.strip() == "" else float(value)


def read_catalogue(archive: str | Path) -> Catalogue:
    """Read the catalogue of a ``.sh3f`` library or of the Sweet Home 3D jar."""
    archive = str(archive)
    with zipfile.ZipFile(archive) as zf:
        names = set(zf.namelist())
        inner = PLUGIN_PROPERTIES if PLUGIN_PROPERTIES in names else JAR_PROPERTIES
        if inner not in names:
            raise ValueError(f"{archive}: no {PLUGIN_PROPERTIES} or {JAR_PROPERTIES} inside")
        props = parse_properties(zf.read(inner).decode("iso-8859-1"))
    library = props.get("name", Path(archive).stem)
    default_licence = props.get("license", "")
    indices = sorted(int(k.split("#", 1)[1]) for k in props if re.fullmatch(r"id#\d+", k))
    entries = []
    for i in indices:
        def get(key: str, default: str | None = None) -> str | None:
            return props.get(f"{key}#{i}", default)
        model = get("model")
        if model is None or not model.lower().endswith(".obj"):
            continue
        rotation = get("modelRotation")
        entries.append(CatalogueEntry(
            archive=archive, library=library, key=get("id"), name=get("name", ""),
            sh3d_category=get("category", ""),
            tags=tuple(t.strip() for t in get("tags", "").split(",") if t.strip()),
            model=model.lstrip("/"), width_cm=float(get("width")), depth_cm=float(get("depth")),
            height_cm=float(get("height")), drop_on_top_cm=_optional_float(get("dropOnTopElevation")),
            model_rotation=tuple(float(v) for v in rotation.split()) if rotation else None,
            creator=get("creator", ""), licence=get("license", default_licence),
            extra={k.split("#", 1)[0]: v for k, v in props.items() if k.endswith(f"#{i}")}))
    return Catalogue(archive, props.get("id", ""), library, default_licence, tuple(entries))


def seat_elevation_cm(entry: CatalogueEntry) -> float | None:
    """Catalogue seat / mattress height (cm): dropOnTopElevation, the top if absent, None if -1."""
    if entry.drop_on_top_cm is None:
        return entry.height_cm
    if entry.drop_on_top_cm < 0:
        return None
    return entry.drop_on_top_cm


def source_url(entry: CatalogueEntry) -> str | None:
    """The Blend Swap page named in the item's licence file, if there is one."""
    with zipfile.ZipFile(entry.archive) as zf:
        for name in zf.namelist():
            if name.startswith(entry.model_dir + "/") and "licen" in name.lower():
                match = re.search(r"blendswap\.com/blends?/view/\d+", zf.read(name).decode("latin-1"))
                if match:
                    return "https://www." + match.group(0)
    return None


@dataclass(frozen=True)
class ObjMesh:
    """Triangles of an OBJ file in its own axes and units. ``face_material`` (M,) indexes
    ``material_rgba`` (K, 4); only vertices used by a face are kept."""

    vertices: np.ndarray
    faces: np.ndarray
    face_material: np.ndarray
    material_names: tuple[str, ...]
    material_rgba: np.ndarray


def parse_mtl(text: str) -> tuple[dict[str, list[float]], dict[str, str]]:
    """Per material name: diffuse colour (``Kd``) with opacity (``d``, or ``1 - Tr``) as rgba,
    and the diffuse texture file (``map_Kd``) where there is one."""
    colours: dict[str, list[float]] = {}
    textures: dict[str, str] = {}
    current = None
    for line in text.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "newmtl":
            current = " ".join(parts[1:])
            colours[current] = [0.7, 0.7, 0.7, 1.0]
        elif current is None:
            continue
        elif parts[0] == "Kd" and len(parts) >= 4:
            colours[current][:3] = [float(v) for v in parts[1:4]]
        elif parts[0] == "d" and len(parts) >= 2:
            colours[current][3] = float(parts[1])
        elif parts[0] == "Tr" and len(parts) >= 2:
            colours[current][3] = 1.0 - float(parts[1])
        elif parts[0] == "map_Kd" and len(parts) >= 2:
            textures[current] = parts[-1]
    return colours, textures


def mean_texture_rgb(data: bytes) -> np.ndarray | None:
    """Mean colour (3,) in [0, 1] of an image file's bytes; None if it cannot be read."""
    import io

    from PIL import Image, UnidentifiedImageError
    try:
        with Image.open(io.BytesIO(data)) as image:
            pixels = np.asarray(image.convert("RGB").resize((32, 32)), dtype=float)
    except (UnidentifiedImageError, OSError):
        return None
    return pixels.reshape(-1, 3).mean(axis=0) / 255.0


def parse_obj(text: str, materials: dict[str, tuple[float, float, float, float]] | None = None) -> ObjMesh:
    """Vertices and triangulated faces (polygons fanned) of an OBJ text; negative indices allowed."""
    vertices, faces, face_material, names = [], [], [], ["default"]
    current = 0
    for line in text.splitlines():
        if line.startswith("v "):
            vertices.append([float(v) for v in line.split()[1:4]])
        elif line.startswith("f "):
            idx = [int(token.split("/", 1)[0]) for token in line.split()[1:]]
            idx = [i - 1 if i > 0 else len(vertices) + i for i in idx]
            for k in range(1, len(idx) - 1):
                faces.append((idx[0], idx[k], idx[k + 1]))
                face_material.append(current)
        elif line.startswith("usemtl"):
            name = line[6:].strip()
            if name not in names:
                names.append(name)
            current = names.index(name)
    if not faces:
        raise ValueError("OBJ has no faces")
    verts, tris = np.asarray(vertices, dtype=float), np.asarray(faces, dtype=np.int64)
    used = np.unique(tris)
    remap = np.full(len(verts), -1, dtype=np.int64)
    remap[used] = np.arange(len(used))
    materials = materials or {}
    rgba = np.array([materials.get(n, (0.7, 0.7, 0.7, 1.0)) for n in names], dtype=float)
    return ObjMesh(verts[used], remap[tris], np.asarray(face_material, dtype=np.int64), tuple(names), rgba)


def read_entry_mesh(entry: CatalogueEntry) -> ObjMesh:
    """The OBJ of ``entry`` (its own axes and units) with material colours: ``Kd`` times the
    mean colour of the material's texture, which the visual meshes use instead of the texture."""
    with zipfile.ZipFile(entry.archive) as zf:
        names = set(zf.namelist())
        text = zf.read(entry.model).decode("latin-1")
        materials: dict = {}
        for match in re.finditer(r"^mtllib\s+(.+)$", text, flags=re.MULTILINE):
            path = f"{entry.model_dir}/{match.group(1).strip()}"
            if path not in names:
                continue
            colours, textures = parse_mtl(zf.read(path).decode("latin-1"))
            for material, texture in textures.items():
                texture_path = f"{entry.model_dir}/{texture}"
                mean = mean_texture_rgb(zf.read(texture_path)) if texture_path in names else None
                if mean is not None:
                    colours[material][:3] = list(np.multiply(colours[material][:3], mean))
            materials.update({name: tuple(rgba) for name, rgba in colours.items()})
    return parse_obj(text, materials)


# Classification ------------------------------------------------------------------------------------

EXCLUDED_WORDS = ("bunk", "loft", "crib", "baby", "wheelchair", "deck chair", "relax", "lounge",
                  "abdominal", "rocking", "swing", "hut", "horse")
"""Name fragments of seats and beds we do not use: bunk / loft beds (an upper deck over the
lying surface), baby furniture, wheelchairs, reclined loungers, fitness benches, toys."""

ARMCHAIR_SOFA_MIN_WIDTH_CM = 70.0
"""Armchairs at least this wide are one-seat sofas; narrower ones are chairs with arms."""
BACKLESS_MAX_RISE_CM = 10.0
"""A chair rising less than this above its seat has no backrest: it is a stool."""
MIN_SEAT_CM, MAX_SEAT_CM = 25.0, 90.0
MIN_TABLE_HEIGHT_CM, MIN_TABLE_SIDE_CM = 35.0, 30.0


def classify(entry: CatalogueEntry) -> tuple[str | None, str]:
    """(category or None, reason): chair, stool, sofa, bed, table, or None when not used."""
    name = entry.name.lower()
    tags = {t.lower() for t in entry.tags}
    words = set(re.findall(r"[a-z]+", name))
    if any(w in name for w in EXCLUDED_WORDS):
        return None, "excluded kind (" + ", ".join(w for w in EXCLUDED_WORDS if w in name) + ")"
    seat = seat_elevation_cm(entry)
    rise = entry.height_cm - seat if seat is not None else None
    category, reason = None, "not furniture we use"
    if "bed" in words and "bedside" not in name:
        category, reason = "bed", "name says bed"
    elif words & {"sofa", "couch", "settee"} or "sofa" in tags or "couch" in tags:
        category, reason = "sofa", "name or tags say sofa / couch"
    elif "armchair" in words:
        wide = entry.width_cm >= ARMCHAIR_SOFA_MIN_WIDTH_CM
        category = "sofa" if wide else "chair"
        reason = f"armchair {'>=' if wide else '<'} {ARMCHAIR_SOFA_MIN_WIDTH_CM:g} cm wide"
    elif words & {"stool", "bench"}:
        category, reason = "stool", "name says stool / bench"
    elif words & {"chair", "seat"}:
        category, reason = "chair", "name says chair / seat"
        if rise is not None and rise < BACKLESS_MAX_RISE_CM:
            category, reason = "stool", f"chair with < {BACKLESS_MAX_RISE_CM:g} cm above its seat (no backrest)"
    elif words & {"table", "desk"} and not words & {"fan", "bat", "tennis", "football", "pool"}:
        if entry.height_cm >= MIN_TABLE_HEIGHT_CM and min(entry.width_cm, entry.depth_cm) >= MIN_TABLE_SIDE_CM:
            return "table", "name says table / desk"
        return None, "too small for a table"
    if category in ("chair", "stool", "sofa", "bed"):
        if seat is None or not MIN_SEAT_CM <= seat <= MAX_SEAT_CM:
            return None, f"seat elevation {seat} cm outside [{MIN_SEAT_CM:g}, {MAX_SEAT_CM:g}]"
    return category, reason
