"""BVH motion files: parsing, forward kinematics in the file's frame, and retargeting to our humanoid.

A BVH joint's local rotation is the product of its rotation channels in the order listed (e.g.
"Zrotation Xrotation Yrotation" → Rz·Rx·Ry, degrees); its position is its parent's plus the
parent's rotation applied to (OFFSET + position channels). The rest pose (all channels 0) has
identity global rotations. "End Site" blocks become joints named `<parent>_end` with no channels.
Lengths are in the file's units.

Retargeting (see `RetargetMap`): each of our bodies copies the global rotation of one BVH joint,
composed with a rest alignment. With `direction_child` set, the alignment is the smallest rotation
that turns our bone (rest direction in our body frame, e.g. -z for a thigh) onto the BVH bone at
rest (the direction of that child's OFFSET), so a T-posed BVH arm drives our arm that hangs down
at rest. `offset_deg` adds a fixed rotation (intrinsic x-y-z Euler angles, degrees, our body
frame) after that. Axes: the BVH `up` axis becomes our +z and its `forward` axis our +x.
Knees and elbows are then folded into pure hinges (`fold_into_hinges`).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..humanoid import BODIES, JOINT_BODY_NAMES
from ..rotations import (normalise, quat_conj, quat_from_axis_angle, quat_from_matrix, quat_mul, quat_rotate,
                         wrap_angle)
from .clip import MotionClip
from .conversion import (DEFAULT_DOF_CONVENTION, PoseTrack, euler_xyz_to_quat, rotation_between,
                         track_to_clip)

_AXES = {"x": 0, "y": 1, "z": 2}


@dataclass
class BvhJoint:
    name: str
    parent: int  # index into Bvh.joints, -1 for the root
    offset: np.ndarray  # (3,) file units, parent frame
    channels: list[str]  # e.g. ["Xposition", ..., "Zrotation"]; [] for end sites


@dataclass
class Bvh:
    joints: list[BvhJoint]
    frame_time: float  # s
    motion: np.ndarray  # (F, number of channels), degrees and file units

    def index(self, name: str) -> int:
        for i, joint in enumerate(self.joints):
            if joint.name == name:
                return i
        raise KeyError(f"BVH has no joint {name!r}")


def parse_bvh(text: str, source: str = "<string>") -> Bvh:
    """Parse a BVH document; raises ValueError naming `source` and the problem."""
    tokens = text.split()
    pos = 0

    def take(expected: str | None = None) -> str:
        nonlocal pos
        if pos >= len(tokens):
            raise ValueError(f"{source}: unexpected end of file")
        token = tokens[pos]
        pos += 1
        if expected is not None and token.upper() != expected.upper():
            raise ValueError(f"{source}: expected {expected!r}, found {token!r}")
        return token

    joints: list[BvhJoint] = []
    take("HIERARCHY")
    stack: list[int] = []
    while True:
        token = take()
        keyword = token.upper()
        if keyword in ("ROOT", "JOINT"):
            joints.append(BvhJoint(take(), stack[-1] if stack else -1, np.zeros(3), []))
            stack.append(len(joints) - 1)
            take("{")
        elif keyword == "END":
            take("Site")
            joints.append(BvhJoint(f"{joints[stack[-1]].name}_end", stack[-1], np.zeros(3), []))
            stack.append(len(joints) - 1)
            take("{")
        elif keyword == "OFFSET":
            joints[stack[-1]].offset = np.array([float(take()) for _ in range(3)])
        elif keyword == "CHANNELS":
            joints[stack[-1]].channels = [take() for _ in range(int(take()))]
        elif keyword == "}":
            stack.pop()
        elif keyword == "MOTION":
            break
        else:
            raise ValueError(f"{source}: unexpected token {token!r} in HIERARCHY")
        if not stack and keyword == "}" and pos < len(tokens) and tokens[pos].upper() != "ROOT":
            take("MOTION")
            break
    take("Frames:")
    num_frames = int(take())
    take("Frame")
    take("Time:")
    frame_time = float(take())
    width = sum(len(j.channels) for j in joints)
    values = np.array(tokens[pos:pos + num_frames * width], dtype=np.float64)
    if values.size != num_frames * width:
        raise ValueError(f"{source}: {num_frames} frames × {width} channels expected,"
                         f" found {values.size} values")
    return Bvh(joints, frame_time, values.reshape(num_frames, width))


def read_bvh(path: str | Path) -> Bvh:
    return parse_bvh(Path(path).read_text(), source=str(path))


def bvh_global_poses(bvh: Bvh, frames: slice = slice(None)) -> tuple[np.ndarray, np.ndarray]:
    """Global joint positions (F, J, 3) (file units) and rotations (F, J, 4) in the BVH frame."""
    motion = bvh.motion[frames]
    count = len(motion)
    positions = np.zeros((count, len(bvh.joints), 3))
    rotations = np.zeros((count, len(bvh.joints), 4))
    column = 0
    for j, joint in enumerate(bvh.joints):
        local_pos = np.broadcast_to(joint.offset, (count, 3)).copy()
        local_rot = np.tile([1.0, 0.0, 0.0, 0.0], (count, 1))
        for channel in joint.channels:
            axis, kind = _AXES[channel[0].lower()], channel[1:].lower()
            if kind == "position":
                local_pos[:, axis] += motion[:, column]
            elif kind == "rotation":
                turn = quat_from_axis_angle(np.eye(3)[axis], np.deg2rad(motion[:, column]))
                local_rot = quat_mul(local_rot, turn)
            else:
                raise ValueError(f"joint {joint.name!r}: unknown channel {channel!r}")
            column += 1
        if joint.parent < 0:
            positions[:, j], rotations[:, j] = local_pos, local_rot
        else:
            parent_rot = rotations[:, joint.parent]
            positions[:, j] = positions[:, joint.parent] + quat_rotate(parent_rot, local_pos)
            rotations[:, j] = quat_mul(parent_rot, local_rot)
    return positions, normalise(rotations)


@dataclass(frozen=True)
class RetargetJoint:
    """Our body ← BVH joint `bvh_joint` (see the module doc for `direction_child`, `offset_deg`)."""

    bvh_joint: str
    direction_child: str | None = None
    offset_deg: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RetargetMap:
    """How a BVH skeleton drives ours. `bodies` covers pelvis and every body with a joint.

    `scale` converts file units to metres; None scales so that the BVH leg (hip → ankle, both
    `leg_chain` segments) is as long as ours.
    """

    bodies: dict[str, RetargetJoint]
    up: str = "+y"
    forward: str = "+z"
    scale: float | None = None
    leg_chain: tuple[str, str, str] = ("LeftUpLeg", "LeftLeg", "LeftFoot")
    credit: str = ""
    licence: str = ""


def _side(ours: str, theirs: str) -> dict[str, RetargetJoint]:
    return {
        f"{ours}_upper_arm": RetargetJoint(f"{theirs}Arm", f"{theirs}ForeArm"),
        f"{ours}_lower_arm": RetargetJoint(f"{theirs}ForeArm", f"{theirs}Hand"),
        f"{ours}_thigh": RetargetJoint(f"{theirs}UpLeg", f"{theirs}Leg"),
        f"{ours}_shin": RetargetJoint(f"{theirs}Leg", f"{theirs}Foot"),
        f"{ours}_foot": RetargetJoint(f"{theirs}Foot"),  # both rest poses stand flat-footed
    }


CMU_RETARGET = RetargetMap(
    # Spine1's children (Neck, shoulders) start at its origin, so it has no bone to align.
    bodies={"pelvis": RetargetJoint("Hips"), "torso": RetargetJoint("Spine1"),
            "head": RetargetJoint("Head", "Head_end"), **_side("right", "Right"), **_side("left", "Left")},
    credit="CMU Graphics Lab Motion Capture Database (mocap.cs.cmu.edu), BVH conversion by B. Hahne"
           " (cgspeed); the database was created with funding from NSF EIA-0196217",
    licence="free for research and commercial use (CMU); no added restrictions on the BVH conversion",
)
"""Skeleton of the cgspeed CMU BVH conversion (Y up, facing +Z, left = +X, T-pose rest)."""


def _axis_change(up: str, forward: str) -> np.ndarray:
    """Quaternion mapping BVH axes to ours: BVH `forward` → +x, `up` → +z (signed, e.g. "-z")."""
    def unit(spec: str) -> np.ndarray:
        match = re.fullmatch(r"([+-]?)([xyz])", spec.strip().lower())
        if match is None:
            raise ValueError(f"axis must look like '+y' or '-z', got {spec!r}")
        return (-1.0 if match.group(1) == "-" else 1.0) * np.eye(3)[_AXES[match.group(2)]]

    fwd, up_vec = unit(forward), unit(up)
    if abs(np.dot(fwd, up_vec)) > 0.5:
        raise ValueError(f"forward {forward!r} and up {up!r} must be different axes")
    rows = np.stack((fwd, np.cross(up_vec, fwd), up_vec))  # our x, y, z in BVH coordinates
    return quat_from_matrix(rows)


def _our_bone_direction(body: str) -> np.ndarray:
    """Rest direction (our body frame) from a body's origin to its first child's origin."""
    child = next((b for b in BODIES if b.parent == body), None)
    if child is None:  # head: up along the neck
        return np.array([0.0, 0.0, 1.0])
    return normalise(np.asarray(child.pos))


HINGE_CHAINS = (("right_thigh", "right_shin", 1.0), ("left_thigh", "left_shin", 1.0),
                ("right_upper_arm", "right_lower_arm", -1.0), ("left_upper_arm", "left_lower_arm", -1.0))
"""(parent body, hinge body, bend sign): knees bend the shin backwards (+), elbows forwards (-)."""
_STRAIGHT = np.sin(np.deg2rad(10.0))  # below this bend the twist is faded out (direction unclear)


def fold_into_hinges(global_rot: dict[str, np.ndarray]) -> None:
    """Make knee and elbow rotations pure hinges about +y, in place (global rotations (T, 4)).

    The parent (thigh, upper arm) is first twisted about its own bone axis so that the child bone
    lies in the hinge plane on the bending side; the parent's bone direction and the child's bone
    direction are both kept, only the child's twist about its own bone is dropped.
    """
    down = np.array([0.0, 0.0, -1.0])
    for parent, child, sign in HINGE_CHAINS:
        local = quat_mul(quat_conj(global_rot[parent]), global_rot[child])
        bone = quat_rotate(local, np.broadcast_to(down, local.shape[:-1] + (3,)))
        azimuth = np.arctan2(bone[:, 1], bone[:, 0])
        wanted = np.pi if sign > 0 else 0.0  # bent side: -x for knees, +x for elbows
        twist = wrap_angle(azimuth - wanted)
        twist *= np.clip(np.hypot(bone[:, 0], bone[:, 1]) / _STRAIGHT, 0.0, 1.0)
        z_axis = np.array([0.0, 0.0, 1.0])
        parent_rot = quat_mul(global_rot[parent], quat_from_axis_angle(z_axis, twist))
        in_plane = quat_rotate(quat_from_axis_angle(z_axis, -twist), bone)
        angle = np.arctan2(-in_plane[:, 0], -in_plane[:, 2])
        global_rot[parent] = parent_rot
        global_rot[child] = quat_mul(parent_rot, quat_from_axis_angle(np.array([0.0, 1.0, 0.0]), angle))


def bvh_scale(bvh: Bvh, retarget: RetargetMap) -> float:
    """Metres per file unit (`retarget.scale`, or matched leg length)."""
    if retarget.scale is not None:
        return float(retarget.scale)
    # The knee's and the ankle's OFFSETs are the BVH thigh and shin.
    theirs = sum(np.linalg.norm(bvh.joints[bvh.index(n)].offset) for n in retarget.leg_chain[1:])
    ours = sum(np.linalg.norm(next(b for b in BODIES if b.name == n).pos) for n in ("left_shin", "left_foot"))
    return float(ours / theirs)


def bvh_track(bvh: Bvh, retarget: RetargetMap = CMU_RETARGET, frames: slice = slice(None)
              ) -> tuple[PoseTrack, dict]:
    """Our-frame PoseTrack of a BVH motion, plus retargeting facts (scale, alignment angles)."""
    positions, rotations = bvh_global_poses(bvh, frames)
    change = _axis_change(retarget.up, retarget.forward)
    scale = bvh_scale(bvh, retarget)
    global_rot = {}
    alignment_deg = {}
    for body, entry in retarget.bodies.items():
        align = np.array([1.0, 0.0, 0.0, 0.0])
        if entry.direction_child is not None:
            bvh_bone = quat_rotate(change, bvh.joints[bvh.index(entry.direction_child)].offset)
            align = rotation_between(_our_bone_direction(body), bvh_bone)
            alignment_deg[body] = round(float(np.rad2deg(2 * np.arccos(np.clip(align[0], -1, 1)))), 2)
        align = quat_mul(align, euler_xyz_to_quat(np.deg2rad(entry.offset_deg)))
        theirs = quat_mul(quat_mul(change, rotations[:, bvh.index(entry.bvh_joint)]), quat_conj(change))
        global_rot[body] = quat_mul(theirs, align)
    missing = [b for b in ("pelvis", *JOINT_BODY_NAMES) if b not in global_rot]
    if missing:
        raise ValueError(f"retarget map lacks bodies {missing}")
    fold_into_hinges(global_rot)
    parents = {b.name: b.parent for b in BODIES}
    joint_quat = np.stack([quat_mul(quat_conj(global_rot[parents[body]]), global_rot[body])
                           for body in JOINT_BODY_NAMES], axis=1)
    root = bvh.index(retarget.bodies["pelvis"].bvh_joint)
    track = PoseTrack(times=np.arange(len(bvh.motion))[frames] * bvh.frame_time,
                      root_pos=quat_rotate(change, positions[:, root]) * scale,
                      root_quat=global_rot["pelvis"], joint_quat=joint_quat)
    return track, {"scale_m_per_unit": scale, "rest_alignment_deg": alignment_deg}


def import_bvh(path: str | Path, name: str, kind: str = "other", retarget: RetargetMap = CMU_RETARGET,
               fps: float = 30.0, frames: slice = slice(None),
               convention: str = DEFAULT_DOF_CONVENTION, **meta) -> MotionClip:
    """Retarget a BVH file (optionally a frame range) to a clip at `fps` (see `track_to_clip`)."""
    bvh = read_bvh(path)
    track, facts = bvh_track(bvh, retarget, frames)
    facts.update({"source_fps": 1.0 / bvh.frame_time, "source_frames": len(track.times)})
    return track_to_clip(name, track, fps=fps, convention=convention, kind=kind,
                         source=meta.pop("source", Path(path).name),
                         credit=meta.pop("credit", retarget.credit),
                         licence=meta.pop("licence", retarget.licence), import_info=facts, **meta)
