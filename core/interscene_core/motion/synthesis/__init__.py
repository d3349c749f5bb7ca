"""Synthesised interaction clips: key poses, leg IK, a footstep gait and furniture checks.

No registry ships sitting or lying motion capture for our humanoid, so these clips are built here
from key poses fitted to the furniture (`seat_fit`, `keyposes`, `lying`), smooth rest-to-rest
interpolation (`track`), a procedural walk (`locomotion`) and analytic leg IK (`ik`), then checked
like every clip (`kinematic_checks.check_clip`, furniture checks in `motion.interaction`).
`generate` writes the library.

Conventions: world / object frames +z up, metres, radians, seconds; quaternions (w, x, y, z);
DoFs in `humanoid.DOF_NAMES` order. See docs/interaction-clips.md.
"""

from .interaction_clips import KINDS, InteractionSpec, build_clip

__all__ = ["KINDS", "InteractionSpec", "build_clip"]
