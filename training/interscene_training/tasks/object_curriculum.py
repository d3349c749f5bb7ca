"""Prioritised objects: draw the furniture of standing starts by how rarely the policy succeeds on it.

Measured on the sit policy (384 approach starts on the 64 procedural training objects): success
per object is all or nothing, 30 objects at 0 % and 24 at 80-100 %, with few in between; drawn
uniformly, each object failing every time still takes 1/64 of the standing starts, like one it
always sits on. With a `share` > 0 that share of the draws follows the weights
``1 - rate_j + floor`` (rate_j: the object's recent success rate), the rest stays uniform, so no
object is ever left out and the ones never sat on get up to `(share / (1 + floor) * M +
(1 - share))` times their uniform share.

The rate of object j is ``(s_j + 0.5) / (c_j + 1)`` with s_j, c_j its successes and episodes,
both multiplied by `decay` at each of its episodes (an exponential window of ~1 / (1 - decay)
episodes), 0.5 before its first. Only episodes from standing starts (the task's default starts, on
its procedural objects) count; clip starts have their own curriculum (`backplay.py`). Training
only: evaluation draws uniformly.
"""

from __future__ import annotations

import numpy as np


class ObjectCurriculum:
    """Success-weighted sampling over `num_objects` objects (pool rows 0 .. num_objects - 1)."""

    def __init__(self, num_objects: int, share: float, decay: float = 0.9, floor: float = 0.05):
        if num_objects < 1:
            raise ValueError("object curriculum: no objects to draw from")
        if not 0.0 <= share <= 1.0:
            raise ValueError(f"object curriculum: share {share} outside [0, 1]")
        if not 0.0 < decay <= 1.0:
            raise ValueError(f"object curriculum: decay {decay} outside (0, 1]")
        self.num_objects, self.share, self.decay, self.floor = num_objects, share, decay, floor
        self.successes = np.zeros(num_objects)
        self.counts = np.zeros(num_objects)
        self.recorded = 0  # episodes since the last `summary`

    def rates(self) -> np.ndarray:
        """(M,) recent success rate per object (0.5 for objects without an episode yet)."""
        return (self.successes + 0.5) / (self.counts + 1.0)

    def probabilities(self) -> np.ndarray:
        """(M,) draw probabilities: `share` by failure weight, the rest uniform."""
        weight = 1.0 - self.rates() + self.floor
        return self.share * weight / weight.sum() + (1.0 - self.share) / self.num_objects

    def draw(self, n: int, rng: np.random.Generator) -> np.ndarray:
        """(n,) object indices."""
        return rng.choice(self.num_objects, size=n, p=self.probabilities())

    def record(self, objects: np.ndarray, succeeded: np.ndarray) -> None:
        """Ended episodes: their objects (k,) and whether each succeeded (k,), in order."""
        for j, ok in zip(np.asarray(objects, dtype=np.int64), np.asarray(succeeded, dtype=bool)):
            self.successes[j] = self.decay * self.successes[j] + float(ok)
            self.counts[j] = self.decay * self.counts[j] + 1.0
        self.recorded += len(objects)

    def summary(self) -> dict[str, float]:
        """Scalars to log: the mean rate, the share of objects under 10 % (of those with an
        episode), the largest draw probability over the uniform one, the episodes recorded since
        the last call."""
        seen = self.counts > 0
        rates = self.rates()
        out = {"curriculum/object_success_mean": float(rates[seen].mean()) if seen.any() else 0.5,
               "curriculum/objects_failing_share": float((rates[seen] < 0.1).mean()) if seen.any() else 0.0,
               "curriculum/object_draw_max_ratio": float(self.probabilities().max() * self.num_objects),
               "curriculum/object_episodes": float(self.recorded)}
        self.recorded = 0
        return out

    def state(self) -> dict:
        return {"successes": self.successes.tolist(), "counts": self.counts.tolist()}

    def restore(self, state: dict) -> None:
        successes, counts = np.asarray(state["successes"], float), np.asarray(state["counts"], float)
        if successes.shape != (self.num_objects,) or counts.shape != (self.num_objects,):
            raise ValueError(f"object curriculum: saved state for {len(successes)} objects, "
                             f"the task has {self.num_objects}")
        self.successes, self.counts = successes, counts
