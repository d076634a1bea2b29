"""The tracker's progress rule (`ReferenceTracker.advance`) as one Warp kernel, one thread per env.

Why a twin of the torch rule: inside the 500 Hz loop the torch version is ~40 tiny ops per physics step,
each a kernel launch on a GPU; this is one launch, and the same kernel runs on the CPU, so the tests
compare it with the torch rule there. The rule itself is documented in `locojump/reference/tracker.py`.
"""

from __future__ import annotations

import torch
import warp as wp


@wp.kernel(enable_backward=False)
def tracker_advance_kernel(
    steps: wp.int64,
    window: wp.int64,
    t_max: wp.int64,
    ref: wp.array(dtype=wp.int64),
    lengths: wp.array(dtype=wp.int64),
    next_touchdown: wp.array3d(dtype=wp.int64),
    contact: wp.array3d(dtype=wp.bool),
    foot_contact: wp.array2d(dtype=wp.bool),
    ptr: wp.array(dtype=wp.int64),
    lag: wp.array(dtype=wp.int64),
    pending: wp.array(dtype=wp.bool),
):
    """Advance env b's pointer by `steps` under the hold/skip rule; ptr, lag and pending in place."""
    b = wp.tid()
    r = ref[b]
    p = ptr[b]
    target = p + steps
    big = t_max
    # hold: the first touchdown after the pointer (or at it, while waiting there) whose foot is not down
    start = p + wp.int64(1)
    if pending[b]:
        start = p
    start = wp.min(start, t_max)
    hold_at = big
    held = False
    for leg in range(4):
        nxt = next_touchdown[r, int(start), leg]
        if nxt <= target and not foot_contact[b, leg]:
            held = True
            hold_at = wp.min(hold_at, nxt)
    new_ptr = target
    if held:
        floor = target - wp.max(window - lag[b], wp.int64(0))
        new_ptr = wp.max(wp.min(hold_at, target), floor)
    now_pending = held and new_ptr == hold_at
    if now_pending:
        lag[b] = lag[b] + (target - new_ptr)
    else:
        lag[b] = wp.int64(0)
    pending[b] = now_pending
    # skip: a foot already down whose reference touchdown is within the window
    length = lengths[r]
    k = wp.min(new_ptr, length - wp.int64(1))
    k_td = wp.min(k, t_max)
    skip_to = big
    early_any = False
    for leg in range(4):
        nxt2 = next_touchdown[r, int(k_td), leg]
        in_reach = (nxt2 - new_ptr <= window) and (nxt2 < length)
        if (not contact[r, int(k), leg]) and foot_contact[b, leg] and in_reach:
            early_any = True
            skip_to = wp.min(skip_to, nxt2)
    if early_any and not held:
        ptr[b] = skip_to
    else:
        ptr[b] = new_ptr


class TrackerAdvanceKernel:
    """Launches `tracker_advance_kernel` on a tracker's tensors (shared with warp, never copied).

    Graph-safe: the warp views are made once, the launch allocates nothing and, on CUDA, goes on torch's
    current stream."""

    def __init__(self, ref: torch.Tensor, lengths: torch.Tensor, next_touchdown: torch.Tensor,
                 contact: torch.Tensor, ptr: torch.Tensor, lag: torch.Tensor, pending: torch.Tensor,
                 window: int) -> None:
        wp.init()
        self.device = ptr.device
        self.wp_device = wp.device_from_torch(self.device)
        self.num_envs = int(ptr.shape[0])
        self.window = int(window)
        self.t_max = int(contact.shape[1])
        self._views = [wp.from_torch(t) for t in (ref, lengths, next_touchdown, contact)]
        self._state = [wp.from_torch(t) for t in (ptr, lag, pending)]
        wp.load_module(tracker_advance_kernel.module, device=self.wp_device)

    def __call__(self, steps: int, foot_contact: torch.Tensor) -> None:
        foot = foot_contact.to(device=self.device, dtype=torch.bool).contiguous()
        stream = wp.stream_from_torch(torch.cuda.current_stream(self.device)) if self.device.type == "cuda" else None
        wp.launch(tracker_advance_kernel, dim=self.num_envs, device=self.wp_device, stream=stream,
                  inputs=[int(steps), self.window, self.t_max, *self._views, wp.from_torch(foot), *self._state])
