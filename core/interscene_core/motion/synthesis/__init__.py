"""Synthesised interaction clips: key poses, leg IK, a footstep gait and furniture checks.

No registry ships sitting or lying motion capture for our humanoid, so these clips are built here
from key poses fitted to the furniture (`seat_fit`, `keyposes`, `lying`), smooth rest-to-rest
interpolation (`track`), a procedural walk (`locomotion`) and analytic leg IK (`ik`), then checked
against the furniture with MuJoCo (`furniture_checks`). `generate` writes the library.

Conventions: world / object frames +z up, metres, radians, seconds; quaternions (w, x, y, z);
DoFs in `humanoid.DOF_NAMES` order. See docs/interaction-clips.md.
"""

from .furniture_checks import InteractionCheckError, check_interaction_clip, clip_geometry
from .interaction_clips import KINDS, InteractionSpec, build_clip

__all__ = ["KINDS", "InteractionCheckError", "InteractionSpec", "build_clip", "check_interaction_clip",
           "clip_geometry"]
