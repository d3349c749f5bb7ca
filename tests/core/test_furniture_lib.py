"""Furniture library: catalogue parsing, canonical frame, ray-cast seats, split, held-out rule,
procedural fill, and the ``lib`` asset in a compiled scene. Everything runs on a tiny
synthetic .sh3f built here, so the Debian packages are not needed."""

import io
import json
import os
import subprocess
import sys
import zipfile

import mujoco
import numpy as np
import pytest
import trimesh
from PIL import Image

from interscene_core.furniture_lib import (FurnitureLibrary, HeldOutError, MeshFurnitureGeometry,
                                           add_mesh_geoms, import_mesh, import_sh3f, register_library,
                                           split_for)
from interscene_core.furniture_lib import collision
from interscene_core.furniture_lib.canonicalise import backrest_offset, canonicalise, model_to_object_rotation
from interscene_core.furniture_lib.library import read_manifest, write_manifest
from interscene_core.furniture_lib.prepare import MIN_COUNTS, fill_procedural
from interscene_core.furniture_lib.procedural import build_procedural, procedural_record
from interscene_core.furniture_lib.sh3f import (classify, parse_obj, parse_properties, read_catalogue,
                                                read_entry_mesh)
from interscene_core.furniture_lib.surfaces import RAY_SPACING, estimate_surfaces
from interscene_core.scene import SIT_TARGET_HEIGHT, SceneError, compile_scene, parse_scene
from interscene_core.scene.furniture import BED_SIT_INSET, build_bed

# A chair in Sweet Home 3D model axes (cm, Y-up, front towards +z): seat top at y = 45,
# backrest 3 cm thick standing on the rear (-z) edge up to y = 90, four legs.
CHAIR_BOXES_CM = [
    ((-20, 40, -20), (20, 45, 20)),                                    # seat
    ((-20, 45, -20), (20, 90, -17)),                                   # backrest
    ((-20, 0, -20), (-17, 40, -17)), ((17, 0, -20), (20, 40, -17)),    # rear legs
    ((-20, 0, 17), (-17, 40, 20)), ((17, 0, 17), (20, 40, 20)),        # front legs
]
CATALOGUE_WIDTH, CATALOGUE_DEPTH, CATALOGUE_HEIGHT, CATALOGUE_SEAT = 50.0, 44.0, 90.0, 45.0


def boxes_obj(boxes, material="wood") -> str:
    """OBJ text (quads) of axis-aligned boxes given as (min corner, max corner)."""
    lines, base = ["mtllib chair.mtl", f"usemtl {material}"], 0
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    for lo, hi in boxes:
        for k in range(8):
            corner = [hi[a] if k >> (2 - a) & 1 else lo[a] for a in range(3)]
            lines.append("v " + " ".join(f"{c:g}" for c in corner))
        lines += ["f " + " ".join(str(base + i + 1) for i in quad) for quad in quads]
        base += 8
    return "\n".join(lines) + "\n"


def write_sh3f(path, library_name: str, drop: float = CATALOGUE_SEAT) -> None:
    properties = f"""# synthetic catalogue
id=Test#{library_name}
name={library_name}
license=CC0 test licence
id#1={library_name}#testChair
name#1=Test chair
category#1=Living room
tags#1=Test, Seat
model#1=/lib/testChair/chair.obj
width#1={CATALOGUE_WIDTH}
depth#1={CATALOGUE_DEPTH}
height#1={CATALOGUE_HEIGHT}
dropOnTopElevation#1={drop}
creator#1=Ana \\u00c9tienne
id#2={library_name}#lamp
name#2=Lamp
model#2=/lib/lamp/lamp.obj
width#2=20
depth#2=20
height#2=40
dropOnTopElevation#2=-1
"""
    with zipfile.ZipFile(path, "w") as zf:
        zf.writestr("PluginFurnitureCatalog.properties", properties.encode("iso-8859-1"))
        zf.writestr("lib/testChair/chair.obj", boxes_obj(CHAIR_BOXES_CM))
        zf.writestr("lib/testChair/chair.mtl", "newmtl wood\nKd 0.5 1.0 1.0\nmap_Kd wood.png\n")
        texture = io.BytesIO()
        Image.new("RGB", (4, 4), (255, 102, 51)).save(texture, format="PNG")
        zf.writestr("lib/testChair/wood.png", texture.getvalue())
        zf.writestr("lib/lamp/lamp.obj", boxes_obj([((-10, 0, -10), (10, 40, 10))]))


@pytest.fixture(scope="module", autouse=True)
def quick_coacd():
    """Cheaper CoACD settings for the few-box test meshes (the library keeps its own)."""
    with pytest.MonkeyPatch.context() as patch:
        for key, value in {"preprocess_resolution": 20, "mcts_iterations": 20, "resolution": 300,
                           "mcts_nodes": 8, "max_convex_hull": 8}.items():
            patch.setitem(collision.COACD_PARAMS, key, value)
            patch.setitem(collision.REFINED_COACD_PARAMS, key, value)
        yield


@pytest.fixture(scope="module")
def library_dir(tmp_path_factory, quick_coacd):
    """A library with the synthetic chair imported (CoACD runs once; later imports hit the cache)."""
    root = tmp_path_factory.mktemp("furniture")
    write_sh3f(root / "TestLib.sh3f", "TestLib")
    records = import_sh3f(root / "TestLib.sh3f", root, log=lambda *_: None)
    write_manifest(root, records)
    return root


def test_properties_escapes_and_continuations():
    text = "a=1\nb : two words\\\n    continued\nc\\=d=\\u00e9\\t!\n! comment\n# comment\ne   spaced\n"
    assert parse_properties(text) == {"a": "1", "b": "two wordscontinued", "c=d": "\u00e9\t!", "e": "spaced"}


def test_catalogue_parsing_and_classification(tmp_path):
    write_sh3f(tmp_path / "TestLib.sh3f", "TestLib")
    catalogue = read_catalogue(tmp_path / "TestLib.sh3f")
    assert catalogue.name == "TestLib" and catalogue.licence == "CC0 test licence"
    chair, lamp = catalogue.entries
    assert (chair.width_cm, chair.depth_cm, chair.height_cm, chair.drop_on_top_cm) == (50.0, 44.0, 90.0, 45.0)
    assert chair.model == "lib/testChair/chair.obj" and chair.creator == "Ana \u00c9tienne"
    assert chair.licence == "CC0 test licence" and chair.tags == ("Test", "Seat")
    assert classify(chair)[0] == "chair"
    assert classify(lamp)[0] is None
    mesh = read_entry_mesh(chair)  # colour = Kd x mean texture colour (255, 102, 51) / 255
    np.testing.assert_allclose(mesh.material_rgba[mesh.material_names.index("wood")], [0.5, 0.4, 0.2, 1.0])
    assert len(mesh.faces) == 12 * len(CHAIR_BOXES_CM)


def test_obj_parsing_fans_polygons_and_drops_unused_vertices():
    mesh = parse_obj("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 9 9 9\nf 1 2 3 4\nf -5 -4 -2\n")
    assert mesh.faces.shape == (3, 3) and len(mesh.vertices) == 4
    assert mesh.vertices.max() == 1.0


def chair_model_mesh():
    mesh = parse_obj(boxes_obj(CHAIR_BOXES_CM))
    return mesh.vertices, mesh.faces


def test_canonical_transform_puts_backrest_on_minus_x_and_fits_dims():
    vertices, faces = chair_model_mesh()
    size = (CATALOGUE_DEPTH / 100, CATALOGUE_WIDTH / 100, CATALOGUE_HEIGHT / 100)
    mesh = canonicalise(vertices, faces, size)
    np.testing.assert_allclose(mesh.bounds, [[-0.22, -0.25, 0.0], [0.22, 0.25, 0.90]], atol=1e-9)
    backrest = mesh.vertices[:, 2] > 0.46
    assert np.all(mesh.vertices[backrest, 0] < -0.22 + 0.04)  # 3 cm * 44/40 thick, at the rear
    assert backrest_offset(mesh, 0.45) < -0.8
    rotation = model_to_object_rotation("+z", "+y")
    np.testing.assert_allclose(rotation @ [0, 0, 1], [1, 0, 0])
    np.testing.assert_allclose(rotation @ [0, 1, 0], [0, 0, 1])
    assert np.isclose(np.linalg.det(rotation), 1.0)


def test_raycast_seat_height_and_sit_target():
    vertices, faces = chair_model_mesh()
    mesh = canonicalise(vertices, faces, (0.44, 0.50, 0.90))
    agree = estimate_surfaces(mesh.vertices, mesh.faces, "chair", catalogue_height=0.45)
    assert agree.source == "raycast" and abs(agree.raycast_height - 0.45) < 1e-6 and not agree.reported
    x, y, z = agree.sit_target
    assert -0.22 + 0.033 < x < 0.22 and abs(y) < 0.03 and np.isclose(z, 0.45 + SIT_TARGET_HEIGHT)
    assert agree.lie_target is None
    disagree = estimate_surfaces(mesh.vertices, mesh.faces, "chair", catalogue_height=0.50)
    assert disagree.reported and np.isclose(disagree.disagreement, -0.05) and disagree.seat_height == agree.seat_height


def test_a_bed_is_sat_on_at_its_foot_end_and_lain_on_over_its_middle():
    """Primitive bed 2.0 m long: foot end at x = 1.0, so the sit target is at 1.0 - 0.30; the lie
    target over the mattress centre, halfway between the headboard's front (-1.0 + 0.06) and 1.0.
    A mesh bed (one box, 2.0 x 1.6 m, top at 0.5 m) gets the same rule from its ray grid."""
    bed = build_bed(mattress_height=0.5, length=2.0, width=1.6, headboard_height=0.6)
    np.testing.assert_allclose(bed.sit_target, (1.0 - BED_SIT_INSET, 0.0, 0.5 + SIT_TARGET_HEIGHT))
    np.testing.assert_allclose(bed.lie_target, (0.03, 0.0, 0.5 + SIT_TARGET_HEIGHT))
    box = trimesh.creation.box(extents=(2.0, 1.6, 0.5))
    box.apply_translation((0.0, 0.0, 0.25))
    surfaces = estimate_surfaces(box.vertices, box.faces, "bed")
    # the outermost ray on the box lies inside its face, and the target snaps to the nearest ray:
    # up to two grid steps (RAY_SPACING, 2 cm) short of 0.70 m (0.675 m here)
    x, y, z = surfaces.sit_target
    aim = 1.0 - BED_SIT_INSET
    assert aim - 2 * RAY_SPACING <= x <= aim and abs(y) <= RAY_SPACING and np.isclose(z, 0.6)
    x, y, _ = surfaces.lie_target
    assert abs(x) <= 0.02 and abs(y) <= 0.02
    sofa = estimate_surfaces(box.vertices, box.faces, "sofa")  # other categories sit over the middle
    assert abs(sofa.sit_target[0]) <= 0.02


def test_a_library_of_another_manifest_version_is_refused(tmp_path):
    (tmp_path / "manifest.json").write_text(json.dumps({"version": 1, "items": []}))
    with pytest.raises(ValueError, match=r"manifest version 1.*reads version 2.*furniture_lib.prepare"):
        FurnitureLibrary(tmp_path)
    assert read_manifest(tmp_path, check_version=False)["version"] == 1  # what prepare reads to keep user items
    write_manifest(tmp_path, [])
    assert FurnitureLibrary(tmp_path).items == {}


def test_split_depends_on_the_id_only():
    ids = [f"item_{i}" for i in range(4000)]
    splits = [split_for(i) for i in ids]
    assert 0.22 < splits.count("test") / len(ids) < 0.28
    assert split_for("anything", held_out=True) == "held_out"
    script = ("from interscene_core.furniture_lib.library import split_for; "
              "print(''.join(split_for(f'item_{i}')[1] for i in range(200)))")
    other_process = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, check=True,
                                   env={**os.environ, "PYTHONHASHSEED": "12345"}).stdout.strip()
    assert other_process == "".join(s[1] for s in splits[:200])


def test_imported_item_record(library_dir):
    library = FurnitureLibrary(library_dir)
    assert library.ids() == ["test_lib_test_chair"]
    item = library.item("test_lib_test_chair")
    assert item["split"] == split_for("test_lib_test_chair") and item["licence"] == "CC0 test licence"
    assert item["dims"] == {"size_x": 0.44, "size_y": 0.5, "size_z": 0.9}
    checks = item["checks"]
    assert checks["seat_source"] == "raycast" and abs(item["seat_height"] - 0.45) < 1e-3
    assert checks["backrest_on_minus_x"] is True and checks["hull_count"] >= 1
    assert abs(checks["seat_top_error_m"]) < 0.02


def test_held_out_libraries_need_the_flag(tmp_path, library_dir):
    write_sh3f(tmp_path / "KatorLegaz.sh3f", "KatorLegaz")
    with pytest.raises(HeldOutError):
        import_sh3f(tmp_path / "KatorLegaz.sh3f", library_dir, log=lambda *_: None)
    records = import_sh3f(tmp_path / "KatorLegaz.sh3f", library_dir, held_out=True, log=lambda *_: None)
    assert [r["split"] for r in records] == ["held_out"]


def test_procedural_fill_reaches_the_counts():
    added = fill_procedural([])
    for category, (train, test) in MIN_COUNTS.items():
        splits = [r["split"] for r in added if r["category"] == category]
        assert splits.count("train") >= train and splits.count("test") >= test
        assert splits.count("train") == train or splits.count("test") == test  # stops as soon as both are met
    assert procedural_record("chair", 3) == procedural_record("chair", 3)
    for record in added:
        if record["category"] in ("chair", "stool", "sofa"):
            assert 0.30 <= record["seat_height"] <= 0.80


def test_armless_sofa_seat_spans_the_width():
    params = {"seat_height": 0.4, "width": 1.2, "depth": 0.9, "backrest_height": 0.4, "armrests": False,
              "armrest_height": 0.2}
    seat = next(p for p in build_procedural("sofa", params).parts if p.name == "seat")
    assert np.isclose(seat.half_size[1], 0.6)
    assert not any(p.name.startswith("armrest") for p in build_procedural("sofa", params).parts)


def test_import_mesh_with_its_own_axes(tmp_path, library_dir):
    vertices, faces = chair_model_mesh()  # SH3D axes: front +z, up +y
    path = tmp_path / "my_chair.stl"
    trimesh.Trimesh(vertices / 100.0, faces).export(path)
    record = import_mesh(path, "chair", (0.40, 0.40, 0.90), library_dir, front="+z", up="+y",
                         seat_height=0.45, add_to_manifest=False)
    assert record["id"] == "user_my_chair" and record["checks"]["backrest_on_minus_x"] is True
    np.testing.assert_allclose(record["bounds"], [[-0.2, -0.2, 0.0], [0.2, 0.2, 0.9]], atol=1e-4)


SCENE = """\
name: lib_scene
room: {size_x: 6.0, size_y: 5.0}
objects:
  - {name: real_chair, category: chair, asset: "lib:test_lib_test_chair", pose: {x: 1.0, y: 0.5, yaw_deg: 90}}
character: {x: -1.0, y: -1.0}
"""


@pytest.fixture
def registered(library_dir):
    """The ``lib`` prefix pointing at the test library, restored to the default afterwards."""
    register_library(library_dir)
    yield library_dir
    register_library()


def test_lib_asset_in_a_scene(registered):
    scene = parse_scene(SCENE, source="lib_scene.yaml")
    info = scene.object_infos["real_chair"]
    assert isinstance(info.geometry, MeshFurnitureGeometry)
    np.testing.assert_allclose(info.facing, [0.0, 1.0], atol=1e-12)  # yaw 90 deg: object +x is world +y
    np.testing.assert_allclose(info.bbox_corners.min(axis=0), [1.0 - 0.25, 0.5 - 0.22, 0.0], atol=1e-4)
    assert abs(info.sit_target[2] - 0.45 - SIT_TARGET_HEIGHT) < 1e-3
    compiled = compile_scene(scene)
    assert compiled.model.nbody > 1
    with pytest.raises(SceneError, match="is a chair, not a sofa"):
        parse_scene(SCENE.replace("category: chair", "category: sofa"))
    with pytest.raises(SceneError, match="no library item"):
        parse_scene(SCENE.replace("lib:test_lib_test_chair", "lib:nope"))


def test_hull_geoms_hold_a_box_on_the_seat(library_dir):
    """The hulls as MuJoCo collision meshes: a box dropped on the seat comes to rest on it."""
    geometry = FurnitureLibrary(library_dir).geometry("test_lib_test_chair")
    spec = mujoco.MjSpec()
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=(2, 2, 0.1))
    body = spec.worldbody.add_body(name="chair")
    add_mesh_geoms(spec, body, "chair", geometry)
    half = 0.05
    box = spec.worldbody.add_body(name="box", pos=(geometry.sit_target[0], 0.0, 0.8))
    box.add_freejoint()
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=(half, half, half), density=500)
    model = spec.compile()
    visual = [g for g in range(model.ngeom)
              if model.geom_contype[g] == 0 and model.geom_type[g] == mujoco.mjtGeom.mjGEOM_MESH]
    assert len(visual) == len(geometry.visual) and model.nmesh == len(geometry.visual) + len(geometry.hulls)
    data = mujoco.MjData(model)
    for _ in range(1000):
        mujoco.mj_step(model, data)
    assert abs(data.body("box").xpos[2] - (geometry.seat_height + half)) < 0.025
    assert np.linalg.norm(data.body("box").cvel) < 1e-2


def test_compile_scene_adds_the_hulls(registered):
    model = compile_scene(parse_scene(SCENE)).model
    names = [model.geom(g).name for g in range(model.ngeom)]
    assert any(name.startswith("real_chair/hull_") for name in names)
