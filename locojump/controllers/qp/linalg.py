"""Batched linear algebra of the QP solver: products, norms and factorisations that CUDA graphs can capture."""

from __future__ import annotations

import torch
from torch import Tensor


def mv(M: Tensor, v: Tensor) -> Tensor:
    """Batched matrix-vector product [B,p,q] x [B,q] -> [B,p]."""
    return torch.einsum("bij,bj->bi", M, v)


def inf_norm(v: Tensor) -> Tensor:
    """Infinity norm over the last dimension."""
    return v.abs().amax(dim=-1)


def cholesky_solve(L: Tensor, rhs: Tensor) -> Tensor:
    """x with L L^T x = rhs [B,n], by two triangular solves (graph-capturable, unlike cholesky_solve)."""
    y = torch.linalg.solve_triangular(L, rhs.unsqueeze(-1), upper=False)
    return torch.linalg.solve_triangular(L.transpose(-1, -2), y, upper=True).squeeze(-1)


def ldlt_quasidefinite(K: Tensor) -> tuple[Tensor, Tensor]:
    """K = L diag(d) L^T for symmetric quasi-definite K [B,N,N], no pivoting; L unit lower [B,N,N].

    A loop over the N columns of fixed-shape tensor ops (no data-dependent control flow), so it can
    be captured in a CUDA graph. Pivots smaller than a tiny floor keep their sign and are floored,
    which only happens for dependent active rows (then the delta regularisation decides).
    """
    B, N, _ = K.shape
    d = torch.zeros(B, N, dtype=K.dtype, device=K.device)
    # diag_embed rather than L[:, i, i] = 1.0: an indexed write of a Python scalar copies a CPU
    # tensor, which CUDA graph capture refuses.
    L = torch.diag_embed(torch.ones_like(d))
    tiny = torch.finfo(K.dtype).eps * 1e-3
    for j in range(N):
        Lj_d = L[:, j, :j] * d[:, :j]                                    # [B, j]
        dj = K[:, j, j] - (L[:, j, :j] * Lj_d).sum(-1)
        dj = torch.where(dj.abs() < tiny, torch.where(dj < 0, -tiny, tiny), dj)
        d[:, j] = dj
        if j + 1 < N:
            col = K[:, j + 1:, j] - (L[:, j + 1:, :j] * Lj_d.unsqueeze(1)).sum(-1)
            L[:, j + 1:, j] = col / dj.unsqueeze(-1)
    return L, d


def ldlt_solve(L: Tensor, d: Tensor, rhs: Tensor) -> Tensor:
    """x with L diag(d) L^T x = rhs [B,N], for the unit lower L of :func:`ldlt_quasidefinite`."""
    y = torch.linalg.solve_triangular(L, rhs.unsqueeze(-1), upper=False, unitriangular=True)
    return torch.linalg.solve_triangular(L.transpose(-1, -2), y / d.unsqueeze(-1), upper=True,
                                         unitriangular=True).squeeze(-1)
