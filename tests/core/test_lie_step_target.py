"""Where a lie step aims (interscene_core.lie_step_target), by hand."""

import numpy as np

from interscene_core.lie_step_target import LIE_STEP_SOFA_FORWARD, lie_step_target


def test_a_bed_is_lain_on_from_its_sit_target():
    sit, lie = (0.7, 0.0, 0.6), (0.03, 0.0, 0.6)
    np.testing.assert_allclose(lie_step_target("bed", sit, lie, (0.0, 1.0)), sit)


def test_a_sofa_is_aimed_at_in_front_of_its_lie_target_along_its_facing():
    assert LIE_STEP_SOFA_FORWARD == 0.10
    lie = np.array([2.0, 1.0, 0.52])
    facing = np.array([np.cos(np.pi / 3), np.sin(np.pi / 3)])  # 60 degrees: (0.5, 0.866)
    np.testing.assert_allclose(lie_step_target("sofa", lie, lie, facing), (2.05, 1.0 + 0.0866025, 0.52), atol=1e-6)


def test_other_categories_keep_their_lie_target_and_the_inputs_are_not_changed():
    lie = np.array([0.0, 0.0, 0.4])
    out = lie_step_target("box", lie, lie, (1.0, 0.0))
    out[0] = 5.0
    np.testing.assert_allclose(lie, (0.0, 0.0, 0.4))
