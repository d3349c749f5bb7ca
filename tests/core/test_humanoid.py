"""The humanoid definition and the compiled MuJoCo model built from it."""

import dataclasses
import subprocess
import sys

import mujoco
import numpy as np
import pytest

from interscene_core import humanoid as h


@pytest.fixture(scope="module")
def model():
    return h.build_humanoid_model()


def test_names_and_offsets():
    assert h.NUM_BODIES == 15 and len(h.BODY_NAMES) == 15
    assert h.BODY_NAMES[0] == "pelvis" and h.BODY_NAMES[-1] == "left_foot"
    assert len(h.JOINT_NAMES) == 12 and h.NUM_DOF == 28 == len(h.DOF_NAMES)
    assert h.DOF_OFFSETS == (0, 3, 6, 9, 10, 13, 14, 17, 18, 21, 24, 25)
    assert h.DOF_NAMES[:3] == ("abdomen_x", "abdomen_y", "abdomen_z")
    assert h.DOF_NAMES[9] == "right_elbow" and h.DOF_NAMES[17] == "right_knee"
    assert h.DOF_NAMES[27] == "left_ankle_z"
    assert h.KEY_BODY_NAMES == ("right_hand", "left_hand", "right_foot", "left_foot")


def test_ranges_gains_and_limits_per_dof():
    knee = h.DOF_NAMES.index("left_knee")
    assert np.rad2deg(h.DOF_RANGE_LOW[knee]) == pytest.approx(0.0)
    assert np.rad2deg(h.DOF_RANGE_HIGH[knee]) == pytest.approx(160.0)
    shoulder_x = h.DOF_NAMES.index("right_shoulder_x")
    assert np.rad2deg([h.DOF_RANGE_LOW[shoulder_x], h.DOF_RANGE_HIGH[shoulder_x]]) == pytest.approx([-180, 45])
    left_hip_z = h.DOF_NAMES.index("left_hip_z")
    assert np.rad2deg([h.DOF_RANGE_LOW[left_hip_z], h.DOF_RANGE_HIGH[left_hip_z]]) == pytest.approx([-35, 60])
    assert h.KP[0] == 1000 and h.KD[0] == 100 and h.TORQUE_LIMIT[0] == 200
    assert h.KP[knee] == 500 and h.TORQUE_LIMIT[knee] == 150 and h.ARMATURE[knee] == 0.02
    assert h.ARMATURE[h.DOF_NAMES.index("neck_y")] == 0.01
    assert np.all(h.DOF_RANGE_LOW <= 0) and np.all(h.DOF_RANGE_HIGH >= 0)  # zero pose is legal


def test_model_layout_contract(model):
    assert (model.nq, model.nv, model.nu, model.nbody) == (35, 34, 28, 16)
    assert model.joint(0).name == "root" and model.jnt_type[0] == mujoco.mjtJoint.mjJNT_FREE
    assert [model.body(i + 1).name for i in range(15)] == list(h.BODY_NAMES)
    for i, name in enumerate(h.DOF_NAMES):
        joint = model.joint(name)
        assert joint.qposadr[0] == 7 + i and joint.dofadr[0] == 6 + i
        assert model.actuator(i).name == name
        assert model.actuator_trnid[i, 0] == joint.id


def test_model_joint_and_actuator_parameters(model):
    np.testing.assert_allclose(model.jnt_range[1:, 0], h.DOF_RANGE_LOW, atol=1e-12)
    np.testing.assert_allclose(model.jnt_range[1:, 1], h.DOF_RANGE_HIGH, atol=1e-12)
    np.testing.assert_allclose(model.dof_armature[6:], h.ARMATURE)
    np.testing.assert_array_equal(model.dof_damping, 0.0)  # damping lives on the actuators
    np.testing.assert_allclose(model.actuator_gainprm[:, 0], h.KP)
    np.testing.assert_allclose(model.actuator_biasprm[:, :3], np.stack([0 * h.KP, -h.KP, -h.KD], axis=1))
    np.testing.assert_allclose(model.actuator_forcerange, np.stack([-h.TORQUE_LIMIT, h.TORQUE_LIMIT], axis=1))
    np.testing.assert_allclose(model.actuator_ctrlrange, np.stack([h.DOF_RANGE_LOW, h.DOF_RANGE_HIGH], axis=1))
    assert model.actuator_ctrllimited.all() and model.actuator_forcelimited.all()


def test_ranges_do_not_depend_on_the_compiler_angle_unit():
    spec = mujoco.MjSpec()
    spec.compiler.degree = False
    h.add_humanoid(spec)
    np.testing.assert_allclose(spec.compile().jnt_range[1:, 1], h.DOF_RANGE_HIGH, atol=1e-12)


def test_masses_match_the_reference(model):
    reference = {"pelvis": 10.0, "torso": 12.0, "head": 3.9, "upper_arm": 1.5, "lower_arm": 1.0,
                 "hand": 0.5, "thigh": 4.5, "shin": 3.0, "foot": 1.0}
    for i, name in enumerate(h.BODY_NAMES):
        key = name.removeprefix("right_").removeprefix("left_")
        assert model.body_mass[i + 1] == pytest.approx(reference[key], rel=0.01), name
    # Pelvis by hand: two spheres of 2226 kg/m^3.
    assert model.body_mass[1] == pytest.approx(4 / 3 * np.pi * (0.09**3 + 0.07**3) * 2226, rel=1e-9)
    assert model.body_mass.sum() == pytest.approx(49.0, abs=0.3)
    from_definition = h.body_masses_from_definition()
    np.testing.assert_allclose(model.body_mass[1:], [from_definition[n] for n in h.BODY_NAMES], rtol=1e-9)


def test_standing_pose_geometry(model):
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    foot_bottom = data.geom_xpos[model.geom("right_foot").id][2] - 0.0275
    assert foot_bottom == pytest.approx(0.89 - 0.421546 - 0.40987 - 0.05, abs=1e-9)
    assert data.ncon == 0  # no self-intersection in the zero pose, feet clear of the floor


def test_self_collision_enabled_and_friction(model):
    assert np.all(model.geom_contype > 0) and np.all(model.geom_conaffinity > 0)
    np.testing.assert_allclose(model.geom_friction, np.tile(h.CONTACT_FRICTION, (model.ngeom, 1)))


def test_physics_config(model):
    assert model.opt.timestep == pytest.approx(1 / 120)
    assert model.opt.integrator == mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    np.testing.assert_allclose(model.opt.gravity, [0, 0, -9.81])
    with pytest.raises(ValueError):
        h.PhysicsConfig(substeps=2)
    with pytest.raises(ValueError):
        h.PhysicsConfig(integrator="leapfrog")
    h.PhysicsConfig(timestep=1 / 60, substeps=2)


def test_fingerprint_is_stable_and_sensitive(monkeypatch):
    first = h.humanoid_fingerprint()
    assert len(first) == 64 and first == h.humanoid_fingerprint()
    changed_knee = dataclasses.replace(h.BODIES[10].joint, kp=501)
    bodies = list(h.BODIES)
    bodies[10] = dataclasses.replace(h.BODIES[10], joint=changed_knee)
    monkeypatch.setattr(h, "BODIES", tuple(bodies))
    assert h.humanoid_fingerprint() != first


def test_constants_import_without_mujoco():
    code = ("import sys; import interscene_core.humanoid, interscene_core.actions, "
            "interscene_core.state, interscene_core.rotations; sys.exit('mujoco' in sys.modules)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
