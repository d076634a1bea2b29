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

wp.set_module_options({"enable_backward": False})


@wp.func
def _unit_remainder(x: float) -> float:
    """torch.remainder(x, 1.0): x - floor(x)."""
    return x - wp.floor(x)


@wp.kernel(enable_backward=False)
def gait_step_kernel(
    dt: wp.float32,
    horizon_dt: wp.float32,                        # s between horizon entries
    table: wp.array2d(dtype=wp.int64),             # [P, L] gait ids of each pattern
    lengths: wp.array(dtype=wp.int64),             # [P]
    pattern: wp.array(dtype=wp.int64),             # [B]
    gait_frequency: wp.array2d(dtype=wp.float32),  # [B, G]
    gait_duty: wp.array2d(dtype=wp.float32),       # [B, G]
    gait_offsets: wp.array2d(dtype=wp.float32),    # [G, 4]
    # state, in place
    position: wp.array(dtype=wp.int64),            # [B] place in the pattern
    phase: wp.array(dtype=wp.float32),
    frequency: wp.array(dtype=wp.float32),
    duty: wp.array(dtype=wp.float32),
    offsets: wp.array2d(dtype=wp.float32),
    next_frequency: wp.array(dtype=wp.float32),
    next_duty: wp.array(dtype=wp.float32),
    next_offsets: wp.array2d(dtype=wp.float32),
    cycles: wp.array(dtype=wp.int64),
    wrapped_out: wp.array(dtype=wp.bool),
    # output: [B, H, 4] contact flags at horizon_dt * (0..H-1) s ahead of the new clock
    horizon: wp.array3d(dtype=wp.bool),
):
    b = wp.tid()
    # PeriodicGait.step
    f = frequency[b]
    advanced = phase[b] + dt * f
    wrapped = advanced >= 1.0
    if wrapped:
        carried = (advanced - 1.0) * (next_frequency[b] / f)
        phase[b] = _unit_remainder(carried)
        frequency[b] = next_frequency[b]
        duty[b] = next_duty[b]
        for leg in range(4):
            offsets[b, leg] = next_offsets[b, leg]
        cycles[b] = cycles[b] + wp.int64(1)
        # GaitSequencer.step: on to the next place in the pattern, queue the gait after it
        position[b] = position[b] + wp.int64(1)
        p = pattern[b]
        g = table[p, (position[b] + wp.int64(1)) % lengths[p]]
        next_frequency[b] = gait_frequency[b, int(g)]
        next_duty[b] = gait_duty[b, int(g)]
        for leg in range(4):
            next_offsets[b, leg] = gait_offsets[int(g), leg]
    else:
        phase[b] = advanced
    wrapped_out[b] = wrapped
    # PeriodicGait.contact_horizon
    to_end = (1.0 - phase[b]) / frequency[b]
    for h in range(horizon.shape[1]):
        t = float(h) * horizon_dt
        for leg in range(4):
            flag = False
            if t < to_end:
                flag = _unit_remainder(phase[b] + t * frequency[b] + offsets[b, leg]) < duty[b]
            else:
                later = _unit_remainder((t - to_end) * next_frequency[b])
                flag = _unit_remainder(later + next_offsets[b, leg]) < next_duty[b]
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
        c = gaits.clock
        self.inputs = [wp.from_torch(t) for t in (gaits.table, gaits.lengths, gaits.pattern, gaits.frequency,
                                                   gaits.duty, gaits.offsets, gaits.position, c.phase, c.frequency,
                                                   c.duty, c.offsets, c.next_frequency, c.next_duty,
                                                   c.next_offsets, c.cycles, c.wrapped, horizon)]
        wp.load_module(gait_step_kernel.module, device=self.wp_device)

    def __call__(self, dt: float) -> None:
        wp.launch(gait_step_kernel, dim=self.num_envs, device=self.wp_device,
                  inputs=[float(dt), self.horizon_dt, *self.inputs])
