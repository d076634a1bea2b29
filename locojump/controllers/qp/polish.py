"""Active-set polishing of a QP answer, as OSQP does, with fixed shapes.

The active set is guessed from the multipliers (semismooth rule), the equality-constrained KKT system of
that guess is solved (regularised LDL^T plus iterative refinement, in float64 by default), and the guess is
refined by a few passes. Why: an interior point stops strictly inside the bounds; the polished point sits
on them, and its multipliers vanish exactly off the active rows. A candidate replaces the current answer only
where it lowers the KKT residual, so polishing never makes an answer worse.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from locojump.controllers.qp.linalg import ldlt_quasidefinite, ldlt_solve, mv
from locojump.controllers.qp.scaling import ScaledQP, unscale
from locojump.controllers.qp.status import QPData, kkt_residual


class PolishSettings(NamedTuple):
    """How many passes, and how each KKT system is solved."""

    passes: int
    delta: float
    """Regularisation of the KKT matrix (removed again by the refinement)."""
    refine_iters: int
    """Iterative refinement steps against the unregularised matrix."""
    float64: bool
    """Solve the KKT systems in float64 whatever the problem's dtype."""


def guess_active(y: Tensor, Cx: Tensor, ls: Tensor, us: Tensor, eq: Tensor) -> tuple[Tensor, Tensor]:
    """Active set [B,m] and the bound each active row is held at [B,m], by the semismooth complementarity
    rule: upper if y + (Cx - u) > 0, lower if y + (Cx - l) < 0. Equalities are always active."""
    upper = (y + Cx - us > 0) | eq
    lower = (y + Cx - ls < 0) & ~upper
    active = upper | lower
    us_f = torch.where(torch.isinf(us), torch.zeros_like(us), us)
    ls_f = torch.where(torch.isinf(ls), torch.zeros_like(ls), ls)
    bound = torch.where(upper, us_f, torch.where(lower, ls_f, torch.zeros_like(us)))
    return active, bound


def solve_active_set(
    Hs: Tensor,
    gs: Tensor,
    Cs: Tensor,
    bound: Tensor,
    active: Tensor,
    delta: float,
    refine_iters: int,
) -> tuple[Tensor, Tensor]:
    """(x [B,n], y [B,m]) solving the KKT system of a guessed active set, with fixed shapes.

    Rows in ``active`` are imposed as equalities C_i x = bound_i; the multiplier of every other row is
    forced to zero by the identity row ``-y_i = 0``, so the [n+m] system keeps its size whatever the
    guess. The system is solved with a delta-regularised LDL^T and ``refine_iters`` steps of iterative
    refinement against the unregularised matrix (OSQP's polishing recipe), which copes with a
    singular H and with dependent active rows.
    """
    n = gs.shape[1]
    a = active.to(gs.dtype)
    Ct = Cs.transpose(-1, -2)
    top = torch.cat([Hs, Ct * a.unsqueeze(-2)], dim=-1)
    bottom = torch.cat([Cs * a.unsqueeze(-1), torch.diag_embed(a - 1.0)], dim=-1)
    K = torch.cat([top, bottom], dim=-2)
    reg = torch.cat([torch.full_like(gs, delta), -delta * a], dim=-1)
    # K + diag(reg) is quasi-definite (H + delta I above, -delta / -1 below), so an LDL^T without
    # pivoting exists; our own factorisation keeps the polish capturable in a CUDA graph, where the
    # batched LU/getrs kernels (MAGMA) are not.
    L, d = ldlt_quasidefinite(K + torch.diag_embed(reg))
    rhs = torch.cat([-gs, a * bound], dim=-1)
    sol = ldlt_solve(L, d, rhs)
    for _ in range(refine_iters):
        sol = sol + ldlt_solve(L, d, rhs - mv(K, sol))
    return sol[:, :n], sol[:, n:]


def polish_answer(problem: QPData, qp: ScaledQP, eq: Tensor, xs: Tensor, ys: Tensor, x: Tensor, y: Tensor,
           feasible: Tensor, cfg: PolishSettings) -> tuple[Tensor, Tensor]:
    """The answer (x, y) of ``problem``, improved by polishing where that lowers its KKT residual.

    Args:
        problem: the unscaled (screened) problem, in which the KKT residual is measured.
        qp: its scaled form, in which the KKT systems are solved.
        eq: [B,m] equality rows.
        xs, ys: the scaled iterate the first active-set guess is read from.
        x, y: the unscaled answer to improve, D xs and E ys / c.
        feasible: [B] elements that may be polished (no invalid input, no infeasibility certificate).
    """
    dtype = x.dtype
    pdt = torch.float64 if cfg.float64 else dtype
    best_res = kkt_residual(*problem, x, y)
    Cx_s = torch.minimum(torch.maximum(mv(qp.Cs, xs), qp.ls), qp.us)  # then from the polished iterate
    y_s = ys
    for _ in range(cfg.passes):
        active, bound = guess_active(y_s, Cx_s, qp.ls, qp.us, eq)
        xp_s, yp_s = solve_active_set(
            qp.Hs.to(pdt), qp.gs.to(pdt), qp.Cs.to(pdt), bound.to(pdt), active, cfg.delta, cfg.refine_iters
        )
        xp_s, yp_s = xp_s.to(dtype), yp_s.to(dtype)
        xp, yp = unscale(qp, xp_s, yp_s)
        res = kkt_residual(*problem, xp, yp)
        ok = torch.isfinite(xp).all(dim=-1) & torch.isfinite(yp).all(dim=-1) & torch.isfinite(res)
        better = ok & feasible & (res < best_res)
        x = torch.where(better.unsqueeze(-1), xp, x)
        y = torch.where(better.unsqueeze(-1), yp, y)
        best_res = torch.where(better, res, best_res)
        Cx_s = torch.where(ok.unsqueeze(-1), mv(qp.Cs, torch.nan_to_num(xp_s)), Cx_s)
        y_s = torch.where(ok.unsqueeze(-1), torch.nan_to_num(yp_s), y_s)
    return x, y
