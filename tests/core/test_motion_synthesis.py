"""Synthesised interaction clips: key poses, leg IK, clip assembly, furniture checks, generation."""

import json
from dataclasses import replace

import numpy as np
import pytest

from interscene_core.humanoid import BODY_NAMES
from interscene_core.motion.clip import InteractionObject, clip_from_qpos, forward_kinematics
from interscene_core.motion.rise_tracking import track_rise
from interscene_core.motion.clip_io import load_clip
from interscene_core.motion.interaction import object_world_pose
from interscene_core.motion.balance import (balance_lost_height, capture_ahead_of_feet, com_ahead_of_feet,
                                            com_and_feet, lift_off_frame, seat_off_balance)
from interscene_core.motion.kinematic_checks import (MAX_SIT_DROP, check_clip, check_rise_balance,
                                                     check_sit_down_balance)
from interscene_core.motion.synthesis import generate
from interscene_core.motion.synthesis.ik import TOE_POINT, FootPlacement, foot_targets, solve_legs
from interscene_core.motion.synthesis.interaction_clips import InteractionSpec, build_clip
from interscene_core.motion.synthesis.keyposes import (fit_rise, seat_feet, seated,
                                                       sit_down_poses, stand_up_poses, standing)
from interscene_core.motion.synthesis.seat_fit import RISE_MAX_KNEE, SeatSpot, fit_seated_pose
from interscene_core.motion.synthesis.track import transition
from interscene_core.rotations import quat_rotate
from interscene_core.scene.furniture import build_chair, build_stool

CHAIR_045 = {"seat_height": 0.45, "seat_width": 0.48, "seat_depth": 0.46, "backrest_height": 0.45}
FOOT_IDS = [BODY_NAMES.index(n) for n in ("right_foot", "left_foot")]


def _toe_points(qpos):
    body_pos, body_quat = forward_kinematics(qpos)
    return body_pos[:, FOOT_IDS] + quat_rotate(body_quat[:, FOOT_IDS], np.broadcast_to(TOE_POINT, (len(qpos), 2, 3)))


def _sole_heights(qpos):
    body_pos, body_quat = forward_kinematics(qpos)
    corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    corners = np.array([0.045, 0.0, -0.0225]) + corners * np.array([0.0885, 0.045, 0.0275])
    pos, quat = body_pos[:, FOOT_IDS, None], body_quat[:, FOOT_IDS, None]
    world = pos + quat_rotate(np.broadcast_to(quat, pos.shape[:2] + (8, 4)),
                              np.broadcast_to(corners, pos.shape[:2] + (8, 3)))
    return world[..., 2].min(axis=-1)


@pytest.fixture(scope="module")
def chair_fit():
    chair = build_chair(**CHAIR_045)
    return fit_seated_pose(chair, SeatSpot(0.0, 0.0, 0.0), chair.sit_target[0])


@pytest.fixture(scope="module")
def sit_clip():
    return build_clip("test_sit", InteractionSpec("sit", "chair", CHAIR_045, approach_angle=0.6,
                                                  walk_distance=1.8, seated_time=0.6))


def test_leg_ik_reaches_targets_exactly():
    rng = np.random.default_rng(3)
    n = 20
    root = np.column_stack((rng.normal(0, 0.05, (n, 2)), np.full(n, 0.8)))
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    feet = {side: foot_targets(np.column_stack((rng.uniform(0.0, 0.3, n), np.full(n, sign * 0.1), np.zeros(n))),
                               rng.uniform(-0.3, 0.3, n), rng.uniform(0.0, 0.4, n))
            for side, sign in (("right", -1.0), ("left", 1.0))}
    dof, errors = solve_legs(root, quat, np.zeros((n, 28)), feet)
    body_pos, _ = forward_kinematics(np.concatenate((root, quat, dof), axis=1))
    for k, side in enumerate(("right", "left")):
        assert np.max(np.abs(errors[side])) == 0.0
        assert np.max(np.abs(body_pos[:, FOOT_IDS[k]] - feet[side][0])) < 1e-9


def test_seated_pose_on_a_045_seat(chair_fit):
    pose = seated(chair_fit)
    qpos = np.concatenate((pose.root_pos, pose.root_quat, pose.dof))[None]
    # Upright pelvis: its lower sphere (r 0.09 at z 0.07) bottoms out 0.09 - 0.07 = 0.02 m below the root.
    np.testing.assert_allclose(pose.root_quat, [1.0, 0.0, 0.0, 0.0], atol=1e-12)
    pelvis_bottom = pose.root_pos[2] - 0.02
    assert 0.45 <= pelvis_bottom <= 0.45 + 0.02
    # Feet on the floor: the lowest foot-box corner of each foot at z = 0 (within 1 mm).
    np.testing.assert_allclose(_sole_heights(qpos)[0], [0.0, 0.0], atol=1e-3)
    # The root is on the seat, within the sit target's 0.2 m (target 0.10 m above the seat centre).
    chair = build_chair(**CHAIR_045)
    assert np.linalg.norm(pose.root_pos - np.asarray(chair.sit_target)) < 0.2
    assert abs(pose.root_pos[0]) < chair.bbox_max[0]


def test_planted_feet_stay_within_5mm_through_a_stand_up(chair_fit):
    chair = build_chair(**CHAIR_045)
    rise = fit_rise(chair, chair_fit)
    lifting, tucked, lean, seat_off, stand = stand_up_poses(chair_fit, rise)
    qpos = transition([tucked, lean, seat_off, stand], [0.5, 0.35, 0.75], 30.0).qpos()
    toes = _toe_points(qpos)
    planted = np.array([tucked.feet["right"].toe, tucked.feet["left"].toe])
    assert np.max(np.linalg.norm(toes - planted, axis=-1)) < 0.005
    assert qpos[-1, 2] - qpos[0, 2] > 0.3  # it did stand up
    # Lifted halfway: both feet off the floor, between the seated and the drawn-back toe points.
    seated_toes = np.array([p.toe for p in seat_feet(chair_fit).values()])
    lifted = np.array([lifting.feet[s].toe for s in ("right", "left")])
    assert np.all(lifted[:, 2] > 0.03)
    assert np.allclose(lifted[:, 0], 0.5 * (seated_toes[:, 0] + planted[:, 0]))


def test_on_a_high_stool_the_feet_hang_and_the_pelvis_sits_over_the_target():
    """A 0.6 m stool: feet on the floor would need the pelvis on the front edge (0.2 m from the
    target); the fit sits over the target with the feet hanging, clear of the floor, and the
    rise slides forward with them hanging, then puts them down on the floor."""
    stool = build_stool(seat_height=0.6, seat_width=0.4, seat_depth=0.45)
    fit = fit_seated_pose(stool, SeatSpot(0.0, 0.0, 0.0), stool.sit_target[0])
    assert fit.feasible and fit.toe_z > 0.1
    assert abs(fit.root_x - stool.sit_target[0]) < 0.02
    pose = seated(fit)
    soles = _sole_heights(np.concatenate((pose.root_pos, pose.root_quat, pose.dof))[None])[0]
    assert np.all(soles > 0.05)
    chair = build_chair(**CHAIR_045)  # a 0.45 m chair keeps its feet on the floor
    assert fit_seated_pose(chair, SeatSpot(0.0, 0.0, 0.0), chair.sit_target[0]).toe_z == 0.0
    rise = fit_rise(stool, fit)
    assert rise.root_x > fit.root_x + 0.1  # slid towards the front edge (0.2 m)
    lifting, tucked, _, _, stand = stand_up_poses(fit, rise)
    np.testing.assert_allclose(lifting.root_pos[2], pose.root_pos[2])
    hanging = np.array([lifting.feet[s].toe for s in ("right", "left")])
    seated_toes = np.array([p.toe for p in seat_feet(fit).values()])
    np.testing.assert_allclose(hanging[:, 2], seated_toes[:, 2])  # still hanging, moved with the pelvis
    np.testing.assert_allclose(hanging[:, 0] - seated_toes[:, 0], rise.root_x - fit.root_x)
    assert all(tucked.feet[s].toe[2] == 0.0 for s in ("right", "left"))
    clip = build_clip("high_stool", InteractionSpec("sit", "stool", {"seat_height": 0.6, "seat_width": 0.4,
                                                                     "seat_depth": 0.45}, walk_distance=1.5))
    report = check_clip(clip)
    assert report.passed, report.failures()


def test_rise_draws_the_feet_towards_the_hips(chair_fit):
    rise = fit_rise(build_chair(**CHAIR_045), chair_fit)
    assert rise.toe_x - rise.root_x < chair_fit.toe_x - chair_fit.root_x - 0.05
    assert rise.root_x >= chair_fit.root_x and rise.knee <= RISE_MAX_KNEE
    assert rise.overlap <= 0.015


def _rise_clip(keys, durations):
    qpos = transition(keys, durations, 30.0).qpos()
    return clip_from_qpos("rise", qpos, 30.0, kind="getup", annotations={"stand_up": (0, len(qpos))})


def test_a_rise_without_leaning_tips_back_and_the_synthesised_one_does_not(chair_fit):
    sit = seated(chair_fit)
    feet = {side: FootPlacement(p.toe, p.yaw, 0.0) for side, p in seat_feet(chair_fit).items()}
    upright = _rise_clip([sit, standing(feet, 0.0)], [1.2])
    [result] = check_rise_balance(upright)
    assert not result.passed and result.value > 0.05  # the CoM stays ~0.2 m behind the feet as it rises
    lifting, tucked, lean, seat_off, stand = stand_up_poses(chair_fit, fit_rise(build_chair(**CHAIR_045), chair_fit))
    clip = _rise_clip([tucked, lean, seat_off, stand], [0.5, 0.35, 0.75])
    [result] = check_rise_balance(clip)
    assert result.passed and result.value == 0.0
    balance = seat_off_balance(clip.qpos, clip.fps, (0, clip.num_frames))
    assert balance["heel_margin"] > 0 and -0.0885 < balance["com_ahead"] < 0.0885  # over the feet


def test_open_loop_tracking_of_a_rise_that_tips_back_does_not_stand(chair_fit):
    chair = CHAIR_045
    sit = seated(chair_fit)
    feet = {side: FootPlacement(p.toe, p.yaw, 0.0) for side, p in seat_feet(chair_fit).items()}
    qpos = transition([sit, sit, standing(feet, 0.0)], [0.3, 1.2], 30.0).qpos()
    interaction = InteractionObject("chair", dict(chair), -qpos[0, 0], -qpos[0, 1], 0.0)  # in the start frame
    clip = clip_from_qpos("upright_rise", qpos, 30.0, kind="getup", interaction=interaction,
                          annotations={"stand_up": (9, len(qpos))},
                          import_info={"furniture": {"asset": "primitive", "dimensions": dict(chair)}})
    result = track_rise(clip)
    assert result["stood"] == 0.0 and result["head_height"] < 1.2  # it never gets over its feet
    with pytest.raises(ValueError, match="no stand_up range"):
        track_rise(clip_from_qpos("no_rise", qpos, 30.0, kind="getup"))


def test_a_sit_down_without_leaning_drops_into_the_seat_and_the_synthesised_one_does_not(chair_fit, sit_clip):
    chair = CHAIR_045
    feet = {side: FootPlacement(p.toe, p.yaw, 0.0) for side, p in seat_feet(chair_fit).items()}
    qpos = transition([standing(feet, 0.0), seated(chair_fit)], [1.2], 30.0).qpos()
    interaction = InteractionObject("chair", dict(chair), -qpos[0, 0], -qpos[0, 1], 0.0)  # in the start frame
    plain = clip_from_qpos("plain_sit", qpos, 30.0, kind="sit", interaction=interaction,
                           annotations={"sit_down": (0, len(qpos))},
                           import_info={"furniture": {"asset": "primitive", "dimensions": dict(chair)}})
    [result] = check_sit_down_balance(plain)
    assert not result.passed and result.value > 0.1  # straight down, the CoM passes the heels early
    [result] = check_sit_down_balance(sit_clip)
    assert result.passed and result.value <= MAX_SIT_DROP
    # The synthesised sit-down touches the seat with the CoM still ahead of the heel edge (0.0885 m
    # behind the feet's centre); the seated pose it ends in has it far behind.
    stand, lowering, touchdown, tucked, _ = sit_down_poses(chair_fit, fit_rise(build_chair(**CHAIR_045), chair_fit))
    ahead = com_ahead_of_feet(np.stack([np.concatenate((p.root_pos, p.root_quat, p.dof))
                                        for p in (lowering, touchdown, seated(chair_fit))]))
    assert ahead[0] > ahead[1] > -0.0885 > ahead[2]
    # It stands where the rise puts the feet, drawn back towards the seat from where they rest seated.
    for side, seated_foot in seat_feet(chair_fit).items():
        assert stand.feet[side].toe == tucked.feet[side].toe
        assert stand.feet[side].toe[0] < seated_foot.toe[0] - 0.05


def test_balance_measures_by_hand():
    standing_row = np.zeros(35)
    standing_row[2], standing_row[3] = 0.89, 1.0
    com, feet = com_and_feet(standing_row)
    ahead = com[0, 0] - feet[0, 0]
    # Turned and moved in the world, the CoM keeps its place ahead of the feet.
    turned = standing_row.copy()
    turned[:3] = (1.0, -2.0, 0.89)
    turned[3:7] = (np.cos(0.35), 0.0, 0.0, np.sin(0.35))  # yaw 0.7 rad
    np.testing.assert_allclose(com_ahead_of_feet(np.stack((standing_row, turned))), [ahead, ahead], atol=1e-9)
    # Held still, the capture point is the CoM; moving at v along the heading it leads by v / omega.
    still = np.tile(standing_row, (3, 1))
    np.testing.assert_allclose(capture_ahead_of_feet(still, 30.0), ahead, atol=1e-9)
    moving = still.copy()
    moving[:, 0] += 0.5 * np.arange(3) / 30.0  # 0.5 m/s
    omega = np.sqrt(9.81 / com[0, 2])
    np.testing.assert_allclose(capture_ahead_of_feet(moving, 30.0), ahead + 0.5 / omega, atol=1e-9)
    # Backing off at 0.5 m/s the capture point is behind the heels at once: the drop is the first
    # frame's height above the surface; held still over the feet, never.
    backing = still.copy()
    backing[:, 0] -= 0.5 * np.arange(3) / 30.0
    assert ahead - 0.5 / omega < -0.0885
    assert balance_lost_height(backing, 30.0, (0, 3), np.array([0.6, 0.55, 0.5]), 0.45) == pytest.approx(0.15)
    assert balance_lost_height(still, 30.0, (0, 3), np.array([0.6, 0.55, 0.5]), 0.45) == 0.0
    assert lift_off_frame(np.array([0.5, 0.51, 0.525, 0.531, 0.6]), 0, 5) == 3
    assert lift_off_frame(np.array([0.5, 0.51, 0.52]), 0, 3) is None


def test_clip_velocities_match_positions_and_are_continuous(sit_clip):
    clip = sit_clip
    inner = slice(1, -1)
    np.testing.assert_allclose(clip.root_lin_vel[inner], (clip.root_pos[2:] - clip.root_pos[:-2]) * clip.fps / 2,
                               atol=1e-9)
    np.testing.assert_allclose(clip.dof_vel[inner], (clip.dof_pos[2:] - clip.dof_pos[:-2]) * clip.fps / 2, atol=1e-9)
    # Segments join at rest: no velocity jumps anywhere (root acceleration < 15 m/s², DoFs < 200 rad/s²).
    assert np.max(np.abs(np.diff(clip.root_lin_vel, axis=0))) * clip.fps < 15.0
    assert np.max(np.abs(np.diff(clip.dof_vel, axis=0))) * clip.fps < 200.0
    assert np.max(np.linalg.norm(clip.root_lin_vel[:, :2], axis=1)) < 2.0


def test_sit_clip_records_its_chair_and_passes_all_checks(sit_clip):
    clip = sit_clip
    assert clip.kind == "sit" and clip.interaction.category == "chair"
    np.testing.assert_allclose(clip.root_pos[0, :2], 0.0, atol=1e-12)
    assert clip.interaction.dimensions["seat_height"] == pytest.approx(0.45)
    x, y, _ = object_world_pose(clip)
    start, stop = clip.annotations["seated"]
    assert stop == clip.num_frames
    # Seated, the root is close to the chair's sit target (0.02, 0, 0.55 in the chair frame).
    c, s = np.cos(clip.interaction.yaw), np.sin(clip.interaction.yaw)
    target = np.array([x + c * 0.02, y + s * 0.02, 0.55])
    assert np.linalg.norm(clip.root_pos[start] - target) < 0.2
    report = check_clip(clip)
    assert report.passed, report.failures()
    measures = {r.measure for r in report.results}
    assert {"furniture_penetration", "seat_gap", "foot_penetration", "planted_foot_sliding",
            "joint_limit_excess"} <= measures


def _with_seated_height_offset(clip, dz):
    qpos = clip.qpos.copy()
    start, stop = clip.annotations["seated"]
    qpos[start:stop, 2] += dz
    return clip_from_qpos(clip.name, qpos, clip.fps, kind=clip.kind, interaction=clip.interaction,
                          annotations=clip.annotations, import_info=clip.import_info)


def test_checks_catch_a_sunk_pelvis(sit_clip):
    report = check_clip(_with_seated_height_offset(sit_clip, -0.05))
    failed = {r.measure: r for r in report.results if not r.passed}
    assert "furniture_penetration" in failed and failed["furniture_penetration"].value > 0.03
    assert "seat_gap" in failed


def test_checks_catch_a_floating_pelvis(sit_clip):
    report = check_clip(_with_seated_height_offset(sit_clip, +0.05))
    results = {r.measure: r for r in report.results}
    assert not results["seat_gap"].passed and results["seat_gap"].value > 0.04
    assert results["furniture_penetration"].passed


def test_kind_schedule_follows_the_shares():
    schedule = generate.kind_schedule(120)
    assert {k: schedule.count(k) for k in generate.KINDS} == {"sit": 36, "getup": 36, "lie": 24, "getup_lying": 24}
    assert len(set(schedule[:4])) == 4  # interleaved, not in blocks


def test_generation_is_deterministic_for_a_seed():
    a, _, _ = generate.generate_one("a", "getup", np.random.default_rng([5, 1]))
    b, _, _ = generate.generate_one("a", "getup", np.random.default_rng([5, 1]))
    c, _, _ = generate.generate_one("a", "getup", np.random.default_rng([6, 1]))
    np.testing.assert_array_equal(a.qpos, b.qpos)
    assert a.interaction == b.interaction
    assert a.qpos.shape != c.qpos.shape or not np.allclose(a.qpos, c.qpos)


def test_furniture_that_fails_every_draw_is_tried_a_seat_step_lower(sit_clip, monkeypatch):
    """After MAX_ATTEMPTS failing draws the seat is lowered by SEAT_STEP (a failure that no new
    approach, gait or timing changes belongs to the furniture)."""
    seats = []

    def build(name, spec):
        seats.append(spec.dimensions["seat_height"])
        return sit_clip

    fails = iter([True] * generate.MAX_ATTEMPTS + [False])
    monkeypatch.setattr(generate, "build_clip", build)
    monkeypatch.setattr(generate, "check_clip", lambda clip: replace(
        check_clip(clip), results=[] if not next(fails) else check_clip(_with_seated_height_offset(clip, -0.05)).results))
    _, _, failures = generate.generate_one("x", "sit", np.random.default_rng(0))
    assert len(failures) == generate.MAX_ATTEMPTS
    assert seats[:generate.MAX_ATTEMPTS] == [seats[0]] * generate.MAX_ATTEMPTS
    assert seats[-1] == pytest.approx(max(seats[0] - generate.SEAT_STEP, 0.3))


def test_generated_library_of_each_kind_passes_and_loads(tmp_path):
    listing = generate.generate_library(tmp_path, count=4, seed=11, log=lambda *_: None)
    written = json.loads((tmp_path / "motions" / "interaction_clips.json").read_text())
    assert written["format"] == generate.LIST_FORMAT and written["count"] == 4
    assert sorted(e["kind"] for e in written["clips"]) == sorted(generate.KINDS)
    for entry in listing["clips"]:
        clip = load_clip(tmp_path / "motions" / entry["file"])
        report = check_clip(clip)
        assert report.passed, report.failures()
        assert entry["checks"]["furniture_penetration"] <= 0.02
        label = "lying" if clip.kind in ("lie", "getup_lying") else "seated"
        assert label in clip.annotations
    assert written["summary"]["max"]["furniture_penetration"] <= 0.02


def test_generation_keeps_the_clips_already_made_for_the_seed(sit_clip, tmp_path, monkeypatch):
    monkeypatch.setattr(generate, "generate_one", lambda name, kind, rng: (replace(sit_clip, name=name), {}, []))
    first = generate.generate_library(tmp_path, count=1, seed=2, log=lambda *_: None)
    listing = tmp_path / "motions" / "interaction_clips.json"
    text = listing.read_text()

    def refuse(name, kind, rng):
        raise AssertionError(f"{name} regenerated")

    monkeypatch.setattr(generate, "generate_one", refuse)
    assert generate.generate_library(tmp_path, count=1, seed=2, log=lambda *_: None) == first
    assert listing.read_text() == text  # nothing redone or rewritten
    with pytest.raises(AssertionError, match="synth_sit_000 regenerated"):
        generate.generate_library(tmp_path, count=1, seed=2, log=lambda *_: None, reuse=False)
    with pytest.raises(AssertionError, match="synth_sit_000 regenerated"):
        generate.generate_library(tmp_path, count=1, seed=3, log=lambda *_: None)  # another seed


def test_preview_renders_a_gif(sit_clip, tmp_path):
    from interscene_core.motion.clip_io import save_clip
    from interscene_core.motion.preview import main

    npz = save_clip(sit_clip, tmp_path)
    out = tmp_path / "preview.gif"
    assert main([str(npz), "--out", str(out), "--size", "64x48", "--stride", "40"]) == 0
    import imageio.v2 as imageio

    frames = imageio.mimread(out)
    assert len(frames) == len(range(0, sit_clip.num_frames, 40))
    assert frames[0].shape[:2] == (48, 64)
    assert np.ptp(np.asarray(frames[0])) > 0  # not a blank image


def test_sofa_sit_clips_sit_near_the_seat_centre_and_get_ups_use_the_whole_sofa():
    offsets = {"sit": [], "getup": []}
    for i in range(400):
        for kind in offsets:
            spec = generate.draw_spec(kind, np.random.default_rng((7, i)))
            if spec.category == "sofa":
                offsets[kind].append(abs(spec.seat_offset))
    assert len(offsets["sit"]) > 50 and max(offsets["sit"]) <= generate.SIT_MAX_SEAT_OFFSET
    assert max(offsets["getup"]) > 0.3  # sofas are 1.6-3.0 m wide: 0.3-1.0 m of room either side
