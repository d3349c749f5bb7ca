"""Fallen states beside furniture: collected where get-ups fall, replayed on the same furniture."""

from __future__ import annotations

import json
import math
import pathlib

import mujoco
import numpy as np
import pytest

from interscene_core.episode_checks import fallen_mask
from interscene_core.humanoid import BODY_NAMES, SPAWN_HEIGHT
from interscene_training.floor_rollouts import Rollouts, StartStates
from interscene_training.furniture_falls import SECONDS, load_falls, main
from interscene_training.object_pool import sample_primitive_objects
from interscene_training.seated_poses import SeatedPoseDatabase, object_record

REPO = pathlib.Path(__file__).resolve().parents[2]


def toppling_database(path: pathlib.Path, n: int = 4) -> None:
    """Standing states tipped 60 degrees forward about y beside two training chairs, from which
    the get-up policy falls (sometimes after catching itself for a while)."""
    objects = sample_primitive_objects(("chair",), 2, "train")
    qpos = np.zeros((n, 35))
    qpos[:, 0] = 0.6                       # in front of the seat
    qpos[:, 2] = SPAWN_HEIGHT
    half = math.radians(60.0) / 2.0
    qpos[:, 3:7] = [math.cos(half), 0.0, math.sin(half), 0.0]
    SeatedPoseDatabase(qpos, np.zeros((n, 34)), np.arange(n) % 2, [object_record(o) for o in objects],
                       {"source": "test"}).save(path)


def test_collected_falls_are_fallen_and_replay_on_their_furniture(tmp_path):
    toppling_database(tmp_path / "db")
    out = tmp_path / "falls"
    assert main(["collect", "--policy", str(REPO / "policies" / "getup"), "--database", str(tmp_path / "db"),
                 "--split", "train", "--count", "3", "--num-envs", "4", "--out", str(out)]) == 0
    falls = load_falls(str(out))
    assert len(falls) == 3 and falls.meta["kept"] == 3 and falls.meta["falls"] >= 3
    assert set(falls.model_index.tolist()) <= {0, 1}
    with np.load(f"{out}.npz") as f:
        assert np.all((f["fall_time"] > 0) & (f["fall_time"] <= SECONDS))
    for k in range(len(falls)):
        model = falls.models[falls.model_index[k]]
        data = mujoco.MjData(model)
        data.qpos[:] = falls.qpos[k]
        data.mocap_pos[0], data.mocap_quat[0] = falls.object_pos[k], falls.object_quat[k]
        mujoco.mj_kinematics(model, data)
        heights = np.array([data.body(name).xpos[2] for name in BODY_NAMES])
        assert fallen_mask(heights)        # the fall rule (the environment's and the scheduler's) holds here
    rollouts = Rollouts(envs=3, models=falls.models)
    try:
        result = rollouts.run([_hold_schedule()], falls, seconds=0.3)
    finally:
        rollouts.close()
    assert result["score"].shape == (1, 3) and np.all(np.isfinite(result["score"]))


def _hold_schedule():
    from interscene_core.floor_rise import KeyframeSchedule

    zero = [0.0] * 28
    return KeyframeSchedule("facedown", zero, [zero], [0.5])


def test_start_sets_join_only_on_shared_models():
    floor = StartStates(np.zeros((2, 35)), np.zeros((2, 34)), np.zeros(2, dtype=np.int64), np.zeros((2, 3)),
                        np.tile([1.0, 0, 0, 0], (2, 1)), ("a",))
    with pytest.raises(ValueError, match="only starts without furniture"):
        floor.on_models(("b",))
    with pytest.raises(ValueError, match="share one models tuple"):
        StartStates.concatenate([floor, StartStates(floor.qpos, floor.qvel, floor.model_index, floor.object_pos,
                                                    floor.object_quat, ("b",))])


def test_the_optimiser_runs_on_open_floor_and_furniture_starts_together(tmp_path):
    from interscene_core.floor_rise import KeyframeSchedule
    from interscene_training import floor_keyframes

    toppling_database(tmp_path / "db")
    falls = tmp_path / "falls"
    assert main(["collect", "--policy", str(REPO / "policies" / "getup"), "--database", str(tmp_path / "db"),
                 "--split", "train", "--count", "2", "--num-envs", "4", "--out", str(falls)]) == 0
    out = tmp_path / "schedule.json"
    _hold_schedule().save(tmp_path / "init.json")
    assert floor_keyframes.main(["optimise", "--clip", "facedown", "--any-orientation", "--init",
                                 str(tmp_path / "init.json"), "--starts", "1", "--falls", str(falls),
                                 "--falls-starts", "2", "--generations", "1", "--population", "2",
                                 "--seconds", "1.5", "--out", str(out)]) == 0
    assert KeyframeSchedule.load(out).clip == "facedown"
    log = json.loads(out.with_suffix(".log.json").read_text())
    assert len(log) == 1 and {"best_stood_floor", "best_stood_furniture", "mean_score"} <= set(log[0])
    # The test split is for measuring only.
    (tmp_path / "falls.json").write_text(json.dumps(json.loads((tmp_path / "falls.json").read_text())
                                                    | {"split": "test"}))
    with pytest.raises(SystemExit, match="training ones"):
        floor_keyframes.main(["optimise", "--clip", "facedown", "--init", str(tmp_path / "init.json"), "--falls",
                              str(falls), "--starts", "1", "--generations", "1", "--population", "2", "--out", str(out)])
