"""legged_gym-style curriculum levels over a reference library (`cfg.curriculum`).

The library's references are ordered by the difficulty of their hardest jump
(`ReferenceLibrary.jump_difficulty`). An env at level l draws its next reference uniformly from the
easiest (l + 1) / levels of them; a finished reference moves it up a level (the env decides what counts:
Go2LocoJumpEnv only an episode that jumped, or on a reference without jumps), a fall or a lost reference
down one, so each env trains at the edge of what it can do.
"""

from __future__ import annotations

import torch


class ReferenceCurriculum:
    def __init__(self, difficulty: torch.Tensor, num_envs: int, levels: int, start_level: int,
                 generator: torch.Generator) -> None:
        if levels < 1 or not 0 <= start_level < levels:
            raise ValueError(f"cfg.curriculum needs levels >= 1 and 0 <= start_level < levels, got {levels} "
                             f"and {start_level}")
        self.order = torch.sort(difficulty, stable=True).indices      # library indices, easiest first
        self.levels, self.generator = levels, generator
        self.level = torch.full((num_envs,), start_level, dtype=torch.long, device=difficulty.device)

    def update(self, done: torch.Tensor, finished: torch.Tensor, failed: torch.Tensor) -> None:
        """Up a level where `finished`, down where `failed`, for the envs of the bool mask `done` (all three
        [num_envs] bool); a masked write, no host sync."""
        level = (self.level + finished.long() - failed.long()).clamp(0, self.levels - 1)
        torch.where(done, level, self.level, out=self.level)

    def load_levels(self, saved: torch.Tensor) -> None:
        """Take the levels of a checkpoint (`level` as it was saved), so that a resumed run trains where
        the last chunk stopped, not at `start_level` again. With another env count the saved levels are
        spread over these envs in sorted order, which keeps their distribution."""
        saved = saved.to(device=self.level.device, dtype=torch.long).clamp(0, self.levels - 1).flatten()
        if saved.numel() == 0:
            raise ValueError("the checkpoint's curriculum levels are empty")
        n = self.level.numel()
        if saved.numel() != n:
            saved = torch.sort(saved).values[torch.arange(n, device=saved.device) * saved.numel() // n]
        self.level.copy_(saved)

    def draw(self) -> torch.Tensor:
        """[num_envs] the next library reference of every env, uniform among those its level allows (drawn
        for all envs: the caller keeps the rows of the envs it resets)."""
        refs = self.order.numel()
        allowed = ((self.level + 1) * refs + self.levels - 1) // self.levels
        u = torch.rand(self.level.numel(), generator=self.generator, device=self.order.device)
        return self.order[(u * allowed).long().clamp(max=refs - 1)]
