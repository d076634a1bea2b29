"""Task registry: `train.py --task NAME` and `play.py` look tasks up here.

A task names its entry points as "module:function" strings, imported only when the task runs, so
`--help` and a bad task name answer before torch and warp load, and the training modules never import
this one (no import cycle). Adding a task is one entry in `_BUILTIN` or one `register` call.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass

from locojump.errors import LocoJumpError


@dataclass(frozen=True)
class Task:
    name: str
    description: str
    train_entry: str                   # "module:function", function(args) -> exit code
    play_entry: str | None = None

    def train(self, *args, **kwargs) -> int:
        return _resolve(self.train_entry)(*args, **kwargs)

    @property
    def play(self) -> Callable[..., int] | None:
        return None if self.play_entry is None else _resolve(self.play_entry)


def _resolve(entry: str) -> Callable[..., int]:
    module, _, function = entry.partition(":")
    return getattr(importlib.import_module(module), function)


_TASKS: dict[str, Task] = {}
_BUILTIN = (
    Task("go2_stand", "Go2 standing on joint PD + gravity compensation (no learning)",
         "locojump.training.stand_task:train"),
    Task("go2_locojump", "Residual PPO on the centroidal-QP controller tracking random references",
         "locojump.training.locojump_task:train", "locojump.training.locojump_task:play"),
    Task("go2_locojump_sagittal", "go2_locojump with 10 sagittal-plane residual outputs instead of 24",
         "locojump.training.locojump_task:train_sagittal", "locojump.training.locojump_task:play_sagittal"),
    Task("go2_locojump_noref", "Ablation without reference: PPO sets the controller's targets, gait per cycle",
         "locojump.training.noref_task:train", "locojump.training.noref_task:play"),
)


def register(task: Task) -> None:
    if task.name in _TASKS:
        raise ValueError(f"task {task.name!r} is registered twice")
    _TASKS[task.name] = task


for _task in _BUILTIN:
    register(_task)


def get_task(name: str) -> Task:
    if name not in _TASKS:
        raise LocoJumpError(f"unknown task {name!r}; registered tasks: {', '.join(sorted(_TASKS))}")
    return _TASKS[name]


def task_table() -> str:
    """One line per registered task, for --help."""
    width = max(len(name) for name in _TASKS) + 2           # the names line up whatever their length
    return "\n".join(f"  {t.name:<{width}}{t.description}" for t in sorted(_TASKS.values(), key=lambda t: t.name))
