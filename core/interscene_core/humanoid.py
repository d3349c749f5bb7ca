"""The simulated humanoid, defined once: 15 bodies, 12 joints, 28 actuated hinge DoF.

Frames and units: metres, radians, kilograms, newton-metres. The character faces +x, +z is up,
its right side is -y. Quaternions are MuJoCo's (w, x, y, z).

Each 3-DoF joint is three hinges about the parent-aligned x, y and z axes (in that order, so the
child rotation is Rx(a)·Ry(b)·Rz(c)); each 1-DoF joint is one hinge about y. Every DoF has one
position actuator (kp = KP, kv = KD: the PD damping lives on the actuator, not on the joint).

Layout contract for any model built with `add_humanoid` (the character is the first body with a
free joint):
  * qpos[0:3] root position (world, m), qpos[3:7] root quaternion (w, x, y, z),
    qpos[7:35] the 28 DoF angles in DOF_NAMES order;
  * qvel[0:3] root linear velocity (world frame), qvel[3:6] root angular velocity in the pelvis'
    *local* frame (MuJoCo free-joint convention), qvel[6:34] DoF velocities;
  * actuators 0..27 are the DoF position actuators in DOF_NAMES order.

The constants import without MuJoCo (policies and training features use them); only the
model-building functions import `mujoco`.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import mujoco

SPAWN_HEIGHT = 0.89
CONTACT_FRICTION = (1.0, 0.05, 0.05)  # sliding, torsional, rolling (condim 3 uses sliding only)
GRAVITY = (0.0, 0.0, -9.81)
HUMANOID_VERSION = "interscene-humanoid-1"


@dataclass(frozen=True)
class GeomDef:
    """A collision/visual geom in its body's frame. `size` follows MuJoCo (radius; box half-sizes)."""

    name: str
    kind: str  # "sphere", "capsule" or "box"
    size: tuple[float, ...]
    density: float  # kg/m^3
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fromto: tuple[float, ...] | None = None  # capsule end points (x0,y0,z0,x1,y1,z1)


@dataclass(frozen=True)
class JointDef:
    """Hinge joint(s) of a body. `ranges_deg` holds one (low, high) per hinge axis (x,y,z or y)."""

    name: str
    ranges_deg: tuple[tuple[float, float], ...]
    kp: float
    kd: float
    armature: float
    torque_limit: float


@dataclass(frozen=True)
class BodyDef:
    name: str
    parent: str | None
    pos: tuple[float, float, float]  # offset from the parent body frame (m)
    geoms: tuple[GeomDef, ...]
    joint: JointDef | None = None


def _capsule_z(name: str, radius: float, z0: float, z1: float, density: float) -> GeomDef:
    return GeomDef(name, "capsule", (radius,), density, fromto=(0.0, 0.0, z0, 0.0, 0.0, z1))


def _arm(side: str, sign: float, shoulder_x: tuple[float, float]) -> tuple[BodyDef, ...]:
    shoulder = JointDef(f"{side}_shoulder", (shoulder_x, (-180, 60), (-90, 90)), 400, 40, 0.02, 100)
    elbow = JointDef(f"{side}_elbow", ((-160, 0),), 300, 30, 0.01, 70)
    return (
        BodyDef(f"{side}_upper_arm", "torso", (-0.02405, sign * 0.18311, 0.2435),
                (_capsule_z(f"{side}_upper_arm", 0.045, -0.05, -0.23, 982),), shoulder),
        BodyDef(f"{side}_lower_arm", f"{side}_upper_arm", (0.0, 0.0, -0.274788),
                (_capsule_z(f"{side}_lower_arm", 0.04, -0.0525, -0.1875, 1056),), elbow),
        BodyDef(f"{side}_hand", f"{side}_lower_arm", (0.0, 0.0, -0.258947),
                (GeomDef(f"{side}_hand", "sphere", (0.04,), 1865),)),
    )


def _leg(side: str, sign: float, hip_x, hip_z) -> tuple[BodyDef, ...]:
    hip = JointDef(f"{side}_hip", (hip_x, (-140, 60), hip_z), 500, 50, 0.02, 200)
    knee = JointDef(f"{side}_knee", ((0, 160),), 500, 50, 0.02, 150)
    ankle = JointDef(f"{side}_ankle", ((-30, 30), (-55, 55), (-40, 40)), 400, 40, 0.01, 90)
    foot = GeomDef(f"{side}_foot", "box", (0.0885, 0.045, 0.0275), 1141, pos=(0.045, 0.0, -0.0225))
    return (
        BodyDef(f"{side}_thigh", "pelvis", (0.0, sign * 0.084887, 0.0),
                (_capsule_z(f"{side}_thigh", 0.055, -0.06, -0.36, 1269),), hip),
        BodyDef(f"{side}_shin", f"{side}_thigh", (0.0, 0.0, -0.421546),
                (_capsule_z(f"{side}_shin", 0.05, -0.045, -0.355, 1014),), knee),
        BodyDef(f"{side}_foot", f"{side}_shin", (0.0, 0.0, -0.40987), (foot,), ankle),
    )


def _clavicle(side: str, sign: float) -> GeomDef:
    # From the base of the neck out towards the shoulder joint; ~1 kg each.
    return GeomDef(f"{side}_clavicle", "capsule", (0.045,), 1100,
                   fromto=(-0.0060125, sign * 0.0457775, 0.2287955, -0.016835, sign * 0.128177, 0.2376182))


BODIES: tuple[BodyDef, ...] = (
    BodyDef("pelvis", None, (0.0, 0.0, SPAWN_HEIGHT),
            (GeomDef("pelvis_lower", "sphere", (0.09,), 2226, pos=(0.0, 0.0, 0.07)),
             GeomDef("pelvis_upper", "sphere", (0.07,), 2226, pos=(0.0, 0.0, 0.205)))),
    BodyDef("torso", "pelvis", (0.0, 0.0, 0.236151),
            (GeomDef("torso", "sphere", (0.11,), 1794, pos=(0.0, 0.0, 0.12)),
             _clavicle("right", -1.0), _clavicle("left", 1.0)),
            JointDef("abdomen", ((-60, 60), (-60, 90), (-50, 50)), 1000, 100, 0.02, 200)),
    BodyDef("head", "torso", (0.0, 0.0, 0.223894),
            (GeomDef("head", "sphere", (0.095,), 1081, pos=(0.0, 0.0, 0.175)),),
            JointDef("neck", ((-50, 50), (-40, 60), (-45, 45)), 100, 10, 0.01, 50)),
    *_arm("right", -1.0, (-180, 45)),
    *_arm("left", 1.0, (-45, 180)),
    *_leg("right", -1.0, (-60, 15), (-60, 35)),
    *_leg("left", 1.0, (-15, 60), (-35, 60)),
)

BODY_NAMES: tuple[str, ...] = tuple(b.name for b in BODIES)
JOINTS: tuple[JointDef, ...] = tuple(b.joint for b in BODIES if b.joint is not None)
JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)
JOINT_BODY_NAMES: tuple[str, ...] = tuple(b.name for b in BODIES if b.joint is not None)


def _hinge_names(joint: JointDef) -> tuple[str, ...]:
    if len(joint.ranges_deg) == 1:
        return (joint.name,)
    return tuple(f"{joint.name}_{axis}" for axis in "xyz")


def _hinge_axes(joint: JointDef) -> tuple[tuple[float, float, float], ...]:
    if len(joint.ranges_deg) == 1:
        return ((0.0, 1.0, 0.0),)
    return ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


DOF_NAMES: tuple[str, ...] = tuple(n for j in JOINTS for n in _hinge_names(j))
JOINT_NUM_DOF: tuple[int, ...] = tuple(len(j.ranges_deg) for j in JOINTS)
DOF_OFFSETS: tuple[int, ...] = tuple(int(x) for x in np.cumsum((0,) + JOINT_NUM_DOF[:-1]))
NUM_DOF = len(DOF_NAMES)
NUM_BODIES = len(BODY_NAMES)
KEY_BODY_NAMES: tuple[str, ...] = ("right_hand", "left_hand", "right_foot", "left_foot")
FOOT_BODIES: tuple[str, ...] = ("right_foot", "left_foot")
ROOT_BODY_ID = BODY_NAMES.index("pelvis")  # rows of body arrays in BODY_NAMES order
HEAD_BODY_ID = BODY_NAMES.index("head")
TORSO_BODY_ID = BODY_NAMES.index("torso")
FOOT_BODY_IDS = np.array([BODY_NAMES.index(n) for n in FOOT_BODIES])  # FOOT_BODIES order


def _per_dof(values) -> np.ndarray:
    out = np.array([v for j, v in zip(JOINTS, values) for _ in j.ranges_deg], dtype=np.float64)
    out.flags.writeable = False
    return out


_RANGES_RAD = np.deg2rad([r for j in JOINTS for r in j.ranges_deg])
DOF_RANGE_LOW = _RANGES_RAD[:, 0].copy()
DOF_RANGE_HIGH = _RANGES_RAD[:, 1].copy()
DOF_RANGE_LOW.flags.writeable = False
DOF_RANGE_HIGH.flags.writeable = False
KP = _per_dof(j.kp for j in JOINTS)
KD = _per_dof(j.kd for j in JOINTS)
ARMATURE = _per_dof(j.armature for j in JOINTS)
TORQUE_LIMIT = _per_dof(j.torque_limit for j in JOINTS)


@dataclass(frozen=True)
class PhysicsConfig:
    """Simulation rates: `substeps` physics steps of `timestep` seconds per control step."""

    timestep: float = 1.0 / 120.0
    control_hz: float = 30.0
    substeps: int = 4
    integrator: str = "implicitfast"  # MuJoCo integrator name; Euler with actuator kv diverges

    def __post_init__(self) -> None:
        if not np.isclose(self.timestep * self.substeps * self.control_hz, 1.0, rtol=1e-9):
            raise ValueError(f"timestep*substeps must equal 1/control_hz, got {self!r}")
        if self.integrator not in MUJOCO_INTEGRATORS:
            choices = sorted(MUJOCO_INTEGRATORS)
            raise ValueError(f"unknown integrator {self.integrator!r}; choose one of {choices}")


MUJOCO_INTEGRATORS = {  # PhysicsConfig.integrator -> mujoco.mjtIntegrator member
    "euler": "mjINT_EULER", "rk4": "mjINT_RK4", "implicit": "mjINT_IMPLICIT",
    "implicitfast": "mjINT_IMPLICITFAST",
}


def configure_physics(spec: mujoco.MjSpec, physics: PhysicsConfig = PhysicsConfig()) -> None:
    """Set timestep, integrator and gravity (m/s^2, world -z) on `spec`."""
    import mujoco

    spec.option.timestep = physics.timestep
    spec.option.integrator = getattr(mujoco.mjtIntegrator, MUJOCO_INTEGRATORS[physics.integrator])
    spec.option.gravity = GRAVITY


def _add_geom(body: mujoco.MjsBody, geom: GeomDef) -> None:
    import mujoco

    geom_type = {"sphere": mujoco.mjtGeom.mjGEOM_SPHERE, "capsule": mujoco.mjtGeom.mjGEOM_CAPSULE,
                 "box": mujoco.mjtGeom.mjGEOM_BOX}[geom.kind]
    g = body.add_geom(name=geom.name, type=geom_type, density=geom.density)
    size = np.zeros(3)
    size[: len(geom.size)] = geom.size
    g.size = size
    if geom.fromto is not None:
        g.fromto = geom.fromto
    else:
        g.pos = geom.pos
    g.friction = CONTACT_FRICTION
    g.rgba = (0.8, 0.6, 0.4, 1.0)


def add_humanoid(spec: mujoco.MjSpec) -> None:
    """Add the character to `spec.worldbody`: pelvis at (0, 0, SPAWN_HEIGHT), identity rotation.

    Adds the free joint "root", the hinges named as DOF_NAMES (ranges, armature, no joint damping)
    and one position actuator per DoF, named as the DoF, in DOF_NAMES order.
    """
    import mujoco

    # Joint ranges are converted by the compiler's angle unit (degrees unless compiler.degree is off).
    to_spec_angle = (lambda deg: np.asarray(deg, dtype=float)) if spec.compiler.degree else np.deg2rad
    created: dict[str, mujoco.MjsBody] = {}
    for body_def in BODIES:
        parent = spec.worldbody if body_def.parent is None else created[body_def.parent]
        body = parent.add_body(name=body_def.name, pos=body_def.pos)
        created[body_def.name] = body
        if body_def.parent is None:
            body.add_freejoint(name="root")
        if body_def.joint is not None:
            joint = body_def.joint
            for name, axis, rng in zip(_hinge_names(joint), _hinge_axes(joint), joint.ranges_deg):
                body.add_joint(name=name, type=mujoco.mjtJoint.mjJNT_HINGE, axis=axis,
                               range=to_spec_angle(rng), limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                               armature=joint.armature)
        for geom in body_def.geoms:
            _add_geom(body, geom)
    for i, name in enumerate(DOF_NAMES):
        act = spec.add_actuator(name=name, target=name, trntype=mujoco.mjtTrn.mjTRN_JOINT)
        act.set_to_position(kp=float(KP[i]), kv=float(KD[i]))
        act.ctrlrange = (DOF_RANGE_LOW[i], DOF_RANGE_HIGH[i])
        act.ctrllimited = mujoco.mjtLimited.mjLIMITED_TRUE
        act.forcerange = (-TORQUE_LIMIT[i], TORQUE_LIMIT[i])
        act.forcelimited = mujoco.mjtLimited.mjLIMITED_TRUE


def build_humanoid_model(floor: bool = True, physics: PhysicsConfig = PhysicsConfig()) -> mujoco.MjModel:
    """Compile the humanoid alone (optionally on an infinite ground plane at z = 0)."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.modelname = "interscene_humanoid"
    configure_physics(spec, physics)
    if floor:
        plane = spec.worldbody.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE,
                                        size=(20.0, 20.0, 0.1))
        plane.friction = CONTACT_FRICTION
        plane.rgba = (0.5, 0.55, 0.6, 1.0)
        spec.worldbody.add_light(name="sun", pos=(0.0, 0.0, 4.0), dir=(0.0, 0.0, -1.0),
                                 castshadow=False)
    add_humanoid(spec)
    return spec.compile()


def _geom_volume(geom: GeomDef) -> float:
    if geom.kind == "sphere":
        return 4.0 / 3.0 * np.pi * geom.size[0] ** 3
    if geom.kind == "box":
        return float(np.prod(2.0 * np.asarray(geom.size)))
    radius = geom.size[0]
    length = float(np.linalg.norm(np.subtract(geom.fromto[3:], geom.fromto[:3])))
    return np.pi * radius**2 * length + 4.0 / 3.0 * np.pi * radius**3


def body_masses_from_definition() -> dict[str, float]:
    """Mass (kg) of each body from geom volumes and densities, in BODY_NAMES order."""
    return {b.name: float(sum(_geom_volume(g) * g.density for g in b.geoms)) for b in BODIES}


def humanoid_definition() -> dict:
    """The whole definition as plain JSON-able data (joint ranges in degrees, lengths in m)."""
    return {
        "version": HUMANOID_VERSION,
        "bodies": [asdict(b) for b in BODIES],
        "dof_names": list(DOF_NAMES),
        "dof_offsets": list(DOF_OFFSETS),
        "contact_friction": list(CONTACT_FRICTION),
        "body_masses_kg": {k: round(v, 6) for k, v in body_masses_from_definition().items()},
        "actuator": "position, kv damping, ctrl and force limited",
    }


def humanoid_fingerprint() -> str:
    """sha256 (hex) of the canonical JSON of `humanoid_definition()`."""
    canonical = json.dumps(humanoid_definition(), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(canonical.encode("utf-8")).hexdigest()
