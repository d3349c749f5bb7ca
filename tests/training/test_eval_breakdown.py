"""Results by the seated start, by the furniture object, by the seat, by the start heading and by the
start distance (eval_breakdown.py): hand-made trials,
the merge of seeds, the breakdowns in a real get-up evaluation, and the training filter on raised
feet."""

import numpy as np
import pytest

from interscene_training.eval_breakdown import (breakdown_markdown, combine_breakdowns, combine_object_breakdowns,
                                                distance_breakdown, distance_labels, heading_breakdown, heading_errors,
                                                heading_labels, object_breakdown, object_breakdown_markdown,
                                                object_label, seat_breakdown, seat_labels, start_breakdown,
                                                start_distances)
from interscene_training.evaluate import combine, evaluate, markdown_table
from interscene_training.tasks.getup import GetupTask
from test_getup_task import config_on_small_database


def test_breakdown_by_hand():
    height = np.array([0.45, 0.55, 0.65, 0.78, 0.80, 0.50])
    feet = np.array([0.05, 0.06, 0.05, 0.06, 0.05, 0.44])  # the last: legs stretched out
    success = np.array([True, False, True, True, True, False])
    upright = np.array([False, False, True, True, True, False])
    held = np.array([False, False, False, True, False, False])
    fell = np.array([True, True, False, False, False, True])
    raised, low, middle, high = start_breakdown(height, feet, success, upright, held, fell)
    assert (raised["band"], raised["trials"], raised["fall_rate"]) == ("feet raised (> 0.20 m)", 1, 1.0)
    assert (low["band"], low["trials"], low["success_rate"], low["fall_rate"]) == \
        ("feet down, root < 0.60 m", 2, 0.5, 1.0)
    assert (middle["band"], middle["trials"], middle["upright_success_rate"]) == ("feet down, root 0.60-0.70 m", 1, 1.0)
    assert (high["band"], high["trials"], high["held_success_rate"]) == ("feet down, root >= 0.70 m", 2, 0.5)
    empty = start_breakdown(np.array([0.5]), np.array([0.05]), success[:1], upright[:1], None, fell[:1])
    assert empty[3] == {"band": "feet down, root >= 0.70 m", "trials": 0, "success_rate": None,
                        "upright_success_rate": None, "held_success_rate": None, "fall_rate": None}
    assert empty[1]["held_success_rate"] is None and empty[1]["success_rate"] == 1.0
    merged = combine_breakdowns([start_breakdown(height, feet, success, upright, held, fell), empty])
    assert merged[1]["trials"] == 3 and merged[1]["success_rate"] == 2 / 3
    assert merged[1]["held_success_rate"] == 0.0  # the seed without held figures is left out
    assert merged[3]["trials"] == 2 and merged[3]["held_success_rate"] == 0.5
    assert "| feet down, root < 0.60 m | 3 | 66.7% |" in breakdown_markdown(merged)


def test_object_breakdown_by_hand():
    assert object_label("chair", {"seat_height": 0.451, "seat_depth": 0.5}) == "chair seat_height 0.45, seat_depth 0.50"
    assert object_label("sofa", {}) == "sofa"
    labels = ["#1 sofa", "#0 chair", "#1 sofa", "#1 sofa"]
    success = np.array([True, False, False, True])
    fell = np.array([False, True, False, False])
    sofa, chair = object_breakdown(labels, {"success_rate": success, "lying_success_rate": None, "fall_rate": fell})
    assert sofa == {"object": "#1 sofa", "trials": 3, "success_rate": 2 / 3, "upright_success_rate": None,
                    "lying_success_rate": None, "held_success_rate": None, "fall_rate": 0.0}
    assert (chair["object"], chair["trials"], chair["success_rate"], chair["fall_rate"]) == ("#0 chair", 1, 0.0, 1.0)
    other_seed = object_breakdown(["#0 chair"], {"success_rate": np.array([True]), "fall_rate": np.array([False])})
    merged = combine_object_breakdowns([[sofa, chair], other_seed])
    assert [(r["object"], r["trials"], r["success_rate"]) for r in merged] == [("#1 sofa", 3, 2 / 3),
                                                                              ("#0 chair", 2, 0.5)]
    table = object_breakdown_markdown(merged)
    assert table.splitlines()[0] == "| object | trials | success | falls |"  # no row judges lying
    assert "| #0 chair | 2 | 50.0% | 50.0% |" in table


def test_seat_breakdown_by_hand():
    assert seat_labels(["chair", "stool", "sofa", "bed"], [0.45, 0.5, 0.62, None]) == [
        "chair, seat < 0.50 m", "stool, seat 0.50-0.60 m", "sofa, seat >= 0.60 m", "bed"]
    rows = seat_breakdown(["stool", "chair", "stool"], [0.7, 0.3, 0.65],
                          {"success_rate": np.array([True, True, False]), "fall_rate": np.array([False] * 3)})
    assert [(r["object"], r["trials"], r["success_rate"]) for r in rows] == [
        ("chair, seat < 0.50 m", 1, 1.0), ("stool, seat >= 0.60 m", 2, 0.5)]
    assert object_breakdown_markdown(rows, header="seat").startswith("| seat | trials |")


def test_getup_evaluation_reports_the_breakdown(tmp_path):
    config, _ = config_on_small_database(tmp_path, 4)  # standing states: feet down, root at 0.89 m
    config.task = "getup"
    config.env.num_threads = 1
    result = evaluate(lambda obs: np.zeros((len(obs), 28)), config, trials=4, seed=0, episode_seconds=0.3)
    rows = result.by_start
    assert [r["trials"] for r in rows] == [0, 0, 0, 4]
    assert rows[3]["success_rate"] == result.success_rate and rows[3]["fall_rate"] == result.fall_rate
    row = {k: v for k, v in vars(result).items() if k != "trial_records"} | {"seed": 0}
    total = combine([row, row])
    assert total["by_start"][3]["trials"] == 8
    assert sum(r["trials"] for r in result.by_object) == 4
    assert sum(r["trials"] * r["success_rate"] for r in result.by_object) == pytest.approx(4 * result.success_rate)
    assert total["by_object"][0]["trials"] == 2 * result.by_object[0]["trials"]
    assert sum(r["trials"] for r in result.by_seat) == 4 and total["by_seat"][0]["trials"] == 2 * result.by_seat[0]["trials"]
    assert result.by_heading is None and result.by_distance is None  # seated starts: no walk
    table = markdown_table([row], total, "getup")
    assert "By the seated start" in table and "By the furniture object" in table and "seat-top height" in table
    assert "start heading" not in table


def test_training_can_leave_out_starts_with_raised_feet(tmp_path):
    config, database = config_on_small_database(tmp_path)
    database.qpos[:2, 2] += 0.3  # the whole body 0.3 m up: feet ~0.36 m above the floor
    database.save(tmp_path / "db")
    config.getup.max_start_feet_height = 0.2
    task = GetupTask(config.getup, 64, "train")
    np.testing.assert_array_equal(task.start_rows, [2, 3, 4, 5])
    starts = task.sample_starts(np.arange(64), np.random.default_rng(0))
    assert (starts.qpos[:, 2] < 0.9).all()  # no raised state drawn
    assert len(GetupTask(config.getup, 4, "test").start_rows) == 6  # evaluation: the whole database
    config.getup.max_start_feet_height = 0.01
    with pytest.raises(ValueError, match="max-start-feet-height"):
        GetupTask(config.getup, 4, "train")


def test_heading_breakdown_by_hand():
    # root at the origin, target 1 m along +x: heading 0 faces it, pi/2 is side-on, -3pi/4 and pi face away
    root = np.zeros((5, 2))
    target = np.tile([1.0, 0.0], (5, 1))
    heading = np.array([0.0, np.pi / 2, -3 * np.pi / 4, np.pi, 2 * np.pi - 0.1])
    errors = heading_errors(root, heading, target)
    np.testing.assert_allclose(errors, [0.0, 90.0, 135.0, 180.0, np.degrees(0.1)], atol=1e-9)
    # the target behind the root turns the same headings around
    np.testing.assert_allclose(heading_errors(np.array([[2.0, 0.0]]), np.array([np.pi]), np.array([[1.0, 0.0]])), [0.0])
    assert heading_labels(errors) == ["heading error 000-045 deg", "heading error 090-135 deg",
                                      "heading error 135-180 deg", "heading error 135-180 deg",
                                      "heading error 000-045 deg"]
    rows = heading_breakdown(errors, {"success_rate": np.array([True, False, False, False, False]),
                                      "fall_rate": np.array([False, False, True, False, True])})
    assert [(r["object"], r["trials"], r["success_rate"], r["fall_rate"]) for r in rows] == [
        ("heading error 000-045 deg", 2, 0.5, 0.5), ("heading error 090-135 deg", 1, 0.0, 0.0),
        ("heading error 135-180 deg", 2, 0.0, 0.5)]


def test_distance_breakdown_by_hand():
    root = np.zeros((5, 2))
    target = np.array([[0.5, 0.0], [0.0, 1.0], [3.0, 4.0], [-2.9, 0.0], [0.0, -7.0]])
    distances = start_distances(root, target)
    np.testing.assert_allclose(distances, [0.5, 1.0, 5.0, 2.9, 7.0])
    assert distance_labels(distances) == ["start distance 0-1 m", "start distance 1-2 m", "start distance 4+ m",
                                          "start distance 2-3 m", "start distance 4+ m"]
    rows = distance_breakdown(distances, {"success_rate": np.array([True, True, False, True, False]),
                                          "fall_rate": np.array([False, False, True, False, False])})
    assert [(r["object"], r["trials"], r["success_rate"], r["fall_rate"]) for r in rows] == [
        ("start distance 0-1 m", 1, 1.0, 0.0), ("start distance 1-2 m", 1, 1.0, 0.0),
        ("start distance 2-3 m", 1, 1.0, 0.0), ("start distance 4+ m", 2, 0.0, 0.5)]


def test_sit_evaluation_counts_each_trial_on_the_object_it_started_on():
    """Trials that end early (here all fall: the zero action bends the knees) reset onto new
    objects; the seat and object rows both keep the object each trial started on."""
    from interscene_training.config import TrainConfig

    config = TrainConfig()
    config.task, config.motions, config.seed, config.torch_threads = "sit", "", 1, 1
    config.env.num_threads, config.sit.num_objects = 1, 6
    result = evaluate(lambda obs: np.zeros((len(obs), 28)), config, trials=12, seed=0, episode_seconds=3.0)
    assert result.fall_rate == 1.0
    object_categories, seat_categories = {}, {}
    for r in result.by_object:
        category = r["object"].split()[1]
        object_categories[category] = object_categories.get(category, 0) + r["trials"]
    for r in result.by_seat:
        category = r["object"].split(",")[0]
        seat_categories[category] = seat_categories.get(category, 0) + r["trials"]
    assert seat_categories == object_categories and sum(seat_categories.values()) == 12
    assert sum(r["trials"] for r in result.by_heading) == 12  # ring starts: every trial in one heading band
    assert all(r["object"].startswith("heading error") for r in result.by_heading)
    assert sum(r["trials"] for r in result.by_distance) == 12  # the ring: 1-5 m from the object
    assert all(r["object"].startswith("start distance") for r in result.by_distance)
    row = {k: v for k, v in vars(result).items() if k != "trial_records"} | {"seed": 0}
    total = combine([row, row])
    assert sum(r["trials"] for r in total["by_heading"]) == 24
    assert "By the start heading's angle to the target" in markdown_table([row], total, "sit")
    assert sum(r["trials"] for r in total["by_distance"]) == 24
    assert "By the start distance to the target" in markdown_table([row], total, "sit")
    assert len(result.trial_records) == 12 and all(r["fell"] for r in result.trial_records)
    assert all(1.0 <= r["start_distance_m"] <= 5.0 + 1e-6 for r in result.trial_records)


def test_trial_records_and_csv(tmp_path):
    """Per-trial rows: hand-made arrays of two trials, missing figures empty, booleans as 0/1."""
    import csv

    from interscene_training.eval_report import TRIAL_COLUMNS, trial_records, write_trials_csv

    label = "#3 " + object_label("chair", {"seat_height": 0.45})
    records = trial_records([label, "#5 chair"], np.array([1.5, 4.2]), np.array([10.0, 170.0]),
                            np.array([0.9, 0.9]), np.array([0.06, 0.06]), np.array([True, False]), None, None,
                            np.array([True, False]), np.array([False, True]), np.array([2.5, np.nan]),
                            np.array([0.05, 1.7]), np.array([0.031, np.inf]), np.array([20.0, 3.2]),
                            np.array([0.004, 0.0]))
    assert records[0]["object"] == label and records[1]["object"] == "#5 chair"
    assert records[0]["error_mm"] == 31.0 and records[1]["error_mm"] is None  # no success: no error
    assert records[1]["first_success_s"] is None and records[1]["upright"] is None
    path = tmp_path / "trials.csv"
    write_trials_csv([r | {"seed": 7} for r in records], path)
    rows = list(csv.DictReader(path.open()))
    assert tuple(rows[0]) == TRIAL_COLUMNS and len(rows) == 2
    assert (rows[0]["seed"], rows[0]["success"], rows[0]["held"], rows[0]["fell"]) == ("7", "1", "1", "0")
    assert (rows[1]["success"], rows[1]["fell"], rows[1]["upright"], rows[1]["time_to_fall_s"]) == ("0", "1", "", "3.2")
    assert rows[0]["max_penetration_mm"] == "4.0" and rows[1]["start_heading_error_deg"] == "170.0"
