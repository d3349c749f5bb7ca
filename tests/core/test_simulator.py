"""Simulator: reset, PD targets, stepping, state consistency, divergence and standing physics."""

import mujoco
import numpy as np
import pytest

from interscene_core import humanoid as h
from interscene_core.actions import STANDING_POSE_TARGETS
from interscene_core.rotations import quat_rotate
from interscene_core.simulator import Simulator
from interscene_core.state import character_state_from_mjdata


@pytest.fixture
def sim():
    return Simulator(h.build_humanoid_model())


def dof(name):
    return h.DOF_NAMES.index(name)


def test_default_reset_is_the_standing_pose(sim):
    state = sim.state()
    np.testing.assert_allclose(state.root_pos, [0, 0, h.SPAWN_HEIGHT])
    np.testing.assert_allclose(state.root_quat, [1, 0, 0, 0])
    np.testing.assert_array_equal(state.dof_pos, 0.0)
    np.testing.assert_array_equal(sim.pd_targets, STANDING_POSE_TARGETS)
    assert sim.time == 0.0 and sim.step_count == 0 and sim.last_reset_reason == "requested"


def test_step_control_advances_four_physics_steps(sim):
    sim.step_control()
    sim.step_control()
    assert sim.step_count == 2 and sim.state().step == 2
    assert sim.time == pytest.approx(2 * 4 / 120)


def test_reset_uses_the_start_keyframe_when_present():
    spec = mujoco.MjSpec()
    h.configure_physics(spec)
    h.add_humanoid(spec)
    qpos = np.zeros(35)
    qpos[:7] = [1.0, 2.0, 0.95, 0, 0, 0, 1]  # facing -x
    qpos[7 + dof("left_knee")] = 0.5
    spec.add_key(name="start", qpos=qpos)
    sim = Simulator(spec.compile())
    np.testing.assert_allclose(sim.state().root_pos, [1.0, 2.0, 0.95])
    assert sim.pd_targets[dof("left_knee")] == pytest.approx(0.5)


def test_reset_to_given_state_and_bad_shapes(sim):
    qpos = sim.model.qpos0.copy()
    qpos[7 + dof("right_elbow")] = -1.0
    qvel = np.zeros(sim.model.nv)
    qvel[2] = 0.5
    sim.step_control()
    sim.reset(qpos, qvel, reason="test")
    state = sim.state()
    assert state.dof_pos[dof("right_elbow")] == pytest.approx(-1.0) and state.root_lin_vel[2] == 0.5
    assert sim.step_count == 0 and sim.last_reset_reason == "test"
    assert sim.pd_targets[dof("right_elbow")] == pytest.approx(-1.0)
    with pytest.raises(ValueError):
        sim.reset(qpos[:-1])
    with pytest.raises(ValueError):
        sim.reset(qvel=np.full(sim.model.nv, np.nan))


def test_invalid_targets_keep_the_last_valid_ones(sim):
    targets = np.zeros(h.NUM_DOF)
    targets[dof("right_knee")] = 0.4
    assert sim.set_pd_targets(targets) == (True, "")
    ok, reason = sim.set_pd_targets(np.full(h.NUM_DOF, np.nan))
    assert not ok and "non-finite" in reason
    assert sim.pd_targets[dof("right_knee")] == pytest.approx(0.4)
    targets[dof("right_knee")] = 9.0
    ok, reason = sim.set_pd_targets(targets)
    assert ok and "right_knee" in reason
    assert sim.pd_targets[dof("right_knee")] == pytest.approx(h.DOF_RANGE_HIGH[dof("right_knee")])


def test_state_after_stepping_matches_a_fresh_forward_pass(sim):
    sim.set_pd_targets(np.random.default_rng(0).uniform(h.DOF_RANGE_LOW, h.DOF_RANGE_HIGH))
    for _ in range(5):
        sim.step_control()
    state = sim.state()
    fresh = mujoco.MjData(sim.model)
    fresh.qpos[:], fresh.qvel[:] = sim.data.qpos, sim.data.qvel
    mujoco.mj_forward(sim.model, fresh)
    expected = character_state_from_mjdata(sim.model, fresh, step=5)
    np.testing.assert_allclose(state.body_pos, expected.body_pos, atol=1e-12)
    np.testing.assert_allclose(state.body_lin_vel, expected.body_lin_vel, atol=1e-9)


def test_elbow_tracks_its_pd_target(sim):
    targets = np.zeros(h.NUM_DOF)
    targets[dof("right_elbow")] = np.deg2rad(-90)
    sim.set_pd_targets(targets)
    for _ in range(30):
        sim.step_control()
    # Gravity on the forearm and hand is ~2 N·m against kp = 300 N·m/rad: well under a degree.
    assert np.rad2deg(sim.state().dof_pos[dof("right_elbow")]) == pytest.approx(-90, abs=1.0)


def test_physics_config_is_written_into_the_model():
    model = h.build_humanoid_model()
    sim = Simulator(model, h.PhysicsConfig(timestep=1 / 60, substeps=2))
    assert model.opt.timestep == pytest.approx(1 / 60)
    sim.step_control()
    assert sim.time == pytest.approx(2 / 60)


def test_divergence_detection_and_recovery(sim):
    assert not sim.diverged() and sim.reset_if_diverged() == ""
    sim.step_control()
    sim.data.qvel[4] = np.nan
    assert sim.divergence_reason() == "non-finite qvel"
    assert sim.reset_if_diverged() == "non-finite qvel"
    assert not sim.diverged() and sim.step_count == 0
    assert sim.last_reset_reason == "diverged: non-finite qvel"
    sim.data.warning[int(mujoco.mjtWarning.mjWARN_BADQACC)].number = 1
    assert "mjWARN_BADQACC" in sim.divergence_reason()


def test_standing_pose_holds_for_ten_seconds(sim):
    sim.set_pd_targets(STANDING_POSE_TARGETS)
    start_height = sim.state().root_pos[2]
    heights, up_z = [], []
    for _ in range(300):  # 10 s at 30 Hz
        sim.step_control()
        state = sim.state()
        heights.append(state.root_pos[2])
        up_z.append(quat_rotate(state.root_quat, [0.0, 0.0, 1.0])[2])
    assert sim.time == pytest.approx(10.0)
    assert np.max(np.abs(np.array(heights) - start_height)) < 0.05
    assert np.min(up_z) > np.cos(np.deg2rad(10))
    assert state.body_pos[h.BODY_NAMES.index("head"), 2] > 1.3
    assert not sim.diverged()
