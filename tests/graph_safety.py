"""Shared by the graph-capture tests: record the aten ops a call dispatches, and name the unsafe ones."""

from __future__ import annotations

from torch.utils._python_dispatch import TorchDispatchMode

# device-to-host reads (`.item()`, `bool(tensor)`, boolean indexing) and tensors made from host data
# (`torch.tensor`, an indexed write of a Python scalar), which CUDA graph capture refuses on cuda
GRAPH_UNSAFE_OPS = ("_local_scalar_dense", "nonzero", "lift_fresh")


class OpRecorder(TorchDispatchMode):
    def __init__(self) -> None:
        super().__init__()
        self.ops: list[str] = []

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):
        self.ops.append(str(func.overloadpacket))
        return func(*args, **(kwargs or {}))


def graph_unsafe(ops: list[str]) -> list[str]:
    """The recorded ops that would break CUDA graph capture."""
    return [op for op in ops if any(bad in op for bad in GRAPH_UNSAFE_OPS)]
