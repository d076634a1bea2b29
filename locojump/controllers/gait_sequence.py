"""Which gait each env runs, cycle by cycle, without a reference (report section II.E: "just switched gait
scheduler after each gait cycle").

Every env follows a pattern: a tuple of gait names repeated, e.g. ("trot", "pronk") is one trot cycle,
one pronk cycle, and again. Its clock is a `PeriodicGait`; when the clock finishes a cycle the gait queued
for the next one starts there (never inside a cycle), and the sequencer queues the one after it, so that
the controller's contact horizon always shows the coming gait.

Stand and trot are the same for every env. The pronk's stance time is fixed and its flight time is per
env (a jump command sets it), so its frequency 1 / (stance + flight) and duty stance / (stance + flight)
are per env too. Stand runs its clock at the trot's rate, so that a stand cycle lasts one trot cycle.
"""

from __future__ import annotations

import torch

from locojump.controllers.gait import NUM_LEGS, GaitParameters, PeriodicGait
from locojump.env_masks import mask_of_ids

GAIT_NAMES = ("stand", "trot", "pronk")
STAND, TROT, PRONK = range(len(GAIT_NAMES))


def check_patterns(patterns: tuple[tuple[str, ...], ...]) -> None:
    """ValueError for an empty pattern list, an empty pattern or a gait name that is not one of GAIT_NAMES."""
    if not patterns:
        raise ValueError("gait patterns must name at least one pattern, e.g. (('trot',),)")
    for k, pattern in enumerate(patterns):
        if isinstance(pattern, str) or not pattern:
            raise ValueError(f"gait pattern {k} must be a non-empty tuple of gait names, got {pattern!r}")
        unknown = [g for g in pattern if g not in GAIT_NAMES]
        if unknown:
            raise ValueError(f"gait pattern {k} names {unknown[0]!r}; allowed: {', '.join(GAIT_NAMES)}")


class GaitSequencer:
    """Per env: a pattern of gaits (indices into `patterns`), its place in the pattern and the clock."""

    def __init__(self, patterns: tuple[tuple[str, ...], ...], trot: GaitParameters, pronk_stance_time: float,
                 num_envs: int, device: torch.device | str = "cpu") -> None:
        check_patterns(patterns)
        if not (trot.frequency > 0 and 0 < trot.duty <= 1):
            raise ValueError(f"trot needs frequency > 0 and duty in (0, 1], got {trot.frequency} and {trot.duty}")
        if not pronk_stance_time > 0:
            raise ValueError(f"pronk stance time must be > 0 s, got {pronk_stance_time}")
        self.device = torch.device(device)
        self.num_envs, self.pronk_stance_time = num_envs, float(pronk_stance_time)
        longest = max(len(p) for p in patterns)
        ids = [[GAIT_NAMES.index(g) for g in p] + [0] * (longest - len(p)) for p in patterns]
        self.table = torch.tensor(ids, dtype=torch.long, device=self.device)                  # [P, L]
        self.lengths = torch.tensor([len(p) for p in patterns], dtype=torch.long, device=self.device)
        self.offsets = torch.zeros(len(GAIT_NAMES), NUM_LEGS, device=self.device)
        self.offsets[TROT] = torch.tensor(trot.offsets, device=self.device)
        # frequency and duty of each gait per env [B, G]: only the pronk's column differs between envs
        # (the pronk's column is each env's from `reset` on)
        self.frequency = torch.full((num_envs, len(GAIT_NAMES)), float(trot.frequency), device=self.device)
        self.duty = torch.ones(num_envs, len(GAIT_NAMES), device=self.device)
        self.duty[:, TROT] = trot.duty
        self.pattern = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.position = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.clock = PeriodicGait(GaitParameters("stand", trot.frequency, 1.0, (0.0,) * NUM_LEGS), num_envs,
                                  self.device)

    def set_pronk_flight(self, flight_time: torch.Tensor, mask: torch.Tensor) -> None:
        """The pronk's flight time of the envs of the bool `mask` [B], from the rows of `flight_time` [B] s
        (masked writes); a cycle already queued keeps its own."""
        period = self.pronk_stance_time + flight_time
        self.frequency[:, PRONK] = torch.where(mask, 1.0 / period, self.frequency[:, PRONK])
        self.duty[:, PRONK] = torch.where(mask, self.pronk_stance_time / period, self.duty[:, PRONK])

    def gait_at(self, position: torch.Tensor) -> torch.Tensor:
        """[B] gait id at `position` [B] of each env's pattern (positions wrap)."""
        length = self.lengths[self.pattern]
        return self.table[self.pattern, torch.remainder(position, length)]

    @property
    def gait(self) -> torch.Tensor:
        """[B] the gait each env runs now."""
        return self.gait_at(self.position)

    @property
    def next_gait(self) -> torch.Tensor:
        """[B] the gait of each env's next cycle."""
        return self.gait_at(self.position + 1)

    def _parameters(self, gait: torch.Tensor, rows: torch.Tensor | slice) -> tuple[torch.Tensor, ...]:
        """(frequency, duty [n], offsets [n,4]) of gait ids [n] for the envs `rows`."""
        column = gait.unsqueeze(-1)
        return (self.frequency[rows].gather(1, column).squeeze(-1), self.duty[rows].gather(1, column).squeeze(-1),
                self.offsets[gait])

    def reset(self, env_ids: torch.Tensor, pattern: torch.Tensor, pronk_flight_time: torch.Tensor) -> None:
        """Start these envs on `pattern` [n] (indices into the patterns) at its first gait, phase 0, with
        their pronk flight times [n] s (`reset_masked` on the mask of `env_ids`)."""
        ids = torch.as_tensor(env_ids, dtype=torch.long, device=self.device).reshape(-1)
        mask = mask_of_ids(ids, self.num_envs)
        flight = torch.ones(self.num_envs, device=self.device).index_copy_(
            0, ids, pronk_flight_time.to(self.device, torch.float32))
        self.reset_masked(mask, self.pattern.index_copy(0, ids, pattern.to(self.pattern)), flight)

    def reset_masked(self, mask: torch.Tensor, pattern: torch.Tensor, pronk_flight_time: torch.Tensor) -> None:
        """`reset` of the envs of the bool `mask` [B], from the rows of `pattern` and `pronk_flight_time`
        [B] (the other rows unused): masked writes only, no host sync."""
        torch.where(mask, pattern.to(self.pattern), self.pattern, out=self.pattern)
        self.position.masked_fill_(mask, 0)
        self.set_pronk_flight(pronk_flight_time, mask)
        self.clock.reset_masked(mask)
        self.clock.set_gait_masked(*self._parameters(self.gait, slice(None)), mask=mask)
        self.clock.set_next(*self._parameters(self.next_gait, slice(None)), mask=mask)

    def step(self, dt: float) -> None:
        """Advance every clock by dt; where a cycle ended, move on in the pattern and queue the gait after
        (masked updates only: graph-safe)."""
        self.clock.step(dt)
        wrapped = self.clock.wrapped
        self.position.add_(wrapped.long())
        self.clock.set_next(*self._parameters(self.next_gait, slice(None)), mask=wrapped)
