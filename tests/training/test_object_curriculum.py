"""The object curriculum: success-weighted draws of the standing starts' furniture."""

import numpy as np
import pytest

from interscene_training.config import TrainConfig
from interscene_training.env import TaskEnv
from interscene_training.tasks import make_task
from interscene_training.tasks.object_curriculum import ObjectCurriculum


def test_rates_and_probabilities_hand_values():
    curriculum = ObjectCurriculum(2, share=1.0, decay=0.5, floor=0.0)
    np.testing.assert_allclose(curriculum.rates(), [0.5, 0.5])  # no episodes yet
    curriculum.record(np.array([0, 0, 1]), np.array([True, True, False]))
    # object 0: s = 0.5 * 1 + 1 = 1.5, c = 1.5 -> (1.5 + 0.5) / 2.5 = 0.8; object 1: s 0, c 1 -> 0.25
    np.testing.assert_allclose(curriculum.successes, [1.5, 0.0])
    np.testing.assert_allclose(curriculum.counts, [1.5, 1.0])
    np.testing.assert_allclose(curriculum.rates(), [0.8, 0.25])
    np.testing.assert_allclose(curriculum.probabilities(), [0.2 / 0.95, 0.75 / 0.95])
    half = ObjectCurriculum(2, share=0.5, decay=0.5, floor=0.0)
    half.successes, half.counts = curriculum.successes.copy(), curriculum.counts.copy()
    np.testing.assert_allclose(half.probabilities(), [0.5 * 0.2 / 0.95 + 0.25, 0.5 * 0.75 / 0.95 + 0.25])


def test_draws_follow_the_failures_and_keep_every_object():
    curriculum = ObjectCurriculum(4, share=0.8, decay=0.9)
    for _ in range(50):
        curriculum.record(np.arange(4), np.array([True, True, True, False]))
    draws = np.bincount(curriculum.draw(20000, np.random.default_rng(0)), minlength=4) / 20000
    expected = curriculum.probabilities()
    np.testing.assert_allclose(draws, expected, atol=0.01)
    assert draws[3] > 0.6 and draws[:3].min() > 0.05  # the failing object most, the others still drawn
    summary = curriculum.summary()
    assert summary["curriculum/objects_failing_share"] == pytest.approx(0.25)
    assert summary["curriculum/object_episodes"] == 200.0
    assert curriculum.summary()["curriculum/object_episodes"] == 0.0  # counted since the last summary


def test_state_round_trip_and_mismatch():
    curriculum = ObjectCurriculum(3, share=0.5)
    curriculum.record(np.array([2]), np.array([True]))
    other = ObjectCurriculum(3, share=0.5)
    other.restore(curriculum.state())
    np.testing.assert_array_equal(other.rates(), curriculum.rates())
    with pytest.raises(ValueError, match="3 objects, the task has 4"):
        ObjectCurriculum(4, share=0.5).restore(curriculum.state())
    with pytest.raises(ValueError, match="share"):
        ObjectCurriculum(3, share=1.5)


def sit_env(num_envs, **sit):
    config = TrainConfig()
    config.env.num_envs, config.env.num_threads = num_envs, 1
    config.sit.num_objects = 4
    for k, v in sit.items():
        setattr(config.sit, k, v)
    return TaskEnv(make_task("sit", config, num_envs), config.env, seed=3)


def test_the_sit_task_records_ended_standing_episodes_by_object():
    env = sit_env(8, object_curriculum=1.0, object_curriculum_decay=1.0, approach_share=0.5)
    env.reset()
    task = env.task
    assert task.object_curriculum.counts.sum() == 0  # the first reset ends no episode
    objects = task.object_index.copy()
    reached = np.zeros(8, dtype=bool)
    reached[:3] = True
    task._reached[:] = reached
    env.restart(np.arange(8))
    expected = np.zeros(4)
    np.add.at(expected, objects[reached], 1.0)  # one episode per env, decay 1: plain counts
    np.testing.assert_allclose(task.object_curriculum.successes, expected)
    np.testing.assert_allclose(task.object_curriculum.counts, np.bincount(objects, minlength=4))
    assert not task._reached.any()  # the new episodes start unreached
    state = task.curriculum_state()["objects"]
    fresh = sit_env(8, object_curriculum=1.0)
    fresh.task.restore_curriculum_state({"objects": state})
    np.testing.assert_allclose(fresh.task.object_curriculum.counts, task.object_curriculum.counts)
    env.close()
    fresh.close()


def test_the_sit_task_marks_reached_episodes_and_evaluation_stays_uniform():
    env = sit_env(4, object_curriculum=1.0)
    env.reset()
    task = env.task
    task.target[:] = env.batch.root_pos  # the character stands on its target
    env.step(np.zeros((4, 28)))
    assert task._reached.all()
    env.close()
    evaluation = sit_env(64, object_curriculum=1.0)
    evaluation.task.eval_mode = True
    evaluation.task.object_curriculum.successes[:] = [100.0, 100.0, 100.0, 0.0]
    evaluation.task.object_curriculum.counts[:] = 100.0
    evaluation.reset()
    assert not evaluation.task._counted.any()
    assert np.bincount(evaluation.task.object_index, minlength=4)[:3].min() > 5  # not the failing one only
    evaluation.close()
