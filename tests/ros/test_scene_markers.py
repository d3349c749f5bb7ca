"""The scene's MarkerArray: one marker per static geom, labels, sit targets and where lie steps aim.

Pure message building (no graph): bedroom_suite has a bed, a sofa, chairs and stools.
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("rclpy", reason="needs the ROS 2 environment (source env.sh)")
from visualization_msgs.msg import Marker  # noqa: E402

from interscene_core.lie_step_target import LIE_STEP_SOFA_FORWARD  # noqa: E402
from interscene_core.scene import compile_scene, load_scene, scene_path  # noqa: E402
from interscene_sim.scene_messages import scene_markers_msg  # noqa: E402


def _position(marker: Marker) -> np.ndarray:
    return np.array([marker.pose.position.x, marker.pose.position.y, marker.pose.position.z])


def test_target_markers_show_sit_targets_and_where_lie_steps_aim():
    compiled = compile_scene(load_scene(scene_path("bedroom_suite")))
    markers = scene_markers_msg(compiled).markers
    assert len({m.id for m in markers}) == len(markers), "marker ids are unique"
    sit = [_position(m) for m in markers if m.ns == "sit_targets"]
    lie = [_position(m) for m in markers if m.ns == "lie_targets"]
    infos = list(compiled.objects.values())
    assert len(sit) == sum(i.sit_target is not None for i in infos)
    assert len(lie) == sum(i.lie_target is not None for i in infos)
    bed = next(i for i in infos if i.category == "bed")
    sofa = next(i for i in infos if i.category == "sofa")
    # A bed's lie step aims at its sit target on the foot end, not at the middle of the mattress.
    assert any(np.allclose(p, bed.sit_target) for p in lie)
    assert not any(np.allclose(p, bed.lie_target) for p in lie)
    # A sofa's, 0.10 m in front of its lie target along the sofa's facing (world xy).
    ahead = np.asarray(sofa.lie_target, dtype=float).copy()
    ahead[:2] += LIE_STEP_SOFA_FORWARD * np.asarray(sofa.facing)
    assert any(np.allclose(p, ahead) for p in lie)
    assert all(m.color.b > m.color.g for m in markers if m.ns == "lie_targets")
    assert all(m.color.g == 1.0 and m.color.b == 0.0 for m in markers if m.ns == "sit_targets")
