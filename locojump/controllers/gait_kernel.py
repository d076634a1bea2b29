"""`GaitSequencer.step` and `PeriodicGait.contact_horizon` as one Warp kernel, one thread per env.

Why a twin of the torch code: the physics loop is captured as one graph, and a graph records Warp launches
only (TrackedGo2's whole-loop capture): torch ops inside the loop would not be replayed. This kernel
advances every env's gait clock by one physics step (switching gait where a cycle ends, then queueing the
next gait of the pattern) and writes the contact flags of the coming horizon where the controller reads
them. It computes what the torch code computes, op for op in float32, so the tests compare the two
exactly; the torch code stays the readable reference.
"""

from __future__ import annotations

import torch
import warp as wp

from locojump.controllers.gait_sequence import GaitSequencer
from locojump.warp_struct import struct_view

wp.set_module_options({"enable_backward": False})


@wp.func
def _unit_remainder(x: float) -> float:
    """torch.remainder(x, 1.0): x - floor(x)."""
    return x - wp.floor(x)


@wp.struct
class GaitClock:
    """A `PeriodicGait`'s state, named as the clock names it, all [B] (offsets [B, 4]) and written in place:
    the phase and the running gait, the gait queued for the next cycle, the completed cycles and whether
    the last step ended one."""

    phase: wp.array(dtype=wp.float32)
    frequency: wp.array(dtype=wp.float32)
    duty: wp.array(dtype=wp.float32)
    offsets: wp.array2d(dtype=wp.float32)
    next_frequency: wp.array(dtype=wp.float32)
    next_duty: wp.array(dtype=wp.float32)
    next_offsets: wp.array2d(dtype=wp.float32)
    cycles: wp.array(dtype=wp.int64)
    wrapped: wp.array(dtype=wp.bool)


@wp.struct
class GaitSequence:
    """What the kernel reads and writes of a `GaitSequencer`, named as the sequencer names it: first each
    env's own (its pattern, its place in it and its clock, written in place), then the tables."""

    pattern: wp.array(dtype=wp.int64)
    """[B] each env's pattern."""
    position: wp.array(dtype=wp.int64)
    """[B] its place in the pattern."""
    clock: GaitClock
    """Its `PeriodicGait`."""
    table: wp.array2d(dtype=wp.int64)
    """[P, L] the gait ids of each pattern, padded."""
    lengths: wp.array(dtype=wp.int64)
    """[P] each pattern's length."""
    frequency: wp.array2d(dtype=wp.float32)
    """[B, G] each gait's clock frequency per env, Hz."""
    duty: wp.array2d(dtype=wp.float32)
    """[B, G] each gait's stance fraction per env."""
    offsets: wp.array2d(dtype=wp.float32)
    """[G, 4] each gait's leg phase offsets."""


@wp.kernel(enable_backward=False)
def gait_step_kernel(
    dt: wp.float32,
    horizon_dt: wp.float32,                        # s between horizon entries
    gaits: GaitSequence,
    # output: [B, H, 4] contact flags at horizon_dt * (0..H-1) s ahead of the new clock
    horizon: wp.array3d(dtype=wp.bool),
):
    b = wp.tid()
    clock = gaits.clock   # a copy of the struct, but its arrays are the same memory: writes go through
    # PeriodicGait.step
    f = clock.frequency[b]
    advanced = clock.phase[b] + dt * f
    wrapped = advanced >= 1.0
    if wrapped:
        carried = (advanced - 1.0) * (clock.next_frequency[b] / f)
        clock.phase[b] = _unit_remainder(carried)
        clock.frequency[b] = clock.next_frequency[b]
        clock.duty[b] = clock.next_duty[b]
        for leg in range(4):
            clock.offsets[b, leg] = clock.next_offsets[b, leg]
        clock.cycles[b] = clock.cycles[b] + wp.int64(1)
        # GaitSequencer.step: on to the next place in the pattern, queue the gait after it
        gaits.position[b] = gaits.position[b] + wp.int64(1)
        p = gaits.pattern[b]
        g = gaits.table[p, (gaits.position[b] + wp.int64(1)) % gaits.lengths[p]]
        clock.next_frequency[b] = gaits.frequency[b, int(g)]
        clock.next_duty[b] = gaits.duty[b, int(g)]
        for leg in range(4):
            clock.next_offsets[b, leg] = gaits.offsets[int(g), leg]
    else:
        clock.phase[b] = advanced
    clock.wrapped[b] = wrapped
    # PeriodicGait.contact_horizon
    to_end = (1.0 - clock.phase[b]) / clock.frequency[b]
    for h in range(horizon.shape[1]):
        t = float(h) * horizon_dt
        for leg in range(4):
            flag = False
            if t < to_end:
                flag = _unit_remainder(clock.phase[b] + t * clock.frequency[b] + clock.offsets[b, leg]) < clock.duty[b]
            else:
                later = _unit_remainder((t - to_end) * clock.next_frequency[b])
                flag = _unit_remainder(later + clock.next_offsets[b, leg]) < clock.next_duty[b]
            horizon[b, h, leg] = flag


class GaitStepKernel:
    """Launches `gait_step_kernel` on a GaitSequencer's tensors (shared with Warp, never copied) and writes
    the horizon into `horizon` [B, H, 4] bool (a strided view is fine). Allocates nothing per launch and
    goes on Warp's current stream, so a graph captures it."""

    def __init__(self, gaits: GaitSequencer, horizon: torch.Tensor, horizon_dt: float) -> None:
        wp.init()
        self.num_envs = gaits.num_envs
        self.wp_device = wp.device_from_torch(gaits.device)
        self.horizon_dt = float(horizon_dt)
        self._gaits = struct_view(GaitSequence, gaits)
        self._horizon = wp.from_torch(horizon)
        wp.load_module(gait_step_kernel.module, device=self.wp_device)

    def __call__(self, dt: float) -> None:
        wp.launch(gait_step_kernel, dim=self.num_envs, device=self.wp_device,
                  inputs=[float(dt), self.horizon_dt, self._gaits, self._horizon])
