"""The floor-rise controller (skill getup_floor): keyframe interpolation, orientation, its checkpoint,
the hand-over to the balance policy, and refusals of bad checkpoints."""

from __future__ import annotations

import json
import math
import pathlib

import numpy as np
import pytest

import interscene_core.learned_controllers  # noqa: F401  (registers the learned skills)
from interscene_core.checkpoint import load_policy
from interscene_core.controllers import make_controller
from interscene_core.features import follow_goal_features, policy_features_from_state
from interscene_core.floor_rise import (FloorRiseController, KeyframeSchedule, forward_up, is_floor_rise, orientation,
                                        save_floor_rise, schedule_targets)
from interscene_core.humanoid import HEAD_BODY_ID, NUM_BODIES, NUM_DOF
from interscene_core.state import CharacterState

FOLLOW = pathlib.Path(__file__).resolve().parents[2] / "policies" / "follow" / "policy.json"
HALF = math.sqrt(0.5)
FACE_DOWN = np.array([HALF, 0.0, HALF, 0.0])    # +90 deg about y: the pelvis' forward axis points down
FACE_UP = np.array([HALF, 0.0, -HALF, 0.0])


def two_key_schedule(clip="facedown", knee=(1.0, 2.0)) -> KeyframeSchedule:
    keys = np.zeros((2, NUM_DOF))
    keys[0, 17], keys[1, 17] = knee                # right knee: 1 rad after 0.5 s, then 2 rad 1 s later
    return KeyframeSchedule(clip, [0.0] * NUM_DOF, keys.tolist(), [0.5, 1.0], arrange_s=1.0)


def state(time, root_quat=FACE_DOWN, root_height=0.15, head_height=0.2, dof=0.4, speed=0.0,
          body_height=0.15) -> CharacterState:
    body_pos = np.zeros((NUM_BODIES, 3))
    body_pos[:, 2] = body_height
    body_pos[0, 2] = root_height
    body_pos[HEAD_BODY_ID, 2] = head_height
    return CharacterState(time=time, step=0, root_pos=np.array([0.3, -0.2, root_height]), root_quat=root_quat,
                          root_lin_vel=np.array([speed, 0.0, 0.0]), root_ang_vel=np.zeros(3),
                          dof_pos=np.full(NUM_DOF, dof),
                          dof_vel=np.zeros(NUM_DOF), body_pos=body_pos,
                          body_quat=np.tile([1.0, 0, 0, 0], (NUM_BODIES, 1)), body_lin_vel=np.zeros((NUM_BODIES, 3)),
                          body_ang_vel=np.zeros((NUM_BODIES, 3)))


def test_targets_go_to_the_arrange_pose_then_through_the_keyframes_and_hold():
    schedule = two_key_schedule()
    start = np.full((2, NUM_DOF), 0.4)
    np.testing.assert_allclose(schedule_targets(schedule, start, 0.5), 0.2)   # half-way from 0.4 to 0
    t = schedule_targets(schedule, start, 1.25)                                # half-way to the first key
    assert t.shape == (2, NUM_DOF) and t[0, 17] == pytest.approx(0.5) and np.count_nonzero(t[0]) == 1
    assert schedule_targets(schedule, start, 2.0)[1, 17] == pytest.approx(1.5)
    assert schedule_targets(schedule, start, 9.0)[0, 17] == pytest.approx(2.0)  # the last key holds


def test_orientation_reads_the_pelvis_forward_axis():
    quats = np.stack([FACE_DOWN, FACE_UP, [1.0, 0, 0, 0]])
    assert orientation(quats).tolist() == ["facedown", "faceup", "side"]
    np.testing.assert_allclose(forward_up(quats), [-1.0, 1.0, 0.0], atol=1e-12)


def test_schedules_are_checked():
    schedule = two_key_schedule()
    schedule.durations = [0.5]
    with pytest.raises(ValueError, match="durations"):
        schedule.check()
    schedule = two_key_schedule()
    schedule.keys[0][3] = math.nan
    with pytest.raises(ValueError, match="finite"):
        schedule.check()


@pytest.fixture
def checkpoint(tmp_path):
    folder = tmp_path / "getup_floor"
    # An absolute balance path (a committed checkpoint stores one relative to its folder).
    save_floor_rise(folder, {"facedown": two_key_schedule(), "faceup": two_key_schedule("faceup", (0.3, 0.6))},
                    str(FOLLOW), {"note": "test"})
    return folder


def test_the_controller_runs_the_schedule_of_its_first_state_then_hands_over_to_the_balance_policy(checkpoint):
    assert is_floor_rise(checkpoint) and not is_floor_rise(FOLLOW)
    controller = make_controller("getup_floor", str(checkpoint))
    assert isinstance(controller, FloorRiseController)
    # Face up at the start: the face-up schedule, from the first state's angles and time.
    np.testing.assert_allclose(controller.pd_targets(state(4.0, FACE_UP), None), 0.4)
    later = state(5.25, FACE_DOWN, dof=0.0)      # orientation and angles of later states do not matter
    assert controller.pd_targets(later, None)[17] == pytest.approx(0.15)
    # Upright enough (head > 1.2 m, root > 0.8 m): the follow policy, asked to stand at this root xy.
    up = state(6.0, np.array([1.0, 0, 0, 0]), root_height=0.85, head_height=1.3)
    follow = load_policy(FOLLOW, skill="follow")
    expected = follow.pd_targets(np.concatenate((policy_features_from_state(up), follow_goal_features(
        up.root_pos, up.root_quat, np.tile(up.root_pos[:2], (10, 1))))))
    np.testing.assert_allclose(controller.pd_targets(up, None), expected)
    # It stays handed over in a crouch below the hand-over heights (the same policy and standing point) ...
    low = state(6.1, root_height=0.6, head_height=0.9, body_height=0.4)
    np.testing.assert_allclose(controller.pd_targets(low, None), follow.pd_targets(np.concatenate((
        policy_features_from_state(low), follow_goal_features(low.root_pos, low.root_quat,
                                                              np.tile(up.root_pos[:2], (10, 1)))))))
    assert controller.handed_over and controller.attempts == 1
    # ... but a fall (head below 0.3 m) starts another attempt: the schedule from this state's angles.
    np.testing.assert_allclose(controller.pd_targets(state(7.0, head_height=0.2, dof=0.1), None), 0.1)
    assert not controller.handed_over and controller.attempts == 2
    assert controller.pd_targets(state(8.25, dof=0.0), None)[17] == pytest.approx(0.5)  # face down; clock from 7 s
    controller.reset()
    assert not controller.handed_over and controller.attempts == 0
    np.testing.assert_allclose(controller.pd_targets(state(0.0), None), 0.4)


def test_bad_checkpoints_are_refused(checkpoint):
    contract = json.loads((checkpoint / "policy.json").read_text())
    (checkpoint / "policy.json").write_text(json.dumps({**contract, "joint_order": contract["joint_order"][::-1]}))
    with pytest.raises(ValueError, match="joint order"):
        FloorRiseController(checkpoint)
    (checkpoint / "policy.json").write_text(json.dumps(contract))
    blob = bytearray((checkpoint / "policy.safetensors").read_bytes())
    blob[-1] ^= 0xFF
    (checkpoint / "policy.safetensors").write_bytes(bytes(blob))
    with pytest.raises(ValueError, match="sha256"):
        FloorRiseController(checkpoint)


def test_schedule_files_round_trip_and_bad_ones_are_refused(tmp_path):
    path = tmp_path / "s.json"
    two_key_schedule().save(path)
    assert KeyframeSchedule.load(path) == two_key_schedule()
    data = json.loads(path.read_text())
    data["durations"] = [0.5]
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="durations"):
        KeyframeSchedule.load(path)


def test_the_controller_holds_the_first_pose_until_the_character_has_settled(checkpoint):
    controller = make_controller("getup_floor", str(checkpoint))
    # Still sliding (0.5 m/s > 0.1 m/s): the first state's pose is held, whatever comes after.
    np.testing.assert_allclose(controller.pd_targets(state(10.0, speed=0.5, dof=0.3), None), 0.3)
    np.testing.assert_allclose(controller.pd_targets(state(11.0, speed=0.5, dof=0.1), None), 0.3)
    # Settled at 11.5 s: the schedule starts there, from that state's angles.
    np.testing.assert_allclose(controller.pd_targets(state(11.5, dof=0.2), None), 0.2)
    np.testing.assert_allclose(controller.pd_targets(state(12.0, speed=0.5), None), 0.1)  # half-way to 0
    # Never settling: the schedule starts after SETTLE_MAX_S (2 s) anyway.
    controller.reset()
    controller.pd_targets(state(0.0, speed=0.5, dof=0.3), None)
    np.testing.assert_allclose(controller.pd_targets(state(1.9, speed=0.5, dof=0.2), None), 0.3)
    np.testing.assert_allclose(controller.pd_targets(state(2.0, speed=0.5, dof=0.2), None), 0.2)


def test_a_schedule_that_ends_without_lifting_the_character_starts_over(checkpoint):
    controller = make_controller("getup_floor", str(checkpoint))
    controller.pd_targets(state(0.0, dof=0.4), None)           # the schedule starts: it ends at 2.5 s
    assert controller.pd_targets(state(3.4, dof=0.3), None)[17] == pytest.approx(2.0)  # holding the last key
    assert controller.attempts == 1
    # 1 s after the last keyframe (STUCK_AFTER_S), still on the floor: a new attempt from this state.
    np.testing.assert_allclose(controller.pd_targets(state(3.6, dof=0.3), None), 0.3)
    assert controller.attempts == 2 and not controller.handed_over
    np.testing.assert_allclose(controller.pd_targets(state(4.1, dof=0.0), None), 0.15)  # half-way to 0
