"""Assisted rising: a training-only force that pulls the root towards the get-up target, weakened
as the policy learns to stand without it (an assistance curriculum).

Why: from a seat whose seated root is well under standing height (most chairs and sofas; the
database's median seated root is 0.55-0.63 m against 0.89 m standing), a policy that has not yet
found the stand-up transition falls or sits on, so the rising motion is seldom seen and never
reinforced; the get-up policies succeeded almost only from high stools. The assist makes standing up
reachable from every seat while the policy learns the motion, and the curriculum hands the work back
to the policy step by step.

The force (`spring_force`), world frame, newtons, applied at the pelvis's centre of mass:

    F = scale * W * (target - root) / max(|target - root|, saturation)

W the character's weight (its mass times the model's gravity): at least `saturation` metres from
the target it has the magnitude `scale * W` towards the target, nearer it falls linearly to zero at the target, so a character
standing at the target holds itself. `AssistCurriculum` owns `scale`: every `episodes` ended
training episodes it looks at the share that *held* the stand (`hold_steps` consecutive steps upright
within the success radius; helped episodes only) and multiplies `scale` by `decay` when that
share reaches `success`; below
`floor` the assist is off for good. `AssistedRising` gives a get-up task the assist from its config
(`config.AssistConfig`): a drawn share of the episodes is helped, for their first seconds; with
`assist_below_height` only episodes from starts with the root lower than that are helped (from a
high stool the policy stands alone, and its successes there would weaken the assist before it has
learnt to rise from a chair).
Evaluation (eval mode) does not assist, unless asked to for a diagnostic (`assist_in_eval`).
"""

from __future__ import annotations

import logging

import numpy as np

from interscene_core.humanoid import HEAD_BODY_ID
from interscene_core.standing_targets import UPRIGHT_HEAD_HEIGHT

from ..dwell import DwellStreak

log = logging.getLogger(__name__)


def spring_force(root_pos: np.ndarray, target: np.ndarray, scale: float, weight: float,
                 saturation: float) -> np.ndarray:
    """(n, 3) world-frame force (N) towards `target` (n, 3) from `root_pos` (n, 3), both in m:
    magnitude scale * weight (N) beyond `saturation` (m), linear to 0 at the target."""
    offset = np.asarray(target, dtype=np.float64) - np.asarray(root_pos, dtype=np.float64)
    distance = np.linalg.norm(offset, axis=-1, keepdims=True)
    return scale * weight * offset / np.maximum(distance, saturation)


def character_weight(model) -> float:
    """N: the character's mass (the subtree of the pelvis, body 1) times the model's gravity."""
    return float(model.body_subtreemass[1] * -model.opt.gravity[2])


class AssistCurriculum:
    """The assist's strength and its schedule (module docstring), for `num_envs` environments.

    Call `track(inside_upright)` once per control step with the (n,) bool "upright within the
    radius" of every env, `episode_ended(env_ids, counted)` when episodes start in `env_ids`
    (`counted`: whether each new episode counts towards the held share, e.g. only helped ones), and `observe()` once per training iteration. A saved `state` is restored only into a
    curriculum of the same start strength and state version: a run started with another
    `--<task>.assist` (or from a run saved before the counting rule) begins at its own."""

    STATE_VERSION = 2

    def __init__(self, num_envs: int, scale: float, decay: float, success: float, episodes: int,
                 hold_steps: int, floor: float):
        if scale < 0 or not 0 < decay <= 1 or episodes < 1 or hold_steps < 1:
            raise ValueError(f"assist: need scale >= 0, 0 < decay <= 1, episodes >= 1, hold_steps >= 1 "
                             f"(got {scale}, {decay}, {episodes}, {hold_steps})")
        self.scale = self.start = float(scale)
        self.decay, self.success, self.episodes = float(decay), float(success), int(episodes)
        self.floor = float(floor)
        self._streak = DwellStreak(num_envs, hold_steps)  # consecutive upright-inside steps
        self._held = np.zeros(num_envs, dtype=bool)  # this episode held the stand
        self._counted = np.zeros(num_envs, dtype=bool)  # the running episode counts (none before the first reset)
        self._ended = 0
        self._held_ended = 0
        self.last_held_share = float("nan")

    @property
    def active(self) -> bool:
        return self.scale > 0.0

    def track(self, inside_upright: np.ndarray) -> None:
        self._held |= self._streak.update(inside_upright)

    def episode_ended(self, env_ids: np.ndarray, counted: np.ndarray | bool = True) -> None:
        """Count the episodes that were running in `env_ids` (those that counted); their envs start
        fresh ones, which count where `counted` ((len(env_ids),) or one bool) says so."""
        ended = env_ids[self._counted[env_ids]]
        self._ended += len(ended)
        self._held_ended += int(self._held[ended].sum())
        self._streak.reset(env_ids)
        self._held[env_ids] = False
        self._counted[env_ids] = counted

    def observe(self) -> dict[str, float]:
        """Decide on a decay once `episodes` episodes have ended; the logged curriculum scalars."""
        if self._ended >= self.episodes:
            self.last_held_share = self._held_ended / self._ended
            if self.active and self.last_held_share >= self.success:
                self.scale *= self.decay
                if self.scale < self.floor:
                    self.scale = 0.0
            self._ended = self._held_ended = 0
        out = {"curriculum/assist_scale": self.scale}
        if np.isfinite(self.last_held_share):
            out["curriculum/assist_held_share"] = self.last_held_share
        return out

    def state(self) -> dict:
        return {"version": self.STATE_VERSION, "start": self.start, "scale": self.scale,
                "ended": self._ended, "held_ended": self._held_ended}

    def restore(self, state: dict) -> bool:
        """Take over a saved state (see the class docstring); False where it was not taken."""
        if state.get("version") != self.STATE_VERSION or state.get("start") != self.start:
            return False
        self.scale = float(state["scale"])
        self._ended, self._held_ended = int(state["ended"]), int(state["held_ended"])
        return True


class AssistedRising:
    """Mixin of the get-up tasks: the assist from `self.config` (`config.AssistConfig` fields) and
    `iet_radius`, with the task's `target` (n, 3), `pool`, `eval_mode` and `target_distance`.
    The task calls `_init_assist(num_envs)` once its pool exists, `_start_assisted_episodes` from
    `sample_starts` and `_track_hold(batch)` once per control step."""

    assist_in_eval = False
    """Whether the assist acts in eval mode too (`eval --assist`: a diagnostic of how much help a
    policy needs, not an evaluation of the skill); training only otherwise."""

    def _assisting(self) -> bool:
        return (self.assist is not None and self.assist.active
                and (not self.eval_mode or self.assist_in_eval))

    def _init_assist(self, num_envs: int) -> None:
        c = self.config
        self.assist = None
        if c.assist > 0:
            self.assist = AssistCurriculum(num_envs, c.assist, c.assist_decay, c.assist_success,
                                           c.assist_episodes, c.assist_hold_steps, c.assist_floor)
            self._character_weight = character_weight(self.pool.models[0])
            self._assisted = np.zeros(num_envs, dtype=bool)  # this episode is helped
            self._episode_time = np.zeros(num_envs)  # s since the episode started

    def _start_assisted_episodes(self, env_ids: np.ndarray, rng: np.random.Generator,
                                 start_root_height: np.ndarray) -> None:
        """New episodes in `env_ids` from roots (len(env_ids),) this high (m): a drawn share of
        them (with `assist_below_height`, of those from lower starts) is helped, and only helped
        episodes count towards the held share."""
        if self.assist is not None:
            low = (start_root_height < self.config.assist_below_height if self.config.assist_below_height > 0
                   else np.ones(len(env_ids), dtype=bool))
            helped = low & (rng.random(len(env_ids)) < self.config.assist_probability)
            self.assist.episode_ended(env_ids, helped)
            self._assisted[env_ids] = helped
            self._episode_time[env_ids] = 0.0

    def holding(self, batch) -> np.ndarray:
        """Upright (head at least UPRIGHT_HEAD_HEIGHT) within the success radius of the task's
        `target_distance`: the scheduler's getup and recover rules, whose 1 s without a break is a
        held episode (`Task.holding`) and, for the assist, the stand held."""
        return ((self.target_distance(batch) < self.config.iet_radius)
                & (batch.body_pos[:, HEAD_BODY_ID, 2] >= UPRIGHT_HEAD_HEIGHT))

    def _track_hold(self, batch) -> None:
        if self.assist is not None:
            self.assist.track(self.holding(batch))

    def _assist_pull(self, body_pos: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(n, 3) N: the spring force from `body_pos` towards `goal` (n, 3 each, world m) in the
        helped episodes still within their `assist_seconds`, zero in the others."""
        helped = self._assisted.copy()
        if self.config.assist_seconds > 0:
            helped &= self._episode_time < self.config.assist_seconds
        force = spring_force(body_pos, goal, self.assist.scale, self._character_weight, self.config.assist_saturation)
        return np.where(helped[:, None], force, 0.0)

    def root_forces(self, batch) -> np.ndarray | None:
        return self._assist_pull(batch.root_pos, self.target) if self._assisting() else None

    def advance(self, dt: float) -> None:
        super().advance(dt)
        if self.assist is not None:
            self._episode_time += dt

    def observe_episodes(self, summary: dict[str, float]) -> dict[str, float]:
        out = super().observe_episodes(summary)
        return out if self.assist is None else out | self.assist.observe()

    def curriculum_state(self) -> dict:
        state = super().curriculum_state()
        return state if self.assist is None else state | {"assist": self.assist.state()}

    def restore_curriculum_state(self, state: dict) -> None:
        super().restore_curriculum_state(state)
        if self.assist is not None and "assist" in state and not self.assist.restore(state["assist"]):
            log.info("%s task: the assist starts at %.3g (the saved curriculum had another start or "
                     "version: %s)", self.name, self.assist.start, state["assist"])
