"""The scene evaluation's trials, ROS-free: seeds, perturbed start poses, and which worker runs what.

A trial is (scene, plan, trial index); with the evaluation seed it fixes everything the
evaluation chooses: the trial seed and from it the start-pose perturbation. The trial seed does
not depend on the plan, so every plan of a scene is tried from the same N start poses.

A character standing at the scene's start pose is moved by up to ±0.15 m and turned by up to
±15° (:class:`Perturbation`). One that starts seated or lying on furniture (the scene's
``start_on`` or ``evaluate --start-on``) gets one of the four best-fitting posture templates, its
target moved by up to ±3 cm along the object's axes and turned by up to ±10°, kept only where it
still fits the object (:func:`furniture_start`, `interscene_core.posture_starts.varied_start`).
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass

import numpy as np

from interscene_core.posture_starts import varied_start
from interscene_core.scene import CompiledScene, Pose2D, start_qpos_for

XY_RANGE_M = 0.15
YAW_RANGE_DEG = 15.0
FURNITURE_XY_RANGE_M = 0.03
FURNITURE_YAW_RANGE_DEG = 10.0
FURNITURE_TEMPLATE_CHOICES = 4


def trial_seed(seed: int, scene_name: str, trial_index: int) -> int:
    """A 63-bit seed from (evaluation seed, scene name, trial index); stable across runs and machines."""
    digest = hashlib.sha256(f"{seed}:{scene_name}:{trial_index}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


@dataclass(frozen=True)
class Perturbation:
    """Offset of the character's start pose: dx, dy (m, world frame), dyaw (degrees about +z)."""

    dx: float
    dy: float
    dyaw_deg: float

    @classmethod
    def from_seed(cls, seed: int, xy_range: float = XY_RANGE_M, yaw_range_deg: float = YAW_RANGE_DEG):
        """Uniform in [-xy_range, xy_range]^2 x [-yaw_range_deg, yaw_range_deg]."""
        dx, dy, dyaw = np.random.default_rng(seed).uniform(-1.0, 1.0, 3)
        return cls(float(dx * xy_range), float(dy * xy_range), float(dyaw * yaw_range_deg))

    def apply(self, pose: Pose2D) -> Pose2D:
        return Pose2D(pose.x + self.dx, pose.y + self.dy, pose.yaw_deg + self.dyaw_deg)

    def start_qpos(self, pose: Pose2D) -> np.ndarray:
        """The character's qpos (35: root position, root quaternion w,x,y,z, 28 DoF at 0) standing
        at the perturbed pose: what ResetSim takes."""
        return start_qpos_for(self.apply(pose))

    def to_json(self) -> dict:
        return {"dx_m": round(self.dx, 4), "dy_m": round(self.dy, 4), "dyaw_deg": round(self.dyaw_deg, 3)}


def furniture_start(compiled: CompiledScene, seed: int) -> tuple[np.ndarray, dict]:
    """The qpos (35,) of a trial that starts on ``compiled.scene.start_on``'s object, varied by the
    trial seed, and the variation as JSON (template rank, dx / dy in the object frame, dyaw).
    PostureStartError when no template fits the object."""
    start = compiled.scene.start_on
    qpos, _, variation = varied_start(compiled.model, compiled.objects[start.object_name], start.posture,
                                      np.random.default_rng(seed), FURNITURE_XY_RANGE_M, FURNITURE_YAW_RANGE_DEG,
                                      FURNITURE_TEMPLATE_CHOICES)
    return qpos, {"start_on": str(start), **variation.to_json()}


@dataclass(frozen=True)
class TrialSpec:
    """One trial to run: ``scene`` is the key the evaluation knows the scene by (its name);
    ``start_on`` is OBJECT:POSTURE when the character starts on furniture, else ""."""

    scene: str
    scene_file: str
    plan: str
    plan_text: str
    trial_index: int
    seed: int
    start_on: str = ""

    def to_command(self, timeout_s: float) -> dict:
        return {"cmd": "trial", "scene": self.scene, "scene_file": self.scene_file, "plan": self.plan,
                "plan_text": self.plan_text, "trial_index": self.trial_index, "trial_seed": self.seed,
                "start_on": self.start_on, "timeout_s": timeout_s}


def next_trial(pending: list[TrialSpec], current_scene: str | None, busy_scenes: list[str]) -> TrialSpec | None:
    """The trial a free worker whose graph runs ``current_scene`` should take next (removed from
    ``pending``): one of its own scene while there are any (no new graph), else one of the scene
    with the most pending trials per worker already on it (``busy_scenes``: the other workers'
    scenes), so that graphs are brought up as rarely as possible and the work stays balanced."""
    if not pending:
        return None
    chosen = next((t for t in pending if t.scene == current_scene), None)
    if chosen is None:
        counts: dict[str, int] = {}
        for trial in pending:
            counts[trial.scene] = counts.get(trial.scene, 0) + 1
        scene = max(counts, key=lambda s: counts[s] / (1 + busy_scenes.count(s)))  # first of ties: input order
        chosen = next(t for t in pending if t.scene == scene)
    pending.remove(chosen)
    return chosen


def wall_budget(trial_timeout_s: float) -> float:
    """Wall s the evaluation waits for a worker's answer to a trial before it counts the worker as
    lost: the trial's own time-out, the cancel, the pauses and resets, and a graph bring-up."""
    return trial_timeout_s + 90.0 if math.isfinite(trial_timeout_s) else math.inf
