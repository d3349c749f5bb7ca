"""Starting seated or lying: posture templates, their placement, the scene's start_on, the keyframe."""

import json
import math

import mujoco
import numpy as np
import pytest

from interscene_core.humanoid import BODY_NAMES
from interscene_core.furniture_contact import SUPPORT_OF_POSTURE, FurnitureContact
from interscene_core.posture_starts import (PostureStartError, PostureTemplate, load_templates, place_template,
                                            ranked_templates)
from interscene_core.scene import (SceneError, StartOn, StartOnError, compile_scene, load_scene, parse_scene,
                                   scene_path, with_start_on)
from interscene_core.simulator import Simulator

from test_scene_format import BASE_SCENE


@pytest.fixture(scope="module")
def living():
    return load_scene(scene_path("living_room"))


def template(dx=0.1, dy=0.0, dz=0.05, category="chair", seat=0.45, posture="sit"):
    qpos = np.zeros(35)
    qpos[0:3], qpos[3] = (dx, dy, dz), 1.0
    return PostureTemplate(posture, category, seat, qpos, np.zeros(34))


def test_place_template_turns_the_offset_and_the_orientation_with_the_object():
    # yaw 90 deg: object +x is world +y, so an offset of 0.1 m along object +x lands 0.1 m along +y
    qpos, qvel = place_template(template(), target=[1.0, 2.0, 0.5], yaw_rad=math.pi / 2)
    np.testing.assert_allclose(qpos[0:3], [1.0, 2.1, 0.55], atol=1e-12)
    np.testing.assert_allclose(qpos[3:7], [math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4)], atol=1e-12)
    assert not qvel.any()


def test_templates_rank_same_category_then_seat_height(living):
    info = living.object_infos["chair_1"]  # a chair, seat 0.45 m
    pool = [template(category="sofa", seat=0.45), template(category="chair", seat=0.60),
            template(category="chair", seat=0.47), template(posture="lie", category="chair", seat=0.45)]
    ranked = ranked_templates(pool, info, "sit")
    assert [(t.category, t.seat_height) for t in ranked] == [("chair", 0.47), ("chair", 0.60), ("sofa", 0.45)]


@pytest.mark.parametrize("start", ["chair_1", "stool_2", "sofa_1:lie", "sofa_2:sit"])
def test_the_bundled_templates_seat_the_character_and_it_stays(living, start):
    """The start keyframe sits (lies) on the object: a support body touches it, no overlap over
    1 cm, the root near the target; held 1 s under PD it stays within 0.2 m of the target."""
    scene = with_start_on(living, start)
    compiled = compile_scene(scene)
    info = compiled.objects[scene.start_on.object_name]
    target = info.sit_target if scene.start_on.posture == "sit" else info.lie_target
    data = compiled.make_data()
    depth, touching = FurnitureContact(compiled.model, info.name, SUPPORT_OF_POSTURE[scene.start_on.posture]).read(data)
    assert touching and depth <= 0.01
    assert np.linalg.norm(data.qpos[0:3] - target) < 0.2
    np.testing.assert_allclose(compiled.start_qpos, data.qpos[:35])
    sim = Simulator(compiled.model)
    sim.reset()
    for _ in range(30):
        sim.step_control()
    assert np.linalg.norm(sim.state().root_pos - target) < 0.2
    assert sim.state().body_pos[BODY_NAMES.index("head"), 2] > 0.3  # not fallen off


def test_start_on_text_and_its_errors(living):
    assert with_start_on(living, "").start_on is None
    assert with_start_on(living, "sofa_1").start_on == StartOn("sofa_1", "sit")  # sit before lie
    assert with_start_on(living, " sofa_1 : lie ").start_on == StartOn("sofa_1", "lie")
    for text, kind, words in (("nope", "unknown_object", "unknown object 'nope'"),
                              ("coffee_table", "not_afforded", "affords neither"),
                              ("chair_1:lie", "not_afforded", "does not afford 'lie'"),
                              ("chair_1:fly", "unknown_posture", "unknown posture 'fly'")):
        with pytest.raises(StartOnError, match=words) as error:
            with_start_on(living, text)
        assert error.value.kind == kind


def test_scene_file_start_on_checks_the_plans_from_there():
    seated = BASE_SCENE.replace("plans:\n  p: [sit chair_1, getup chair_1, lie sofa_1, getup sofa_1, walk_to 0.0 0.0, wait 2]",
                                "start_on: {object: chair_1}\nplans:\n  p: [getup chair_1, lie sofa_1]")
    assert seated != BASE_SCENE
    scene = parse_scene(seated, "seated.yaml")
    assert scene.start_on == StartOn("chair_1", "sit")
    with pytest.raises(SceneError, match=r"seated.yaml: plans.p\[0\]: .*cannot get up from 'sofa_1'"):
        parse_scene(seated.replace("[getup chair_1, lie sofa_1]", "[getup sofa_1]"), "seated.yaml")
    with pytest.raises(SceneError, match=r"seated.yaml: start_on: 'table_1' \(table\) affords neither"):
        parse_scene(seated.replace("{object: chair_1}", "{object: table_1}"), "seated.yaml")
    with pytest.raises(SceneError, match=r"start_on: unknown posture 'kneel'"):
        parse_scene(seated.replace("{object: chair_1}", "{object: chair_1, posture: kneel}"), "seated.yaml")


def test_template_files_are_checked(tmp_path):
    templates = load_templates()
    assert {t.posture for t in templates} == {"sit", "lie"} and len(templates) >= 20
    path = tmp_path / "templates.json"
    path.write_text(json.dumps({"format": "interscene-posture-templates", "humanoid_fingerprint": "0" * 64,
                                "templates": []}))
    with pytest.raises(PostureStartError, match="another humanoid model.*export-postures"):
        load_templates(path)
    path.write_text("{not json")
    with pytest.raises(PostureStartError, match="templates.json"):
        load_templates(path)


def test_a_start_that_no_template_fits_is_a_scene_error(living, monkeypatch):
    """With only a template floating 0.5 m above the seat, nothing touches it: the compiler names
    the object and the field."""
    import interscene_core.posture_starts as posture_starts

    floating = (template(dx=0.0, dz=0.5),)
    monkeypatch.setattr(posture_starts, "load_templates", lambda path=None: floating)
    with pytest.raises(SceneError, match=r"start_on: no sit template fits 'chair_1' \(1 tried: none touches it"):
        compile_scene(with_start_on(living, "chair_1"))


def test_varied_starts_move_within_the_ranges_and_still_fit(living):
    """Varied starts (for repeated evaluation trials): seeded, spread over templates and offsets
    within ±3 cm / ±10°, each one touching the chair without overlap over 1 cm; the offsets are in
    the object's frame (the chair faces -y: yaw -90°)."""
    from interscene_core.posture_starts import choose_start, varied_start

    compiled = compile_scene(with_start_on(living, "chair_1"))
    info = compiled.objects["chair_1"]
    contact = FurnitureContact(compiled.model, "chair_1", SUPPORT_OF_POSTURE["sit"])
    data = compiled.make_data()
    best, _ = choose_start(compiled.model, info, "sit")
    starts = [varied_start(compiled.model, info, "sit", np.random.default_rng(seed)) for seed in range(12)]
    again = varied_start(compiled.model, info, "sit", np.random.default_rng(3))
    np.testing.assert_array_equal(again[0], starts[3][0])
    variations = [v for _, _, v in starts]
    assert len({v.template for v in variations}) >= 2 and all(0 <= v.template < 4 for v in variations)
    assert all(abs(v.dx) <= 0.03 and abs(v.dy) <= 0.03 and abs(v.dyaw_deg) <= 10.0 for v in variations)
    assert max(abs(v.dyaw_deg) for v in variations) > 3.0 and any(v.template == 0 for v in variations)
    for qpos, qvel, variation in starts:
        data.qpos[:35], data.qvel[:] = qpos, 0.0
        mujoco.mj_forward(compiled.model, data)
        depth, touching = contact.read(data)
        assert touching and depth <= 0.01 and not qvel.any()
        if variation.template == 0:  # the best template, moved: the root moved by R(yaw)(dx, dy)
            c, s = math.cos(info.yaw_rad), math.sin(info.yaw_rad)
            turn = math.radians(variation.dyaw_deg)
            offset = best[0:3] - np.asarray(info.sit_target)
            turned = np.array([math.cos(turn) * offset[0] - math.sin(turn) * offset[1],
                               math.sin(turn) * offset[0] + math.cos(turn) * offset[1], offset[2]])
            shift = np.array([c * variation.dx - s * variation.dy, s * variation.dx + c * variation.dy, 0.0])
            np.testing.assert_allclose(qpos[0:3], np.asarray(info.sit_target) + turned + shift, atol=1e-9)


def test_varied_start_falls_back_to_the_best_start_when_no_variation_fits(living):
    from interscene_core.posture_starts import choose_start, varied_start

    compiled = compile_scene(with_start_on(living, "chair_1"))
    info = compiled.objects["chair_1"]
    best, _ = choose_start(compiled.model, info, "sit")
    qpos, _, variation = varied_start(compiled.model, info, "sit", np.random.default_rng(0), xy_range=2.0,
                                      yaw_range_deg=0.0, tries=3, choices=1)
    # 2 m shifts leave the chair: every draw fails, so the unvaried best template comes back
    assert variation.to_json() == {"template": 0, "dx_m": 0.0, "dy_m": 0.0, "dyaw_deg": 0.0}
    np.testing.assert_array_equal(qpos, best)
