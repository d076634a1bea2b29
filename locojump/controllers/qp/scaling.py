"""Ruiz equilibration and cost scaling of a batch of QPs, as OSQP does.

Why: one set of solver parameters (tolerances, regularisations) then works for problems posed in Newtons
or in normalised units.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from locojump.controllers.qp.linalg import inf_norm

SCALING_MIN = 1e-4
SCALING_MAX = 1e4


class ScaledQP(NamedTuple):
    """The equilibrated problem: Hs = c D H D, gs = c D g, Cs = E C D, ls = E l, us = E u.

    Unscaling: x = D xs, Cx = Cs xs / E, y = E ys / c.
    """

    Hs: Tensor
    """[B,n,n]"""
    gs: Tensor
    """[B,n]"""
    Cs: Tensor
    """[B,m,n]"""
    ls: Tensor
    """[B,m]"""
    us: Tensor
    """[B,m]"""
    D: Tensor
    """[B,n] column scaling."""
    E: Tensor
    """[B,m] row scaling."""
    c: Tensor
    """[B,1] cost scaling."""

    def to(self, dtype: torch.dtype) -> ScaledQP:
        """The same problem in another floating dtype."""
        return ScaledQP(*(t.to(dtype) for t in self))


def scale(H: Tensor, g: Tensor, C: Tensor, l: Tensor, u: Tensor, iters: int) -> ScaledQP:
    """Ruiz equilibration of [[H, C^T], [C, 0]] (``iters`` iterations, 0 disables it) and a cost scaling.

    Columns or rows that are entirely zero keep scale 1 (they are free rows or unused variables).
    """
    B, n = g.shape
    D = torch.ones_like(g)
    E = torch.ones(B, C.shape[1], dtype=g.dtype, device=g.device)
    Hs, Cs = H, C
    for _ in range(iters):
        col = torch.maximum(Hs.abs().amax(dim=-2), Cs.abs().amax(dim=-2))
        row = Cs.abs().amax(dim=-1)
        dD = torch.where(col > 1e-10, col.clamp(SCALING_MIN, SCALING_MAX).rsqrt(), torch.ones_like(col))
        dE = torch.where(row > 1e-10, row.clamp(SCALING_MIN, SCALING_MAX).rsqrt(), torch.ones_like(row))
        Hs = dD.unsqueeze(-1) * Hs * dD.unsqueeze(-2)
        Cs = dE.unsqueeze(-1) * Cs * dD.unsqueeze(-2)
        D = D * dD
        E = E * dE
    gs = D * g
    h_norm = Hs.abs().amax(dim=-2).mean(dim=-1)
    c = 1.0 / torch.maximum(h_norm, inf_norm(gs)).clamp(SCALING_MIN, SCALING_MAX)
    c = torch.where(torch.maximum(h_norm, inf_norm(gs)) > 1e-10, c, torch.ones_like(c)).unsqueeze(-1)
    return ScaledQP(c.unsqueeze(-1) * Hs, c * gs, Cs, E * l, E * u, D, E, c)


def unscale(qp: ScaledQP, xs: Tensor, ys: Tensor) -> tuple[Tensor, Tensor]:
    """(x, y) of the original problem from the scaled primal xs [B,n] and multipliers ys [B,m]."""
    return qp.D * xs, qp.E * ys * (1.0 / qp.c)
