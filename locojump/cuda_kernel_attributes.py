"""CUDA function attributes of a loaded Warp kernel that Warp does not set itself.

Why: a kernel that keeps per-thread arrays in local memory (the stance QPs' row arrays and register spills)
reads them through the SM's L1 cache, which shares one 256 KB store per SM (H100) with shared memory. How the
driver splits it for a kernel without shared memory is left to the driver unless the kernel says which it
prefers (``cudaFuncAttributePreferredSharedMemoryCarveout``), and Warp sets only the kernel's dynamic
shared-memory size. The attribute belongs to the loaded function, so set it before a CUDA graph captures a
launch of it.
"""

from __future__ import annotations

import ctypes
import functools
from typing import Any

import warp as wp

__all__ = ["set_shared_memory_carveout"]

_CU_FUNC_ATTRIBUTE_PREFERRED_SHARED_MEMORY_CARVEOUT = 9  # CUfunction_attribute (cuda.h)


@functools.cache
def _cu_func_set_attribute() -> Any:
    driver = ctypes.CDLL("libcuda.so.1")
    fn = driver.cuFuncSetAttribute
    fn.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    fn.restype = ctypes.c_int
    return fn


def set_shared_memory_carveout(kernel: Any, device: Any, block_dim: int, percent: int) -> None:
    """Ask the driver to give `percent` (0..100) of the unified L1 / shared-memory store of each SM to shared
    memory when `kernel` runs (0: the most L1 cache, 100: the most shared memory, -1: no preference, the
    default; a hint the driver may round), for its module as loaded on the CUDA `device` (a Warp device) with
    `block_dim` threads per block. Loads the module if it is not loaded."""
    if isinstance(percent, bool) or not isinstance(percent, int) or not -1 <= percent <= 100:
        raise ValueError(f"the shared-memory carveout must be an int percent from 0 to 100, or -1 for the "
                         f"driver's choice; got {percent!r}")
    device = wp.get_device(device)
    if not device.is_cuda:
        raise ValueError(f"the shared-memory carveout is a CUDA attribute; got device {device}")
    prior_block_dim = kernel.module.options["block_dim"]  # Module.load sets it as a side effect
    try:
        handle = kernel.module.load(device, block_dim).get_kernel_hooks(kernel).forward
    finally:
        kernel.module.options["block_dim"] = prior_block_dim
    with wp.ScopedDevice(device):  # the function belongs to the device's context
        result = _cu_func_set_attribute()(ctypes.c_void_p(handle),
                                          _CU_FUNC_ATTRIBUTE_PREFERRED_SHARED_MEMORY_CARVEOUT, percent)
    if result != 0:
        raise RuntimeError(f"cuFuncSetAttribute(PREFERRED_SHARED_MEMORY_CARVEOUT, {percent}) failed on "
                           f"{kernel.key}: CUresult {result}")
