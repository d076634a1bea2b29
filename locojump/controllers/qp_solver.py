"""Batched dense convex QP solver in pure torch: interior point plus polishing.

Solves, independently for every batch element b,

    minimise  1/2 x^T H x + g^T x     subject to   l <= C x <= u,

with H [B,n,n], g [B,n], C [B,m,n], l and u [B,m]. Bounds may be +-inf; an equality is a row with l = u.

Why this design: the controller solves thousands of small (n = 12) QPs per control step on a GPU, so the
solver must be batched, must run under CUDA-graph capture (no host sync, no data-dependent Python
control flow, fixed shapes) and must not depend on a C++ solver that would force a device round trip.

Algorithm, per batch element, everything masked rather than branched; each step is a module of
:mod:`locojump.controllers.qp`:

1. ``scaling``: Ruiz equilibration of the KKT matrix and a cost scaling (as in OSQP), so that one set of
   parameters works for problems in Newtons or in normalised units.
2. ``ipm``: Mehrotra predictor-corrector primal-dual interior point, one n x n Cholesky per iteration,
   equalities by primal-dual regularisation, best iterate kept; for float32 input a few float64 Newton
   steps finish the float32 run.
3. ``polish``: the active set is guessed from the duals, the equality-constrained KKT system of that
   active set is solved, and the guess is refined by a few passes; a candidate replaces the current
   answer only where it lowers the KKT residual.
4. ``status``: non-convex input (H not positive semidefinite, tested by a Cholesky of H + tol I),
   non-finite input, primal infeasibility (l > u, or a Farkas certificate) and dual infeasibility
   (unbounded problems) are reported per element in ``QPResult.status``; x is always finite.

Every element runs the same fixed number of iterations; one that converged earlier is frozen by
``torch.where`` (masked early exit).
"""

from __future__ import annotations

import torch
from torch import Tensor

from locojump.controllers.qp.ipm import IPMSettings, interior_point
from locojump.controllers.qp.polish import PolishSettings, polish_answer
from locojump.controllers.qp.scaling import scale, unscale
from locojump.controllers.qp.status import (
    QPData,
    QPResult,
    QPStatus,
    certificate_status,
    final_status,
    initial_status,
    kkt_residual,
    kkt_residual_parts,
    non_convex,
    screen_input,
)

__all__ = ["QPResult", "QPStatus", "kkt_residual", "kkt_residual_parts", "solve_qp"]


def _check_shapes(H: Tensor, g: Tensor, C: Tensor, l: Tensor, u: Tensor) -> None:
    if H.dim() != 3 or g.dim() != 2 or C.dim() != 3 or l.dim() != 2 or u.dim() != 2:
        raise ValueError("solve_qp expects H [B,n,n], g [B,n], C [B,m,n], l [B,m], u [B,m]")
    B, n = g.shape
    m = C.shape[1]
    if H.shape != (B, n, n) or C.shape != (B, m, n) or l.shape != (B, m) or u.shape != (B, m):
        raise ValueError(
            f"inconsistent shapes H {tuple(H.shape)}, g {tuple(g.shape)}, C {tuple(C.shape)}, "
            f"l {tuple(l.shape)}, u {tuple(u.shape)}"
        )
    if not H.is_floating_point() or len({H.dtype, g.dtype, C.dtype, l.dtype, u.dtype}) != 1:
        raise ValueError("H, g, C, l, u must share one floating dtype")


def solve_qp(
    H: Tensor,
    g: Tensor,
    C: Tensor,
    l: Tensor,
    u: Tensor,
    *,
    max_iter: int = 30,
    eps_abs: float | None = None,
    eps_rel: float | None = None,
    eps_prim_inf: float = 1e-5,
    eps_dual_inf: float = 1e-5,
    scaling_iters: int = 10,
    polish: bool = True,
    polish_passes: int = 3,
    polish_delta: float = 1e-9,
    polish_refine_iters: int = 3,
    polish_float64: bool = True,
    ipm_delta_eq: float | None = None,
    ipm_reg_primal: float | None = None,
    ipm_tau: float = 0.99,
    ipm_float64_iters: int = 6,
    x0: Tensor | None = None,
) -> QPResult:
    """Solve a batch of convex QPs ``min 1/2 x^T H x + g^T x  s.t.  l <= Cx <= u``.

    All elements run exactly ``max_iter`` iterations and ``polish_passes`` polishing passes: an element
    that meets its tolerances earlier is frozen by masking, so the call is free of host synchronisation
    and data-dependent control flow and can be captured in a CUDA graph (the Python ``if`` statements
    depend only on the iteration counter and on arguments).

    Args:
        H, g, C, l, u: problem data, [B,n,n], [B,n], [B,m,n], [B,m], [B,m]; same dtype (float32 or
            float64) and device. H is symmetrised. Use l = u for equalities and +-inf for missing bounds.
        max_iter: fixed interior point iteration count.
        eps_abs, eps_rel: termination tolerances on the unscaled problem (OSQP's form; default 1e-9 in
            float64, 1e-6 in float32). Also decide SOLVED vs MAX_ITER for the returned point.
        eps_prim_inf, eps_dual_inf: tolerances of the infeasibility certificates.
        scaling_iters: Ruiz equilibration iterations (0 disables scaling).
        polish, polish_passes, polish_delta, polish_refine_iters, polish_float64: active-set polishing.
        ipm_delta_eq, ipm_reg_primal, ipm_tau: interior point regularisations and fraction to boundary.
        ipm_float64_iters: float64 Newton steps appended to a float32 interior point run (0 disables).
        x0: optional warm start [B,n].

    Returns:
        :class:`QPResult`.
    """
    _check_shapes(H, g, C, l, u)
    B, n = g.shape
    m_user = C.shape[1]
    dtype, device = g.dtype, g.device
    f64 = dtype == torch.float64
    if m_user == 0:  # one free row keeps every tensor non-empty
        C = torch.zeros(B, 1, n, dtype=dtype, device=device)
        l = torch.full((B, 1), float("-inf"), dtype=dtype, device=device)
        u = torch.full((B, 1), float("inf"), dtype=dtype, device=device)

    problem, invalid, crossed = screen_input(QPData(H, g, C, l, u))
    qp = scale(*problem, scaling_iters)
    nonconvex = non_convex(qp.Hs) & ~invalid
    qp = qp._replace(Hs=torch.where(nonconvex.view(B, 1, 1), torch.zeros_like(qp.Hs), qp.Hs))
    l, u = problem.l, problem.u
    eq = ((u - l).abs() <= 1e-9 * (1.0 + u.abs())) & torch.isfinite(u)
    free = torch.isinf(l) & torch.isinf(u)
    rejected = invalid | crossed | nonconvex
    status = initial_status(invalid, crossed, nonconvex)

    eps_abs = eps_abs if eps_abs is not None else (1e-9 if f64 else 1e-6)
    ipm = IPMSettings(
        max_iter=max_iter,
        eps_abs=eps_abs,
        eps_rel=eps_rel if eps_rel is not None else (1e-9 if f64 else 1e-6),
        delta_eq=ipm_delta_eq if ipm_delta_eq is not None else (1e-9 if f64 else 1e-6),
        reg_primal=ipm_reg_primal if ipm_reg_primal is not None else (1e-10 if f64 else 1e-7),
        tau=ipm_tau,
    )
    xs0 = torch.zeros_like(g) if x0 is None else x0.to(dtype) / qp.D
    res = interior_point(qp, eq, rejected, xs0, ipm, ipm_float64_iters)
    status = torch.where(res.converged, torch.full_like(status, int(QPStatus.SOLVED)), status)
    iters = torch.where(rejected, torch.zeros_like(res.iterations), res.iterations)
    status = certificate_status(qp, res.x, res.y, free, ~res.converged & ~rejected, status, eps_prim_inf,
                                eps_dual_inf)

    x, y = unscale(qp, res.x, res.y)
    solvable = ~rejected & (status != int(QPStatus.PRIMAL_INFEASIBLE)) & (status != int(QPStatus.DUAL_INFEASIBLE))
    if polish and polish_passes > 0:
        cfg = PolishSettings(polish_passes, polish_delta, polish_refine_iters, polish_float64)
        x, y = polish_answer(problem, qp, eq, res.x, res.y, x, y, solvable, cfg)
    status = final_status(problem, x, y, free, solvable, status, eps_abs, ipm.eps_rel)

    zero_x = (invalid | nonconvex).unsqueeze(-1)
    x_out = torch.where(zero_x, torch.zeros_like(x), torch.nan_to_num(x, 0.0, 0.0, 0.0))
    y_out = torch.where(zero_x, torch.zeros_like(y), torch.nan_to_num(y, 0.0, 0.0, 0.0))
    stat, prim, _ = kkt_residual_parts(*problem, x_out, y_out)
    if m_user == 0:
        y_out = y_out[:, :0]
    return QPResult(x=x_out, status=status, iterations=iters, primal_residual=prim, dual_residual=stat, y=y_out)
