"""Plausibility measures of evaluation trials: penetration into the furniture and foot sliding."""

import numpy as np

from interscene_core.humanoid import SPAWN_HEIGHT
from interscene_training.object_pool import build_pool, sample_primitive_objects
from interscene_training.plausibility import PlausibilityMeter
from interscene_training.vec_env import VecPhysics


def _physics_with_a_stool(character_xy):
    pool = build_pool(sample_primitive_objects(("stool",), 1, "test"))
    n = len(character_xy)
    physics = VecPhysics(pool.models, n)
    qpos = np.zeros((n, 35))
    qpos[:, :2], qpos[:, 2], qpos[:, 3] = character_xy, SPAWN_HEIGHT, 1.0
    physics.reset(np.arange(n), np.zeros(n, dtype=int), qpos, np.zeros((n, 34)), np.zeros((n, 3)),
                  np.tile([1.0, 0.0, 0.0, 0.0], (n, 1)))
    return physics


def test_standing_inside_the_stool_penetrates_and_standing_beside_it_does_not():
    physics = _physics_with_a_stool([(0.0, 0.0), (3.0, 0.0)])  # the stool stands at the origin
    meter = PlausibilityMeter(physics, dt=1 / 30)
    meter.update(physics.character_batch().body_pos, np.array([True, True]))
    assert meter.penetration[0] > 0.02  # the legs pass through the seat board
    assert meter.penetration[1] == 0.0
    physics.close()


def test_a_character_standing_still_does_not_slide_and_inactive_trials_are_ignored():
    physics = _physics_with_a_stool([(3.0, 0.0), (-3.0, 0.0)])
    meter = PlausibilityMeter(physics, dt=1 / 30)
    for _ in range(30):
        physics.step(np.zeros((2, 28)))  # hold the standing pose
        meter.update(physics.character_batch().body_pos, np.array([True, False]))
    assert meter.contact_time[0] > 1.5  # two feet on the floor for ~1 s
    assert meter.foot_sliding()[0] < 0.01  # m/s
    assert meter.contact_time[1] == 0.0 and meter.foot_sliding()[1] == 0.0
    physics.close()
