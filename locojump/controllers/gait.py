"""Desired contact per leg: from the reference's contact schedule, or from a periodic phase clock.

Both sources produce the same `LegSchedule` (contact flags, swing progress, stance and swing durations),
which is what the swing-leg controller and the centroidal QP consume, so the controller does not care
whether a reference is tracked.

(a) With a reference, the tracker hands over a horizon of contact flags [B, H, 4]; `contact_timing_from_
horizon` reads, statelessly, how long each leg stays in its state and how long the next state lasts.
Swing progress also needs the time already spent in the state, which no forward horizon holds, so the thin
`ReferenceContactSchedule` counts it.

(b) Without one, `PeriodicGait` runs a phase clock in [0, 1) (CAJun's phase gait generator): each leg's
phase is the clock plus the leg's offset; a cycle starts at touch-down, the first `duty` fraction of it is
stance and the rest swing. Each env runs its own gait and switches to the next one only when a whole cycle
ends; `contact_horizon` gives the same flags (a) reads, so the controller consumes it unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch

NUM_LEGS = 4


class LegSchedule(NamedTuple):
    """What the leg controllers need to know about the gait at one control step, legs FL, FR, RL, RR."""

    contact: torch.Tensor          # [B,4] bool: the leg should be in stance
    swing_progress: torch.Tensor   # [B,4] in [0,1]: fraction of the current swing done (0 for stance legs)
    stance_duration: torch.Tensor  # [B,4] s: this stance (stance legs) or the coming one (swing legs)
    swing_duration: torch.Tensor   # [B,4] s: this swing (swing legs) or the coming one (stance legs)


class ContactTiming(NamedTuple):
    """Timing read off a horizon of contact flags; times in seconds, measured from the horizon start."""

    contact: torch.Tensor              # [B,4] bool: the flags now (first horizon step)
    time_to_switch: torch.Tensor       # [B,4]: until the flag changes; the horizon length if it does not
    switches_in_horizon: torch.Tensor  # [B,4] bool: the flag changes within the horizon
    next_state_duration: torch.Tensor  # [B,4]: length of the state after the switch, cut at the horizon end
    next_state_complete: torch.Tensor  # [B,4] bool: that next state also ends within the horizon


def _first_true(mask: torch.Tensor, dim: int) -> torch.Tensor:
    """Index of the first True along `dim`, the dim's size where there is none."""
    size = mask.shape[dim]
    index = torch.argmax(mask.to(torch.uint8), dim=dim)
    return torch.where(mask.any(dim=dim), index, torch.full_like(index, size))


def contact_timing_from_horizon(contact_horizon: torch.Tensor, dt: float,
                                dtype: torch.dtype | None = None) -> ContactTiming:
    """Per-leg remaining time in state and length of the next state from flags [B,H,4] spaced by dt.

    Flag k covers [k dt, (k+1) dt). A leg whose flag does not change within the horizon reports the
    horizon length H dt as its time to switch (a lower bound) and a next state of length 0. Times come in
    `dtype` (torch's default dtype when None).
    """
    flags = contact_horizon.bool()
    horizon = flags.shape[-2]
    now = flags[..., :1, :]
    switch_index = _first_true(flags != now, dim=-2)  # [B,4]
    steps = torch.arange(horizon, device=flags.device).reshape(horizon, 1)
    back_after_switch = (flags == now) & (steps >= switch_index.unsqueeze(-2))
    return_index = _first_true(back_after_switch, dim=-2)
    dtype = torch.get_default_dtype() if dtype is None else dtype
    return ContactTiming(
        contact=now.squeeze(-2),
        time_to_switch=switch_index.to(dtype) * dt,
        switches_in_horizon=switch_index < horizon,
        next_state_duration=(return_index - switch_index).to(dtype) * dt,
        next_state_complete=return_index < horizon,
    )


def liftoff_shifted_flags(flags: torch.Tensor, flags_ahead: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """The schedule's flags c'(t) with lift-offs moved by `shift` entries, from c(t) and c(t + shift).

    `flags` and `flags_ahead` are bool [B, ..., 4], `shift` int [B]: c'(t) = c(t) & c(t + k) for k >= 0 (a
    leg lifts off k entries earlier, its touchdowns stay), c(t) | c(t + k) for k < 0 (it lifts off |k|
    later). Exact while every stance and swing phase is longer than |k| entries; otherwise a phase shorter
    than |k| disappears (k > 0: a short stance; k < 0: a short swing).
    """
    k = shift.reshape(-1, *([1] * (flags.dim() - 1)))
    return torch.where(k >= 0, flags & flags_ahead, flags | flags_ahead)


def shift_liftoff(contact: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
    """`liftoff_shifted_flags` of whole schedules [B, T, 4] (bool) by `shift` [B] entries, t + k clamped to
    [0, T - 1] as the tracker clamps its pointer at a reference's last entry."""
    steps = torch.arange(contact.shape[-2], device=contact.device)
    ahead = (steps + shift.reshape(-1, 1).to(steps)).clamp(0, contact.shape[-2] - 1)     # [B, T]
    flags_ahead = contact.gather(-2, ahead.unsqueeze(-1).expand_as(contact))
    return liftoff_shifted_flags(contact, flags_ahead, shift)


def progress_from_times(elapsed: torch.Tensor, remaining: torch.Tensor) -> torch.Tensor:
    """Fraction of a state done, elapsed / (elapsed + remaining), in [0,1]; 0 when both are 0."""
    total = elapsed + remaining
    return torch.where(total > 0, elapsed / torch.clamp(total, min=torch.finfo(total.dtype).tiny),
                       torch.zeros_like(total)).clamp(0.0, 1.0)


class ReferenceContactSchedule:
    """LegSchedule from the reference tracker's contact horizon; counts the time spent in each state.

    That count is its only state: the horizon says how long the swing still lasts, the count how long it has
    lasted, and together they give the swing progress and the full swing duration.
    """

    def __init__(self, num_envs: int, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32):
        self.time_in_state = torch.zeros(num_envs, NUM_LEGS, device=device, dtype=dtype)
        self.last_contact = torch.ones(num_envs, NUM_LEGS, device=device, dtype=torch.bool)
        self.started = torch.zeros(num_envs, device=device, dtype=torch.bool)  # False until the first update

    def reset_masked(self, mask: torch.Tensor) -> None:
        """Start the envs of the bool `mask` [B] afresh: their next update counts from 0 in its state
        (masked writes: no host sync)."""
        self.time_in_state.masked_fill_(mask[:, None], 0.0)
        self.started.masked_fill_(mask, False)

    def update(self, contact_horizon: torch.Tensor, horizon_dt: float, control_dt: float) -> LegSchedule:
        """Advance by one control step of `control_dt` and read the schedule from [B,H,4] flags."""
        timing = contact_timing_from_horizon(contact_horizon, horizon_dt, dtype=self.time_in_state.dtype)
        contact = timing.contact
        continuing = (contact == self.last_contact) & self.started.unsqueeze(-1)
        # In place, so that a captured CUDA graph carries the state from one replay to the next.
        self.time_in_state.copy_(torch.where(continuing, self.time_in_state + control_dt,
                                             torch.zeros_like(self.time_in_state)))
        self.last_contact.copy_(contact)
        self.started.fill_(True)
        remaining = timing.time_to_switch
        next_duration = timing.next_state_duration
        current_duration = self.time_in_state + remaining
        swing = ~contact
        return LegSchedule(
            contact=contact,
            swing_progress=torch.where(swing, progress_from_times(self.time_in_state, remaining),
                                       torch.zeros_like(remaining)),
            stance_duration=torch.where(contact, current_duration, next_duration),
            swing_duration=torch.where(swing, current_duration, next_duration),
        )


def gait_phase_step(phase: torch.Tensor, dt: float | torch.Tensor,
                    frequency: float | torch.Tensor) -> torch.Tensor:
    """Advance the gait clock [B] in [0,1) by dt seconds at `frequency` Hz (float or [B]), wrapping at 1."""
    return torch.remainder(phase + dt * frequency, 1.0)


def contact_from_phase(
    phase: torch.Tensor,
    offsets: torch.Tensor,
    duty: float | torch.Tensor,
    frequency: float | torch.Tensor,
) -> LegSchedule:
    """Contact and swing progress of each leg from the clock phase [B] and per-leg offsets ([4] or [B,4]).

    Leg phase = phase + offset (mod 1); the leg is in stance while leg phase < duty (a float, [4] or [B,1]),
    then swings, swing progress running linearly from 0 at lift-off to 1 at touch-down. Durations follow
    from the frequency (Hz, float or [B]): stance duty/f, swing (1 - duty)/f. duty = 1 never swings.
    """
    offsets = torch.as_tensor(offsets, dtype=phase.dtype, device=phase.device)
    duty = torch.as_tensor(duty, dtype=phase.dtype, device=phase.device)
    frequency = torch.as_tensor(frequency, dtype=phase.dtype, device=phase.device)
    leg_phase = torch.remainder(phase.unsqueeze(-1) + offsets, 1.0)
    contact = leg_phase < duty
    swing_fraction = 1.0 - duty
    progress = (leg_phase - duty) / torch.clamp(swing_fraction, min=torch.finfo(phase.dtype).eps)
    swing_progress = torch.where(contact, torch.zeros_like(leg_phase), progress.clamp(0.0, 1.0))
    period = (1.0 / frequency).unsqueeze(-1) if frequency.dim() > 0 else 1.0 / frequency
    shape = leg_phase.shape
    return LegSchedule(
        contact=contact,
        swing_progress=swing_progress,
        stance_duration=(duty * period).expand(shape).clone(),
        swing_duration=(swing_fraction * period).expand(shape).clone(),
    )


@dataclass(frozen=True)
class GaitParameters:
    """A periodic gait: clock frequency (Hz), stance fraction of a cycle and per-leg phase offsets."""

    name: str
    frequency: float
    duty: float
    offsets: tuple[float, float, float, float]  # FL, FR, RL, RR, fractions of a cycle


# CAJun's (and its predecessor's) gait configs: trot at 2 Hz with swing ratio 0.5, diagonal pairs half a
# cycle apart; pronk with all legs in phase at 1 Hz, swing ratio 0.5. Stand keeps all feet down; its clock
# runs at the trot rate so that switching to trot continues from the same phase.
TROT = GaitParameters("trot", frequency=2.0, duty=0.5, offsets=(0.0, 0.5, 0.5, 0.0))
PRONK = GaitParameters("pronk", frequency=1.0, duty=0.5, offsets=(0.0, 0.0, 0.0, 0.0))
STAND = GaitParameters("stand", frequency=2.0, duty=1.0, offsets=(0.0, 0.0, 0.0, 0.0))
GAITS = {gait.name: gait for gait in (TROT, PRONK, STAND)}


class PeriodicGait:
    """Phase-clock gait scheduler for the no-reference mode (CAJun's phase gait generator).

    Per env it holds the clock phase [B] in [0, 1) and the gait the clock runs: frequency [B] (Hz), duty
    [B] and per-leg offsets [B,4]. A gait asked for with `set_next` starts when the running cycle ends
    (the phase wraps at 1), never inside one: switching mid-cycle would cut a swing or a flight short, and
    at a cycle's end every gait here has its offset-0 legs touching down. Until `set_next` is called the
    next gait is the running one, so a single gait repeats. All state is written in place: the physics
    loop's graph runs its Warp twin (gait_kernel.py) on these very tensors.
    """

    def __init__(self, gait: GaitParameters | str, num_envs: int, device: torch.device | str = "cpu",
                 dtype: torch.dtype = torch.float32):
        self.gait = GAITS[gait] if isinstance(gait, str) else gait
        self.device = torch.device(device)
        self.dtype = dtype
        like = dict(device=self.device, dtype=dtype)
        self.phase = torch.zeros(num_envs, **like)
        self.frequency = torch.full((num_envs,), self.gait.frequency, **like)
        self.duty = torch.full((num_envs,), self.gait.duty, **like)
        self.offsets = torch.tensor(self.gait.offsets, **like).expand(num_envs, NUM_LEGS).clone()
        self.next_frequency = self.frequency.clone()
        self.next_duty = self.duty.clone()
        self.next_offsets = self.offsets.clone()
        # Completed cycles since the reset: a counter rather than a flag, so that a caller reading it
        # once per policy step (several clock steps) sees every cycle end.
        self.cycles = torch.zeros(num_envs, device=self.device, dtype=torch.long)
        self.wrapped = torch.zeros(num_envs, device=self.device, dtype=torch.bool)  # a cycle ended in the last step

    def reset_masked(self, mask: torch.Tensor, phase: float = 0.0) -> None:
        """Put the clock of the envs of the bool `mask` [B] at `phase`; 0 is touch-down of offset-0 legs
        (masked writes: no host sync)."""
        self.phase.masked_fill_(mask, phase)
        self.cycles.masked_fill_(mask, 0)
        self.wrapped.masked_fill_(mask, False)

    def set_gait_masked(self, frequency: torch.Tensor, duty: torch.Tensor, offsets: torch.Tensor,
                        mask: torch.Tensor) -> None:
        """Run this gait now and next in the envs of the bool `mask` [B], from rows of frequency, duty [B]
        and offsets [B,4] (masked writes: no host sync)."""
        for now, later, value in ((self.frequency, self.next_frequency, frequency), (self.duty, self.next_duty, duty),
                                  (self.offsets, self.next_offsets, offsets)):
            rows = mask.view(-1, *([1] * (now.dim() - 1)))
            torch.where(rows, value, now, out=now)
            torch.where(rows, value, later, out=later)

    def set_next(self, frequency: torch.Tensor, duty: torch.Tensor, offsets: torch.Tensor,
                 mask: torch.Tensor | None = None) -> None:
        """The gait of the next cycle ([B], [B], [B,4]) for the envs of the bool `mask` [B] (all by default);
        a masked update, no indexing, so it is graph-safe."""
        for later, value in ((self.next_frequency, frequency), (self.next_duty, duty)):
            later.copy_(value if mask is None else torch.where(mask, value, later))
        self.next_offsets.copy_(offsets if mask is None else torch.where(mask[:, None], offsets, self.next_offsets))

    def schedule(self) -> LegSchedule:
        """The schedule at the current phase, without advancing the clock."""
        return contact_from_phase(self.phase, self.offsets, self.duty.unsqueeze(-1), self.frequency)

    def time_to_cycle_end(self) -> torch.Tensor:
        """[B] s until the running cycle ends and the next gait starts."""
        return (1.0 - self.phase) / self.frequency

    def contact_horizon(self, times: torch.Tensor) -> torch.Tensor:
        """[B,H,4] contact flags at `times` [H] s ahead: the running gait until its cycle ends, the next gait
        after it (repeating, as it will unless `set_next` changes it before then)."""
        t = times.to(self.phase).unsqueeze(0)                                       # [1,H]
        to_end = self.time_to_cycle_end().unsqueeze(-1)                             # [B,1]
        in_cycle = t < to_end                                                       # [B,H]
        now = self.phase.unsqueeze(-1) + t * self.frequency.unsqueeze(-1)
        later = torch.remainder((t - to_end) * self.next_frequency.unsqueeze(-1), 1.0)
        phase = torch.where(in_cycle, now, later)
        offsets = torch.where(in_cycle.unsqueeze(-1), self.offsets.unsqueeze(1), self.next_offsets.unsqueeze(1))
        duty = torch.where(in_cycle, self.duty.unsqueeze(-1), self.next_duty.unsqueeze(-1))
        return torch.remainder(phase.unsqueeze(-1) + offsets, 1.0) < duty.unsqueeze(-1)

    def step(self, dt: float) -> LegSchedule:
        """Advance the clock by dt seconds (less than one cycle) and return the new schedule. An env whose
        cycle ends within dt starts its next gait there and runs the rest of dt in it."""
        advanced = self.phase + dt * self.frequency
        wrapped = advanced >= 1.0
        # the phase past the cycle's end, converted to the next gait's clock (the ratio is 1 for the same gait)
        carried = (advanced - 1.0) * (self.next_frequency / self.frequency)
        self.phase.copy_(torch.where(wrapped, torch.remainder(carried, 1.0), advanced))
        for now, later in ((self.frequency, self.next_frequency), (self.duty, self.next_duty)):
            now.copy_(torch.where(wrapped, later, now))
        self.offsets.copy_(torch.where(wrapped.unsqueeze(-1), self.next_offsets, self.offsets))
        self.cycles.add_(wrapped.long())
        self.wrapped.copy_(wrapped)
        return self.schedule()
