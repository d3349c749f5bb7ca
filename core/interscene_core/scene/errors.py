"""The scene package's error type (its own module so that every scene module can raise it)."""

from __future__ import annotations


class SceneError(ValueError):
    """A scene file problem; ``str()`` is ``<file>: <field path>: <reason>``."""

    def __init__(self, source: str, field_path: str, reason: str):
        super().__init__(f"{source}: {field_path}: {reason}")
        self.source, self.field_path, self.reason = source, field_path, reason
