"""The benchmark: its tasks (the paper's, ``task1`` ... in its order), each one module that registers itself.

Importing this package imports every module in it, whatever its name; a
module that defines a task registers it with the ``@register`` decorator,
so adding a task is adding one file. Use :func:`get_task` /
:func:`build_scene`; ``registry()`` lists the tasks in the order they were
registered (the modules are imported in the order of their names).
"""

import importlib
import pkgutil

from zsip.tasks.base import Answer, Goal, OracleAnnotation, Scene, Task, get_task, register, registry

for _mod in sorted(pkgutil.iter_modules(__path__), key=lambda m: m.name):
    importlib.import_module(f"{__name__}.{_mod.name}")


def build_scene(task_id: str, seed: int = 0, config=None, clutter: int | None = None) -> Scene:
    """The scene of ``task_id`` for ``seed`` with at most ``clutter`` distractors (None: the default level;
    see :meth:`Task.build`)."""
    return get_task(task_id).build(seed, config, clutter)


__all__ = ["Answer", "Goal", "OracleAnnotation", "Scene", "Task", "build_scene", "get_task", "register", "registry"]
