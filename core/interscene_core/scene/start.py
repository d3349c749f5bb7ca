"""Where the character starts: standing at the scene's start pose, or on a piece of furniture.

A scene file's optional ``start_on: {object: chair_1, posture: sit}`` (posture optional: the first
of "sit", "lie" the object affords) puts the character seated or lying on that object when the
simulation starts or resets; the compiler turns it into the ``start`` keyframe with a posture
template (`interscene_core.posture_starts`). Command lines take the same as ``OBJECT[:POSTURE]``
(:func:`with_start_on`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING, Mapping

from .errors import SceneError
from .furniture import ObjectInfo

if TYPE_CHECKING:
    from .format import Scene

STARTING_POSTURES = ("sit", "lie")


class StartOnError(SceneError):
    """A start_on that cannot be: ``kind`` is "unknown_object", "not_afforded" or "unknown_posture";
    ``str()`` names ``source`` (the scene file, or "command line") and the ``--start-on`` option."""

    def __init__(self, kind: str, reason: str, source: str = "command line"):
        super().__init__(source, "--start-on", reason)
        self.kind = kind


@dataclass(frozen=True)
class StartOn:
    """The character starts in ``posture`` ("sit" or "lie") on the object ``object_name``."""

    object_name: str
    posture: str

    def __str__(self) -> str:
        return f"{self.object_name}:{self.posture}"


def resolve_start_on(infos: Mapping[str, ObjectInfo], object_name: str, posture: str | None = None) -> StartOn:
    """Check `object_name` / `posture` against the scene's objects; StartOnError with the reason."""
    info = infos.get(object_name)
    if info is None:
        raise StartOnError("unknown_object", f"unknown object {object_name!r} (objects: {', '.join(sorted(infos))})")
    if posture is None:
        afforded = [p for p in STARTING_POSTURES if p in info.affordances]
        if not afforded:
            raise StartOnError("not_afforded", f"{object_name!r} ({info.category}) affords neither sitting nor lying")
        posture = afforded[0]
    if posture not in STARTING_POSTURES:
        raise StartOnError("unknown_posture", f"unknown posture {posture!r} (expected {' or '.join(STARTING_POSTURES)})")
    if posture not in info.affordances:
        raise StartOnError("not_afforded", f"{object_name!r} ({info.category}) does not afford {posture!r}")
    return StartOn(object_name, posture)


def parse_start_on(text: str, infos: Mapping[str, ObjectInfo]) -> StartOn | None:
    """``"chair_1"``, ``"sofa_1:lie"`` -> StartOn; ``""`` -> None (standing). StartOnError if invalid."""
    text = text.strip()
    if not text:
        return None
    name, _, posture = text.partition(":")
    return resolve_start_on(infos, name.strip(), posture.strip() or None)


def with_start_on(scene: Scene, text: str) -> Scene:
    """`scene` with its start replaced by ``OBJECT[:POSTURE]`` (``""``: keep the scene's own);
    StartOnError naming the scene file if it cannot be."""
    try:
        start_on = parse_start_on(text, scene.object_infos)
    except StartOnError as error:
        raise StartOnError(error.kind, error.reason, scene.source) from None
    return scene if start_on is None else dataclasses.replace(scene, start_on=start_on)
