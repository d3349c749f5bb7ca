"""tuck-seated: the tuck run in physics on seated states draws the feet back and keeps the seat."""

import numpy as np

from interscene_core.humanoid import FOOT_BODY_IDS
from interscene_core.motion.clip import forward_kinematics
from interscene_core import seated_tuck
from interscene_core.seated_tuck import KNEE_DOFS, TUCK_KNEE
from interscene_training.seated_poses import SeatedPoseDatabase
from interscene_training.seated_tuck import tuck_database
from test_getup_task import sample_clip_seated_states


def seated_database(tmp_path) -> SeatedPoseDatabase:
    """Seated states of a synthesised sit clip settled on two procedural chairs (seats 0.56 m high,
    seated roots 0.61-0.67 m), their knees then straightened to 1.2 rad (the clip sits with them at
    ~1.7 rad already; the sit policy leaves them at ~1.2-1.35 rad on low seats)."""
    collector, objects, stats, _ = sample_clip_seated_states(tmp_path, per_object=4)
    qpos = np.array(collector.qpos)
    qpos[:, 7 + np.array(KNEE_DOFS)] = 1.2
    return SeatedPoseDatabase(qpos, np.array(collector.qvel), np.array(collector.index), objects,
                              stats | {"posture": "sit"})


def feet_ahead(qpos: np.ndarray) -> np.ndarray:
    """(n,) horizontal distance (m) from the root to the feet's midpoint, object frame."""
    body_pos = forward_kinematics(qpos)[0]
    return np.linalg.norm(body_pos[:, FOOT_BODY_IDS, :2].mean(axis=1) - qpos[:, :2], axis=-1)


def test_the_tuck_bends_the_knees_and_draws_the_feet_back_on_the_seat(tmp_path):
    source = seated_database(tmp_path)
    source.save(tmp_path / "seated")
    assert (source.qpos[:, 2] >= seated_tuck.TUCK_BELOW_ROOT_HEIGHT).all()
    kept = tuck_database(str(tmp_path / "seated"), num_threads=1)  # too high to tuck: kept as sampled
    knee_rows = 7 + np.array(KNEE_DOFS)
    assert kept.report["tuck"]["tucked"] == 0 and kept.report["tuck"]["kept"] == len(kept) == len(source)
    # in evaluation order, turned onto their objects and back
    order = np.lexsort((source.qpos[:, 0], source.qpos[:, 1], source.object_index))
    order_kept = np.lexsort((kept.qpos[:, 0], kept.qpos[:, 1], kept.object_index))
    np.testing.assert_allclose(kept.qpos[order_kept], source.qpos[order], atol=1e-9)
    np.testing.assert_allclose(kept.qvel[order_kept], source.qvel[order], atol=1e-9)
    tucked = tuck_database(str(tmp_path / "seated"), num_threads=1, batch=5,  # two batches
                           below_root_height=0.7)  # these chairs count as low now
    info = tucked.report["tuck"]
    assert info["below_root_height"] == 0.7
    assert info["source_states"] == len(source) and info["kept"] == len(tucked) >= len(source) // 2
    assert info["tucked"] == len(tucked)
    assert tucked.objects == source.objects and sum(tucked.report["counts"]) == len(tucked)
    assert all(k <= s for k, s in zip(tucked.counts(), source.counts()))  # each state kept at most once
    knees = tucked.qpos[:, knee_rows]
    assert (np.abs(knees - TUCK_KNEE) < 0.3).all(), knees
    assert np.median(feet_ahead(tucked.qpos)) < np.median(feet_ahead(source.qpos)) - 0.03
    assert (tucked.qpos[:, 2] < 0.7).all() and (np.abs(tucked.qvel[:, :3]) < 0.3).all()  # still seated
    round_trip = SeatedPoseDatabase.load(tucked.save(tmp_path / "tucked"), posture="sit")
    np.testing.assert_allclose(round_trip.qpos, tucked.qpos)
