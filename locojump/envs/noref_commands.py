"""The commands of a go2_locojump_noref episode, drawn at each reset: a gait pattern, a forward velocity
and a jump height. As in CAJun the rewards track commands, not a trajectory.

The jump height is the COM apex above its standing height. It also sets the pronk's flight time: a
ballistic arc up from the lift-off height to the apex and back down to it, where lift-off is at the legs'
reach (`PlanningModel.z_max`, the highest COM with the feet still down), so a jump no higher than that
reach has no flight and is refused.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import torch

from locojump.controllers.gait_sequence import GAIT_NAMES, STAND, check_patterns

if TYPE_CHECKING:
    from locojump.envs.go2_noref_config import Go2NoRefCfg


def flight_time(rise: torch.Tensor, gravity: float) -> torch.Tensor:
    """s of a ballistic flight that rises `rise` m above its lift-off height and lands back at it."""
    return 2.0 * torch.sqrt(2.0 * rise / gravity)


def _check_range(name: str, bounds: tuple[float, float], lowest: float) -> None:
    lo, hi = (float(b) for b in bounds)
    if not (math.isfinite(lo) and math.isfinite(hi) and lowest <= lo <= hi):
        raise ValueError(f"cfg.commands.{name} must be (lo, hi) with {lowest:.3f} <= lo <= hi, got {tuple(bounds)}")


class CommandSampler:
    """Per-env commands [B] (pattern index, forward velocity m/s, jump height m), redrawn by `sample`."""

    def __init__(self, commands: Go2NoRefCfg.commands, stand_height: float, liftoff_height: float,
                 gravity: float, num_envs: int, device: torch.device | str) -> None:
        """`commands`: the config's commands section (patterns, pattern_weights, forward_velocity,
        jump_height); heights are COM heights above the ground."""
        patterns = tuple(tuple(p) for p in commands.patterns)
        check_patterns(patterns)
        weights = tuple(float(w) for w in commands.pattern_weights)
        if len(weights) != len(patterns) or min(weights) < 0 or sum(weights) <= 0:
            raise ValueError(f"cfg.commands.pattern_weights must be {len(patterns)} weights >= 0, not all 0, "
                             f"got {commands.pattern_weights}")
        _check_range("forward_velocity", commands.forward_velocity, 0.0)
        self.reach = liftoff_height - stand_height      # a jump must rise above the legs' reach
        _check_range("jump_height", commands.jump_height, self.reach + 1e-3)
        self.device = torch.device(device)
        self.gravity = gravity
        self.velocity_range, self.jump_range = tuple(commands.forward_velocity), tuple(commands.jump_height)
        self.weights = torch.tensor(weights, device=self.device)
        # a pattern of stand cycles only is a standing command: its velocity is 0
        self.moves = torch.tensor([any(g != GAIT_NAMES[STAND] for g in p) for p in patterns], device=self.device)
        self.patterns = patterns
        self.pattern = torch.zeros(num_envs, dtype=torch.long, device=self.device)
        self.velocity = torch.zeros(num_envs, device=self.device)
        self.jump_height = torch.full((num_envs,), float(self.jump_range[0]), device=self.device)

    def _uniform(self, n: int, bounds: tuple[float, float], generator: torch.Generator | None) -> torch.Tensor:
        lo, hi = bounds
        return lo + (hi - lo) * torch.rand(n, generator=generator, device=self.device)

    def sample(self, mask: torch.Tensor, generator: torch.Generator | None = None) -> None:
        """New commands for the envs of the bool `mask` [B]: drawn for every env and kept where the mask is
        set (masked writes, no host sync)."""
        n = self.pattern.numel()
        pattern = torch.multinomial(self.weights, n, replacement=True, generator=generator)
        torch.where(mask, pattern, self.pattern, out=self.pattern)
        velocity = self._uniform(n, self.velocity_range, generator) * self.moves[pattern]
        torch.where(mask, velocity, self.velocity, out=self.velocity)
        torch.where(mask, self._uniform(n, self.jump_range, generator), self.jump_height, out=self.jump_height)

    def pronk_flight_time(self) -> torch.Tensor:
        """[B] s of flight that reaches each env's commanded jump height."""
        return flight_time(self.jump_height - self.reach, self.gravity)
