"""Training tasks behind one small interface (`base.Task`), looked up by name in a registry.

Importing this package registers the built-in tasks: "sit", "lie", "reach", "follow", "getup",
"getup_lying" and "getup_floor".
"""

from . import follow, getup, getup_floor, lie, reach, sit  # noqa: F401  (register the built-in tasks)
from .base import EpisodeStarts, Task, available_tasks, has_object_context, make_task, register_task

__all__ = ["EpisodeStarts", "Task", "available_tasks", "has_object_context", "make_task", "register_task"]
