"""Seated-pose sampling (paper Sec. 3.3): a database of physically settled seated states.

Sources:

* ``policy`` (the paper's): run a trained sit policy (deterministic actions) from the sit task's
  default starts on training furniture, every environment on one object (round robin), and keep
  the states that pass `SeatedCriteria`;
* ``clips``: start from the seated frames of the sit clips on their fitted objects (reference
  states), hold each frame's pose under PD for `settle_seconds` and keep the settled states that
  pass the same criteria (for when no sit policy is good enough yet).

A state passes when the root is within `max_target_distance` of the sit target, the body sits on
the furniture (the pelvis or a thigh touches it: on our humanoid a seated pelvis capsule often rests
~1-3 cm above the seat with the thighs carrying the weight), no character geom overlaps it by more than `max_penetration`, the root moves slower
than `max_root_speed` and no hinge faster than `max_dof_speed`.

The database is ``<stem>.npz`` + ``<stem>.json``. Arrays, in the *object frame* (the object's origin
on the floor at (0, 0, 0), its facing +x; metres, rad, quaternions w, x, y, z): ``qpos`` (K, 35),
``qvel`` (K, 34, MuJoCo layout: root angular velocity in the pelvis frame) and ``object_index`` (K,)
into the JSON's ``objects`` (each with its box parts or library item id, seat height and sit
target), which make the database self-contained. The JSON also holds the humanoid fingerprint, the
source, the criteria, counts per object and the sampling cost (the generation report).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from interscene_core.humanoid import humanoid_fingerprint
from interscene_core.rotations import quat_mul, quat_rotate
from interscene_core.scene.furniture import BoxPart, FurnitureGeometry

from .object_pool import PoolObject, yaw_to_quat
from .plausibility import ContactProbe

FORMAT = "interscene-seated-poses"
VERSION = 1


@dataclass(frozen=True)
class SeatedCriteria:
    max_target_distance: float = 0.2  # m, root to the sit target
    max_penetration: float = 0.01  # m, deepest character-furniture overlap
    max_root_speed: float = 0.1  # m/s
    max_dof_speed: float = 1.0  # rad/s, fastest hinge


def object_record(obj: PoolObject) -> dict:
    """JSON record of a pool object (box parts, or a library item id for mesh furniture)."""
    geometry = obj.geometry
    record = {"category": obj.category, "dimensions": obj.dimensions, "seat_height": geometry.seat_height,
              "sit_target": None if geometry.sit_target is None else list(geometry.sit_target)}
    item_id = getattr(geometry, "item_id", "")
    if item_id:
        record["item_id"] = item_id
    else:
        record["parts"] = [list(p.center) + list(p.half_size) for p in geometry.parts]
    return record


def object_from_record(record: dict, library=None) -> PoolObject:
    """Inverse of `object_record` (mesh items are read from `library`, default the library)."""
    if "item_id" in record:
        if library is None:
            from interscene_core.furniture_lib import FurnitureLibrary

            library = FurnitureLibrary()
        return PoolObject(record["category"], dict(record["dimensions"]), library.geometry(record["item_id"]))
    parts = tuple(BoxPart(f"part{k}", tuple(p[:3]), tuple(p[3:])) for k, p in enumerate(record["parts"]))
    target = None if record["sit_target"] is None else tuple(record["sit_target"])
    return PoolObject(record["category"], dict(record["dimensions"]),
                      FurnitureGeometry(parts, seat_height=record["seat_height"], sit_target=target))


def to_object_frame(qpos: np.ndarray, qvel: np.ndarray, object_pos: np.ndarray, object_yaw: np.ndarray):
    """World-frame character states (n, 35) / (n, 34) -> the frame of objects at object_pos (n, 3)
    with object_yaw (n,)."""
    turn = yaw_to_quat(-np.asarray(object_yaw))
    local = qpos.copy()
    local[:, 0:3] = quat_rotate(turn, qpos[:, 0:3] - object_pos * np.array([1.0, 1.0, 0.0]))
    local[:, 3:7] = quat_mul(turn, qpos[:, 3:7])
    local_vel = qvel.copy()
    local_vel[:, 0:3] = quat_rotate(turn, qvel[:, 0:3])  # the angular part is in the pelvis frame
    return local, local_vel


class SeatedPoseDatabase:
    """A loaded database (see the module docstring)."""

    def __init__(self, qpos, qvel, object_index, objects: list[dict], report: dict):
        self.qpos, self.qvel = np.asarray(qpos, dtype=float), np.asarray(qvel, dtype=float)
        self.object_index = np.asarray(object_index, dtype=np.int64)
        self.objects, self.report = objects, report

    def __len__(self) -> int:
        return len(self.qpos)

    def save(self, stem: str | Path) -> Path:
        stem = Path(stem)
        stem.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(stem.with_suffix(".npz"), qpos=self.qpos, qvel=self.qvel,
                            object_index=self.object_index)
        header = {"format": FORMAT, "version": VERSION, "humanoid_fingerprint": humanoid_fingerprint(),
                  "states": len(self), "objects": self.objects} | self.report
        stem.with_suffix(".json").write_text(json.dumps(header, indent=1))
        return stem.with_suffix(".json")

    @classmethod
    def load(cls, stem: str | Path) -> "SeatedPoseDatabase":
        """Load `<stem>.json` + `.npz`; ValueError saying what is wrong with a bad database."""
        stem = Path(stem)
        if stem.suffix in (".json", ".npz"):
            stem = stem.with_suffix("")
        header_path, arrays_path = stem.with_suffix(".json"), stem.with_suffix(".npz")
        for path in (header_path, arrays_path):
            if not path.is_file():
                raise ValueError(f"seated-pose database {stem}: {path.name} is missing")
        header = json.loads(header_path.read_text())
        if header.get("format") != FORMAT or header.get("version") != VERSION:
            raise ValueError(f"{header_path}: not a {FORMAT} v{VERSION} file")
        if header.get("humanoid_fingerprint") != humanoid_fingerprint():
            raise ValueError(f"{header_path}: sampled with another humanoid model (fingerprint differs)")
        with np.load(arrays_path) as arrays:
            qpos, qvel, index = arrays["qpos"], arrays["qvel"], arrays["object_index"]
        objects = header.pop("objects")
        if len(qpos) == 0 or index.max() >= len(objects) or qpos.shape[1:] != (35,) or qvel.shape[1:] != (34,):
            raise ValueError(f"{arrays_path}: arrays do not match the header ({len(objects)} objects)")
        return cls(qpos, qvel, index, objects, header)

    def counts(self) -> list[int]:
        return np.bincount(self.object_index, minlength=len(self.objects)).tolist()


SEAT_BODIES = ("pelvis", "right_thigh", "left_thigh")
"""The bodies whose contact with the furniture counts as sitting on it."""


class SeatContactProbe(ContactProbe):
    """data -> (deepest character-furniture overlap m, whether a SEAT_BODIES geom touches it)."""

    def __init__(self, model: mujoco.MjModel):
        super().__init__(model, SEAT_BODIES)

    def __call__(self, data: mujoco.MjData) -> tuple[float, bool]:
        depth, seated, _ = self.read(data)
        return depth, seated


def seated_checks(env, probe: SeatContactProbe, criteria: SeatedCriteria) -> np.ndarray:
    """(n,) which environments of a sit-task `env` hold a seated state passing `criteria` now."""
    batch, task = env.batch, env.task
    near = task.target_distance(batch) < criteria.max_target_distance
    slow = (np.linalg.norm(batch.root_lin_vel, axis=1) < criteria.max_root_speed) & (
        np.abs(batch.dof_vel).max(axis=1) < criteria.max_dof_speed)
    good = near & slow
    for i in np.flatnonzero(good):
        depth, on_seat = probe(env.physics.datas[i])
        good[i] = on_seat and depth <= criteria.max_penetration
    return good
