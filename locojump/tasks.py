"""Task registry: `train.py --task NAME` and `play.py` look tasks up here.

A task names its config class and the function that runs it, so adding one is one `register` call
next to its config.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from locojump.errors import LocoJumpError


@dataclass(frozen=True)
class Task:
    name: str
    description: str
    train: Callable[..., int]          # train(args) -> exit code
    play: Callable[..., int] | None = None


_TASKS: dict[str, Task] = {}


def register(task: Task) -> None:
    if task.name in _TASKS:
        raise ValueError(f"task {task.name!r} is registered twice")
    _TASKS[task.name] = task


def get_task(name: str) -> Task:
    _load_builtin_tasks()
    if name not in _TASKS:
        raise LocoJumpError(f"unknown task {name!r}; registered tasks: {', '.join(sorted(_TASKS))}")
    return _TASKS[name]


def task_names() -> list[str]:
    _load_builtin_tasks()
    return sorted(_TASKS)


def _load_builtin_tasks() -> None:
    # Imported lazily so that `--help` and bad names answer before torch/warp load.
    if _TASKS:
        return
    from locojump.envs import task_registry  # noqa: F401  (registers the built-in tasks)
