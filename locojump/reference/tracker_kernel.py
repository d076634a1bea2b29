"""The tracker's progress rule (`ReferenceTracker.advance`) as one Warp kernel, one thread per env.

Why a twin of the torch rule: inside the 500 Hz loop the torch version is ~40 tiny ops per physics step,
each a kernel launch on a GPU; this is one launch, and the same kernel runs on the CPU, so the tests
compare it with the torch rule there. The rule itself is documented in `locojump/reference/tracker.py`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import torch
import warp as wp

from locojump.warp_streams import current_warp_stream
from locojump.warp_struct import struct_view

if TYPE_CHECKING:   # tracker.py imports this module lazily, when it builds its kernel
    from locojump.reference.tracker import ReferenceTracker


@wp.struct
class TrackerArrays:
    """What the rule reads and writes of a `ReferenceTracker`, named as the tracker names it: each env's
    own (written in place), the rule's constants, then the library's tables."""

    ref: wp.array(dtype=wp.int64)
    """[B] each env's reference."""
    ptr: wp.array(dtype=wp.int64)
    """[B] the pointer into it."""
    lag: wp.array(dtype=wp.int64)
    """[B] the steps held back at the pending touchdown."""
    pending: wp.array(dtype=wp.bool)
    """[B] waiting at a touchdown for the robot's foot."""
    window: wp.int64
    """W: the most steps the pointer is held back, or skips ahead, for one touchdown."""
    t_max: wp.int64
    """T: the library's padded length; also next_touchdown's "no touchdown" value."""
    lengths: wp.array(dtype=wp.int64)
    """[R] each reference's own length."""
    next_touchdown: wp.array3d(dtype=wp.int64)
    """[R, T+1, 4] the first touchdown at or after each step, per leg."""
    contact: wp.array3d(dtype=wp.bool)
    """[R, T, 4] the reference's contact flags."""


@wp.kernel(enable_backward=False)
def tracker_advance_kernel(tracker: TrackerArrays, steps: wp.int64, foot_contact: wp.array2d(dtype=wp.bool)):
    """Advance env b's pointer by `steps` under the hold/skip rule; ptr, lag and pending in place."""
    b = wp.tid()
    r = tracker.ref[b]
    p = tracker.ptr[b]
    target = p + steps
    big = tracker.t_max
    # hold: the first touchdown after the pointer (or at it, while waiting there) whose foot is not down
    start = p + wp.int64(1)
    if tracker.pending[b]:
        start = p
    start = wp.min(start, tracker.t_max)
    hold_at = big
    held = False
    for leg in range(4):
        nxt = tracker.next_touchdown[r, int(start), leg]
        if nxt <= target and not foot_contact[b, leg]:
            held = True
            hold_at = wp.min(hold_at, nxt)
    new_ptr = target
    if held:
        floor = target - wp.max(tracker.window - tracker.lag[b], wp.int64(0))
        new_ptr = wp.max(wp.min(hold_at, target), floor)
    now_pending = held and new_ptr == hold_at
    if now_pending:
        tracker.lag[b] = tracker.lag[b] + (target - new_ptr)
    else:
        tracker.lag[b] = wp.int64(0)
    tracker.pending[b] = now_pending
    # skip: a foot already down whose reference touchdown is within the window
    length = tracker.lengths[r]
    k = wp.min(new_ptr, length - wp.int64(1))
    k_td = wp.min(k, tracker.t_max)
    skip_to = big
    early_any = False
    for leg in range(4):
        nxt2 = tracker.next_touchdown[r, int(k_td), leg]
        in_reach = (nxt2 - new_ptr <= tracker.window) and (nxt2 < length)
        if (not tracker.contact[r, int(k), leg]) and foot_contact[b, leg] and in_reach:
            early_any = True
            skip_to = wp.min(skip_to, nxt2)
    if early_any and not held:
        tracker.ptr[b] = skip_to
    else:
        tracker.ptr[b] = new_ptr


class TrackerAdvanceKernel:
    """Launches `tracker_advance_kernel` on a tracker's tensors (shared with warp, never copied).

    Graph-safe: the warp views are made once, the launch allocates nothing and, on CUDA, goes on torch's
    current stream."""

    def __init__(self, tracker: ReferenceTracker) -> None:
        wp.init()
        self.device = tracker.ptr.device
        self.wp_device = wp.device_from_torch(self.device)
        self.num_envs = int(tracker.ptr.shape[0])
        self._tracker = struct_view(TrackerArrays, tracker)
        wp.load_module(tracker_advance_kernel.module, device=self.wp_device)

    def __call__(self, steps: int, foot_contact: torch.Tensor) -> None:
        foot = foot_contact.to(device=self.device, dtype=torch.bool).contiguous()
        stream = current_warp_stream(self.device)
        wp.launch(tracker_advance_kernel, dim=self.num_envs, device=self.wp_device, stream=stream,
                  inputs=[self._tracker, int(steps), wp.from_torch(foot)])
