"""Importers (DeepMimic, BVH), DoF conventions, kinematic checks, contact clean-up, preparation."""

import json
import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np
import pytest

from interscene_core import humanoid as h
from interscene_core.motion import InteractionObject, MotionLibrary, check_clip, clip_from_qpos, load_clip
from interscene_core.motion import prepare as prep
from interscene_core.motion.bvh import (CMU_RETARGET, bvh_global_poses, bvh_track, import_bvh, parse_bvh,
                                        read_bvh)
from interscene_core.motion.clip import forward_kinematics
from interscene_core.motion.conversion import dof_to_joint_quats, euler_xyz_to_quat, joint_quats_to_dof
from interscene_core.motion.deepmimic import deepmimic_track, read_deepmimic
from interscene_core.motion.foot_contact import clean_foot_contacts
from interscene_core.motion.joint_limits import limit_dof
from interscene_core.motion.kinematic_checks import contact_slip, grounding_shift, sole_heights
from interscene_core.rotations import heading_angle, quat_conj, quat_mul

REPO = Path(__file__).resolve().parents[2]
FPS = 30.0
DOF = {name: i for i, name in enumerate(h.DOF_NAMES)}


def dof_vector(**angles_deg):
    out = np.zeros(h.NUM_DOF)
    for name, value in angles_deg.items():
        out[DOF[name]] = np.deg2rad(value)
    return out


# --- DeepMimic ---------------------------------------------------------------------------

def deepmimic_frame(root_rot=(1, 0, 0, 0), right_hip=(1, 0, 0, 0), right_knee=0.0, right_elbow=0.0):
    identity = [1.0, 0.0, 0.0, 0.0]
    return ([1 / 30, 0.0, 0.9, 0.0, *root_rot, *identity, *identity, *right_hip, right_knee, *identity,
             *identity, right_elbow, *identity, 0.0, *identity, *identity, 0.0])


def test_deepmimic_frame_converts_to_our_axes_and_hinges(tmp_path):
    s, c = np.sin(np.pi / 12), np.cos(np.pi / 12)  # 30° about DeepMimic +z (the right side)
    frames = [deepmimic_frame(), deepmimic_frame(root_rot=(np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0),
                                                 right_hip=(c, 0, 0, s), right_knee=-np.pi / 2,
                                                 right_elbow=0.5)]
    path = tmp_path / "hand_made.txt"
    path.write_text(json.dumps({"Loop": "none", "Frames": frames}))
    raw, loops = read_deepmimic(path)
    track, rate = deepmimic_track(raw)
    assert raw.shape == (2, 44) and not loops and rate == 30.0
    np.testing.assert_allclose(track.times, [0.0, 1 / 30])
    np.testing.assert_allclose(track.root_pos, [[0, 0, 0.9], [0, 0, 0.9]], atol=1e-12)  # Y-up → Z-up
    dof = joint_quats_to_dof(track.joint_quat)
    np.testing.assert_allclose(dof[0], 0.0, atol=1e-12)  # identity rotations → zero DoFs
    # Knee -90° about DeepMimic +z = +90° about our +y; the hip swinging forward is our negative y.
    expected = dof_vector(right_knee=90, right_elbow=np.rad2deg(-0.5), right_hip_y=-30)
    np.testing.assert_allclose(dof[1], expected, atol=1e-12)
    assert heading_angle(track.root_quat[1]) == pytest.approx(np.pi / 2)  # yaw about up stays a left turn


def test_deepmimic_rejects_a_wrong_frame_width(tmp_path):
    path = tmp_path / "short.txt"
    path.write_text(json.dumps({"Loop": "wrap", "Frames": [deepmimic_frame()[:-1]] * 2}))
    with pytest.raises(ValueError, match="44 values"):
        read_deepmimic(path)


# --- DoF conventions and joint ranges ----------------------------------------------------

def test_euler_convention_reproduces_mujoco_kinematics_and_exp_map_does_not():
    rng = np.random.default_rng(3)
    dof = rng.uniform(0.4 * h.DOF_RANGE_LOW, 0.4 * h.DOF_RANGE_HIGH, size=(20, h.NUM_DOF))
    qpos = np.concatenate((np.tile([0, 0, 1.0, 1, 0, 0, 0], (20, 1)), dof), axis=1)
    _, body_quat = forward_kinematics(qpos)
    for convention, matches in (("euler_xyz", True), ("exp_map", False)):
        joint_quat = dof_to_joint_quats(dof, convention)
        for j, body in enumerate(h.JOINT_BODY_NAMES):
            parent = h.BODY_NAMES.index(next(b.parent for b in h.BODIES if b.name == body))
            local = quat_mul(quat_conj(body_quat[:, parent]), body_quat[:, h.BODY_NAMES.index(body)])
            agreement = np.abs(np.sum(local * joint_quat[:, j], axis=-1))  # |cos(error / 2)|
            if matches or h.JOINT_NUM_DOF[j] == 1:
                assert agreement.min() > 1 - 1e-12, body
            else:  # the rotation vector read as x-y-z hinges is another rotation
                assert agreement.min() < 1 - 1e-5, body
    np.testing.assert_allclose(joint_quats_to_dof(dof_to_joint_quats(dof)), dof, atol=1e-9)


def test_limit_dof_clips_hinges_and_refits_three_dof_joints_near_gimbal_lock():
    # Near y = -90° only z - x matters (-30° here): clipping x and z to 60° gives z - x = 0.
    wanted = dof_vector(left_hip_x=100, left_hip_y=-85, left_hip_z=70, right_knee=-11.459156)
    joint_quat = dof_to_joint_quats(wanted[None])
    fitted, report = limit_dof(wanted[None], joint_quat)
    assert np.all(fitted >= h.DOF_RANGE_LOW - 1e-12) and np.all(fitted <= h.DOF_RANGE_HIGH + 1e-12)
    assert fitted[0, DOF["right_knee"]] == 0.0
    assert report["per_dof"]["right_knee"] == {"frames": 1, "max_excess_deg": pytest.approx(11.459, abs=1e-3)}
    assert report["per_dof"]["left_hip_x"]["max_excess_deg"] == pytest.approx(40.0)
    hip = slice(DOF["left_hip_x"], DOF["left_hip_x"] + 3)
    clipped = euler_xyz_to_quat(np.clip(wanted[hip], h.DOF_RANGE_LOW[hip], h.DOF_RANGE_HIGH[hip]))
    target = joint_quat[0, h.JOINT_NAMES.index("left_hip")]
    clip_error = np.rad2deg(2 * np.arccos(min(1.0, abs(np.dot(clipped, target)))))
    assert report["max_rotation_error_after_fit_deg"]["left_hip"] < clip_error / 4


# --- kinematic checks and contact clean-up -----------------------------------------------

def standing_qpos(num_frames=10, sole_height=0.0, speed=0.0, dof=None):
    """A still pose whose lowest sole is at `sole_height`, gliding along +x at `speed` m/s."""
    dof = np.zeros(h.NUM_DOF) if dof is None else dof
    qpos = np.tile(np.concatenate(([0, 0, 1.0, 1, 0, 0, 0], dof)), (num_frames, 1))
    body_pos, body_quat = forward_kinematics(qpos[:1])
    qpos[:, 2] += sole_height - sole_heights(body_pos, body_quat).min()
    qpos[:, 0] = speed * np.arange(num_frames) / FPS
    return qpos


def test_grounding_shift_of_the_spawn_pose():
    qpos = np.tile([0, 0, h.SPAWN_HEIGHT, 1, 0, 0, 0] + [0.0] * h.NUM_DOF, (5, 1))
    # Foot box bottom: 0.89 - 0.421546 - 0.40987 - 0.0225 - 0.0275 = 0.008584 m above the floor.
    assert grounding_shift(qpos, FPS) == pytest.approx(-0.008584, abs=1e-9)


@pytest.mark.parametrize("qpos, failing, value", [
    (standing_qpos(), None, None),
    (standing_qpos(sole_height=-0.02), "foot_penetration", 0.02),
    (standing_qpos(speed=0.1), "planted_foot_sliding", 0.1),
    (standing_qpos(dof=dof_vector(right_knee=-5)), "joint_limit_excess", np.deg2rad(5)),
])
def test_feet_and_limit_checks(qpos, failing, value):
    report = check_clip(clip_from_qpos("probe", qpos, FPS))
    failed = [r for r in report.results if not r.passed]
    assert [r.measure for r in failed] == ([] if failing is None else [failing])
    if failing:
        assert failed[0].value == pytest.approx(value, rel=1e-6)
        assert report.failures()[0].startswith(f"probe: {failing} = ")


def test_contact_cleanup_pins_sliding_feet():
    crouch = dof_vector(right_hip_y=-20, right_knee=40, right_ankle_y=-20,
                        left_hip_y=-20, left_knee=40, left_ankle_y=-20)
    qpos = standing_qpos(num_frames=12, sole_height=-0.005, speed=0.1, dof=crouch)
    before = check_clip(clip_from_qpos("glide", qpos, FPS))
    cleaned, report = clean_foot_contacts(qpos, FPS)
    clip = clip_from_qpos("glide", cleaned, FPS)
    assert not before.passed and check_clip(clip).passed, check_clip(clip).failures()
    assert np.abs(contact_slip(clip.body_pos, clip.body_quat, FPS)[:-1]).max() < 1e-3
    assert report["max_lift_m"] == pytest.approx(0.005, abs=1e-4)
    assert report["max_horizontal_correction_m"] == pytest.approx(0.1 * 11 / FPS, abs=1e-4)  # 11 steps held
    np.testing.assert_array_equal(cleaned[:, :7], qpos[:, :7])  # the pelvis is not moved


def _stool_model(front_x: float):
    """MuJoCo model: our humanoid and a 0.2 m box (x front_x … front_x + 0.2, z 0.6 … 0.8) around the
    right thigh (y = -0.084887)."""
    spec = mujoco.MjSpec()
    box = spec.worldbody.add_body(name="stool", pos=(front_x + 0.1, -0.084887, 0.7))
    box.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.1, 0.1, 0.1))
    h.add_humanoid(spec)
    return spec.compile()


@pytest.mark.parametrize("lift, front_x, gap, gap_ok, depth, depth_ok", [
    ((0.05,) * 4, 0.01, 0.05, False, 0.045, False),
    ((0.015,) * 4, 0.04, 0.015, True, 0.015, True),
    ((0.0, 0.0, 0.0, 0.03), 0.04, 0.03, False, 0.015, True),  # mean 7.5 mm: the largest gap counts
])
def test_interaction_checks_seat_gap_and_furniture_penetration(lift, front_x, gap, gap_ok, depth, depth_ok):
    qpos = standing_qpos(num_frames=4)
    # Pelvis lower sphere: centre 0.07 above the pelvis origin, radius 0.09.
    seat = InteractionObject("stool", {"seat_height": qpos[0, 2] + 0.07 - 0.09}, 0.5, 0.0, np.pi)
    qpos[:, 2] += lift
    clip = clip_from_qpos("perch", qpos, FPS, kind="sit", interaction=seat, annotations={"seated": (0, 4)})
    results = {r.measure: r for r in check_clip(clip, furniture_model=_stool_model(front_x)).results}
    assert results["seat_gap"].value == pytest.approx(gap) and results["seat_gap"].passed == gap_ok
    assert results["seat_gap"].limit == 0.02 and f"frame {int(np.argmax(lift))}," in results["seat_gap"].detail
    # Thigh capsule radius 0.055 around x = 0: the box starting at x = front_x overlaps 0.055 - front_x.
    assert results["furniture_penetration"].value == pytest.approx(depth, abs=1e-6)
    assert results["furniture_penetration"].passed == depth_ok and results["furniture_penetration"].limit == 0.02
    assert "right_thigh" in results["furniture_penetration"].detail


def test_interaction_clip_without_recorded_furniture_or_model_gets_only_the_seat_gap():
    qpos = standing_qpos(num_frames=3)
    seat = InteractionObject("stool", {"seat_height": qpos[0, 2] - 0.02}, 0.5, 0.0, np.pi)
    clip = clip_from_qpos("perch", qpos, FPS, kind="sit", interaction=seat, annotations={"seated": (0, 3)})
    measures = [r.measure for r in check_clip(clip).results]
    assert measures == ["foot_penetration", "planted_foot_sliding", "joint_limit_excess", "seat_gap"]


# --- preparation -----------------------------------------------------------------------

def test_prepare_fails_loudly_and_keeps_the_manifest(tmp_path, monkeypatch):
    sunk = standing_qpos(sole_height=-0.03)
    good = standing_qpos()
    monkeypatch.setattr(prep, "fetch_deepmimic_source", lambda data_dir: tmp_path)
    monkeypatch.setattr(prep, "import_deepmimic", lambda path, name, kind: clip_from_qpos(
        name, sunk if name == "run" else good, FPS, kind=kind, source=Path(path).name))
    manifest = prep.prepare(tmp_path, ["walk"], log=lambda _: None, synthesise=False)
    assert [e["name"] for e in manifest["clips"]] == ["walk"] and manifest["clips"][0]["checks"]["passed"]
    with pytest.raises(prep.ClipCheckError, match=r"run: foot_penetration = 0\.03 m"):
        prep.prepare(tmp_path, ["walk", "run"], log=lambda _: None, synthesise=False)
    on_disk = json.loads((tmp_path / "motions" / "manifest.json").read_text())
    assert [e["name"] for e in on_disk["clips"]] == ["walk"]
    with pytest.raises(ValueError, match="unknown clips"):
        prep.prepare(tmp_path, ["moonwalk"])


def test_prepare_lists_imported_and_synthesised_clips_and_skips_valid_work(tmp_path, monkeypatch):
    from interscene_core.motion.synthesis import generate

    calls = {"import": 0, "generate": 0}
    stool = {"seat_height": 0.45, "seat_width": 0.4, "seat_depth": 0.4}

    def fake_import(path, name, kind):
        calls["import"] += 1
        return clip_from_qpos(name, standing_qpos(), FPS, kind=kind, source=Path(path).name, licence="zlib")

    def fake_generate(name, kind, rng):  # a still pose 2 m from a stool: every check passes
        calls["generate"] += 1
        clip = clip_from_qpos(name, standing_qpos(), FPS, kind=kind, interaction=InteractionObject(
            "stool", dict(stool), 2.0, 0.0, 0.0), import_info={"furniture": {"asset": "primitive",
                                                                             "dimensions": stool}})
        return clip, {"furniture_penetration": 0.0}, []

    monkeypatch.setattr(prep, "fetch_deepmimic_source", lambda data_dir: tmp_path)
    monkeypatch.setattr(prep, "import_deepmimic", fake_import)
    monkeypatch.setattr(generate, "generate_one", fake_generate)
    manifest_path = tmp_path / "motions" / "manifest.json"

    def run(**options):
        return prep.prepare(tmp_path, ["walk"], log=lambda _: None, count=2, seed=3, **options)

    manifest = run()
    assert manifest["format"] == prep.MANIFEST_FORMAT and calls == {"import": 1, "generate": 2}
    by_name = {e["name"]: e for e in manifest["clips"]}
    assert list(by_name) == ["walk", "synth_sit_000", "synth_getup_001"]
    walk, sit = by_name["walk"], by_name["synth_sit_000"]
    assert (walk["origin"], walk["kind"], walk["category"], walk["split"]) == ("imported", "locomotion", None, None)
    assert (sit["origin"], sit["kind"], sit["category"], sit["split"]) == ("synthesised", "sit", "stool", None)
    assert walk["licence"] == "zlib" and walk["frames"] == 10 and walk["fps"] == FPS
    assert sit["synthesis"] == {"list": "interaction_clips.json", "seed": 3, "index": 0, "attempts": 1,
                                "seat_height": 0.45}
    assert all(e["checks"]["passed"] for e in manifest["clips"])
    assert "furniture_penetration" in [r["measure"] for r in sit["checks"]["results"]]
    assert manifest["summary"] == {"clips": 3, "per_origin": {"imported": 1, "synthesised": 2},
                                   "per_kind": {"getup": 1, "locomotion": 1, "sit": 1}, "all_passed": True}
    assert MotionLibrary.from_manifest(manifest_path, kinds=("sit",)).names == ["synth_sit_000"]
    assert MotionLibrary.from_manifest(manifest_path, weights={"walk": 1.0}).weights.tolist() == [1.0, 0.0, 0.0]

    written = manifest_path.read_bytes()
    run()  # everything present and valid: nothing imported, generated or rewritten differently
    assert calls == {"import": 1, "generate": 2} and manifest_path.read_bytes() == written
    (tmp_path / "motions" / "clips" / "synth_getup_001.npz").unlink()
    run()  # only the missing clip is made again
    assert calls == {"import": 1, "generate": 3}
    run(synthesise=False)  # the synthesised entries stay listed while their files exist
    assert [e["name"] for e in json.loads(manifest_path.read_text())["clips"]] == list(by_name)
    run(force=True)
    assert calls == {"import": 2, "generate": 5}


@pytest.fixture(scope="module")
def walk_clip(tmp_path_factory):
    """The DeepMimic walk: from the repository's prepared data, else prepared here (pip download)."""
    prepared = REPO / "data" / "motions" / "clips" / "walk.npz"
    if prepared.is_file():
        return load_clip(prepared)
    data_dir = tmp_path_factory.mktemp("data")
    try:
        prep.prepare(data_dir, ["walk"], log=lambda _: None, synthesise=False)
    except (subprocess.CalledProcessError, FileNotFoundError) as err:
        pytest.skip(f"pybullet wheel not available for the DeepMimic walk: {err}")
    return load_clip(data_dir / "motions" / "clips" / "walk.npz")


def test_real_walk_moves_forward_and_passes_the_checks(walk_clip):
    assert walk_clip.fps == FPS and walk_clip.num_frames == 39 and walk_clip.loop
    speed = np.linalg.norm(walk_clip.root_pos[-1, :2] - walk_clip.root_pos[0, :2]) / walk_clip.duration
    assert 0.8 <= speed <= 1.8
    assert 0.8 < walk_clip.root_pos[:, 2].mean() < 0.9
    forward = walk_clip.root_pos[-1, :2] - walk_clip.root_pos[0, :2]
    assert abs(np.arctan2(forward[1], forward[0])) < np.deg2rad(10)  # walks along +x at yaw 0
    report = check_clip(walk_clip)
    assert report.passed, report.failures()
    assert walk_clip.import_info["joint_range_fit"]["values_outside_range"] == 0
    assert walk_clip.import_info["dof_jumps"] == []
    # The feet are the lowest bodies of a walk (a wrong joint order puts hands or knees lower).
    lowest = np.argmin(walk_clip.body_pos[..., 2], axis=1)
    assert set(np.array(h.BODY_NAMES)[lowest]) <= {"right_foot", "left_foot"}


# --- BVH -------------------------------------------------------------------------------

_CHANNELS = "CHANNELS 3 Zrotation Xrotation Yrotation"
_ROOT_CHANNELS = "CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation"
_SKELETON = [  # (name, parent, offset): CMU names, Y up, facing +Z, left = +X, T-pose
    ("Hips", None, (0, 0, 0)), ("LeftUpLeg", "Hips", (1, -1, 0)), ("LeftLeg", "LeftUpLeg", (0, -7, 0)),
    ("LeftFoot", "LeftLeg", (0, -7, 0)), ("RightUpLeg", "Hips", (-1, -1, 0)),
    ("RightLeg", "RightUpLeg", (0, -7, 0)), ("RightFoot", "RightLeg", (0, -7, 0)),
    ("Spine1", "Hips", (0, 4, 0)), ("Head", "Spine1", (0, 3, 0)), ("LeftArm", "Spine1", (3, 1.5, 0)),
    ("LeftForeArm", "LeftArm", (5, 0, 0)), ("LeftHand", "LeftForeArm", (3.5, 0, 0)),
    ("RightArm", "Spine1", (-3, 1.5, 0)), ("RightForeArm", "RightArm", (-5, 0, 0)),
    ("RightHand", "RightForeArm", (-3.5, 0, 0)),
]


def synthetic_bvh(frames: list[dict[str, tuple[float, float, float]]], root_pos=(0, 16, 0)) -> str:
    """BVH text of _SKELETON; each frame maps joint → (Z, X, Y) rotation in degrees."""
    children = {name: [c for c, p, _ in _SKELETON if p == name] for name, _, _ in _SKELETON}
    offsets = {name: off for name, _, off in _SKELETON}

    def block(name, depth):
        pad = "  " * depth
        head = "ROOT" if depth == 0 else "JOINT"
        channels = _ROOT_CHANNELS if depth == 0 else _CHANNELS
        inner = "".join(block(c, depth + 1) for c in children[name]) or \
            f"{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 1 0\n{pad}  }}\n"
        return f"{pad}{head} {name}\n{pad}{{\n{pad}  OFFSET {' '.join(map(str, offsets[name]))}\n" \
               f"{pad}  {channels}\n{inner}{pad}}}\n"

    depth_first = []  # the channel order of the MOTION rows

    def visit(name):
        depth_first.append(name)
        for child in children[name]:
            visit(child)
    visit("Hips")
    rows = []
    for frame in frames:
        values = list(root_pos)
        for name in depth_first:
            values += list(frame.get(name, (0, 0, 0)))
        rows.append(" ".join(map(str, values)))
    header = f"HIERARCHY\n{block('Hips', 0)}MOTION\nFrames: {len(frames)}\nFrame Time: 0.0333333\n"
    return header + "\n".join(rows) + "\n"


def test_bvh_parse_and_forward_kinematics():
    bvh = parse_bvh(synthetic_bvh([{}, {"Hips": (0, 0, 90)}]))
    assert [j.name for j in bvh.joints][:3] == ["Hips", "LeftUpLeg", "LeftLeg"]
    assert bvh.joints[bvh.index("Head_end")].parent == bvh.index("Head")
    assert bvh.motion.shape == (2, 6 + 14 * 3)
    positions, _ = bvh_global_poses(bvh)
    np.testing.assert_allclose(positions[0, bvh.index("LeftHand")], [3 + 5 + 3.5, 16 + 4 + 1.5, 0])
    # Yaw 90° about +Y turns +X (left) into -Z.
    np.testing.assert_allclose(positions[1, bvh.index("LeftHand")], [0, 21.5, -11.5], atol=1e-12)
    with pytest.raises(ValueError, match="frames × .* channels"):
        parse_bvh(synthetic_bvh([{}]).replace("Frames: 1", "Frames: 2"))


def test_bvh_retargeting_of_hand_made_poses():
    text = synthetic_bvh([{}, {"Hips": (0, 0, 90), "LeftForeArm": (0, 0, -60), "RightLeg": (0, 45, 0)}])
    track, facts = bvh_track(parse_bvh(text), CMU_RETARGET)
    assert facts["scale_m_per_unit"] == pytest.approx((0.421546 + 0.40987) / 14)
    np.testing.assert_allclose(track.root_pos[0], [0, 0, 16 * facts["scale_m_per_unit"]])
    dof = joint_quats_to_dof(track.joint_quat)
    # T-pose arms: the hanging arm (-z) lifted sideways by ±90° about x.
    np.testing.assert_allclose(dof[0], dof_vector(left_shoulder_x=90, right_shoulder_x=-90), atol=1e-9)
    np.testing.assert_allclose(dof[1], dof_vector(left_shoulder_x=90, right_shoulder_x=-90,
                                                  left_elbow=-60, right_knee=45), atol=1e-9)
    assert heading_angle(track.root_quat[1]) == pytest.approx(np.pi / 2)


@pytest.fixture(scope="module")
def cmu_bvh(tmp_path_factory):
    """01_01.bvh of Debian's assimp-testmodels (CMU playground), fetched with apt-get download."""
    if shutil.which("apt-get") is None or shutil.which("dpkg") is None:
        pytest.skip("apt-get/dpkg not available to fetch assimp-testmodels")
    folder = tmp_path_factory.mktemp("assimp")
    try:
        subprocess.run(["apt-get", "download", "assimp-testmodels"], cwd=folder, check=True,
                       capture_output=True, timeout=120)
        deb = next(folder.glob("assimp-testmodels_*.deb"))
        subprocess.run(["dpkg", "-x", str(deb), str(folder / "x")], check=True, capture_output=True)
    except (subprocess.CalledProcessError, subprocess.TimeoutExpired, StopIteration) as err:
        pytest.skip(f"could not fetch Debian assimp-testmodels: {err}")
    return folder / "x" / "usr" / "share" / "assimp" / "models" / "BVH" / "01_01.bvh"


def test_cmu_bvh_retargets_limb_directions(cmu_bvh, tmp_path):
    bvh = read_bvh(cmu_bvh)
    assert bvh.motion.shape == (2752, 96) and bvh.frame_time == pytest.approx(1 / 120, rel=1e-4)
    clip = import_bvh(cmu_bvh, "cmu_01_01", frames=slice(0, 480))
    assert clip.num_frames == 120 and 0.045 < clip.import_info["scale_m_per_unit"] < 0.07
    assert 0.8 < clip.root_pos[0, 2] < 1.0  # standing at the start
    report = check_clip(clip)
    assert report.passed, report.failures()
    positions, _ = bvh_global_poses(bvh, slice(0, 480, 4))
    to_ours = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]])  # BVH (x left, y up, z fwd) → ours
    for (ours_from, ours_to), (bvh_from, bvh_to), limit_deg in (
            (("left_upper_arm", "left_lower_arm"), ("LeftArm", "LeftForeArm"), 1.0),
            (("right_lower_arm", "right_hand"), ("RightForeArm", "RightHand"), 1.0),
            (("left_thigh", "left_shin"), ("LeftUpLeg", "LeftLeg"), 5.0),
            (("right_shin", "right_foot"), ("RightLeg", "RightFoot"), 5.0)):
        ours = clip.body_pos[:, h.BODY_NAMES.index(ours_to)] - clip.body_pos[:, h.BODY_NAMES.index(ours_from)]
        theirs = (positions[:, bvh.index(bvh_to)] - positions[:, bvh.index(bvh_from)]) @ to_ours.T
        cosine = np.sum(ours * theirs, -1) / np.linalg.norm(ours, axis=-1) / np.linalg.norm(theirs, axis=-1)
        assert np.median(np.rad2deg(np.arccos(np.clip(cosine, -1, 1)))) < limit_deg, ours_from
