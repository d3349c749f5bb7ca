"""Furniture specifications for training and evaluation: procedural, library ids, mesh files; mesh
hulls in the training pool collide, and environments switch between box and mesh models."""

import numpy as np
import pytest
import trimesh

from interscene_core.furniture_lib import MeshFurnitureGeometry, collision
from interscene_core.humanoid import BODY_NAMES, SPAWN_HEIGHT
from interscene_training import furniture_sets
from interscene_training.config import TrainConfig
from interscene_training.furniture_sets import furniture_objects
from interscene_training.object_pool import build_pool, collision_parts
from interscene_training.vec_env import VecPhysics

SEAT_HEIGHT = 0.45


@pytest.fixture
def stool_file(tmp_path, monkeypatch):
    """A 0.5 x 0.5 m stool mesh (seat top 0.45 m, four legs) in metres, +x front, +z up; the user
    library goes to tmp_path and CoACD runs with cheap settings."""
    for key, value in {"preprocess_resolution": 20, "mcts_iterations": 20, "resolution": 300,
                       "mcts_nodes": 8, "max_convex_hull": 8}.items():
        monkeypatch.setitem(collision.COACD_PARAMS, key, value)
        monkeypatch.setitem(collision.REFINED_COACD_PARAMS, key, value)
    monkeypatch.setattr(furniture_sets, "USER_LIBRARY_DIR", tmp_path / "user_library")
    parts = [trimesh.creation.box(extents=(0.5, 0.5, 0.05), transform=_shift(0.0, 0.0, SEAT_HEIGHT - 0.025))]
    for x in (-0.22, 0.22):
        for y in (-0.22, 0.22):
            parts.append(trimesh.creation.box(extents=(0.05, 0.05, 0.40), transform=_shift(x, y, 0.20)))
    path = tmp_path / "stool.stl"
    trimesh.util.concatenate(parts).export(path)
    return path


def _shift(x, y, z):
    matrix = np.eye(4)
    matrix[:3, 3] = (x, y, z)
    return matrix


def test_procedural_is_the_default_and_splits_differ():
    train = furniture_objects("", ("chair", "stool"), 4, "train")
    assert [o.category for o in train] == ["chair", "stool", "chair", "stool"]
    test = furniture_objects("procedural", ("chair", "stool"), 4, "test")
    assert train[0].dimensions != test[0].dimensions


def test_bad_entries_are_named():
    with pytest.raises(ValueError, match="furniture entry 'wardrobe:x.obj'"):
        furniture_objects("wardrobe:x.obj", ("chair",), 1, "test")
    with pytest.raises(ValueError, match="no such mesh file"):
        furniture_objects("chair:/nonexistent/chair.obj", ("chair",), 1, "test")


def test_a_mesh_file_becomes_a_colliding_pool_object(stool_file):
    objects = furniture_objects(f"procedural,stool:{stool_file}", ("chair",), 2, "test")
    mesh = objects[-1]
    assert mesh.category == "stool" and isinstance(mesh.geometry, MeshFurnitureGeometry)
    assert abs(mesh.geometry.seat_height - SEAT_HEIGHT) < 0.01
    pool = build_pool(objects)
    assert pool.models[0].ngeom == pool.models[-1].ngeom  # one size signature for box and mesh models
    assert len(collision_parts(mesh.geometry)) >= 1

    physics = VecPhysics(pool.models, 2)
    feet = [BODY_NAMES.index("right_foot"), BODY_NAMES.index("left_foot")]
    qpos = np.zeros((2, 35))
    qpos[:, 2] = SEAT_HEIGHT + SPAWN_HEIGHT + 0.05
    qpos[:, 3] = 1.0
    for model_index in (len(objects) - 1, 0, len(objects) - 1):  # switch mesh -> box -> mesh
        physics.reset(np.array([0, 1]), np.array([model_index, 0]), qpos, np.zeros((2, 34)),
                      np.zeros((2, 3)), np.tile([1.0, 0, 0, 0], (2, 1)))
        for _ in range(10):
            physics.step(np.zeros((2, 28)))  # PD targets: the standing pose
        foot_z = physics.character_batch().body_pos[:, feet, 2].min(axis=1)
        on_stool = model_index == len(objects) - 1
        # env 0 stands on the stool's seat (mesh hulls); env 1's chair stands at the origin too,
        # so it lands on that chair's seat or beside it: only the stool's height is exact.
        if on_stool:
            assert foot_z[0] > SEAT_HEIGHT - 0.03, f"feet at {foot_z[0]:.3f} m went through the seat"
        assert np.isfinite(foot_z).all()
    physics.close()


def test_the_sit_task_takes_a_furniture_list(stool_file):
    from interscene_training import tasks

    config = TrainConfig()
    config.sit.furniture = f"stool:{stool_file}"
    task = tasks.make_task("sit", config, 3, "test", None)
    assert len(task.pool) == 1 and np.isfinite(task.pool.sit_target).all()
    config.sit.furniture = "procedural"
    config.sit.categories = "table"
    with pytest.raises(ValueError, match="without a sit target"):
        tasks.make_task("sit", config, 3, "test", None)


def test_a_database_object_from_a_mesh_file_is_read_back_from_the_user_library(stool_file):
    from interscene_training.seated_poses import object_from_record, object_record

    stool = furniture_objects(f"stool:{stool_file}", ("stool",), 1, "test")[0]
    record = object_record(stool)
    assert record["item_id"] == "user_stool" and "parts" not in record
    rebuilt = object_from_record(record)  # not in the furniture library: the user library has it
    assert isinstance(rebuilt.geometry, MeshFurnitureGeometry)
    assert rebuilt.geometry.seat_height == pytest.approx(stool.geometry.seat_height)
    np.testing.assert_allclose(rebuilt.geometry.bbox_corners(), stool.geometry.bbox_corners())
    with pytest.raises(ValueError, match="no library item 'user_nothing'"):
        object_from_record(record | {"item_id": "user_nothing"})


def test_a_scene_object_brings_the_geometry_the_scene_simulates():
    from interscene_training.seated_poses import object_from_record, object_record

    sofa = furniture_objects("scene:living_room/sofa_2", ("chair",), 1, "test")[0]
    # living_room.yaml: sofa_2 seat_height 0.40, width 1.7, depth 0.85 (primitive: box parts)
    assert sofa.category == "sofa" and sofa.dimensions["width"] == pytest.approx(1.7)
    corners = sofa.geometry.bbox_corners()
    assert np.ptp(corners[:, 1]) == pytest.approx(1.7) and np.ptp(corners[:, 0]) == pytest.approx(0.85)
    model = build_pool([sofa]).models[0]
    tops = [model.geom_pos[g, 2] + model.geom_size[g, 2] for g in range(model.ngeom)
            if model.geom(g).name.startswith("object/") and model.geom_contype[g]]
    assert len(tops) == len(sofa.geometry.parts) and min(tops) == pytest.approx(0.40)  # the seat box
    rebuilt = object_from_record(object_record(sofa))  # a database sampled on it loads back
    assert rebuilt.geometry.parts == tuple(type(p)(f"part{k}", p.center, p.half_size)
                                           for k, p in enumerate(sofa.geometry.parts))


def test_bad_scene_entries_are_named():
    with pytest.raises(ValueError, match="has no object 'throne'.*sofa_2"):
        furniture_objects("scene:living_room/throne", ("chair",), 1, "test")
    with pytest.raises(ValueError, match="no bundled scene 'castle'"):
        furniture_objects("scene:castle/sofa_1", ("chair",), 1, "test")
    with pytest.raises(ValueError, match="expected 'scene:<scene>/<object>'"):
        furniture_objects("scene:sofa_1", ("chair",), 1, "test")
