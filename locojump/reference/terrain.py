"""Terrain derived from a sequence: ground blocks along x, gaps being missing ground.

Each block is [x_start, x_end, top_height] (world frame, metres). Blocks are sorted and do not overlap;
a gap is simply an interval no block covers (the env lowers the floor plane into a pit there).
Heights persist after a step: the ground stays at the new height until the next change.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Terrain:
    blocks: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # [n, 3]

    def __post_init__(self) -> None:
        self.blocks = np.asarray(self.blocks, dtype=float).reshape(-1, 3)


class TerrainBuilder:
    """Accumulates ground along the path: start at height 0 from `x_start`, change height at edges,
    leave gaps, and close the last block `margin` past the end."""

    def __init__(self, x_start: float, height: float = 0.0) -> None:
        self._blocks: list[list[float]] = []
        self._x, self._h = float(x_start), float(height)

    @property
    def height(self) -> float:
        return self._h

    def step(self, x_edge: float, new_height: float) -> None:
        """The ground changes to new_height at x_edge."""
        if abs(new_height - self._h) > 1e-12:
            self._close(x_edge)
            self._x, self._h = float(x_edge), float(new_height)

    def gap(self, x0: float, x1: float, new_height: float) -> None:
        """No ground on (x0, x1); the ground after it is at new_height."""
        self._close(x0)
        self._x, self._h = float(x1), float(new_height)

    def _close(self, x_end: float) -> None:
        if x_end > self._x + 1e-12:
            self._blocks.append([self._x, float(x_end), self._h])
        self._x = float(x_end)

    def finish(self, x_end: float) -> Terrain:
        self._close(max(x_end, self._x + 1e-3))
        return Terrain(np.array(self._blocks, dtype=float).reshape(-1, 3))
