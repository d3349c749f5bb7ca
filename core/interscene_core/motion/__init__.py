"""Reference motions of our humanoid: the clip format, importers, kinematic checks, sampling.

Conventions (all modules): world frame +z up, the character faces +x at yaw 0; metres, radians,
seconds; quaternions (w, x, y, z); DoFs in `humanoid.DOF_NAMES` order, bodies in `BODY_NAMES`
order. See docs/motion-clips.md for the file format and `prepare` for the data preparation.
"""

from .clip import CLIP_KINDS, InteractionObject, MotionClip, clip_from_qpos, forward_kinematics
from .clip_io import ClipFormatError, load_clip, save_clip, validate_clip
from .kinematic_checks import ClipReport, check_clip
from .library import MotionFrames, MotionLibrary

__all__ = [
    "CLIP_KINDS", "ClipFormatError", "ClipReport", "InteractionObject", "MotionClip",
    "MotionFrames", "MotionLibrary", "check_clip", "clip_from_qpos", "forward_kinematics",
    "load_clip", "save_clip", "validate_clip",
]
