"""Prioritised objects for database starts: draw the furniture of the get-ups' database starts by
how rarely the policy holds the stand from it.

The sit task's object curriculum (`object_curriculum.py`) moved the sit policy's approach success
from 42.8 % to 66.7 % by drawing a share of its standing starts on the objects it failed on. The
get-ups have the same shape of failure: on the held-back sitter's hand-over test states the
deployed get-up policy held 50-96 % on sofas under 0.5 m and chairs of 0.5-0.6 m, and under 5 %
on chairs and stools under 0.5 m, while rows were drawn uniformly, so every solved object took
as many episodes as an unsolved one. `DatabaseCurriculum` draws the object first (a share of the
draws by failure weight, the rest uniformly, `ObjectCurriculum`) and then a uniform row of that
object among the task's start rows.

An episode's outcome is *held*: `hold_steps` consecutive control steps of `holding(batch)`
(upright within the radius: the scheduler's getup rule), recorded when the next episode of its
environment starts. Only database starts in training count; clip starts have their own curriculum
(`backplay.py`) and evaluation draws rows uniformly (`base.draw_rows`).

The host task provides `self.database` (object_index per row), `self.start_rows`, `self.eval_mode`,
`self.hold_steps` and `holding(batch)`; it calls `_init_database_curriculum(num_envs, share, decay)`
once, `_database_rows(n, rng)` to draw rows, `_end_database_episodes(env_ids)` at the top of
`sample_starts`, `_count_database_episodes(env_ids, rows)` for the rows it started and
`_track_database_hold(batch)` once per control step.
"""

from __future__ import annotations

import logging

import numpy as np

from ..dwell import DwellStreak
from .base import draw_rows
from .object_curriculum import ObjectCurriculum

log = logging.getLogger(__name__)


class DatabaseCurriculum:
    """Mixin: success-weighted objects for the rows of a pose database (module docstring)."""

    def _init_database_curriculum(self, num_envs: int, share: float, decay: float) -> None:
        self.database_curriculum = None
        if share <= 0:
            return
        objects = self.database.object_index[self.start_rows]
        # curriculum slot k <-> database object self._curriculum_objects[k] (objects with start rows)
        self._curriculum_objects, slot_of_row = np.unique(objects, return_inverse=True)
        self._rows_of_slot = [self.start_rows[slot_of_row == k] for k in range(len(self._curriculum_objects))]
        self.database_curriculum = ObjectCurriculum(len(self._curriculum_objects), share, decay)
        self._slot_of_env = np.zeros(num_envs, dtype=np.int64)
        self._database_counted = np.zeros(num_envs, dtype=bool)  # the running episode counts
        self._database_held = np.zeros(num_envs, dtype=bool)     # ... and held the stand so far
        self._database_streak = DwellStreak(num_envs, self.hold_steps)

    def _database_rows(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n,) database rows: by the curriculum's objects in training, else uniform over start_rows."""
        if self.database_curriculum is None or self.eval_mode:
            return self.start_rows[draw_rows(len(self.start_rows), n, rng, self.eval_mode)]
        slots = self.database_curriculum.draw(n, rng)
        return np.array([rng.choice(self._rows_of_slot[k]) for k in slots], dtype=np.int64)

    def _end_database_episodes(self, env_ids: np.ndarray) -> None:
        """Record the episodes that end in `env_ids` (new starts follow) and clear their marks."""
        if self.database_curriculum is None:
            return
        ended = env_ids[self._database_counted[env_ids]]
        self.database_curriculum.record(self._slot_of_env[ended], self._database_held[ended])
        self._database_counted[env_ids] = False
        self._database_held[env_ids] = False
        self._database_streak.reset(env_ids)

    def _count_database_episodes(self, env_ids: np.ndarray, rows: np.ndarray) -> None:
        """The episodes starting in `env_ids` from database `rows` count (training only)."""
        if self.database_curriculum is None or self.eval_mode:
            return
        objects = self.database.object_index[rows]
        self._slot_of_env[env_ids] = np.searchsorted(self._curriculum_objects, objects)
        self._database_counted[env_ids] = True

    def _track_database_hold(self, batch) -> None:
        if self.database_curriculum is not None:
            self._database_held |= self._database_streak.update(self.holding(batch))

    def observe_episodes(self, summary: dict[str, float]) -> dict[str, float]:
        out = super().observe_episodes(summary)
        if self.database_curriculum is not None:
            out.update(self.database_curriculum.summary())
        return out

    def curriculum_state(self) -> dict:
        state = super().curriculum_state()
        if self.database_curriculum is None:
            return state
        return state | {"database_objects": self.database_curriculum.state()}

    def restore_curriculum_state(self, state: dict) -> None:
        super().restore_curriculum_state(state)
        if self.database_curriculum is not None and "database_objects" in state:
            try:
                self.database_curriculum.restore(state["database_objects"])
            except ValueError as error:  # another database: its objects start afresh
                log.info("%s task: the database curriculum starts afresh (%s)", self.name, error)
