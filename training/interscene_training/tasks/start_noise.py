"""Perturbed database starts for the get-up tasks (training only).

A get-up policy trained on a database of seated states sees the scheduler hand over states the
database does not hold exactly: the sit step there starts from a walking character, not a standing
one, and leaves the pelvis a little lower and further back. Measured on one scene sofa, states about
a centimetre apart decided between standing up and staying seated
(docs/training.md, *Perturbed starts*). With ``start_dof_noise`` > 0 every training start from the
database gets Gaussian noise of that standard deviation (rad) on its 28 hinge angles, clamped to
the joint ranges, and its root raised by up to ``start_lift`` (m, uniform), so the perturbed limbs
settle onto the seat rather than start inside it. Velocities are kept. Evaluation starts are
perturbed only for the diagnostic ``eval --start-dof-noise / --start-lift``.
"""

from __future__ import annotations

import numpy as np

from interscene_core.actions import clamp_to_joint_ranges


def perturbed_starts(qpos: np.ndarray, rng: np.random.Generator, dof_noise: float, lift: float) -> np.ndarray:
    """A copy of the start states qpos (n, 35) (root position m, root quaternion w, x, y, z, 28
    hinge angles rad) with N(0, dof_noise^2) added to the hinge angles (clamped to their ranges)
    and the root height raised by U(0, lift) m; qpos itself is left as it is."""
    if dof_noise < 0 or lift < 0:
        raise ValueError(f"start noise {dof_noise} rad, lift {lift} m: neither may be negative")
    out = np.array(qpos, dtype=np.float64, copy=True)
    n = len(out)
    if dof_noise > 0:
        out[:, 7:] = clamp_to_joint_ranges(out[:, 7:] + dof_noise * rng.standard_normal((n, out.shape[1] - 7)))
    if lift > 0:
        out[:, 2] += rng.uniform(0.0, lift, n)
    return out
