"""The seated posture report (seated_report.py): figures of hand-made poses, rows per object."""

import json

import numpy as np
import pytest

from interscene_core.humanoid import DOF_NAMES
from interscene_training.seated_poses import SeatedPoseDatabase
from interscene_training.seated_report import (COLUMNS, KNEES, database_rows, posture_figures, rows_markdown,
                                               seated_report_command)


def pose(x=0.0, y=0.0, z=0.9, yaw=0.0, knee=0.0):
    qpos = np.zeros(35)
    qpos[:3] = x, y, z
    qpos[3:7] = np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)
    qpos[7 + np.array(KNEES)] = knee
    return qpos


def test_knee_dofs_are_the_two_knees():
    assert sorted(DOF_NAMES[i] for i in KNEES) == ["left_knee", "right_knee"]


def test_figures_of_hand_made_poses():
    straight = posture_figures(pose())
    assert straight["root_height"][0] == pytest.approx(0.9)
    assert straight["knee_flexion"][0] == pytest.approx(0.0)
    bent = posture_figures(pose(knee=np.pi / 2))
    assert bent["knee_flexion"][0] == pytest.approx(90.0)
    assert bent["feet_ahead"][0] < straight["feet_ahead"][0] - 0.2  # a bent knee swings the shin back
    assert bent["feet_height"][0] > straight["feet_height"][0] + 0.2
    # the same pose moved and turned: the figures are in the character's own heading frame
    moved = posture_figures(pose(x=3.0, y=-1.0, yaw=2.0, knee=np.pi / 2))
    for c in COLUMNS:
        assert moved[c][0] == pytest.approx(bent[c][0], abs=1e-9)


def test_database_rows_average_per_object(tmp_path):
    qpos = np.stack([pose(z=0.5, knee=1.0), pose(z=0.7, knee=1.4), pose(z=0.8, knee=0.5)])
    objects = [{"category": "sofa", "seat_height": 0.42}, {"category": "chair", "seat_height": 0.40},
               {"category": "stool", "seat_height": 0.7}]
    database = SeatedPoseDatabase(qpos, np.zeros((3, 34)), np.array([0, 0, 1]), objects, {"posture": "sit"})
    rows = database_rows(database)
    assert [(r["source"], r["states"]) for r in rows] == [("#1 chair", 1), ("#0 sofa", 2)]  # by seat height
    assert rows[1]["root_height"] == pytest.approx(0.6)
    assert rows[1]["knee_flexion"] == pytest.approx(np.degrees(1.2))
    assert "| #0 sofa | 0.42 | 2 | 0.60 |" in rows_markdown(rows, "t")
    database.save(tmp_path / "db")
    seated_report_command(["--database", str(tmp_path / "db"), "--json", str(tmp_path / "r.json")])
    assert len(json.loads((tmp_path / "r.json").read_text())[str(tmp_path / "db")]) == 2


def test_bad_inputs_exit_with_a_message(tmp_path):
    with pytest.raises(SystemExit, match="give --database"):
        seated_report_command([])
    with pytest.raises(SystemExit, match="missing"):
        seated_report_command(["--database", str(tmp_path / "none")])


def test_clip_rows_take_the_first_seated_frame_of_get_up_clips():
    from interscene_core.motion.clip import InteractionObject, clip_from_qpos
    from interscene_training.seated_report import clip_rows

    frames = np.stack([pose(z=0.9), pose(z=0.45, knee=1.5), pose(z=0.5, knee=1.0), pose(z=0.9)])
    chair = InteractionObject(category="chair", dimensions={"seat_height": 0.41}, x=0.5, y=0.0, yaw=np.pi)
    getup = clip_from_qpos("g", frames, 30.0, kind="getup", interaction=chair, annotations={"seated": (1, 3)},
                           import_info={"furniture": {"dimensions": {"seat_height": 0.41}}})
    sit = clip_from_qpos("s", frames, 30.0, kind="sit", interaction=chair, annotations={"seated": (1, 3)})
    rows = clip_rows([sit, getup])
    assert len(rows) == 1 and rows[0]["source"] == "g chair" and rows[0]["seat_height"] == pytest.approx(0.41)
    assert rows[0]["root_height"] == pytest.approx(0.45) and rows[0]["knee_flexion"] == pytest.approx(np.degrees(1.5))
