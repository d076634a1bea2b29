"""Which torch calls make the host wait for the GPU, found by torch's dispatcher on any device.

A policy step that waits for the GPU cannot run ahead of it, and a CUDA graph cannot capture it. Torch
hides most such waits inside ordinary-looking code: `x[ids] = 0.0` writes a host scalar tensor, whose copy
to the device synchronises (40 of the 43 stream syncs of a 4096-env policy step on an H200, before the
env used `index_fill_`); `x[mask]` runs `nonzero` inside the op. `HostReadCounter` counts them, with the
LocoJump line that issued each, on the CPU as well, so a CPU test catches what would stall a GPU.

Not seen here: indexing by a Python list or numpy array (the conversion happens before the dispatcher),
and `tensor.to(device)` of host data. Keep index tensors on the device for those.
"""

from __future__ import annotations

import traceback
from collections import defaultdict
from pathlib import Path

import torch
from torch.utils._python_dispatch import TorchDispatchMode

# aten ops that read device memory on the host
HOST_READ_OPS = ("nonzero", "_local_scalar_dense", "is_nonzero", "masked_select", "repeat_interleave",
                 "unique", "_unique2", "unique_consecutive", "argwhere")
INDEX_OPS = ("index", "index_put", "index_put_", "_index_put_impl_")
_PROJECT = str(Path(__file__).resolve().parent)


def waits_for_device(name: str, args: tuple) -> bool:
    """Whether the aten op `name` called with `args` makes the host wait for a GPU: a host read, an index by
    a boolean mask, a write by index of a host scalar, or `normal` with a tensor std (it checks std >= 0 by
    reading `std.min()`; rsl-rl's action sampling did so at every PPO step). On the CPU every tensor is a
    host tensor, so any 0-dim tensor written by index counts (on a GPU, only one that lives on the host)."""
    if name in HOST_READ_OPS:
        return True
    if name == "normal" and len(args) > 1 and isinstance(args[1], torch.Tensor):
        return True
    if name in INDEX_OPS and len(args) > 1 and isinstance(args[1], (list, tuple)):
        if any(isinstance(t, torch.Tensor) and t.dtype in (torch.bool, torch.uint8) for t in args[1]):
            return True
        value = args[2] if len(args) > 2 else None
        return isinstance(value, torch.Tensor) and value.dim() == 0 and value.device.type == "cpu"
    return False


def innermost_project_site() -> str | None:
    """"path:line" (relative to the package) of the innermost LocoJump frame of the current call stack,
    this module's own frames left out; None outside LocoJump."""
    frames = [f for f in traceback.extract_stack() if f.filename.startswith(_PROJECT) and f.filename != __file__]
    return f"{Path(frames[-1].filename).relative_to(_PROJECT)}:{frames[-1].lineno}" if frames else None


class HostReadCounter(TorchDispatchMode):
    """Inside `with HostReadCounter() as c:`, every aten op is counted (`ops`), and those that wait for the
    device by op name (`waits`) and by the innermost LocoJump file:line that called them (`sites`)."""

    def __init__(self) -> None:
        super().__init__()
        self.ops = 0
        self.waits: dict[str, int] = defaultdict(int)
        self.sites: dict[str, int] = defaultdict(int)

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.ops += 1
        name = str(func.overloadpacket).split(".")[-1]
        if waits_for_device(name, args):
            self.waits[name] += 1
            self.sites[f"{innermost_project_site() or '?'} {name}"] += 1
        return func(*args, **(kwargs or {}))
