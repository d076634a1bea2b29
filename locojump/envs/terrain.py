"""Terrain blocks of the references as MuJoCo Warp boxes, and the ground height under a point.

A block is [x_start, x_end, top] (see locojump.reference.terrain). Each becomes a box from the pit
floor up to `top`, 2 m wide; the floor plane drops to the pit depth, so a gap between blocks is a
hole the robot can fall into.
"""

from __future__ import annotations

import torch

PIT_DEPTH = -0.5       # floor plane height under gaps, m
BLOCK_HALF_WIDTH = 1.0  # m, lateral half size of every block


def terrain_boxes(blocks: torch.Tensor, mask: torch.Tensor, pit_depth: float = PIT_DEPTH,
                  half_width: float = BLOCK_HALF_WIDTH) -> tuple[torch.Tensor, torch.Tensor]:
    """Box centres and half sizes [N,K,3] for blocks [N,K,3] (invalid ones get zero size)."""
    x0, x1, top = blocks.unbind(-1)
    half_z = 0.5 * (top - pit_depth)
    centers = torch.stack([0.5 * (x0 + x1), torch.zeros_like(x0), pit_depth + half_z], dim=-1)
    half = torch.stack([0.5 * (x1 - x0), torch.full_like(x0, half_width), half_z], dim=-1)
    return centers * mask[..., None], half * mask[..., None]


def ground_height(blocks: torch.Tensor, mask: torch.Tensor, x: torch.Tensor) -> torch.Tensor:
    """Top height [N,L] under points x [N,L]. Over a gap or past the ends, the nearest block's top
    (a swing foot aiming there should land at ground level, not reach into the pit)."""
    x0, x1, top = (b.unsqueeze(1) for b in blocks.unbind(-1))       # [N,1,K]
    xq = x.unsqueeze(-1)                                              # [N,L,1]
    distance = torch.clamp(x0 - xq, min=0) + torch.clamp(xq - x1, min=0)
    distance = torch.where(mask.unsqueeze(1), distance, torch.full_like(distance, float("inf")))
    nearest = distance.argmin(dim=-1, keepdim=True)
    return torch.gather(top.expand_as(distance), -1, nearest).squeeze(-1)
