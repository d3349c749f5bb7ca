"""Backplay: a reverse curriculum over the interaction clips' reference-state starts.

Reference state init (RSI) draws clip frames from anywhere in a sit (lie) clip: walking towards
the object, turning, sitting down, seated. Measured on the sit policy, success falls from ~90 %
from seated frames and ~50 % from sit_down frames to a few per cent from turn frames, and to none
from the approach starts the scheduler hands over from: what fails is the link before sitting
down. Backplay (Resnick et al. 2018; Florensa et al. 2017, "reverse curriculum") starts episodes
near the end of the demonstration and moves the start window backwards as the policy succeeds.

Each usable RSI frame has a *lead time*: seconds from the frame to the first frame of a phase
(`phase`, default "sit_down"), 0 for frames at or after it. Starts are drawn from frames with
lead <= W (the window); a share of them from the *frontier band* W - step < lead <= W, whose
episodes are labelled "rsi_frontier". When the frontier's success over at least `episodes`
episodes reaches `success`, W grows by `step`, until it covers every frame the base distribution
(uniform, or the RSI phase weights) can draw. Times in seconds of clip time. What counts as a
frontier success is the episode summary's `metric`: "success" (the root came within the task's
success radius) or "finished" (the episode ended early by IET, e.g. upright at the get-up target)
or "held" (the task's `holding` steps lasted `hold_steps` without a break, e.g. 1 s upright at the
get-up target as the scheduler asks; for runs without IET).

`ReferenceCurriculum` wires a task's clip reference (`demos.InteractionReference`), its RSI phase
weights and the backplay curriculum to the task interface; the sit, lie and get-up tasks share it.
"""

from __future__ import annotations

import copy

import numpy as np

from ..config import METRIC_CHOICES
from .base import EpisodeStarts, merge_starts

FRONTIER = "rsi_frontier"
METRICS = METRIC_CHOICES


def parse_phase_weights(text: str) -> dict[str, float]:
    """'turn:1,sit_down:2' -> {"turn": 1.0, "sit_down": 2.0} (ValueError naming a malformed entry)."""
    weights = {}
    for item in (part.strip() for part in text.split(",") if part.strip()):
        name, sep, value = item.partition(":")
        try:
            weights[name.strip()] = float(value)
        except ValueError:
            raise ValueError(f"RSI phase weight '{item}': expected PHASE:WEIGHT") from None
        if not sep or not name.strip():
            raise ValueError(f"RSI phase weight '{item}': expected PHASE:WEIGHT")
    return weights


def lead_times(frame_times: np.ndarray, phase_starts: np.ndarray) -> np.ndarray:
    """(n,) seconds from each frame (time, s) to its clip's phase start (s), 0 at or after it; a
    clip without the phase (phase start NaN) counts as lead 0 (always inside the window)."""
    lead = np.asarray(phase_starts, dtype=np.float64) - np.asarray(frame_times, dtype=np.float64)
    return np.where(np.isfinite(lead), np.maximum(lead, 0.0), 0.0)


class Backplay:
    """The window state and the start distribution it implies over the reference's entries.

    base (n,): the probabilities without the curriculum (sum 1); lead (n,): lead times (s).
    """

    def __init__(self, base: np.ndarray, lead: np.ndarray, window: float, step: float = 0.25,
                 success: float = 0.5, episodes: int = 200, frontier_share: float = 0.5,
                 metric: str = "success"):
        if window <= 0 or step <= 0:
            raise ValueError(f"backplay: window ({window} s) and step ({step} s) must be > 0")
        if metric not in METRICS:
            raise ValueError(f"backplay: metric {metric!r} is not one of {', '.join(METRICS)}")
        self.metric = metric
        if not 0.0 <= frontier_share <= 1.0 or not 0.0 < success <= 1.0:
            raise ValueError("backplay: frontier share must be in [0, 1] and success in (0, 1]")
        self.base = np.asarray(base, dtype=np.float64) / np.sum(base)
        self.lead = np.asarray(lead, dtype=np.float64)
        self.step, self.success, self.episodes, self.frontier_share = step, success, episodes, frontier_share
        self.max_window = float(self.lead[self.base > 0].max())
        self.window = float(window)
        self._successes, self._count = 0.0, 0.0
        self._skip_empty_bands()

    @property
    def complete(self) -> bool:
        return self.window >= self.max_window

    def frontier(self) -> np.ndarray:
        """(n,) bool: entries in the frontier band (lead in (W - step, W]) the base can draw."""
        return (self.lead > self.window - self.step) & (self.lead <= self.window) & (self.base > 0)

    def probabilities(self) -> np.ndarray:
        """(n,) start probabilities: (1 - share) x base within the window + share x base within the band."""
        inside = self.base * (self.lead <= self.window)
        band = self.base * self.frontier()
        if band.sum() == 0:
            return inside / inside.sum()
        return (1.0 - self.frontier_share) * inside / inside.sum() + self.frontier_share * band / band.sum()

    def observe(self, summary: dict[str, float]) -> dict[str, float]:
        """Count the frontier episodes of one iteration's episode summary (`EpisodeStats.summary`);
        widen the window when enough of them succeeded. Returns scalars to log."""
        count = summary.get(f"episode/by_start/{FRONTIER}/count", 0.0)
        if count:
            key = f"episode/by_start/{FRONTIER}/{self.metric}"
            if key not in summary:
                raise ValueError(f"backplay metric {self.metric!r}: the task reports no such episode measure "
                                 f"(held: the get-up tasks only)")
            self._successes += summary[key] * count
            self._count += count
        out = {"curriculum/backplay_window": self.window}
        if self._count >= self.episodes:
            rate = self._successes / self._count
            out["curriculum/backplay_frontier_success"] = rate
            self._successes, self._count = 0.0, 0.0
            if rate >= self.success and not self.complete:
                self.window = min(self.window + self.step, self.max_window)
                self._skip_empty_bands()
                out["curriculum/backplay_window"] = self.window
        return out

    def _skip_empty_bands(self) -> None:
        while not self.complete and not self.frontier().any():
            self.window = min(self.window + self.step, self.max_window)

    def state(self) -> dict[str, float]:
        return {"window": self.window, "successes": self._successes, "count": self._count}

    def restore(self, state: dict) -> None:
        self.window = min(float(state["window"]), self.max_window)
        self._successes, self._count = float(state["successes"]), float(state["count"])


class ReferenceCurriculum:
    """Mixin of tasks with clip reference-state starts: `self.reference` (the reference with the
    curriculum's probabilities, or None) and `self.backplay` (or None), set by `_set_reference`
    from a config with the `config.BackplayConfig` fields; the `Task` curriculum hooks."""

    def _set_reference(self, reference, config) -> None:
        if reference is not None and config.rsi_phase_weights:
            reference = reference.with_phase_weights(parse_phase_weights(config.rsi_phase_weights))
        self.backplay = None
        if reference is not None and config.backplay_window > 0:
            reference = copy.copy(reference)
            base = reference.probabilities
            base = np.full(len(reference.entries), 1.0) if base is None else base
            lead = lead_times(reference.entry_times(), reference.phase_start_times(config.backplay_phase))
            self.backplay = Backplay(base, lead, config.backplay_window, config.backplay_step,
                                     config.backplay_success, config.backplay_episodes,
                                     config.backplay_frontier_share, config.backplay_metric)
            reference.probabilities = self.backplay.probabilities()
        self.reference = reference

    def _mixed_starts(self, env_ids: np.ndarray, rng, probability: float, other_starts) -> EpisodeStarts:
        """Clip starts (`self._reference_starts(ids, rng)`) for a `probability` share of env_ids in
        training, `other_starts(ids, rng)` for the rest and for every start in evaluation."""
        use_clip = np.zeros(len(env_ids), dtype=bool)
        if self.reference is not None and not self.eval_mode:
            use_clip = rng.random(len(env_ids)) < probability
        if not use_clip.any():
            return other_starts(env_ids, rng)
        parts = [(use_clip, self._reference_starts(env_ids[use_clip], rng))]
        if (~use_clip).any():
            parts.append((~use_clip, other_starts(env_ids[~use_clip], rng)))
        return merge_starts(len(env_ids), parts)

    def _start_kinds(self, entries: np.ndarray) -> list[str]:
        """Start labels of reference entries: "rsi_<phase>", FRONTIER for the backplay band."""
        kinds = ["rsi_" + (phase or "other") for phase in self.reference.entry_phases[entries]]
        if self.backplay is not None:
            band = self.backplay.frontier()[entries]
            kinds = [FRONTIER if b else k for k, b in zip(kinds, band)]
        return kinds

    def observe_episodes(self, summary: dict[str, float]) -> dict[str, float]:
        if self.backplay is None:
            return {}
        window = self.backplay.window
        out = self.backplay.observe(summary)
        if self.backplay.window != window:
            self.reference.probabilities = self.backplay.probabilities()
        return out

    def curriculum_state(self) -> dict:
        return {} if self.backplay is None else {"backplay": self.backplay.state()}

    def restore_curriculum_state(self, state: dict) -> None:
        if self.backplay is not None and "backplay" in state:
            self.backplay.restore(state["backplay"])
            self.reference.probabilities = self.backplay.probabilities()
