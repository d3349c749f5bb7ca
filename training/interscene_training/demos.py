"""Demonstrations from motion clips: AMP demo samples and interaction reference states (RSI).

`DemoBank` turns every clip of a `motion.MotionLibrary` into discriminator frames on a dense time
grid (control period / `oversample`) once, so a demo sample (K frames one control period apart,
newest first, plus the object state at the newest frame) is an index gather. Times before a
clip's start are clamped to it; looping clips wrap (to the grid's resolution).

`InteractionReference` serves reference-state init for the sit, lie and get-up tasks: frames of the
clips of one kind ("sit", "lie" or "getup") with their fitted object, frames whose character
penetrates the object by more than 1 cm left out (the paper skips such frames), the scene moved
so the object stands at the origin and turned by a random yaw. World frame, m, quaternions (w, x, y, z).
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from interscene_core.features import (DISCRIMINATOR_FRAME_SIZE, discriminator_frame, key_body_positions,
                                      object_state_features)
from interscene_core.motion import ClipFormatError, MotionClip, MotionLibrary, load_clip
from interscene_core.motion.interaction import object_world_pose
from interscene_core.rotations import quat_mul, quat_rotate
from interscene_core.scene.furniture import PRIMITIVE_BUILDERS, PRIMITIVE_DIMENSIONS, resolve_asset

from .object_pool import PoolObject, build_training_model, object_to_world, yaw_to_quat

log = logging.getLogger(__name__)
MAX_RSI_PENETRATION = 0.01  # m


def clip_object(clip: MotionClip) -> PoolObject | None:
    """The clip's interaction object as furniture geometry, or None (no object / unknown asset).

    Uses ``import_info["furniture"]`` = {asset, dimensions} through the asset resolvers when the
    clip records it (exact geometry); else the procedural builder of the category with the
    interaction's dimensions (keys the builder does not know are ignored, missing ones default).
    """
    obj = clip.interaction
    if obj is None:
        return None
    recorded = clip.import_info.get("furniture") if isinstance(clip.import_info, dict) else None
    try:
        if recorded:
            resolver, asset_id = resolve_asset(recorded["asset"])
            specs = resolver.dimension_specs(obj.category)
            given = recorded.get("dimensions", {})
            dims = {k: float(given.get(k, s.default)) for k, s in specs.items()}
            return PoolObject(obj.category, dims, resolver.build(obj.category, asset_id, dims))
        if obj.category in PRIMITIVE_BUILDERS:
            specs = PRIMITIVE_DIMENSIONS[obj.category]
            dims = {k: float(obj.dimensions.get(k, s.default)) for k, s in specs.items()}
            return PoolObject(obj.category, dims, PRIMITIVE_BUILDERS[obj.category](**dims))
    except (KeyError, ValueError) as error:
        log.warning("clip %s: cannot build its %s (%s)", clip.name, obj.category, error)
    return None


@dataclass
class _ClipGrid:
    start: int  # first row in the bank
    count: int  # rows
    loop: bool


class DemoBank:
    """Discriminator frames of `clips` on a grid of `dt / oversample` s, with optional object state."""

    def __init__(self, library: MotionLibrary, clip_ids: list[int], frames: int, dt: float,
                 oversample: int = 4, with_object: bool = True):
        if not clip_ids:
            raise ValueError("a demo bank needs at least one clip")
        self.library, self.clip_ids = library, list(clip_ids)
        self.frames, self.stride = frames, oversample
        self.with_object = with_object
        weights = library.weights[self.clip_ids]
        total = weights.sum()
        self.weights = weights / total if total > 0 else np.full(len(weights), 1.0 / len(weights))
        step = dt / oversample
        rows, contexts, self.grids = [], [], []
        self.times: list[np.ndarray] = []
        for c in self.clip_ids:
            clip = library.clips[c]
            times = np.arange(0.0, library.durations[c] + 1e-9, step)
            if clip.loop and len(times) > 1:
                times = times[:-1]
            frames_ = library.frames_at(np.full(len(times), c), times)
            rows.append(discriminator_frame(frames_.root_pos, frames_.root_quat, frames_.root_lin_vel,
                                            frames_.root_ang_vel, frames_.dof_pos, frames_.dof_vel,
                                            key_body_positions(frames_.body_pos)).astype(np.float32))
            if with_object:
                contexts.append(_object_context(clip, frames_).astype(np.float32))
            start = sum(g.count for g in self.grids)
            self.grids.append(_ClipGrid(start, len(times), bool(clip.loop)))
            self.times.append(times)
        self.bank = np.concatenate(rows)
        self.context = np.concatenate(contexts) if with_object else np.zeros((len(self.bank), 0), np.float32)
        self._start = np.array([g.start for g in self.grids])
        self._count = np.array([g.count for g in self.grids])
        self._loop = np.array([g.loop for g in self.grids])

    @property
    def sample_size(self) -> int:
        return self.frames * DISCRIMINATOR_FRAME_SIZE + self.context.shape[1]

    def window_rows(self, clip_slot: np.ndarray, row_in_clip: np.ndarray) -> np.ndarray:
        """(n, K) bank rows of the K frames ending at `row_in_clip` of clip slot `clip_slot`."""
        back = row_in_clip[:, None] - self.stride * np.arange(self.frames)[None, :]
        count = self._count[clip_slot][:, None]
        back = np.where(self._loop[clip_slot][:, None], np.mod(back, count), np.maximum(back, 0))
        return self._start[clip_slot][:, None] + back

    def sample(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n, sample_size) float32 demo samples: clips by weight, time uniform in the clip."""
        slot = rng.choice(len(self.clip_ids), size=n, p=self.weights)
        row = (rng.random(n) * self._count[slot]).astype(np.int64)
        window = self.window_rows(slot, row)
        out = np.empty((n, self.sample_size), dtype=np.float32)
        stacked = self.frames * DISCRIMINATOR_FRAME_SIZE
        out[:, :stacked] = self.bank[window].reshape(n, stacked)
        out[:, stacked:] = self.context[window[:, 0]]
        return out


def _object_context(clip: MotionClip, frames) -> np.ndarray:
    obj = clip_object(clip)
    x, y, yaw = object_world_pose(clip)
    n = len(frames.root_pos)
    pos = np.tile([x, y, 0.0], (n, 1))
    yaws = np.full(n, yaw)
    corners = object_to_world(np.broadcast_to(obj.geometry.bbox_corners(), (n, 8, 3)), pos, yaws)
    facing = np.tile([np.cos(yaw), np.sin(yaw)], (n, 1))
    return object_state_features(frames.root_pos, frames.root_quat, pos, yaw_to_quat(yaws), corners, facing)


@dataclass
class ReferenceStates:
    """Sampled RSI states (world frame, object at the origin); see InteractionReference.sample."""

    qpos: np.ndarray  # (n, 35)
    qvel: np.ndarray  # (n, 34) MuJoCo layout
    object_index: np.ndarray  # (n,) into InteractionReference.objects
    object_pos: np.ndarray  # (n, 3)
    object_yaw: np.ndarray  # (n,)
    disc_history: np.ndarray  # (n, K, 125)
    body_height: np.ndarray | None = None  # (n, 15) z of every body (BODY_NAMES order)
    entry: np.ndarray | None = None  # (n,) index of each frame in InteractionReference.entries


class InteractionReference:
    """RSI states from the clips `slots` of a bank that has objects (one PoolObject per clip), all
    of one `kind` ("sit", "lie", "getup" or "getup_lying")."""

    def __init__(self, bank: DemoBank, slots: list[int], kind: str = "sit"):
        self.bank, self.kind = bank, kind
        self.slots = np.array(slots)
        lib = bank.library
        self.objects = [clip_object(lib.clips[bank.clip_ids[s]]) for s in slots]
        entries = []  # (slot index k, row in clip) of usable frames
        for k, s in enumerate(slots):
            clip = lib.clips[bank.clip_ids[s]]
            depths = _penetration_depths(clip, self.objects[k], lib, bank.clip_ids[s], bank.times[s])
            entries += [(k, r) for r in np.flatnonzero(depths <= MAX_RSI_PENETRATION)]
        if not entries:
            raise ValueError(f"no {kind} clip frame is free of object penetration")
        self.entries = np.array(entries)
        self.entry_phases = np.array([_frame_phase(lib.clips[bank.clip_ids[slots[k]]], bank.times[slots[k]][r])
                                      for k, r in entries])
        self.probabilities: np.ndarray | None = None  # per entry; None = uniform over the entries
        self._poses = [object_world_pose(lib.clips[bank.clip_ids[s]]) for s in slots]
        poses = np.array(self._poses, dtype=np.float64).reshape(-1, 3)  # x, y, yaw
        roots = np.array([lib.clips[bank.clip_ids[s]].root_pos[0] for s in slots], dtype=np.float64).reshape(-1, 3)
        self.first_roots = quat_rotate(yaw_to_quat(-poses[:, 2]), roots - np.column_stack((poses[:, :2],
                                                                                            np.zeros(len(poses)))))
        """(n_slots, 3) root position (m) of each clip's first frame in its object's frame (the
        seated root of a get-up clip)."""

    def with_phase_weights(self, weights: dict[str, float]) -> "InteractionReference":
        """A copy sampling each annotated phase (e.g. "turn", "sit_down", "seated") with probability
        proportional to its weight, uniformly within it; phases not named are never sampled."""
        weighted = copy.copy(self)
        weighted.probabilities = phase_weighted(self.entry_phases, weights, np.unique(self.entry_phases), self.kind)
        return weighted

    def entry_times(self) -> np.ndarray:
        """(n_entries,) clip time (s) of every usable frame."""
        return np.array([self.bank.times[self.slots[k]][r] for k, r in self.entries])

    def phase_start_times(self, phase: str) -> np.ndarray:
        """(n_entries,) time (s) at which `phase` begins in each entry's clip (NaN: no such phase)."""
        lib = self.bank.library
        starts = []
        for s in self.slots:
            clip = lib.clips[self.bank.clip_ids[s]]
            span = clip.annotations.get(phase)
            starts.append(np.nan if span is None else span[0] / clip.fps)
        return np.array(starts)[self.entries[:, 0]]

    def sample(self, n: int, rng: np.random.Generator) -> ReferenceStates:
        chosen = draw_entries(len(self.entries), self.probabilities, n, rng)
        k, row = self.entries[chosen, 0], self.entries[chosen, 1]
        slot = self.slots[k]
        lib, bank = self.bank.library, self.bank
        clip_ids = np.array(bank.clip_ids)[slot]
        times = np.array([bank.times[s][r] for s, r in zip(slot, row)])
        f = lib.frames_at(clip_ids, times)
        obj = np.array([self._poses[i] for i in k])  # (n, 3): x, y, yaw
        turn = rng.uniform(-np.pi, np.pi, n)
        spin = yaw_to_quat(turn)
        shifted = f.root_pos - np.column_stack((obj[:, :2], np.zeros(n)))
        qpos = np.concatenate((quat_rotate(spin, shifted), quat_mul(spin, f.root_quat), f.dof_pos), axis=1)
        local_ang = quat_rotate(_conj(f.root_quat), f.root_ang_vel)  # unchanged by a world turn
        qvel = np.concatenate((quat_rotate(spin, f.root_lin_vel), local_ang, f.dof_vel), axis=1)
        history = bank.bank[bank.window_rows(slot, row)]
        yaw = np.mod(obj[:, 2] + turn + np.pi, 2 * np.pi) - np.pi
        return ReferenceStates(qpos, qvel, k, np.zeros((n, 3)), yaw, history.astype(np.float64),
                               f.body_pos[..., 2].copy(), chosen)


def phase_weighted(entry_phases: np.ndarray, weights: dict[str, float], phases, kind: str) -> np.ndarray:
    """(n,) probabilities over entries of phases `entry_phases` (n,) drawing each phase with
    probability proportional to its weight, uniformly within it (phases not named: never).
    ValueError for a weight on a phase not in `phases` (of the `kind` clips), a negative weight,
    or no frame left to draw."""
    if set(weights) - set(phases) or any(w < 0 for w in weights.values()):
        raise ValueError(f"RSI phase weights {weights}: phases of the {kind} clips are "
                         f"{', '.join(phases)}; weights must be >= 0")
    names, phase_of_entry, counts = np.unique(entry_phases, return_inverse=True, return_counts=True)
    mass = np.array([weights.get(p, 0.0) for p in names])[phase_of_entry] / counts[phase_of_entry]
    if mass.sum() <= 0:
        raise ValueError(f"RSI phase weights {weights}: no frame left to sample")
    return mass / mass.sum()


def draw_entries(count: int, probabilities: np.ndarray | None, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) entry indices out of `count`: uniform where `probabilities` is None, else by them."""
    if probabilities is None:
        return rng.integers(0, count, n)
    return rng.choice(count, n, p=probabilities)


def _conj(q: np.ndarray) -> np.ndarray:
    return np.concatenate((q[:, :1], -q[:, 1:]), axis=1)


def _frame_phase(clip: MotionClip, time: float) -> str:
    """The annotation whose half-open frame range holds the frame at `time` s (the later one where
    two share a boundary frame); "" for a frame outside every range."""
    frame = int(round(time * clip.fps))
    inside = [(start, name) for name, (start, stop) in clip.annotations.items() if start <= frame < stop]
    return max(inside)[1] if inside else ""


def _penetration_depths(clip, obj: PoolObject, lib, clip_id, times) -> np.ndarray:
    """(len(times),) deepest character-object penetration (m) of the clip's frames."""
    model = build_training_model(obj.geometry, len(obj.geometry.parts))
    data = mujoco.MjData(model)
    x, y, yaw = object_world_pose(clip)
    data.mocap_pos[0] = (x, y, 0.0)
    data.mocap_quat[0] = yaw_to_quat(np.array(yaw))
    object_body = model.body("object").id
    frames = lib.frames_at(np.full(len(times), clip_id), times)
    depths = np.zeros(len(times))
    for t in range(len(times)):
        data.qpos[:] = np.concatenate((frames.root_pos[t], frames.root_quat[t], frames.dof_pos[t]))
        mujoco.mj_kinematics(model, data)
        mujoco.mj_collision(model, data)
        for contact in data.contact[: data.ncon]:
            bodies = {int(model.geom_bodyid[contact.geom1]), int(model.geom_bodyid[contact.geom2])}
            if object_body in bodies and -contact.dist > depths[t]:
                depths[t] = -contact.dist
    return depths


SitReference = InteractionReference  # the name the sit task and older code use

REFERENCE_KINDS = ("sit", "lie", "getup", "getup_lying")
"""Clip kinds that serve reference states with their fitted object."""


class ClipStates:
    """RSI states from the frames of some clips of a demo bank: slot k contributes its first
    `rows[k]` grid frames; a sampled frame has its root moved over the origin (xy), the whole
    frame turned by a random yaw, and its discriminator history taken from the clip."""

    def __init__(self, bank: DemoBank, slots, rows):
        self.bank = bank
        self.slots = np.asarray(slots, dtype=np.int64)
        self._rows = np.maximum(np.asarray(rows, dtype=np.int64), 1)

    def sample(self, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """qpos (n, 35), qvel (n, 34) (MuJoCo layout), discriminator history (n, K, 125)."""
        k = rng.integers(0, len(self.slots), n)
        return self.states_at(self.slots[k], (rng.random(n) * self._rows[k]).astype(np.int64), rng)

    def states_at(self, slot: np.ndarray, row: np.ndarray, rng: np.random.Generator
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The frames `row` (n,) of the bank's clip slots `slot` (n,) as `sample` returns them."""
        bank, lib = self.bank, self.bank.library
        n = len(slot)
        times = np.array([bank.times[s][r] for s, r in zip(slot, row)])
        f = lib.frames_at(np.array(bank.clip_ids)[slot], times)
        spin = yaw_to_quat(rng.uniform(-np.pi, np.pi, n))
        root = np.column_stack((np.zeros((n, 2)), f.root_pos[:, 2]))
        qpos = np.concatenate((root, quat_mul(spin, f.root_quat), f.dof_pos), axis=1)
        local_ang = quat_rotate(_conj(f.root_quat), f.root_ang_vel)  # pelvis frame: unchanged by a world turn
        qvel = np.concatenate((quat_rotate(spin, f.root_lin_vel), local_ang, f.dof_vel), axis=1)
        return qpos, qvel, bank.bank[bank.window_rows(slot, row)].astype(np.float64)


@dataclass
class Demos:
    """What training gets from the motion clips."""

    bank: DemoBank
    sit_reference: InteractionReference | None
    lie_reference: InteractionReference | None = None
    getup_reference: InteractionReference | None = None
    getup_lying_reference: InteractionReference | None = None

    @property
    def with_object(self) -> bool:
        return self.bank.with_object

    def reference(self, kind: str) -> InteractionReference | None:
        """The reference states of the clips of `kind` (REFERENCE_KINDS), or None."""
        if kind not in REFERENCE_KINDS:
            raise ValueError(f"no reference states for clip kind {kind!r} (known: {', '.join(REFERENCE_KINDS)})")
        return getattr(self, f"{kind}_reference")


def load_demos(directory: str | Path, kinds: tuple[str, ...], frames: int, dt: float,
               object_conditioning: bool, extra_clips: tuple[MotionClip, ...] = ()) -> Demos | None:
    """Demos from the clips of `kinds` in `directory` plus `extra_clips` (e.g. `standing_clip()`),
    None if the directory has no clips.

    With `object_conditioning`, only clips with an interaction object are demos (their object
    state is part of the sample); if no clip has one, conditioning is turned off (logged)."""
    directory = Path(directory)
    if not directory.is_dir() or not any(directory.glob("*.npz")):
        return None
    clips = []
    for path in sorted(directory.glob("*.npz")):
        try:
            clip = load_clip(path)
        except (ClipFormatError, OSError, ValueError) as error:  # e.g. a clip being written right now
            log.warning("skipping motion clip %s: %s", path.name, error)
            continue
        if not kinds or clip.kind in kinds:
            clips.append(clip)
    if not clips:
        return None
    clips += list(extra_clips)
    library = MotionLibrary(clips)
    has_object = [i for i, c in enumerate(library.clips) if clip_object(c) is not None]
    if object_conditioning and not has_object:
        log.warning("no clip of kinds %s has an interaction object: discriminator without object state",
                    kinds)
        object_conditioning = False
    ids = has_object if object_conditioning else list(range(len(library.clips)))
    if object_conditioning and len(ids) < len(library.clips):
        log.info("object conditioning: %d of %d clips (with objects) are demos", len(ids), len(library.clips))
    bank = DemoBank(library, ids, frames, dt, with_object=object_conditioning)
    references = {}
    for kind in REFERENCE_KINDS:
        slots = [s for s, c in enumerate(ids) if library.clips[c].kind == kind
                 and clip_object(library.clips[c]) is not None]
        references[kind] = InteractionReference(bank, slots, kind) if slots else None
    return Demos(bank, references["sit"], references["lie"], references["getup"], references["getup_lying"])



def standing_clip(seconds: float = 4.0, fps: float = 30.0) -> MotionClip:
    """A kinematic "idle" clip of our humanoid standing in place and swaying its arms slowly."""
    from interscene_core.humanoid import DOF_NAMES, SPAWN_HEIGHT
    from interscene_core.motion import clip_from_qpos

    t = np.arange(int(seconds * fps)) / fps
    qpos = np.zeros((len(t), 35))
    qpos[:, 2] = SPAWN_HEIGHT
    qpos[:, 3] = 1.0
    for name, amplitude in (("right_shoulder_x", -0.3), ("left_shoulder_x", 0.3)):
        qpos[:, 7 + DOF_NAMES.index(name)] = amplitude * (1 - np.cos(2 * np.pi * t / seconds))
    return clip_from_qpos("standing_sway", qpos, fps, kind="idle", loop=True)


def pose_demos(frames: int, dt: float, seconds: float = 4.0, fps: float = 30.0) -> Demos:
    """Demos without mocap: `standing_clip` alone (tests, benchmarks and the reach task; no
    object state)."""
    library = MotionLibrary([standing_clip(seconds, fps)])
    return Demos(DemoBank(library, [0], frames, dt, with_object=False), None)
