"""Start states on furniture: the character seated on a chair or lying on a sofa when a scene begins.

A *posture template* is a settled seated (lying) character state taken from a seated-pose database
(`python -m interscene_training export-postures`), stored relative to the posture target of the
object it was settled on: in that object's frame (facing +x, z up; m, rad, quaternions w, x, y, z)
with the root position given as the offset from the object's sit (lie) target. Templates ship with
the package (``postures/templates.json``) together with the humanoid fingerprint they were made for.

:func:`place_template` moves a template onto a placed object (world frame): root = target +
R(yaw) offset, orientation turned by the object's yaw, velocities zero. :func:`choose_start` tries
the templates of the posture in order of fit (same category first, then the nearest seat height)
on a compiled model and keeps the first whose deepest overlap with the furniture is within
``max_penetration`` while a seat body (pelvis or thighs; pelvis or torso lying) touches it.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING

import mujoco
import numpy as np

from .furniture_contact import SUPPORT_OF_POSTURE, FurnitureContact
from .humanoid import humanoid_fingerprint
from .rotations import quat_mul

if TYPE_CHECKING:  # the scene compiler imports this module
    from .scene.furniture import ObjectInfo

TEMPLATE_FILE = Path(__file__).parent / "postures" / "templates.json"
FORMAT = "interscene-posture-templates"
POSTURES = ("sit", "lie")
MAX_PENETRATION = 0.01
"""m: the deepest character-furniture overlap a placed template may have (the databases' limit)."""


class PostureStartError(ValueError):
    """No start state on the object (no template of the posture, none fits, wrong humanoid)."""


@dataclass(frozen=True)
class PostureTemplate:
    posture: str
    category: str  # of the object it was settled on
    seat_height: float  # m, of that object
    qpos: np.ndarray  # (35,) object frame; qpos[0:3] = root - posture target
    qvel: np.ndarray  # (34,) MuJoCo layout (root angular velocity in the pelvis frame)


def load_templates(path: str | Path = TEMPLATE_FILE) -> tuple[PostureTemplate, ...]:
    """Read a template file; PostureStartError if it is missing, malformed or for another humanoid."""
    return _load(str(path))


@lru_cache(maxsize=4)
def _load(path: str) -> tuple[PostureTemplate, ...]:
    try:
        document = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError) as error:
        raise PostureStartError(f"posture templates {path}: {error}") from error
    if document.get("format") != FORMAT:
        raise PostureStartError(f"posture templates {path}: not a {FORMAT} file")
    if document.get("humanoid_fingerprint") != humanoid_fingerprint():
        raise PostureStartError(f"posture templates {path} were made for another humanoid model "
                                f"(fingerprint differs); re-export them with `python -m interscene_training "
                                f"export-postures`")
    templates = []
    for k, row in enumerate(document.get("templates", [])):
        qpos, qvel = np.asarray(row["qpos"], dtype=float), np.asarray(row["qvel"], dtype=float)
        if row.get("posture") not in POSTURES or qpos.shape != (35,) or qvel.shape != (34,) or not (
                np.all(np.isfinite(qpos)) and np.all(np.isfinite(qvel))):
            raise PostureStartError(f"posture templates {path}: templates[{k}] is malformed")
        qpos.setflags(write=False)
        qvel.setflags(write=False)
        templates.append(PostureTemplate(row["posture"], str(row["category"]), float(row["seat_height"]),
                                         qpos, qvel))
    return tuple(templates)


def posture_target(info: ObjectInfo, posture: str) -> np.ndarray | None:
    """(3,) world-frame sit or lie target of `info`, None when the object has none."""
    target = info.sit_target if posture == "sit" else info.lie_target
    return None if target is None else np.asarray(target, dtype=float)


def place_template(template: PostureTemplate, target, yaw_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """World qpos (35,) and zero qvel (34,) of `template` on an object with yaw `yaw_rad` whose
    posture target is `target` (3,)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    qpos = template.qpos.copy()
    dx, dy, dz = template.qpos[0:3]
    qpos[0:3] = np.asarray(target, dtype=float) + (c * dx - s * dy, s * dx + c * dy, dz)
    turn = np.array([math.cos(yaw_rad / 2), 0.0, 0.0, math.sin(yaw_rad / 2)])
    qpos[3:7] = quat_mul(turn, template.qpos[3:7])
    return qpos, np.zeros(34)


def ranked_templates(templates, info: ObjectInfo, posture: str) -> list[PostureTemplate]:
    """The templates of `posture`, those settled on the same category first, then by seat height."""
    height = info.seat_height if info.seat_height is not None else 0.45
    own = [t for t in templates if t.posture == posture]
    return sorted(own, key=lambda t: (t.category != info.category, abs(t.seat_height - height)))


def choose_start(model: mujoco.MjModel, info: ObjectInfo, posture: str, templates=None,
                 max_penetration: float = MAX_PENETRATION) -> tuple[np.ndarray, np.ndarray]:
    """(qpos (35,), qvel (34,)) of the best-fitting template placed on `info` in `model` (a compiled
    scene holding body `info.name`); PostureStartError naming the object when none fits."""
    if posture not in POSTURES:
        raise PostureStartError(f"unknown posture {posture!r} (expected one of {', '.join(POSTURES)})")
    target = posture_target(info, posture)
    if target is None or posture not in info.affordances:
        raise PostureStartError(f"{info.name!r} ({info.category}) does not afford {posture!r}")
    candidates = ranked_templates(load_templates() if templates is None else templates, info, posture)
    if not candidates:
        raise PostureStartError(f"no {posture} posture template to start on {info.name!r}")
    data = mujoco.MjData(model)
    contact = FurnitureContact(model, info.name, SUPPORT_OF_POSTURE[posture])
    best = math.inf
    for template in candidates:
        qpos, qvel = place_template(template, target, info.yaw_rad)
        data.qpos[:35], data.qvel[:34] = qpos, qvel
        mujoco.mj_forward(model, data)
        depth, touching = contact.read(data)
        if touching and depth <= max_penetration:
            return qpos, qvel
        best = min(best, depth) if touching else best
    detail = f"the closest overlaps it by {1000 * best:.0f} mm" if math.isfinite(best) else "none touches it"
    raise PostureStartError(f"no {posture} template fits {info.name!r} ({len(candidates)} tried: {detail}; "
                            f"limit {1000 * max_penetration:.0f} mm)")
