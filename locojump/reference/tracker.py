"""Per-env reference pointers with contact-aware progress (report section II-E: the reference fed to
each robot follows its own tracking progress).

Each env holds a reference index `ref` and a step pointer `ptr` into the library (tensors [B]).

Progress rule of `advance(steps, foot_contact)`, per env, with W = touchdown_window:
  * Time: the pointer moves to target = ptr + steps.
  * Hold (late touchdown): if some leg's reference contact flag goes False -> True at a step
    td in (ptr, target] and the robot's foot of that leg is not in contact, the pointer stops at the
    earliest such td (and stays there, `pending`, until that foot touches down). The steps lost this
    way are counted in `lag`; the pointer is never held more than
    W steps in total for one touchdown: once lag would exceed W it moves on to target - (W - lag_before)
    (so at most W behind time) and the count restarts when the pointer passes the touchdown.
  * Skip (early touchdown): otherwise, if at the new pointer a leg is in flight/swing in the
    reference but the robot's foot is in contact, and that leg's reference touchdown is at most W steps
    ahead, the pointer jumps to that touchdown (the earliest among such legs), never more than W steps.
  * `done` is set once the pointer is past the reference's last step (ptr >= length).
All of it is tensor arithmetic over envs; the horizon is one gather.
"""

from __future__ import annotations

import torch
from torch import Tensor

from locojump.controllers.gait import liftoff_shifted_flags
from locojump.env_masks import mask_of_ids
from locojump.reference.library import ReferenceLibrary


class ReferenceTracker:
    def __init__(self, library: ReferenceLibrary, num_envs: int, device: str | torch.device | None = None,
                 horizon_steps: int = 10, horizon_spacing: int = 5, touchdown_window: int = 25,
                 kernel: bool = True) -> None:
        """`kernel`: advance with the Warp twin of the rule (tracker_kernel.py, one launch instead of ~40
        ops per physics step); False keeps the torch ops below, which the kernel is tested against."""
        if num_envs < 1 or horizon_steps < 1 or horizon_spacing < 1 or touchdown_window < 0:
            raise ValueError("ReferenceTracker needs num_envs, horizon_steps, horizon_spacing >= 1 and "
                             f"touchdown_window >= 0, got {num_envs}, {horizon_steps}, {horizon_spacing}, "
                             f"{touchdown_window}")
        self.device = torch.device(device) if device is not None else library.device
        self.lib = library
        self.states = library.states.to(self.device)
        self.contact = library.contact.to(self.device)
        self.lengths = library.lengths.to(self.device)
        self.next_touchdown = library.next_touchdown().to(self.device)
        self.t_max = int(self.states.shape[1])
        self.num_envs, self.n_h = num_envs, horizon_steps
        self.spacing, self.window = horizon_spacing, touchdown_window
        self.ref = torch.zeros(num_envs, dtype=torch.int64, device=self.device)
        self.ptr = torch.zeros(num_envs, dtype=torch.int64, device=self.device)
        self.lag = torch.zeros(num_envs, dtype=torch.int64, device=self.device)
        self.pending = torch.zeros(num_envs, dtype=torch.bool, device=self.device)  # waiting on a touchdown
        self._offsets = self.spacing * torch.arange(1, self.n_h + 1, device=self.device)
        self._kernel = None
        if kernel:
            from locojump.reference.tracker_kernel import TrackerAdvanceKernel

            self._kernel = TrackerAdvanceKernel(self)

    @property
    def done(self) -> Tensor:
        return self.ptr >= self.lengths[self.ref]

    def _clamped(self, idx: Tensor) -> Tensor:
        last = (self.lengths[self.ref] - 1).view(-1, *([1] * (idx.dim() - 1)))
        return torch.minimum(idx, last)

    def current(self) -> dict[str, Tensor]:
        """{'state' [B,15], 'contact' [B,4], 'step' [B]} at the pointer (the last step once done)."""
        k = self._clamped(self.ptr)
        return {"state": self.states[self.ref, k], "contact": self.contact[self.ref, k], "step": k}

    def horizon(self, steps: int | None = None, spacing: int | None = None) -> tuple[Tensor, Tensor]:
        """(states [B,n,15], contact [B,n,4]) at ptr + spacing * (1..n), held at the reference's last step;
        n and spacing default to the tracker's (the controller's contact horizon)."""
        if steps is None and spacing is None:
            offsets = self._offsets
        else:
            offsets = (spacing or self.spacing) * torch.arange(1, (steps or self.n_h) + 1, device=self.device)
        k = self._clamped(self.ptr[:, None] + offsets[None, :])
        r = self.ref[:, None].expand_as(k)
        return self.states[r, k], self.contact[r, k]

    def schedule_contact(self, shift: Tensor) -> Tensor:
        """[B, 1 + n, 4] the controller's contact schedule: the flags at ptr and ptr + spacing * (1..n) (as
        `current` and `horizon`), each with its lift-off moved `shift` [B] entries earlier (negative: later;
        gait.liftoff_shifted_flags), the entry ahead clamped to [0, last step]. Only the controller's
        schedule moves: the progress rule of `advance` reads the reference's own flags."""
        offsets = torch.cat([torch.zeros_like(self._offsets[:1]), self._offsets])
        k = self._clamped(self.ptr[:, None] + offsets[None, :])
        r = self.ref[:, None].expand_as(k)
        ahead = self._clamped((k + shift.to(k)[:, None]).clamp(min=0))
        return liftoff_shifted_flags(self.contact[r, k], self.contact[r, ahead], shift)

    def advance(self, steps: int, foot_contact: Tensor) -> None:
        """Move every pointer `steps` forward under the hold/skip rule of the module docstring."""
        if self._kernel is not None:
            self._kernel(steps, foot_contact)
            return
        foot = foot_contact.to(self.device, torch.bool)
        big = self.t_max
        target = self.ptr + int(steps)
        # first touchdown after the pointer, or at it while the pointer waits there for the robot
        start = self.ptr + (~self.pending).long()
        nxt = self.next_touchdown[self.ref, start.clamp(max=self.t_max)]               # [B,4]
        late = (nxt <= target[:, None]) & ~foot
        hold_at = torch.where(late, nxt, torch.full_like(nxt, big)).amin(-1)
        held = late.any(-1)
        floor = target - (self.window - self.lag).clamp(min=0)
        new_ptr = torch.where(held, torch.maximum(torch.minimum(hold_at, target), floor), target)
        # State written in place, never rebound: a captured CUDA graph holds these addresses.
        self.pending.copy_(held & (new_ptr == hold_at))
        self.lag.copy_(torch.where(self.pending, self.lag + (target - new_ptr), torch.zeros_like(self.lag)))

        k = self._clamped(new_ptr)
        ref_c = self.contact[self.ref, k]
        nxt2 = self.next_touchdown[self.ref, k.clamp(max=self.t_max)]                 # first td >= k
        in_reach = (nxt2 - new_ptr[:, None] <= self.window) & (nxt2 < self.lengths[self.ref, None])
        early = ~ref_c & foot & in_reach
        skip_to = torch.where(early, nxt2, torch.full_like(nxt2, big)).amin(-1)
        skip = early.any(-1) & ~held
        self.ptr.copy_(torch.where(skip, skip_to, new_ptr))

    def reset(self, env_ids: Tensor, random_start: bool = False, generator: torch.Generator | None = None,
              new_reference: bool = True) -> None:
        """Give envs a new random reference (or keep theirs) and start at step 0 or a random step
        (`reset_masked` on the mask of `env_ids`)."""
        ids = torch.as_tensor(env_ids, device=self.device, dtype=torch.int64).reshape(-1)
        if ids.numel() == 0:
            return
        self.reset_masked(mask_of_ids(ids, self.num_envs), random_start, generator, new_reference)

    def reset_masked(self, mask: Tensor, random_start: bool = False, generator: torch.Generator | None = None,
                     new_reference: bool = True) -> None:
        """`reset` of the envs of the bool `mask` [B]: masked writes of fixed shape, no host sync. The
        random draws are made for every env and kept where the mask is set, so a reset consumes the
        generator alike whichever envs it resets."""
        if mask.shape != (self.num_envs,) or mask.dtype != torch.bool:
            raise ValueError(f"a tracker reset mask must be a [{self.num_envs}] bool tensor, got {mask.dtype} "
                             f"{tuple(mask.shape)}")
        mask = mask.to(self.device)
        # State written in place, never rebound: the tracker kernel's struct holds these addresses.
        if new_reference:
            u = torch.rand(self.num_envs, generator=generator, device=self.device)
            drawn = (u * self.lib.num_refs).long().clamp(max=self.lib.num_refs - 1)
            torch.where(mask, drawn, self.ref, out=self.ref)
        if random_start:
            torch.where(mask, self._random_stance_steps(generator), self.ptr, out=self.ptr)
        else:
            self.ptr.masked_fill_(mask, 0)
        self.lag.masked_fill_(mask, 0)
        self.pending.masked_fill_(mask, False)

    def _random_stance_steps(self, generator: torch.Generator | None, tries: int = 16) -> Tensor:
        """[B] a uniformly random step of each env's reference where at least two reference feet are down.

        The robot starts standing at the reference state, so a start in a flight phase (or a one-foot
        swing) puts a standing robot in mid-air with a take-off velocity: physically unreachable, and
        the controller alone falls from there. `tries` candidates per env; step 0 (a stance) if none fits.
        """
        last = (self.lengths[self.ref] - 1).float()
        u = torch.rand(self.num_envs, tries, generator=generator, device=self.device)
        steps = (u * last[:, None]).long()                                          # [B, tries]
        stance = self.contact[self.ref[:, None].expand_as(steps), steps].sum(-1) >= 2
        first = torch.where(stance, torch.arange(tries, device=self.device), tries).amin(-1)
        picked = steps.gather(1, first.clamp(max=tries - 1)[:, None]).squeeze(1)
        return torch.where(first < tries, picked, torch.zeros_like(picked))
