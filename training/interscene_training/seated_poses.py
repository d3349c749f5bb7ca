"""Seated-pose sampling (paper Sec. 3.3): a database of physically settled seated (or lying) states.

The *posture* is "sit" (the get-up task's starts) or "lie" (the getup_lying task's: the same
machinery on sofas and beds with the lie task, its clips and `posture_criteria("lie")`).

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
than `max_root_speed` and no hinge faster than `max_dof_speed`. A lying state: the root within
`max_target_distance` of the lie target, the pelvis or the torso touching the furniture, the head
at most `max_head_height` above the lie target's height (a character sitting on a sofa's edge at
the lie target, which is the sit target there, has its head ~0.7 m up), the same overlap and
stillness limits.

The database is ``<stem>.npz`` + ``<stem>.json``. Arrays, in the *object frame* (the object's origin
on the floor at (0, 0, 0), its facing +x; metres, rad, quaternions w, x, y, z): ``qpos`` (K, 35),
``qvel`` (K, 34, MuJoCo layout: root angular velocity in the pelvis frame) and ``object_index`` (K,)
into the JSON's ``objects`` (each with its box parts or library item id, seat height and sit
target), which make the database self-contained. The JSON also holds the humanoid fingerprint, the
source, the posture (absent in older files: "sit"), the criteria, counts per object and the
sampling cost (the generation report).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from interscene_core.humanoid import HEAD_BODY_ID, humanoid_fingerprint
from interscene_core.rotations import quat_mul, quat_rotate
from interscene_core.furniture_contact import LYING_SUPPORT, SEAT_SUPPORT
from interscene_core.standing_targets import LYING_HEAD_CLEARANCE
from interscene_core.scene.furniture import BoxPart, FurnitureGeometry

from .object_pool import PoolObject, yaw_to_quat
from .plausibility import ContactProbe

FORMAT = "interscene-seated-poses"
VERSION = 1


POSTURES = ("sit", "lie")

SEAT_BODIES, LYING_BODIES = SEAT_SUPPORT, LYING_SUPPORT  # interscene_core.furniture_contact


@dataclass(frozen=True)
class SeatedCriteria:
    max_target_distance: float = 0.2  # m, root to the sit (lie) target
    max_penetration: float = 0.01  # m, deepest character-furniture overlap
    max_root_speed: float = 0.1  # m/s
    max_dof_speed: float = 1.0  # rad/s, fastest hinge
    contact_bodies: tuple[str, ...] = SEAT_BODIES  # one of them must touch the furniture
    max_head_height: float | None = None  # m, head above the target's height (lying); None = any


def posture_criteria(posture: str) -> SeatedCriteria:
    """The acceptance criteria of a seated ("sit") or lying ("lie") state."""
    if posture == "sit":
        return SeatedCriteria()
    if posture == "lie":
        return SeatedCriteria(contact_bodies=LYING_BODIES, max_head_height=LYING_HEAD_CLEARANCE)
    raise ValueError(f"unknown posture {posture!r} (known: {', '.join(POSTURES)})")


def object_record(obj: PoolObject) -> dict:
    """JSON record of a pool object (box parts, or a library item id for mesh furniture)."""
    geometry = obj.geometry
    lie_target = getattr(geometry, "lie_target", None)
    record = {"category": obj.category, "dimensions": obj.dimensions, "seat_height": geometry.seat_height,
              "sit_target": None if geometry.sit_target is None else list(geometry.sit_target),
              "lie_target": None if lie_target is None else list(lie_target)}
    item_id = getattr(geometry, "item_id", "")
    if item_id:
        record["item_id"] = item_id
    else:
        record["parts"] = [list(p.center) + list(p.half_size) for p in geometry.parts]
    return record


def object_from_record(record: dict, library=None) -> PoolObject:
    """Inverse of `object_record`. Mesh items are read from `library`; by default from the furniture
    library, or, for an item it lacks, from the user library that `<category>:<mesh file>` furniture
    entries import into (furniture_sets.USER_LIBRARY_DIR), so a database sampled on a user's mesh
    loads like any other."""
    if "item_id" in record:
        item_id = record["item_id"]
        return PoolObject(record["category"], dict(record["dimensions"]),
                          (library if library is not None else _library_holding(item_id)).geometry(item_id))
    parts = tuple(BoxPart(f"part{k}", tuple(p[:3]), tuple(p[3:])) for k, p in enumerate(record["parts"]))
    target = None if record["sit_target"] is None else tuple(record["sit_target"])
    lie_target = None if record.get("lie_target") is None else tuple(record["lie_target"])
    return PoolObject(record["category"], dict(record["dimensions"]),
                      FurnitureGeometry(parts, seat_height=record["seat_height"], sit_target=target,
                                        lie_target=lie_target))


def _library_holding(item_id: str):
    """The furniture library if it has `item_id`, else the user library if that has it; else the
    furniture library, whose lookup error names the item and the library."""
    from interscene_core.furniture_lib import FurnitureLibrary
    from interscene_core.furniture_lib.library import MANIFEST_NAME

    from .furniture_sets import USER_LIBRARY_DIR

    main = FurnitureLibrary()
    if item_id not in main.items and (USER_LIBRARY_DIR / MANIFEST_NAME).is_file():
        user = FurnitureLibrary(USER_LIBRARY_DIR)
        if item_id in user.items:
            return user
    return main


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

    @property
    def posture(self) -> str:
        """"sit" or "lie" (databases written before the posture was recorded are seated)."""
        return self.report.get("posture", "sit")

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
    def load(cls, stem: str | Path, posture: str | None = None) -> "SeatedPoseDatabase":
        """Load `<stem>.json` + `.npz`; ValueError saying what is wrong with a bad database, or
        that its posture is not `posture` (when given)."""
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
        if posture is not None and header.get("posture", "sit") != posture:
            raise ValueError(f"{header_path}: a database of {header.get('posture', 'sit')} states, not {posture}")
        if len(qpos) == 0 or index.max() >= len(objects) or qpos.shape[1:] != (35,) or qvel.shape[1:] != (34,):
            raise ValueError(f"{arrays_path}: arrays do not match the header ({len(objects)} objects)")
        return cls(qpos, qvel, index, objects, header)

    def counts(self) -> list[int]:
        return np.bincount(self.object_index, minlength=len(self.objects)).tolist()


class SeatContactProbe(ContactProbe):
    """data -> (deepest character-furniture overlap m, whether a geom of `bodies` (default
    SEAT_BODIES; LYING_BODIES for lying) touches it)."""

    def __init__(self, model: mujoco.MjModel, bodies: tuple[str, ...] = SEAT_BODIES):
        super().__init__(model, bodies)

    def __call__(self, data: mujoco.MjData) -> tuple[float, bool]:
        depth, seated, _ = self.read(data)
        return depth, seated




def handover_inside(env, criteria: SeatedCriteria) -> np.ndarray:
    """(n,) which environments of a sit- (lie-) task `env` are in the posture's place now: the root
    within ``criteria.max_target_distance`` of the target and, where `criteria` bounds the head
    (lying), the head at most ``criteria.max_head_height`` above the target's height. What the
    scheduler's sit (lie) rule dwells on before it hands over; `seated_checks` adds stillness,
    contact and overlap."""
    batch, task = env.batch, env.task
    inside = task.target_distance(batch) < criteria.max_target_distance
    if criteria.max_head_height is not None:
        inside &= batch.body_pos[:, HEAD_BODY_ID, 2] - task.target[:, 2] <= criteria.max_head_height
    return inside


def seated_checks(env, probe: SeatContactProbe, criteria: SeatedCriteria) -> np.ndarray:
    """(n,) which environments of a sit- (lie-) task `env` hold a state passing `criteria` now
    (`probe` built with `criteria.contact_bodies`)."""
    batch = env.batch
    slow = (np.linalg.norm(batch.root_lin_vel, axis=1) < criteria.max_root_speed) & (
        np.abs(batch.dof_vel).max(axis=1) < criteria.max_dof_speed)
    good = handover_inside(env, criteria) & slow
    for i in np.flatnonzero(good):
        depth, on_seat = probe(env.physics.datas[i])
        good[i] = on_seat and depth <= criteria.max_penetration
    return good
