"""Potential-based shaping of the get-up reward towards a balanced rise (training only).

From a low seat the gated get-up rewards ("near_upright", "upright") pay almost nothing until the
head is nearly upright, and a rise only succeeds after the feet have been drawn back and the
trunk leant forward until the centre of mass (CoM) is over the feet; with the CoM behind them the
character falls back onto the seat (`interscene_core.motion.balance`). Nothing in those rewards
tells the policy that this preparation is progress. The shaping term pays for it as the change of
a potential (Ng, Harada and Russell 1999, "Policy invariance under reward transformations"):

    phi(s) = -( |com_xy - feet_xy| + max(0, stand_height - root_z) )    (m)
    F = weight * (phi(s') - phi(s))

so over an episode the shaping sums to weight * (phi(last) - phi(after the first step)), the
first step being unshaped (the start's potential is not known before it): it cannot be farmed by
holding a posture, only earned by moving towards standing balanced over the feet (CoM over the
mean foot-box centre, root at the standing height). `stand_height` is the height of the episode's
target (0.89 m for the get-up targets). A fall ends the episode in a state of low potential, so
the shaping counts it as a loss; it adds no reward at time-outs (no terminal correction).

Frames and units: the world frame of each environment, +z up, metres.
"""

from __future__ import annotations

import numpy as np

from interscene_core.motion.balance import com_and_feet_of_bodies


def rise_potential(com: np.ndarray, feet_xy: np.ndarray, root_height: np.ndarray,
                   stand_height: np.ndarray | float) -> np.ndarray:
    """(n,) phi in m: minus the horizontal distance CoM - feet centre and minus the root's
    shortfall under `stand_height` (none above it). com (n, 3), feet_xy (n, 2), root_height (n,)."""
    com, feet_xy = np.asarray(com, dtype=np.float64), np.asarray(feet_xy, dtype=np.float64)
    off_balance = np.linalg.norm(com[:, :2] - feet_xy, axis=-1)
    shortfall = np.maximum(0.0, np.asarray(stand_height, dtype=np.float64) - np.asarray(root_height))
    return -(off_balance + shortfall)


class RiseShaping:
    """Mixin for a task with per-env targets (`self.target`, (n, 3)): `_init_shaping` once,
    `_start_shaped_episodes` from `sample_starts`, `_shaping` from `reward`. The first step of an
    episode gets no shaping (its previous potential is unknown until then)."""

    def _init_shaping(self, num_envs: int, weight: float) -> None:
        if weight < 0 or not np.isfinite(weight):
            raise ValueError(f"rise shaping weight must be finite and >= 0, got {weight}")
        self._shaping_weight = float(weight)
        self._potential = np.full(num_envs, np.nan)

    def _start_shaped_episodes(self, env_ids: np.ndarray) -> None:
        self._potential[env_ids] = np.nan

    def _shaping(self, batch) -> np.ndarray | float:
        """(n,) weight * (phi(now) - phi(previous step)), 0 where an episode just started; 0.0
        when the weight is 0."""
        if self._shaping_weight == 0.0:
            return 0.0
        com, feet_xy = com_and_feet_of_bodies(batch.body_pos, batch.body_quat)
        phi = rise_potential(com, feet_xy, batch.root_pos[:, 2], self.target[:, 2])
        change = np.where(np.isnan(self._potential), 0.0, phi - self._potential)
        self._potential = phi
        return self._shaping_weight * change
