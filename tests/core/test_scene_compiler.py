"""Scene compiler: model layout, start keyframe, furniture placement, targets, cameras."""

import math

import mujoco
import numpy as np
import pytest

from interscene_core.humanoid import BODY_NAMES, SPAWN_HEIGHT
from interscene_core.scene import (SIT_TARGET_HEIGHT, SceneError, bundled_scene_names, compile_scene,
                                   load_scene, parse_scene, scene_path)

TEST_SCENE = """\
name: compiler_test
room: {size_x: 6.0, size_y: 5.0, walls: {height: 2.5, thickness: 0.1}}
objects:
  - {name: chair_1, category: chair, asset: primitive, pose: {x: 2.0, y: 1.0, yaw_deg: 90}}
  - name: crate
    category: box
    asset: primitive
    dimensions: {size_x: 1.0, size_y: 0.6, height: 0.4}
    pose: {x: -1.0, y: -1.0, yaw_deg: 45}
  - {name: sofa_1, category: sofa, asset: primitive, pose: {x: -1.5, y: 1.8, yaw_deg: -90}}
character: {x: 0.5, y: -0.5, yaw_deg: 90}
"""

R2 = math.sqrt(0.5)


@pytest.fixture(scope="module")
def compiled():
    return compile_scene(parse_scene(TEST_SCENE, source="test_scene.yaml"))


@pytest.fixture(scope="module")
def data(compiled):
    return compiled.make_data()


def test_character_is_the_only_thing_with_joints(compiled):
    model = compiled.model
    assert (model.nq, model.nv, model.nu, model.njnt) == (35, 34, 28, 29)
    assert model.jnt_qposadr[model.joint("root").id] == 0
    for name in ("chair_1", "crate", "sofa_1", "walls"):
        body = model.body(name)
        assert body.jntnum[0] == 0 and body.weldid[0] == 0  # static: welded to the world
    assert model.opt.timestep == pytest.approx(1 / 120)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST


def test_start_keyframe_stands_the_character_at_the_start_pose(compiled, data):
    expected_root = [0.5, -0.5, SPAWN_HEIGHT, R2, 0.0, 0.0, R2]  # yaw 90 deg, (w, x, y, z)
    np.testing.assert_allclose(data.qpos[:7], expected_root, atol=1e-12)
    np.testing.assert_array_equal(data.qpos[7:], np.zeros(28))
    np.testing.assert_allclose(compiled.start_qpos, data.qpos)
    np.testing.assert_allclose(compiled.model.key("start").qpos, compiled.start_qpos)


def test_chair_geoms_at_hand_derived_world_positions(compiled, data):
    model = compiled.model
    names = {model.geom(i).name for i in range(model.ngeom) if model.geom(i).name.startswith("chair_1/")}
    assert names == {"chair_1/seat", "chair_1/backrest", "chair_1/leg_front_left", "chair_1/leg_front_right",
                     "chair_1/leg_back_left", "chair_1/leg_back_right"}
    # Default chair: seat 0.46 deep (x) x 0.48 wide (y), top at 0.45, 0.05 thick; backrest 0.04
    # thick and 0.45 tall on the rear edge; legs 0.04 square. Yaw 90 deg maps object (x, y) to (-y, x).
    expected = {"chair_1/seat": (2.0, 1.0, 0.425),
                "chair_1/backrest": (2.0, 1.0 - 0.21, 0.675),
                "chair_1/leg_front_left": (2.0 - 0.22, 1.0 + 0.21, 0.2),
                "chair_1/leg_back_right": (2.0 + 0.22, 1.0 - 0.21, 0.2)}
    for name, position in expected.items():
        np.testing.assert_allclose(data.geom(name).xpos, position, atol=1e-9, err_msg=name)
    np.testing.assert_allclose(model.geom("chair_1/seat").size, (0.23, 0.24, 0.025))
    np.testing.assert_allclose(data.geom("chair_1/seat").xmat.reshape(3, 3)[:, 0], (0, 1, 0), atol=1e-9)


def test_chair_info_targets_and_bbox(compiled):
    chair = compiled.objects["chair_1"]
    np.testing.assert_allclose(chair.facing, (0.0, 1.0), atol=1e-12)
    # Centre of the seat top in front of the backrest: object (0.02, 0, 0.45), 0.10 above.
    np.testing.assert_allclose(chair.sit_target, (2.0, 1.02, 0.55), atol=1e-12)
    assert chair.sit_target[2] == pytest.approx(chair.seat_height + 0.10)
    assert chair.lie_target is None and chair.affordances == {"sit"}
    np.testing.assert_allclose(chair.approach_point, (2.0, 1.0 + 0.23 + 0.6), atol=1e-12)
    # Object bbox x [-0.23, 0.23], y [-0.24, 0.24], z [0, 0.9]; corner k: max x if k&4, y if k&2, z if k&1.
    expected = [(2.24, 0.77, 0.0), (2.24, 0.77, 0.9), (1.76, 0.77, 0.0), (1.76, 0.77, 0.9),
                (2.24, 1.23, 0.0), (2.24, 1.23, 0.9), (1.76, 1.23, 0.0), (1.76, 1.23, 0.9)]
    np.testing.assert_allclose(chair.bbox_corners, expected, atol=1e-12)


def test_rotated_box_corners(compiled, data):
    crate = compiled.objects["crate"]
    a, b = 0.8 * R2, 0.2 * R2  # (0.5 +- 0.3) / sqrt(2) for a 1.0 x 0.6 box yawed 45 deg
    expected_xy = {0: (-1 - b, -1 - a), 2: (-1 - a, -1 - b), 4: (-1 + a, -1 + b), 6: (-1 + b, -1 + a)}
    for k, xy in expected_xy.items():
        np.testing.assert_allclose(crate.bbox_corners[k], (*xy, 0.0), atol=1e-12)
        np.testing.assert_allclose(crate.bbox_corners[k + 1], (*xy, 0.4), atol=1e-12)
    np.testing.assert_allclose(crate.footprint, [expected_xy[k] for k in (0, 4, 6, 2)], atol=1e-12)
    geom = data.geom("crate/body")
    half = compiled.model.geom("crate/body").size
    signs = [(sx, sy, sz) for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]  # k = 4x + 2y + z
    mujoco_corners = [geom.xpos + geom.xmat.reshape(3, 3) @ (half * np.array(s)) for s in signs]
    np.testing.assert_allclose(np.array(mujoco_corners), crate.bbox_corners, atol=1e-9)
    assert crate.sit_target is None and not crate.affordances


def test_sofa_sit_and_lie_targets(compiled):
    sofa = compiled.objects["sofa_1"]
    # Default sofa: cushion top 0.42, backrest 0.20 thick on -x -> surface centre at object x = 0.10.
    # Yaw -90 deg maps object +x to world -y.
    np.testing.assert_allclose(sofa.sit_target, (-1.5, 1.8 - 0.10, 0.42 + SIT_TARGET_HEIGHT), atol=1e-12)
    np.testing.assert_allclose(sofa.lie_target, sofa.sit_target)
    assert SIT_TARGET_HEIGHT == 0.10 and sofa.affordances == {"sit", "lie"}


def test_floor_and_walls(compiled, data):
    model = compiled.model
    floor = model.geom("floor")
    assert floor.type[0] == mujoco.mjtGeom.mjGEOM_PLANE
    np.testing.assert_allclose(floor.size[:2], (3.1, 2.6))
    assert model.mat_texid[floor.matid[0], mujoco.mjtTextureRole.mjTEXROLE_RGB] >= 0
    np.testing.assert_allclose(data.geom("walls/north").xpos, (0.0, 2.55, 1.25))
    np.testing.assert_allclose(model.geom("walls/north").size, (3.1, 0.05, 1.25))
    np.testing.assert_allclose(data.geom("walls/east").xpos, (3.05, 0.0, 1.25))
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 720


def _image_coords(model, data, camera, points, aspect=16 / 9):
    """Pinhole projection with the compiled camera pose; camera looks along its local -z."""
    cam = model.camera(camera).id
    local = (np.asarray(points) - data.cam_xpos[cam]) @ data.cam_xmat[cam].reshape(3, 3)
    tan_half = math.tan(math.radians(model.cam_fovy[cam]) / 2)
    assert np.all(local[:, 2] < 0), "a point is behind the camera"
    depth = -local[:, 2]
    return np.column_stack([local[:, 0] / depth / (tan_half * aspect), local[:, 1] / depth / tan_half])


def test_cameras(compiled, data):
    model = compiled.model
    follow = model.camera("follow")
    assert follow.mode[0] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    assert model.body(follow.bodyid[0]).name == "pelvis"
    top_axes = data.cam_xmat[model.camera("top").id].reshape(3, 3)
    np.testing.assert_allclose(top_axes[:, 2], (0, 0, 1), atol=1e-12)  # looks along -z: straight down
    floor_corners = [(sx * 3.0, sy * 2.5, 0.0) for sx in (-1, 1) for sy in (-1, 1)]
    for camera in ("overview", "top"):
        coords = _image_coords(model, data, camera, floor_corners)
        assert np.all(np.abs(coords) < 1.0), camera
    pelvis = data.body("pelvis").xpos
    assert np.all(np.abs(_image_coords(model, data, "follow", [pelvis])) < 0.2)


def test_object_named_like_a_humanoid_body_is_rejected():
    text = TEST_SCENE.replace("name: crate", "name: torso")
    with pytest.raises(SceneError, match=r"^s\.yaml: objects\[1\]\.name: 'torso' is already a body"):
        compile_scene(parse_scene(text, source="s.yaml"))


@pytest.mark.parametrize("name", bundled_scene_names())
def test_bundled_scene_compiles_and_character_starts_clear_of_furniture(name):
    compiled = compile_scene(load_scene(scene_path(name)))
    model, data = compiled.model, compiled.make_data()
    assert model.nq == 35
    humanoid_bodies = {model.body(b).id for b in BODY_NAMES}
    static_geoms = {i for i in range(model.ngeom) if "/" in model.geom(i).name}
    assert len(static_geoms) >= len(compiled.scene.objects)
    touching = [(model.geom(c.geom1).name, model.geom(c.geom2).name) for c in data.contact
                if {c.geom1, c.geom2} & static_geoms
                and {model.geom_bodyid[c.geom1], model.geom_bodyid[c.geom2]} & humanoid_bodies]
    assert not touching
    for info in compiled.objects.values():
        if "sit" in info.affordances:
            assert info.sit_target[2] == pytest.approx(info.seat_height + SIT_TARGET_HEIGHT)
