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
:func:`varied_start` draws starts around it for repeated trials (another fitting template, the
target moved by a few cm, the template turned by a few degrees), each checked the same way.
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


def _check_posture(info: ObjectInfo, posture: str) -> np.ndarray:
    if posture not in POSTURES:
        raise PostureStartError(f"unknown posture {posture!r} (expected one of {', '.join(POSTURES)})")
    target = posture_target(info, posture)
    if target is None or posture not in info.affordances:
        raise PostureStartError(f"{info.name!r} ({info.category}) does not afford {posture!r}")
    return target


class _FitCheck:
    """Deepest overlap with the object and whether a support body touches it, for a placed qpos."""

    def __init__(self, model: mujoco.MjModel, info: ObjectInfo, posture: str, max_penetration: float):
        self.model, self.data = model, mujoco.MjData(model)
        self.contact = FurnitureContact(model, info.name, SUPPORT_OF_POSTURE[posture])
        self.max_penetration = max_penetration

    def read(self, qpos: np.ndarray) -> tuple[float, bool]:
        self.data.qpos[:35], self.data.qvel[:34] = qpos, 0.0
        mujoco.mj_forward(self.model, self.data)
        return self.contact.read(self.data)

    def fits(self, qpos: np.ndarray) -> bool:
        depth, touching = self.read(qpos)
        return touching and depth <= self.max_penetration


def choose_start(model: mujoco.MjModel, info: ObjectInfo, posture: str, templates=None,
                 max_penetration: float = MAX_PENETRATION) -> tuple[np.ndarray, np.ndarray]:
    """(qpos (35,), qvel (34,)) of the best-fitting template placed on `info` in `model` (a compiled
    scene holding body `info.name`); PostureStartError naming the object when none fits."""
    target = _check_posture(info, posture)
    candidates = ranked_templates(load_templates() if templates is None else templates, info, posture)
    if not candidates:
        raise PostureStartError(f"no {posture} posture template to start on {info.name!r}")
    check = _FitCheck(model, info, posture, max_penetration)
    best = math.inf
    for template in candidates:
        qpos, qvel = place_template(template, target, info.yaw_rad)
        depth, touching = check.read(qpos)
        if touching and depth <= max_penetration:
            return qpos, qvel
        best = min(best, depth) if touching else best
    detail = f"the closest overlaps it by {1000 * best:.0f} mm" if math.isfinite(best) else "none touches it"
    raise PostureStartError(f"no {posture} template fits {info.name!r} ({len(candidates)} tried: {detail}; "
                            f"limit {1000 * max_penetration:.0f} mm)")


@dataclass(frozen=True)
class StartVariation:
    """How a varied start differs from the best-fitting one: ``template`` is the rank of the
    template used among the fitting ones (0 = the one :func:`choose_start` picks); ``dx``, ``dy``
    (m) move the posture target in the object's frame (+x = the object's facing) and ``dyaw_deg``
    turns the placed template about it; all zero when no varied placement fitted."""

    template: int
    dx: float
    dy: float
    dyaw_deg: float

    def to_json(self) -> dict:
        return {"template": self.template, "dx_m": round(self.dx, 4), "dy_m": round(self.dy, 4),
                "dyaw_deg": round(self.dyaw_deg, 3)}


def varied_start(model: mujoco.MjModel, info: ObjectInfo, posture: str, rng: np.random.Generator,
                 xy_range: float = 0.03, yaw_range_deg: float = 10.0, choices: int = 4, tries: int = 16,
                 templates=None, max_penetration: float = MAX_PENETRATION
                 ) -> tuple[np.ndarray, np.ndarray, StartVariation]:
    """A start on `info` varied by `rng` (for repeated trials from different states): one of the
    `choices` best-ranked templates that fit, its target moved by up to ±`xy_range` m along the
    object's axes and turned by up to ±`yaw_range_deg`; the first of `tries` draws that still fits
    (overlap ≤ `max_penetration`, a support body touching), else the unvaried best start.
    (qpos (35,), qvel (34,), the variation); PostureStartError as :func:`choose_start`."""
    target = _check_posture(info, posture)
    check = _FitCheck(model, info, posture, max_penetration)
    ranked = ranked_templates(load_templates() if templates is None else templates, info, posture)
    fitting = [t for t in ranked if check.fits(place_template(t, target, info.yaw_rad)[0])][:max(1, choices)]
    if not fitting:
        choose_start(model, info, posture, ranked, max_penetration)  # raises with the closest overlap
    c, s = math.cos(info.yaw_rad), math.sin(info.yaw_rad)
    for _ in range(tries):
        rank = int(rng.integers(len(fitting)))
        dx, dy = rng.uniform(-xy_range, xy_range, 2)
        dyaw = float(rng.uniform(-yaw_range_deg, yaw_range_deg))
        moved = target + np.array([c * dx - s * dy, s * dx + c * dy, 0.0])
        qpos, qvel = place_template(fitting[rank], moved, info.yaw_rad + math.radians(dyaw))
        if check.fits(qpos):
            return qpos, qvel, StartVariation(rank, float(dx), float(dy), dyaw)
    qpos, qvel = place_template(fitting[0], target, info.yaw_rad)
    return qpos, qvel, StartVariation(0, 0.0, 0.0, 0.0)
