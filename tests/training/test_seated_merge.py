"""merge-seated: states keep their object, shared objects are stored once, postures must agree."""

import json

import numpy as np
import pytest

from interscene_training.object_pool import sample_primitive_objects
from interscene_training.seated_merge import merge_databases, merge_seated_command
from interscene_training.seated_poses import SeatedPoseDatabase, object_record


def _database(records, index, x0, report):
    """A database whose rows are told apart by their root x (x0, x0 + 0.01, ...)."""
    qpos = np.zeros((len(index), 35))
    qpos[:, 0] = x0 + 0.01 * np.arange(len(index))
    qpos[:, 2], qpos[:, 3] = 0.5, 1.0
    return SeatedPoseDatabase(qpos, np.zeros((len(index), 34)), np.array(index), records, report)


def test_merge_keeps_each_state_on_its_object_and_shares_equal_objects():
    chair, stool, sofa = (object_record(o) for o in sample_primitive_objects(("chair", "stool", "sofa"), 3, "train"))
    first = _database([chair, stool], [0, 1, 1], 0.0, {"policy": "a.json", "posture": "sit", "counts": [1, 2]})
    second = _database([sofa, chair], [1, 0, 1, 0], 1.0, {"policy": "b.json", "posture": "sit", "counts": [2, 2]})
    merged = merge_databases([first, second], ["db/a", "db/b"])
    # chair is in both sources: 3 objects, not 4; the second source's objects follow the first's
    assert merged.objects == [chair, stool, sofa]
    np.testing.assert_array_equal(merged.object_index, [0, 1, 1, 0, 2, 0, 2])  # b: 1 -> chair, 0 -> sofa
    np.testing.assert_allclose(merged.qpos[:, 0], [0.0, 0.01, 0.02, 1.0, 1.01, 1.02, 1.03])
    assert merged.counts() == [3, 2, 2] and merged.report["counts"] == [3, 2, 2]
    assert merged.posture == "sit"
    sources = merged.report["merged"]
    assert [s["source"] for s in sources] == ["db/a", "db/b"] and [s["states"] for s in sources] == [3, 4]
    assert [s["policy"] for s in sources] == ["a.json", "b.json"] and sources[1]["counts"] == [2, 2]


def test_merge_refuses_mixed_postures_and_a_single_source():
    chair, sofa = (object_record(o) for o in sample_primitive_objects(("chair", "sofa"), 2, "train"))
    seated = _database([chair], [0], 0.0, {"posture": "sit"})
    lying = _database([sofa], [0], 0.0, {"posture": "lie"})
    with pytest.raises(ValueError, match="different postures: lie, sit"):
        merge_databases([seated, lying], ["s", "l"])
    with pytest.raises(ValueError, match="at least two"):
        merge_databases([seated], ["s"])


def test_merge_command_writes_a_database_the_loader_accepts(tmp_path, capsys):
    chair, stool = (object_record(o) for o in sample_primitive_objects(("chair", "stool"), 2, "train"))
    _database([chair], [0, 0], 0.0, {"posture": "sit"}).save(tmp_path / "a")
    _database([stool, chair], [0, 1], 2.0, {"posture": "sit"}).save(tmp_path / "b")
    merge_seated_command(["--databases", str(tmp_path / "a"), str(tmp_path / "b"), "--out", str(tmp_path / "ab")])
    assert "4 states on 2 objects (1 shared between sources) from 2 databases" in capsys.readouterr().out
    loaded = SeatedPoseDatabase.load(tmp_path / "ab", posture="sit")
    np.testing.assert_array_equal(loaded.object_index, [0, 0, 1, 0])
    header = json.loads((tmp_path / "ab.json").read_text())
    assert header["states"] == 4 and "humanoid_fingerprint" not in header["merged"][0]
    with pytest.raises(SystemExit, match="merge-seated: .*missing"):
        merge_seated_command(["--databases", str(tmp_path / "a"), str(tmp_path / "nope"), "--out", str(tmp_path / "x")])
