"""Backplay, the reverse curriculum over RSI clip frames: window, frontier, widening, state."""

import numpy as np
import pytest

from interscene_training.tasks.backplay import FRONTIER, Backplay, lead_times

LEADS = np.array([0.0, 0.0, 0.3, 0.6, 0.9, 1.2])


def frontier_summary(count, success):
    return {f"episode/by_start/{FRONTIER}/count": float(count),
            f"episode/by_start/{FRONTIER}/success": success}


def test_lead_times_hand_values():
    np.testing.assert_allclose(lead_times([0.5, 1.0, 1.5, 0.2], [1.0, 1.0, 1.0, np.nan]), [0.5, 0.0, 0.0, 0.0])


def test_window_and_frontier_band_set_the_start_probabilities():
    backplay = Backplay(np.ones(6), LEADS, window=0.5, step=0.25)
    np.testing.assert_array_equal(backplay.frontier(), [False, False, True, False, False, False])
    # half uniform over the window's three frames, half on the band's one frame
    np.testing.assert_allclose(backplay.probabilities(), [1 / 6, 1 / 6, 1 / 6 + 1 / 2, 0, 0, 0])
    base = np.array([1.0, 1.0, 2.0, 1.0, 1.0, 0.0])  # e.g. phase weights: frame 5 never drawn
    backplay = Backplay(base, LEADS, window=0.5, step=0.25, frontier_share=0.0)
    np.testing.assert_allclose(backplay.probabilities(), [0.25, 0.25, 0.5, 0, 0, 0])
    assert backplay.max_window == pytest.approx(0.9)


def test_the_window_widens_only_after_enough_frontier_successes():
    backplay = Backplay(np.ones(6), LEADS, window=0.5, step=0.25, success=0.5, episodes=200)
    assert backplay.observe({}) == {"curriculum/backplay_window": 0.5}
    backplay.observe(frontier_summary(150, 0.6))  # 90 of 150: not enough episodes yet
    out = backplay.observe(frontier_summary(100, 0.3))  # 120 of 250 = 0.48 < 0.5: stays, counts reset
    assert out["curriculum/backplay_frontier_success"] == pytest.approx(0.48) and backplay.window == 0.5
    out = backplay.observe(frontier_summary(200, 0.5))
    assert out["curriculum/backplay_window"] == 0.75 and backplay.frontier()[3]
    backplay.observe(frontier_summary(200, 0.9))
    assert backplay.window == 1.0 and not backplay.complete
    backplay.observe(frontier_summary(200, 0.9))
    assert backplay.window == pytest.approx(1.2) and backplay.complete  # capped at the earliest frame
    assert backplay.probabilities()[5] > 0


def test_the_held_metric_needs_a_task_that_reports_it():
    backplay = Backplay(np.ones(6), LEADS, window=0.5, step=0.25, episodes=10, metric="held")
    backplay.observe({"episode/by_start/rsi_frontier/count": 10.0, "episode/by_start/rsi_frontier/held": 0.6})
    assert backplay.window == 0.75
    with pytest.raises(ValueError, match="no such episode measure"):
        backplay.observe(frontier_summary(10, 1.0))  # success and finished only


def test_empty_bands_are_skipped_and_state_round_trips():
    backplay = Backplay(np.ones(2), np.array([0.0, 1.0]), window=0.25, step=0.25)
    assert backplay.window == 1.0  # bands (0, 0.25], ..., (0.5, 0.75] hold no frame
    backplay = Backplay(np.ones(6), LEADS, window=0.5, step=0.25, episodes=200)
    backplay.observe(frontier_summary(50, 1.0))
    again = Backplay(np.ones(6), LEADS, window=0.5, step=0.25, episodes=200)
    again.restore({**backplay.state(), "window": 0.75})
    assert again.window == 0.75 and again.state()["count"] == 50
    with pytest.raises(ValueError, match="must be > 0"):
        Backplay(np.ones(6), LEADS, window=0.0)



def test_the_finished_metric_counts_early_finishes_not_root_successes():
    """A get-up frontier whose roots reach the target but never finish upright does not widen."""
    backplay = Backplay(np.ones(6), LEADS, window=0.5, step=0.25, episodes=200, metric="finished")
    summary = frontier_summary(200, 1.0) | {f"episode/by_start/{FRONTIER}/finished": 0.2}
    out = backplay.observe(summary)
    assert out["curriculum/backplay_frontier_success"] == pytest.approx(0.2) and backplay.window == 0.5
    backplay.observe(frontier_summary(200, 0.0) | {f"episode/by_start/{FRONTIER}/finished": 0.7})
    assert backplay.window == 0.75
    with pytest.raises(ValueError, match="metric"):
        Backplay(np.ones(6), LEADS, window=0.5, metric="upright")
