"""Getting up after a fall by keyframes, then standing by a learned policy (skill ``getup_floor``).

A *schedule* (:class:`KeyframeSchedule`) drives the PD targets (hinge angles, rad, DOF_NAMES order,
humanoid.py) from the start pose linearly to an arrange pose over ``arrange_s`` seconds, then
linearly through K keyframes, each reached ``durations[k]`` seconds (s) after the one before, and
holds the last. Schedules start from the frames of a getup_floor clip (face down or face up) and are
optimised by CMA-ES in simulation (`interscene_training.floor_keyframes`). A schedule alone lifts
the character but cannot balance it (its last keyframe is a PD hold), so
:class:`FloorRiseController` hands over, at the first state with the head above ``switch_head`` and
the root above ``switch_root`` (m, world z of the body origins), to the follow policy asked to
stand where it is (its ten path targets at the root's xy of the hand-over). The scheduler's
recover step starts the moment a body touches below the fall height, often while the character
is still sliding off a seat; the controller first holds the pose of its first state until the root
is slower than SETTLE_SPEED (at most SETTLE_MAX_S), as the fallen states it was optimised on were
left to settle, and starts the schedule from there. A fall after the hand-over (the shared fall
rule, `episode_checks.fallen_mask`), or a schedule that has not handed over STUCK_AFTER_S after
its last keyframe, starts the controller over from the state reached: settle, schedule, hand-over
(``attempts`` counts the starts); the scheduler's step limit bounds the tries.

The checkpoint (``policies/getup_floor/policy.json`` + ``.safetensors``): the JSON has
``format`` = FORMAT, the joint order, the hand-over heights, the balance policy's path (relative to
the JSON's folder) and what was measured; the safetensors hold per orientation
``<clip>.arrange`` (28,), ``<clip>.keys`` (K, 28) and ``<clip>.durations`` (K,). The controller
picks the schedule by :func:`orientation` of its first state (``side`` -> the nearer of the two).
World frame, m, s; quaternions w, x, y, z.
"""

from __future__ import annotations

import hashlib
import json
import pathlib
from dataclasses import asdict, dataclass

import numpy as np

from .episode_checks import fallen_mask
from .humanoid import DOF_NAMES, HEAD_BODY_ID, NUM_DOF
from .state import CharacterState

FORMAT = "interscene-floor-rise"
FORMAT_VERSION = 1
CLIPS = ("facedown", "faceup")
SWITCH_HEAD = 1.2
SWITCH_ROOT = 0.8
SETTLE_SPEED = 0.1
"""m/s: the schedule starts once the root is slower than this (the fallen states' settle rule) ..."""
SETTLE_MAX_S = 2.0
"""s: ... or after this long; until then the pose of the first state is held."""
STUCK_AFTER_S = 1.0
"""s: a schedule that has not handed over this long after its last keyframe starts over."""


@dataclass
class KeyframeSchedule:
    """PD-target keyframes (K, 28) rad reached after durations (K,) s, from the arrange pose (28,)."""

    clip: str
    arrange_pose: list
    keys: list
    durations: list
    arrange_s: float = 1.0

    def check(self, where: str = "schedule") -> "KeyframeSchedule":
        keys, arrange = np.asarray(self.keys, dtype=float), np.asarray(self.arrange_pose, dtype=float)
        durations = np.asarray(self.durations, dtype=float)
        if (keys.ndim != 2 or keys.shape[1] != NUM_DOF or arrange.shape != (NUM_DOF,)
                or durations.shape != (len(keys),) or not np.all(durations > 0) or not self.arrange_s > 0
                or not (np.all(np.isfinite(keys)) and np.all(np.isfinite(arrange)))):
            raise ValueError(f"{where}: keys must be finite (K, {NUM_DOF}) with K positive durations, a finite "
                             f"({NUM_DOF},) arrange pose and arrange_s > 0")
        return self

    @property
    def duration_s(self) -> float:
        """s from the start to the last keyframe."""
        return float(self.arrange_s + sum(self.durations))

    def save(self, path: str | pathlib.Path) -> None:
        pathlib.Path(path).parent.mkdir(parents=True, exist_ok=True)
        pathlib.Path(path).write_text(json.dumps(asdict(self), indent=1))

    @staticmethod
    def load(path: str | pathlib.Path) -> "KeyframeSchedule":
        return KeyframeSchedule(**json.loads(pathlib.Path(path).read_text())).check(str(path))


def schedule_targets(schedule: KeyframeSchedule, start_dof: np.ndarray, t: float) -> np.ndarray:
    """(..., 28) PD targets `t` s after the start, for characters that started at hinge angles (..., 28)."""
    start_dof = np.asarray(start_dof, dtype=np.float64)
    arrange = np.asarray(schedule.arrange_pose, dtype=np.float64)
    if t < schedule.arrange_s:
        return start_dof + (t / schedule.arrange_s) * (arrange - start_dof)
    t -= schedule.arrange_s
    previous = arrange
    for key, duration in zip(np.asarray(schedule.keys, dtype=np.float64), schedule.durations):
        if t < duration:
            return np.broadcast_to(previous + (t / duration) * (key - previous), start_dof.shape).copy()
        t, previous = t - duration, key
    return np.broadcast_to(previous, start_dof.shape).copy()


def forward_up(root_quat: np.ndarray) -> np.ndarray:
    """(...,) world z of the root body's x axis (the pelvis' forward direction); quat w, x, y, z."""
    w, x, y, z = np.moveaxis(np.asarray(root_quat, dtype=np.float64), -1, 0)
    return 2.0 * (x * z - w * y)


def orientation(root_quat: np.ndarray) -> np.ndarray:
    """(...,) "facedown", "faceup" or "side": :func:`forward_up` below -0.5, above 0.5, or between."""
    up = forward_up(root_quat)
    return np.where(up < -0.5, "facedown", np.where(up > 0.5, "faceup", "side"))


def save_floor_rise(folder: str | pathlib.Path, schedules: dict[str, KeyframeSchedule], balance: str,
                    measured: dict | None = None) -> None:
    """Write the checkpoint (module docstring) as `folder`/policy.json + policy.safetensors; `balance`
    is the follow checkpoint's path relative to `folder` (or absolute)."""
    from safetensors.numpy import save_file

    folder = pathlib.Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    json_path, tensor_path = folder / "policy.json", folder / "policy.safetensors"
    tensors = {}
    for clip, s in schedules.items():
        s.check(clip)
        tensors[f"{clip}.arrange"] = np.asarray(s.arrange_pose, dtype=np.float64)
        tensors[f"{clip}.keys"] = np.asarray(s.keys, dtype=np.float64)
        tensors[f"{clip}.durations"] = np.asarray(s.durations, dtype=np.float64)
        tensors[f"{clip}.arrange_s"] = np.array([s.arrange_s])
    save_file(tensors, str(tensor_path))
    digest = hashlib.sha256(tensor_path.read_bytes()).hexdigest()
    json_path.write_text(json.dumps({"format": FORMAT, "format_version": FORMAT_VERSION, "skill": "getup_floor",
                                     "weights_sha256": digest,
                                     "joint_order": list(DOF_NAMES), "clips": sorted(schedules),
                                     "balance": balance, "switch_head": SWITCH_HEAD, "switch_root": SWITCH_ROOT,
                                     "measured": measured or {}}, indent=1) + "\n")


def is_floor_rise(path: str | pathlib.Path) -> bool:
    """Whether the checkpoint at `path` is a floor-rise checkpoint (not a learned policy)."""
    from .checkpoint import policy_paths

    json_path, _ = policy_paths(path)
    try:
        return json.loads(json_path.read_text()).get("format") == FORMAT
    except (OSError, ValueError, AttributeError):
        return False


class FloorRiseController:
    """The recover step's controller: the schedule of its first state's orientation, then the balance
    policy from the first state upright enough (module docstring)."""

    skill = "getup_floor"

    def __init__(self, path: str | pathlib.Path):
        from safetensors.numpy import load_file

        from .checkpoint import load_policy, policy_paths

        json_path, tensor_path = policy_paths(path)
        contract = json.loads(json_path.read_text())
        if contract.get("format") != FORMAT or contract.get("format_version") != FORMAT_VERSION:
            raise ValueError(f"{json_path}: not a {FORMAT} v{FORMAT_VERSION} checkpoint")
        if contract.get("joint_order") != list(DOF_NAMES):
            raise ValueError(f"{json_path}: its joint order differs from this humanoid's")
        if contract.get("weights_sha256") != hashlib.sha256(tensor_path.read_bytes()).hexdigest():
            raise ValueError(f"{tensor_path}: its sha256 differs from the one {json_path.name} records")
        tensors = load_file(str(tensor_path))
        self.schedules = {clip: KeyframeSchedule(clip, tensors[f"{clip}.arrange"].tolist(),
                                                 tensors[f"{clip}.keys"].tolist(),
                                                 tensors[f"{clip}.durations"].tolist(),
                                                 float(tensors[f"{clip}.arrange_s"][0])).check(f"{json_path}:{clip}")
                          for clip in contract["clips"]}
        if not self.schedules:
            raise ValueError(f"{json_path}: no schedule")
        self.switch_head, self.switch_root = float(contract["switch_head"]), float(contract["switch_root"])
        balance, _ = policy_paths(json_path.parent / contract["balance"])
        if not balance.is_file():
            raise ValueError(f"{json_path}: its balance policy {balance} is missing")
        self.balance = load_policy(balance, skill="follow")
        self.reset()

    def reset(self) -> None:
        self.attempts = 0
        self._start_over()

    def _start_over(self) -> None:
        self._schedule: KeyframeSchedule | None = None
        self._first_dof: np.ndarray | None = None
        self._first_time = 0.0
        self._start_dof = np.zeros(NUM_DOF)
        self._start_time = 0.0
        self._hold_xy: np.ndarray | None = None

    @property
    def handed_over(self) -> bool:
        """Whether the balance policy has taken over in the current attempt."""
        return self._hold_xy is not None

    def _pick(self, root_quat) -> KeyframeSchedule:
        kind = str(orientation(root_quat))
        if kind not in self.schedules:
            kind = "faceup" if forward_up(root_quat) > 0 else "facedown"
        return self.schedules.get(kind) or next(iter(self.schedules.values()))

    def pd_targets(self, state: CharacterState, goal=None) -> np.ndarray:
        from .features import follow_goal_features, policy_features_from_state

        now = float(state.time)
        body_pos = np.asarray(state.body_pos)
        if self.handed_over and bool(fallen_mask(body_pos[:, 2])):
            self._start_over()  # fell again after rising: begin another attempt from here
        elif (self._schedule is not None and not self.handed_over
              and now - self._start_time > self._schedule.duration_s + STUCK_AFTER_S):
            self._start_over()  # the schedule ended without lifting it: another attempt from here
        if self._first_dof is None:
            self.attempts += 1
            self._first_dof = np.asarray(state.dof_pos, dtype=np.float64).copy()
            self._first_time = now
        if self._schedule is None:
            moving = float(np.linalg.norm(np.asarray(state.root_lin_vel, dtype=np.float64))) > SETTLE_SPEED
            if moving and now - self._first_time < SETTLE_MAX_S:
                return self._first_dof.copy()
            self._schedule = self._pick(state.root_quat)
            self._start_dof = np.asarray(state.dof_pos, dtype=np.float64).copy()
            self._start_time = now
        if (not self.handed_over and body_pos[HEAD_BODY_ID, 2] > self.switch_head
                and float(state.root_pos[2]) > self.switch_root):
            self._hold_xy = np.asarray(state.root_pos[:2], dtype=np.float64).copy()
        if not self.handed_over:
            return schedule_targets(self._schedule, self._start_dof, float(state.time) - self._start_time)
        goal_features = follow_goal_features(state.root_pos, state.root_quat, np.tile(self._hold_xy, (10, 1)))
        targets = self.balance.pd_targets(np.concatenate((policy_features_from_state(state), goal_features)))
        if not np.all(np.isfinite(targets)):
            raise ValueError("the balance policy produced non-finite PD targets")
        return targets
