"""Assisted lying: a training-only force on the torso that pulls it towards where it lies along the
sofa or bed, weakened as the policy learns to lie down without it (the get-up tasks' schedule,
`assist.AssistCurriculum`).

Why: from the sit policy's seated states the first lie policies learnt to recline against the
backrest. On seats about 0.95 m deep and more that brings the head down to the seat; on shallower
sofas the backrest holds the head up, and lying along the seat - turning the trunk and lowering it
onto the cushion towards an armrest, as the lie clips lie - is a motion those policies did not find
from such starts (`docs/training.md`, *Lying down*). The assist makes that motion happen while a
policy learns it, and hands it back step by step. Measured so far it did not carry over to lying
without it (`docs/training.md`, *Assisted lying: negative*).

The force, world frame, newtons, on the torso's centre of mass (`assist.spring_force`):

    F = scale * W * (place - torso) / max(|place - torso|, saturation)

`torso` the torso body's origin, W the character's weight, `place` the torso's lying place: the
root's xy plus `LYING_TORSO_REACH` along the lying direction whose head place
(`LYING_HEAD_REACH` along it) is nearer to the head (`ObjectPool.lie_head_dirs`: -x on a bed, +y or
-y on a sofa; the rule of `lying_head_error`), at the lie target's height. Lying there, the torso
needs no force; sitting upright, it is pulled sideways and down over the seat.

Only episodes from the seated database are helped (a drawn share, `assist_probability`, for their
first `assist_seconds`) and counted: the clip starts already lie or are on their way down. *Held*
(the curriculum's measure and the environment's `held`): `hold_steps` consecutive steps with the
root within the IET radius of the lie target and the head lying, the scheduler's lie rule.
Evaluation does not assist, unless asked to for a diagnostic (`assist_in_eval`).
"""

from __future__ import annotations

import numpy as np

from interscene_core.humanoid import HEAD_BODY_ID, TORSO_BODY_ID
from interscene_core.motion.synthesis.lying import LYING_HEAD_REACH, LYING_TORSO_REACH

from .assist import AssistedRising


def torso_lying_places(root_pos: np.ndarray, head_xy: np.ndarray, head_dirs: np.ndarray,
                       height: np.ndarray) -> np.ndarray:
    """(n, 3) world m: where the torso's origin lies for roots `root_pos` (n, 3), heads at
    `head_xy` (n, 2) and lying directions `head_dirs` (n, 2, 2) (world unit xy vectors): along
    the direction whose head place is nearer to the head, at `height` (n,)."""
    root_xy = np.asarray(root_pos, dtype=np.float64)[:, :2]
    head_places = root_xy[:, None, :] + LYING_HEAD_REACH * head_dirs
    nearer = np.argmin(np.sum((np.asarray(head_xy)[:, None, :] - head_places) ** 2, axis=-1), axis=1)
    direction = head_dirs[np.arange(len(root_xy)), nearer]
    return np.column_stack((root_xy + LYING_TORSO_REACH * direction, height))


class AssistedLying(AssistedRising):
    """Mixin of the lie task: `AssistedRising`'s curriculum, bookkeeping and checkpointed state,
    with the force on the torso (module docstring) and the lying hold. Needs the lie task's
    `head_dirs`, `target`, `lying_head_limit()` and `start_kind`; the task calls `_init_assist`
    once its pool exists, `_start_assisted_lying` from `sample_starts` and `_track_hold` per step."""

    def _check_lie_assist(self) -> None:
        if self.config.assist > 0 and self.config.assist_below_height != 0:
            raise ValueError("lie task: --lie.assist-below-height is not used (it must stay 0); the lie "
                             "assist helps the seated-database starts")

    def _start_assisted_lying(self, env_ids: np.ndarray, rng: np.random.Generator) -> None:
        """New episodes in `env_ids` (their start kinds already set): a drawn share of those from
        the seated database is helped, and only those count towards the held share."""
        if self.assist is None:
            return
        seated = self.start_kind[env_ids] == "seated"
        helped = seated & (rng.random(len(env_ids)) < self.config.assist_probability)
        self.assist.episode_ended(env_ids, helped)
        self._assisted[env_ids] = helped
        self._episode_time[env_ids] = 0.0

    def holding(self, batch) -> np.ndarray:
        """Lying at the target: the root within the IET radius of the lie target and the head at
        most `LYING_HEAD_CLEARANCE` above its height."""
        return ((self.target_distance(batch) < self.config.iet_radius)
                & (batch.body_pos[:, HEAD_BODY_ID, 2] <= self.lying_head_limit()))

    def root_forces(self, batch) -> None:
        return None

    def torso_forces(self, batch) -> np.ndarray | None:
        if not self._assisting():
            return None
        places = torso_lying_places(batch.root_pos, batch.body_pos[:, HEAD_BODY_ID, :2],
                                    self.head_dirs, self.target[:, 2])
        return self._assist_pull(batch.body_pos[:, TORSO_BODY_ID], places)
