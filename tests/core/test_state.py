"""CharacterState extraction against MuJoCo's own per-body velocity function."""

import dataclasses

import mujoco
import numpy as np
import pytest

from interscene_core import humanoid as h
from interscene_core.rotations import normalise, quat_rotate
from interscene_core.state import (CharacterIndex, character_qpos_qvel, character_state_from_mjdata,
                                   validate_character_state)


def model_with_static_body_first():
    """A scene-like model: a static box body precedes the character in the body list."""
    spec = mujoco.MjSpec()
    h.configure_physics(spec)
    table = spec.worldbody.add_body(name="table", pos=(3.0, 0.0, 0.4))
    table.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=(0.4, 0.4, 0.4))
    h.add_humanoid(spec)
    return spec.compile()


def random_moving_data(model, seed):
    rng = np.random.default_rng(seed)
    data = mujoco.MjData(model)
    data.qpos[:3] = rng.uniform(-1, 1, 3) + [0, 0, 1]
    data.qpos[3:7] = normalise(rng.normal(size=4))
    data.qpos[7:] = rng.uniform(h.DOF_RANGE_LOW, h.DOF_RANGE_HIGH)
    data.qvel[:] = rng.normal(scale=2.0, size=model.nv)
    mujoco.mj_forward(model, data)
    return data


@pytest.mark.parametrize("build", [h.build_humanoid_model, model_with_static_body_first])
def test_body_velocities_match_mj_object_velocity(build):
    model = build()
    data = random_moving_data(model, seed=11)
    state = character_state_from_mjdata(model, data, step=4)
    assert state.step == 4 and state.time == data.time
    for i, name in enumerate(h.BODY_NAMES):
        body_id = model.body(name).id
        expected = np.zeros(6)  # [angular, linear] at the body frame origin (XBODY), world axes
        mujoco.mj_objectVelocity(model, data, mujoco.mjtObj.mjOBJ_XBODY, body_id, expected, 0)
        np.testing.assert_allclose(state.body_ang_vel[i], expected[:3], atol=1e-10, err_msg=name)
        np.testing.assert_allclose(state.body_lin_vel[i], expected[3:], atol=1e-10, err_msg=name)
        np.testing.assert_allclose(state.body_pos[i], data.xpos[body_id])
        np.testing.assert_allclose(state.body_quat[i], data.xquat[body_id])


def test_root_fields_are_world_frame():
    model = h.build_humanoid_model()
    data = random_moving_data(model, seed=5)
    state = character_state_from_mjdata(model, data, step=0)
    np.testing.assert_allclose(state.root_lin_vel, data.qvel[:3])
    np.testing.assert_allclose(state.root_lin_vel, state.body_lin_vel[0], atol=1e-10)
    np.testing.assert_allclose(state.root_ang_vel, state.body_ang_vel[0], atol=1e-10)
    np.testing.assert_allclose(quat_rotate(state.root_quat, data.qvel[3:6]), state.root_ang_vel)
    np.testing.assert_allclose(state.root_pos, state.body_pos[0])
    np.testing.assert_allclose(state.dof_pos, data.qpos[7:])
    np.testing.assert_allclose(state.dof_vel, data.qvel[6:])


def test_state_owns_its_arrays():
    model = h.build_humanoid_model()
    data = random_moving_data(model, seed=2)
    state = character_state_from_mjdata(model, data, step=0)
    before = dataclasses.replace(state)
    mujoco.mj_step(model, data)
    mujoco.mj_forward(model, data)
    for field in dataclasses.fields(state):
        np.testing.assert_array_equal(getattr(state, field.name), getattr(before, field.name))
        assert not np.shares_memory(np.asarray(getattr(state, field.name)), data.qpos)


def test_qpos_qvel_round_trip():
    model = model_with_static_body_first()
    data = random_moving_data(model, seed=9)
    qpos, qvel = character_qpos_qvel(character_state_from_mjdata(model, data, step=0))
    np.testing.assert_allclose(qpos, data.qpos, atol=1e-12)
    np.testing.assert_allclose(qvel, data.qvel, atol=1e-12)


def test_index_finds_the_character_after_a_static_body():
    index = CharacterIndex.from_model(model_with_static_body_first())
    np.testing.assert_array_equal(index.body_ids, np.arange(2, 17))
    assert index.root_qpos_adr == 0 and index.root_dof_adr == 0
    np.testing.assert_array_equal(index.dof_qpos_adr, np.arange(7, 35))
    np.testing.assert_array_equal(index.actuator_ids, np.arange(28))


def test_validation_reports_shape_nan_and_quaternion_norm():
    model = h.build_humanoid_model()
    state = character_state_from_mjdata(model, random_moving_data(model, seed=1), step=0)
    assert validate_character_state(state) == (True, "")
    ok, reason = validate_character_state(dataclasses.replace(state, dof_pos=np.zeros(27)))
    assert not ok and "dof_pos" in reason and "(27,)" in reason
    bad_vel = state.body_lin_vel.copy()
    bad_vel[3, 1] = np.nan
    ok, reason = validate_character_state(dataclasses.replace(state, body_lin_vel=bad_vel))
    assert not ok and "body_lin_vel is not finite" in reason
    ok, reason = validate_character_state(dataclasses.replace(state, root_quat=2 * state.root_quat))
    assert not ok and "unit" in reason
