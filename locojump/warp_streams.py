"""Torch's current CUDA stream as a Warp stream, with one Warp wrapper per CUDA stream.

Every Warp launch of the loop names torch's current stream, so that Warp and torch work stays in one
order. `wp.stream_from_torch` makes a new `wp.Stream` each call, and a wrapper that is garbage-collected
during a graph capture drops Warp's native record of that stream: the capture then fails ("unknown
capture stream", CUDA error 906 on the next memset). So a launch takes Warp's current stream when it is
torch's, and otherwise one wrapper kept alive for the life of the process.
"""

from __future__ import annotations

import torch
import warp as wp

_wrappers: dict[int, wp.Stream] = {}   # CUDA stream handle -> the one Warp wrapper of it


def current_warp_stream(device: torch.device) -> wp.Stream | None:
    """Warp's view of torch's current stream on `device` (None on the CPU, where Warp has no streams)."""
    if device.type != "cuda":
        return None
    torch_stream = torch.cuda.current_stream(device)
    handle = torch_stream.cuda_stream
    warp_stream = wp.get_stream(wp.device_from_torch(device))
    if warp_stream.cuda_stream == handle:
        return warp_stream
    stream = _wrappers.get(handle)
    if stream is None:
        stream = _wrappers[handle] = wp.stream_from_torch(torch_stream)
    return stream
