"""Where a lie step aims on a sofa or a bed: the scheduler's lie step, the lie task with
``--lie.target step`` and `eval` of a lie policy.

An object's lie target (`scene.furniture`, 0.10 m above the lying surface) is where the lying clips
put the pelvis: over the middle of a bed's mattress, over a sofa's sit target. The lie policy lies
down from the seated state its sit step hands over, and ends elsewhere:

- on a bed it sits on the foot end and lies back along the mattress, legs over the end, so the step
  aims at the bed's *sit* target (its pelvis does not travel to the mattress middle: aimed there it
  held lying in none of the 32 trials from the sitter's hand-over states on bedroom_suite's bed,
  aimed at the sit target in 31);
- on a sofa it lies with the pelvis forward of the seat's middle, so the step aims
  `LIE_STEP_SOFA_FORWARD` in front of the lie target (chosen on the hand-over states of 57 training
  sofas: held 56.5 % at the lie target, 72.4 % at 0.10 m, 71.4 % at 0.15 m, 70.8 % at 0.20 m,
  1.0 % at 0.15 m behind it; docs/training.md, *Where the lie step aims*).

The lying rule itself (the root within 0.2 m of the target, the head at most 0.2 m above its
height, for 1 s) is unchanged; the target moves in the horizontal plane only.
"""

from __future__ import annotations

import numpy as np

LIE_STEP_SOFA_FORWARD = 0.10
"""Metres in front of a sofa's lie target (along its facing) where a lie step aims."""


def lie_step_target(category: str, sit_target, lie_target, facing_xy) -> np.ndarray:
    """(3,) target of a lie step on an object of `category` with these sit and lie targets (3,) and
    unit facing (2,), all in one frame (world, or the object frame with facing (1, 0)); metres."""
    if category == "bed":
        return np.asarray(sit_target, dtype=float).copy()
    target = np.array(lie_target, dtype=float)
    if category == "sofa":
        target[:2] += LIE_STEP_SOFA_FORWARD * np.asarray(facing_xy, dtype=float)
    return target
