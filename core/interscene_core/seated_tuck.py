"""Drawing the feet back under the knees before rising from a low seat (the "tuck").

The held-back sit policy leaves a character on a low seat (seated root under
TUCK_BELOW_ROOT_HEIGHT) with its knees bent 69-77 degrees and its feet 0.51-0.63 m ahead of the
root (`seated-report`); the get-up clips rise from knees at 86-96 degrees with the feet 0.47-0.48 m
ahead, and a get-up policy trained on
tucked states rises far more often from a low seat (docs/training.md, *Tucked starts*). The tuck is a scripted PD motion, run in physics like any skill: over
TUCK_RAMP_SECONDS the knee targets go linearly from their start angles to TUCK_KNEE and the ankle
pitch targets to TUCK_ANKLE_PITCH, every other hinge target stays at its start angle; then the
end targets are held for TUCK_HOLD_SECONDS. From a seat whose seated root is at
TUCK_BELOW_ROOT_HEIGHT or higher (high stools and chairs, where the feet would leave the floor)
the controller holds the whole start pose instead; the scheduler's tuck step ends at once there
(`scheduling.machine`) and `tuck-seated` keeps such states as they were sampled, since a character
perched on the seat's edge sinks back while a hold keeps its pose, and rises better as it is.

Training and deployment share these functions: `python -m interscene_training tuck-seated` runs
the tuck on a seated-pose database (the get-up policy's training starts); asked to
(``--tuck-before-getup``), the scheduler runs :class:`TuckController` as a tuck step before each
get-up from sitting (the policy node resets it on activation and on each new goal). PD targets are hinge angles in
rad, DOF_NAMES order (humanoid.py); heights in m, world frame; times in s.
"""

from __future__ import annotations

import numpy as np

from .humanoid import DOF_NAMES
from .state import CharacterState

TUCK_KNEE = 1.7
"""rad (97 degrees): knee angle the tuck bends both knees to, at the top of the get-up clips' seated
frames (their first frames bend the knees 1.51-1.71 rad)."""

TUCK_ANKLE_PITCH = 0.15
"""rad: ankle pitch (ankle_y) the tuck sets, that of most get-up clips' first frames (0.14-0.16 rad)."""

TUCK_RAMP_SECONDS = 1.0
TUCK_HOLD_SECONDS = 0.5
TUCK_SECONDS = TUCK_RAMP_SECONDS + TUCK_HOLD_SECONDS
"""s: the whole tuck (the scheduler's tuck step lasts this long)."""

TUCK_BELOW_ROOT_HEIGHT = 0.6
"""m: the tuck bends the knees only when the seated root is lower than this."""

KNEE_DOFS = tuple(DOF_NAMES.index(n) for n in ("right_knee", "left_knee"))
ANKLE_PITCH_DOFS = tuple(DOF_NAMES.index(n) for n in ("right_ankle_y", "left_ankle_y"))


def needs_tuck(root_height, below: float | None = None) -> np.ndarray:
    """(n,) or scalar bool: whether a character seated with this root height (m) bends its knees:
    the root lower than `below` (m; default TUCK_BELOW_ROOT_HEIGHT, the scheduler's tuck step)."""
    bound = TUCK_BELOW_ROOT_HEIGHT if below is None else below
    return np.asarray(root_height, dtype=np.float64) < bound


def tuck_end_targets(start_dof_pos, tuck=True) -> np.ndarray:
    """(..., 28) PD targets the tuck ends on: the start angles (..., 28) with the knees and ankle
    pitches set where `tuck` (scalar or (...,) bool) holds, unchanged elsewhere."""
    start = np.asarray(start_dof_pos, dtype=np.float64)
    end = start.copy()
    end[..., list(KNEE_DOFS)] = TUCK_KNEE
    end[..., list(ANKLE_PITCH_DOFS)] = TUCK_ANKLE_PITCH
    tuck = np.asarray(tuck, dtype=bool)[..., None]
    return np.where(tuck, end, start)


def tuck_pd_targets(start_dof_pos, elapsed_s, tuck=True) -> np.ndarray:
    """(..., 28) PD targets `elapsed_s` (scalar or (...,)) after the tuck began from the hinge
    angles `start_dof_pos` (..., 28): linear from the start to `tuck_end_targets` over
    TUCK_RAMP_SECONDS, then held."""
    start = np.asarray(start_dof_pos, dtype=np.float64)
    share = np.clip(np.asarray(elapsed_s, dtype=np.float64) / TUCK_RAMP_SECONDS, 0.0, 1.0)[..., None]
    return start + share * (tuck_end_targets(start, tuck) - start)


class TuckController:
    """The scheduler's tuck step: `tuck_pd_targets` from the state of its first call after `reset`
    (start angles, start time, whether the root is low enough to tuck)."""

    skill = "tuck"

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self._start_dof: np.ndarray | None = None
        self._start_time = 0.0
        self._tuck = False

    def pd_targets(self, state: CharacterState, goal=None) -> np.ndarray:
        if self._start_dof is None:
            self._start_dof = np.asarray(state.dof_pos, dtype=np.float64).copy()
            self._start_time = float(state.time)
            self._tuck = bool(needs_tuck(state.root_pos[2]))
        return tuck_pd_targets(self._start_dof, float(state.time) - self._start_time, self._tuck)
