"""Action ↔ PD target mapping with hand-derived offsets and scales."""

import numpy as np
import pytest

from interscene_core import actions as act
from interscene_core.humanoid import DOF_NAMES, DOF_RANGE_HIGH, DOF_RANGE_LOW, NUM_DOF

deg = np.deg2rad


def dof(name):
    return DOF_NAMES.index(name)


@pytest.mark.parametrize("name, offset_deg, scale_deg", [
    ("right_knee", 80.0, 0.7 * 160.0),
    ("left_knee", 80.0, 0.7 * 160.0),
    ("right_elbow", -80.0, 0.7 * 160.0),
    ("abdomen_x", 0.0, 1.2 * 90.0),  # largest |limit| of abdomen is y's 90
    ("abdomen_z", 0.0, 1.2 * 90.0),
    ("neck_y", 0.0, 1.2 * 60.0),
    ("right_shoulder_x", 0.0, 180.0),  # min(1.2·180°, π)
    ("left_shoulder_z", 0.0, 180.0),
    ("right_hip_y", 0.0, 1.2 * 140.0),
    ("left_ankle_x", 0.0, 1.2 * 55.0),
])
def test_offset_and_scale(name, offset_deg, scale_deg):
    assert act.PD_OFFSET[dof(name)] == pytest.approx(deg(offset_deg))
    assert act.PD_SCALE[dof(name)] == pytest.approx(deg(scale_deg))


def test_zero_action_bends_knees_to_80_degrees():
    targets = act.action_to_pd_target(np.zeros(NUM_DOF))
    assert targets[dof("right_knee")] == pytest.approx(deg(80))
    assert targets[dof("left_elbow")] == pytest.approx(deg(-80))
    three_dof = [i for i, n in enumerate(DOF_NAMES) if n[-2:] in ("_x", "_y", "_z")]
    assert len(three_dof) == 24
    np.testing.assert_array_equal(targets[three_dof], 0.0)


def test_actions_are_clamped_to_unit_box():
    ones = act.action_to_pd_target(np.ones(NUM_DOF))
    np.testing.assert_allclose(act.action_to_pd_target(np.full(NUM_DOF, 5.0)), ones)
    assert ones[dof("right_knee")] == pytest.approx(deg(80 + 112))
    np.testing.assert_allclose(act.action_to_pd_target(-np.ones(NUM_DOF)), act.PD_OFFSET - act.PD_SCALE)


def test_round_trip_vectorised():
    a = np.random.default_rng(3).uniform(-1, 1, size=(5, 2, NUM_DOF))
    targets = act.action_to_pd_target(a)
    assert targets.shape == (5, 2, NUM_DOF)
    np.testing.assert_allclose(act.pd_target_to_action(targets), a, atol=1e-12)


def test_every_joint_range_is_reachable_inside_the_unit_box():
    for bound in (DOF_RANGE_LOW, DOF_RANGE_HIGH):
        assert np.all(np.abs(act.pd_target_to_action(bound)) <= 1.0 + 1e-12)


def test_standing_pose():
    np.testing.assert_array_equal(act.STANDING_POSE_TARGETS, np.zeros(NUM_DOF))
    assert not act.STANDING_POSE_TARGETS.flags.writeable
    knee_action = act.pd_target_to_action(act.STANDING_POSE_TARGETS)[dof("right_knee")]
    assert knee_action == pytest.approx(-80 / 112)


def test_clamp_to_joint_ranges():
    wild = np.full((3, NUM_DOF), 10.0)
    np.testing.assert_array_equal(act.clamp_to_joint_ranges(wild), np.broadcast_to(DOF_RANGE_HIGH, (3, NUM_DOF)))
    np.testing.assert_array_equal(act.clamp_to_joint_ranges(-wild[0]), DOF_RANGE_LOW)


def test_validate_accepts_in_range_targets_unchanged():
    targets = np.linspace(0.1, 0.9, NUM_DOF) * DOF_RANGE_HIGH
    ok, clamped, reason = act.validate_pd_targets(list(targets))
    assert ok and reason == ""
    np.testing.assert_array_equal(clamped, targets)


def test_validate_clamps_and_names_the_dofs():
    targets = np.zeros(NUM_DOF)
    targets[dof("right_knee")] = deg(170)
    targets[dof("neck_x")] = deg(-90)
    ok, clamped, reason = act.validate_pd_targets(targets)
    assert ok and "right_knee" in reason and "neck_x" in reason and "2 target" in reason
    assert clamped[dof("right_knee")] == pytest.approx(deg(160))
    assert clamped[dof("neck_x")] == pytest.approx(deg(-50))


@pytest.mark.parametrize("bad, words", [
    (np.zeros(27), "shape (27,)"),
    (np.zeros((1, NUM_DOF)), "shape (1, 28)"),
    (["a"] * NUM_DOF, "not numeric"),
    (np.r_[np.nan, np.zeros(NUM_DOF - 1)], "abdomen_x"),
    (np.r_[np.zeros(NUM_DOF - 1), np.inf], "left_ankle_z"),
])
def test_validate_rejects_with_a_reason(bad, words):
    ok, clamped, reason = act.validate_pd_targets(bad)
    assert not ok and clamped is None and words in reason
