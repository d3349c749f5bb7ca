"""Get-up results by seated root height (eval_breakdown.py): hand-made trials, the merge of seeds,
and the breakdown in a real get-up evaluation."""

import numpy as np

from interscene_training.config import TrainConfig
from interscene_training.eval_breakdown import breakdown_markdown, combine_breakdowns, seat_height_breakdown
from interscene_training.evaluate import combine, evaluate, markdown_table
from test_getup_task import small_database


def test_breakdown_by_hand():
    height = np.array([0.45, 0.55, 0.65, 0.78, 0.80])
    success = np.array([True, False, True, True, True])
    upright = np.array([False, False, True, True, True])
    held = np.array([False, False, False, True, False])
    fell = np.array([True, True, False, False, False])
    low, middle, high = seat_height_breakdown(height, success, upright, held, fell)
    assert (low["band"], low["trials"], low["success_rate"], low["fall_rate"]) == ("root < 0.60 m", 2, 0.5, 1.0)
    assert (middle["band"], middle["trials"], middle["upright_success_rate"]) == ("0.60-0.70 m", 1, 1.0)
    assert (high["band"], high["trials"], high["held_success_rate"]) == ("root >= 0.70 m", 2, 0.5)
    empty = seat_height_breakdown(np.array([0.5]), success[:1], upright[:1], None, fell[:1])
    assert empty[2] == {"band": "root >= 0.70 m", "trials": 0, "success_rate": None,
                        "upright_success_rate": None, "held_success_rate": None, "fall_rate": None}
    assert empty[0]["held_success_rate"] is None and empty[0]["success_rate"] == 1.0
    merged = combine_breakdowns([seat_height_breakdown(height, success, upright, held, fell), empty])
    assert merged[0]["trials"] == 3 and merged[0]["success_rate"] == 2 / 3
    assert merged[0]["held_success_rate"] == 0.0  # the seed without held figures is left out
    assert merged[2]["trials"] == 2 and merged[2]["held_success_rate"] == 0.5
    assert "| root < 0.60 m | 3 | 66.7% |" in breakdown_markdown(merged)


def test_getup_evaluation_reports_the_breakdown(tmp_path):
    database, _ = small_database(4)  # standing states: all in the top band
    database.save(tmp_path / "db")
    config = TrainConfig()
    config.task = "getup"
    config.getup.database = config.getup.test_database = str(tmp_path / "db")
    config.env.num_threads = 1
    result = evaluate(lambda obs: np.zeros((len(obs), 28)), config, trials=4, seed=0, episode_seconds=0.3)
    rows = result.by_start_height
    assert [r["trials"] for r in rows] == [0, 0, 4]
    assert rows[2]["success_rate"] == result.success_rate and rows[2]["fall_rate"] == result.fall_rate
    row = vars(result) | {"seed": 0}
    total = combine([row, row])
    assert total["by_start_height"][2]["trials"] == 8
    assert "By the seated root height" in markdown_table([row], total, "getup")
