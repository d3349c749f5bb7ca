"""Optimising floor-rise schedules: the perturbation CMA-ES searches over, and batched rollouts
(the schedule itself and its controller: tests/core/test_floor_rise.py)."""

from __future__ import annotations

import math
import pathlib

import numpy as np
import pytest

from interscene_core.humanoid import NUM_DOF
from interscene_core.floor_rise import KeyframeSchedule
from interscene_training.floor_keyframes import perturbed
from interscene_training.floor_rollouts import Rollouts, StartStates
from interscene_training.tasks.reach import FAR_AWAY


def two_key_schedule() -> KeyframeSchedule:
    arrange = np.zeros(NUM_DOF)
    keys = np.zeros((2, NUM_DOF))
    keys[0, 17] = 1.0          # right knee to 1 rad after 0.5 s
    keys[1, 17] = 2.0          # then to 2 rad after 1 s more
    return KeyframeSchedule("facedown", arrange.tolist(), keys.tolist(), [0.5, 1.0], arrange_s=1.0)


def test_perturbation_clips_to_joint_ranges_and_scales_durations():
    schedule = two_key_schedule()
    theta = np.zeros(2 * NUM_DOF + 2)
    theta[17] = 5.0                        # far past the knee's 2.79 rad limit
    theta[2 * NUM_DOF:] = [math.log(2.0), 9.0]
    moved = perturbed(schedule, theta)
    assert np.asarray(moved.keys)[0, 17] == pytest.approx(2.79, abs=0.01)
    np.testing.assert_allclose(moved.durations, [1.0, 1.0 * math.exp(1.5)])


def test_a_short_rollout_reports_per_schedule_and_state():
    rollouts = Rollouts(envs=4)
    try:
        qpos = np.zeros((2, 35))
        qpos[:, 2] = 0.12                                                    # lying on its back
        qpos[:, 3:7] = [math.sqrt(0.5), 0.0, -math.sqrt(0.5), 0.0]
        starts = StartStates(qpos, np.zeros((2, 34)), np.zeros(2, dtype=np.int64), np.tile(FAR_AWAY, (2, 1)),
                             np.tile([1.0, 0.0, 0.0, 0.0], (2, 1)), rollouts.models)
        result = rollouts.run([two_key_schedule(), two_key_schedule()], starts, seconds=0.5)
    finally:
        rollouts.close()
    assert result["stood"].shape == result["score"].shape == (2, 2)
    assert np.all(result["switched_s"] == -1.0)                       # no balance policy: no hand-over
    assert np.all(result["stood"] == 0.0) and np.all(np.isfinite(result["score"]))


def test_export_then_evaluate_the_deployed_controller(tmp_path):
    from interscene_training import floor_keyframes

    paths = []
    for clip in ("facedown", "faceup"):
        schedule = two_key_schedule()
        schedule.clip = clip
        paths.append(tmp_path / f"{clip}.json")
        schedule.save(paths[-1])
    follow = pathlib.Path(__file__).resolve().parents[2] / "policies" / "follow" / "policy.json"
    out = tmp_path / "getup_floor"
    assert floor_keyframes.main(["export", "--schedules", ",".join(map(str, paths)), "--balance", str(follow),
                                 "--out", str(out)]) == 0
    summary = floor_keyframes.evaluate_checkpoint(str(out), states=3, seconds=2.0)
    assert summary["states"] == 3 and summary["split"] == "test"
    assert sum(v["states"] for v in summary["by_orientation"].values()) == 3
    assert summary["stood"] == 0            # a knee bend does not lift anyone in 2 s
