"""Batched dense convex QP solver in pure torch: interior point (default) or ADMM, plus polishing.

Solves, independently for every batch element b,

    minimise  1/2 x^T H x + g^T x     subject to   l <= C x <= u,

with H [B,n,n], g [B,n], C [B,m,n], l and u [B,m]. Bounds may be +-inf; an equality is a row with l = u.

Why this design: the controller solves thousands of small (n = 12) QPs per control step on a GPU, so the
solver must be batched, must run under CUDA-graph capture (no host sync, no data-dependent Python
control flow, fixed shapes) and must not depend on a C++ solver that would force a device round trip.

Algorithm, per batch element, everything masked rather than branched:

1. Ruiz equilibration of the KKT matrix and a cost scaling (as in OSQP), so that one set of parameters
   works for problems in Newtons or in normalised units.
2. ``method="ipm"`` (default): Mehrotra predictor-corrector primal-dual interior point, one n x n
   Cholesky per iteration, equalities by primal-dual regularisation, best iterate kept. Why the
   default: the stance QP's Hessian has curvatures spread over ~1e6 (the small ``reg`` term alone acts
   on the 6-dimensional null space of the wrench map), where ADMM needed 250-1700 iterations to find
   the active set on 8 % of the instances, while the interior point converges in 10-15 iterations
   whatever the conditioning. For float32 input a few float64 Newton steps finish the float32 run
   (a float32 interior point stalls near mu ~ 1e-6, before weakly active rows are told apart).
   ``method="admm"``: OSQP (Stellato et al., 2020) with per-constraint rho (equality rows 1e3 rho,
   free rows 1e-6), a cached explicit inverse applied to the residual of the x-update (so its rounding
   does not move the fixed point), over-relaxation, adaptive rho on a fixed schedule, termination and
   infeasibility certificates every ``check_interval`` iterations. Cheaper per iteration, kept for
   well-conditioned problems and as a cross-check.
3. Polishing: the active set is guessed from the duals (semismooth rule y + (Cx - u) > 0, ...), the
   equality-constrained KKT system of that active set is solved (regularised LU plus iterative
   refinement, in float64 by default), and the guess is refined by a few primal-dual active-set passes.
   A candidate replaces the current answer only where it lowers the KKT residual.

Every element runs the same fixed number of iterations; one that converged earlier is frozen by
``torch.where`` (masked early exit). Non-convex input (H not positive semidefinite, tested by a Cholesky of
H + tol I), non-finite input, primal infeasibility (l > u, or a Farkas certificate) and dual
infeasibility (unbounded problems) are reported per element in ``QPResult.status``; x is always finite.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import torch
from torch import Tensor

__all__ = ["QPResult", "QPStatus", "kkt_residual", "kkt_residual_parts", "solve_qp"]


class QPStatus(IntEnum):
    """Per-element outcome of :func:`solve_qp` (stored as int64 in ``QPResult.status``)."""

    SOLVED = 1
    """Primal and dual residuals meet eps_abs / eps_rel (after polishing, if enabled)."""
    MAX_ITER = 2
    """The iteration budget ran out before the tolerances were met; x is the best iterate found."""
    PRIMAL_INFEASIBLE = 3
    """No x satisfies l <= Cx <= u (certificate found, or l > u); x is the last iterate."""
    DUAL_INFEASIBLE = 4
    """The problem is unbounded below; x is the last iterate."""
    NON_CONVEX = 5
    """H is not positive semidefinite; x is zero."""
    INVALID_INPUT = 6
    """NaN or inf in H, g or C, NaN in l or u, or l = +inf / u = -inf; x is zero."""


SOLVED = QPStatus.SOLVED
MAX_ITER = QPStatus.MAX_ITER
PRIMAL_INFEASIBLE = QPStatus.PRIMAL_INFEASIBLE
DUAL_INFEASIBLE = QPStatus.DUAL_INFEASIBLE
NON_CONVEX = QPStatus.NON_CONVEX
INVALID_INPUT = QPStatus.INVALID_INPUT

_RHO_MIN = 1e-6
_RHO_MAX = 1e6
_RHO_EQ_FACTOR = 1e3
_SCALING_MIN = 1e-4
_SCALING_MAX = 1e4


@dataclass
class QPResult:
    """Solution of a batch of QPs.

    ``y`` is the multiplier of ``l <= Cx <= u`` with the sign convention of OSQP and proxsuite:
    stationarity reads ``Hx + g + C^T y = 0``, ``y_i > 0`` only where row i is at its upper bound and
    ``y_i < 0`` only where it is at its lower bound.
    """

    x: Tensor
    """[B, n] primal solution (finite for every element, whatever its status)."""
    status: Tensor
    """[B] int64, values of :class:`QPStatus`."""
    iterations: Tensor
    """[B] int64, ADMM iterations until the element met its termination test (max_iter if never)."""
    primal_residual: Tensor
    """[B] ||Cx - clip(Cx, l, u)||_inf of the returned x."""
    dual_residual: Tensor
    """[B] ||Hx + g + C^T y||_inf of the returned (x, y)."""
    y: Tensor
    """[B, m] constraint multipliers (zero for inactive rows after polishing)."""


def _mv(M: Tensor, v: Tensor) -> Tensor:
    """Batched matrix-vector product [B,p,q] x [B,q] -> [B,p]."""
    return torch.einsum("bij,bj->bi", M, v)


def _inf_norm(v: Tensor) -> Tensor:
    return v.abs().amax(dim=-1)


def kkt_residual_parts(
    H: Tensor, g: Tensor, C: Tensor, l: Tensor, u: Tensor, x: Tensor, y: Tensor
) -> tuple[Tensor, Tensor, Tensor]:
    """Stationarity, primal feasibility and complementarity residuals, each [B] (absolute, inf-norm).

    * stationarity: ``||Hx + g + C^T y||_inf``
    * primal: ``||Cx - clip(Cx, l, u)||_inf``
    * complementarity (includes the sign of y): per row ``max(min(y+, u - Cx), min(y-, Cx - l))``
      with ``y+ = max(y, 0)``, ``y- = max(-y, 0)``; where a bound is infinite the distance is infinite,
      so the term is the offending multiplier itself. It is zero exactly when y vanishes off the active
      bounds and has the right sign on them, and it does not mix the units of y and Cx the way a product
      ``y * gap`` would.
    """
    Cx = _mv(C, x)
    stat = _inf_norm(_mv(H, x) + g + _mv(C.transpose(-1, -2), y))
    prim = _inf_norm(Cx - torch.minimum(torch.maximum(Cx, l), u))
    y_up = y.clamp(min=0.0)
    y_lo = (-y).clamp(min=0.0)
    gap_u = torch.where(torch.isinf(u), torch.full_like(u, float("inf")), (u - Cx).abs())
    gap_l = torch.where(torch.isinf(l), torch.full_like(l, float("inf")), (Cx - l).abs())
    comp = torch.maximum(torch.minimum(y_up, gap_u), torch.minimum(y_lo, gap_l)).amax(dim=-1)
    return stat, prim, comp


def kkt_residual(H: Tensor, g: Tensor, C: Tensor, l: Tensor, u: Tensor, x: Tensor, y: Tensor) -> Tensor:
    """KKT residual [B]: the max of stationarity, primal feasibility and complementarity.

    See :func:`kkt_residual_parts` for the definitions. It is absolute (in the units of the problem), so
    problems should be posed in well-scaled units when it is used as an acceptance test.
    """
    stat, prim, comp = kkt_residual_parts(H, g, C, l, u, x, y)
    return torch.maximum(torch.maximum(stat, prim), comp)


def _ruiz(
    H: Tensor, g: Tensor, C: Tensor, iters: int
) -> tuple[Tensor, Tensor, Tensor, Tensor, Tensor, Tensor]:
    """Ruiz equilibration of [[H, C^T], [C, 0]] and a cost scaling, as OSQP does.

    Returns (Hs, gs, Cs, D, E, c) with Hs = c D H D, gs = c D g, Cs = E C D. Columns or rows that are
    entirely zero keep scale 1 (they are free rows or unused variables).
    """
    B, n = g.shape
    D = torch.ones_like(g)
    E = torch.ones(B, C.shape[1], dtype=g.dtype, device=g.device)
    Hs, Cs = H, C
    for _ in range(iters):
        col = torch.maximum(Hs.abs().amax(dim=-2), Cs.abs().amax(dim=-2))
        row = Cs.abs().amax(dim=-1)
        dD = torch.where(col > 1e-10, col.clamp(_SCALING_MIN, _SCALING_MAX).rsqrt(), torch.ones_like(col))
        dE = torch.where(row > 1e-10, row.clamp(_SCALING_MIN, _SCALING_MAX).rsqrt(), torch.ones_like(row))
        Hs = dD.unsqueeze(-1) * Hs * dD.unsqueeze(-2)
        Cs = dE.unsqueeze(-1) * Cs * dD.unsqueeze(-2)
        D = D * dD
        E = E * dE
    gs = D * g
    h_norm = Hs.abs().amax(dim=-2).mean(dim=-1)
    c = 1.0 / torch.maximum(h_norm, _inf_norm(gs)).clamp(_SCALING_MIN, _SCALING_MAX)
    c = torch.where(torch.maximum(h_norm, _inf_norm(gs)) > 1e-10, c, torch.ones_like(c)).unsqueeze(-1)
    return c.unsqueeze(-1) * Hs, c * gs, Cs, D, E, c


def _admm_operator(Hs: Tensor, Cs: Tensor, rho: Tensor, sigma: float) -> Tensor:
    """[K^-1; C K^-1] stacked to [B, n+m, n], with K = H + sigma I + C^T diag(rho) C.

    An explicit inverse turns each linear solve into one batched matrix-vector product (one kernel on
    the GPU, no per-element LAPACK call on the CPU). Its rounding error, which grows with cond(K), is
    made harmless by applying it to the *residual* of the x-update (one step of iterative refinement,
    see the loop), so the fixed point is exact up to the rounding of the residuals themselves.
    """
    n = Hs.shape[-1]
    eye = torch.eye(n, dtype=Hs.dtype, device=Hs.device)
    K = Hs + sigma * eye + Cs.transpose(-1, -2) @ (rho.unsqueeze(-1) * Cs)
    L, _ = torch.linalg.cholesky_ex(K)
    Kinv = torch.cholesky_inverse(L)
    return torch.cat([Kinv, Cs @ Kinv], dim=-2)


def _polish_solve(
    Hs: Tensor,
    gs: Tensor,
    Cs: Tensor,
    bound: Tensor,
    active: Tensor,
    delta: float,
    refine_iters: int,
) -> tuple[Tensor, Tensor]:
    """Solve the KKT system of a guessed active set, with fixed shapes.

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
    L, d = _ldlt_quasidefinite(K + torch.diag_embed(reg))

    def solve(r: Tensor) -> Tensor:
        y = torch.linalg.solve_triangular(L, r.unsqueeze(-1), upper=False, unitriangular=True)
        return torch.linalg.solve_triangular(L.transpose(-1, -2), y / d.unsqueeze(-1), upper=True,
                                             unitriangular=True).squeeze(-1)

    rhs = torch.cat([-gs, a * bound], dim=-1)
    sol = solve(rhs)
    for _ in range(refine_iters):
        sol = sol + solve(rhs - _mv(K, sol))
    return sol[:, :n], sol[:, n:]


def _ldlt_quasidefinite(K: Tensor) -> tuple[Tensor, Tensor]:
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


def _cholesky_solve(L: Tensor, rhs: Tensor) -> Tensor:
    """x with L L^T x = rhs [B,n], by two triangular solves (graph-capturable, unlike cholesky_solve)."""
    y = torch.linalg.solve_triangular(L, rhs.unsqueeze(-1), upper=False)
    return torch.linalg.solve_triangular(L.transpose(-1, -2), y, upper=True).squeeze(-1)


def _step_to_boundary(v: Tensor, dv: Tensor, mask: Tensor) -> Tensor:
    """Largest a in (0, 1] with v + a dv >= 0 on the masked entries, [B]."""
    neg = mask & (dv < 0)
    ratio = torch.where(neg, -v / torch.where(neg, dv, -torch.ones_like(dv)), torch.ones_like(v))
    return ratio.amin(dim=-1).clamp(max=1.0)


def _ipm_newton(ctx: tuple, r_cu: Tensor, r_cl: Tensor) -> tuple[Tensor, ...]:
    """One Newton direction of the interior point for complementarity right-hand sides r_cu, r_cl.

    Slacks and multipliers are eliminated, leaving (H + C^T diag(d) C) dx = rhs with the Cholesky
    factor L of that matrix, shared by the predictor and the corrector.
    """
    L, Cs, Cst, r_d, r_pu, r_pl, r_e, s_u, s_l, lam_u, lam_l, sig_u, sig_l, fu, fl, fe, delta_eq = ctx
    w = fu * (-r_cu / s_u + sig_u * r_pu) + fl * (r_cl / s_l + sig_l * r_pl) + fe * r_e / delta_eq
    rhs = -r_d - _mv(Cst, w)
    dx = _cholesky_solve(L, rhs)
    Cdx = _mv(Cs, dx)
    ds_u = fu * (-r_pu - Cdx)
    dl_u = fu * (-r_cu - lam_u * ds_u) / s_u
    ds_l = fl * (r_pl + Cdx)
    dl_l = fl * (-r_cl - lam_l * ds_l) / s_l
    dy_e = fe * (Cdx + r_e) / delta_eq
    return dx, ds_u, dl_u, ds_l, dl_l, dy_e


def _ipm(
    Hs: Tensor,
    gs: Tensor,
    Cs: Tensor,
    ls: Tensor,
    us: Tensor,
    eq: Tensor,
    done: Tensor,
    D: Tensor,
    E: Tensor,
    c: Tensor,
    x0: Tensor,
    max_iter: int,
    eps_abs: float,
    eps_rel: float,
    delta_eq: float,
    reg_primal: float,
    tau: float,
    init: tuple[Tensor, ...] | None = None,
) -> tuple[Tensor, Tensor, Tensor, Tensor, tuple[Tensor, ...]]:
    """Mehrotra predictor-corrector interior point on the scaled problem, fixed iteration count.

    Each finite bound of an inequality row gets a slack and a multiplier (u - Cx = s_u, Cx - l = s_l);
    equality rows are handled by a primal-dual regularisation (C_e dx - delta dy_e = -r_e), whose fixed
    point satisfies C_e x = b exactly, and H gets a proximal term reg_primal I in the Newton matrix, so
    the one n x n Cholesky per iteration is well defined for singular H. Why an interior point: the
    stance QP has a Hessian with a 1e-6 spread of curvatures (the reg term acts alone on the null
    space of the wrench map), on which first-order methods need thousands of iterations, while the
    Newton steps here converge in ~20 whatever the conditioning.

    ``init`` = (x, s_u, s_l, lam_u, lam_l, y_e) continues from an earlier interior iterate (used for
    the float64 continuation of a float32 solve).

    Returns scaled (x, y, converged [B], iterations [B], state of the best iterate).
    """
    B, n = gs.shape
    dt = gs.dtype
    Cst = Cs.transpose(-1, -2)
    has_u = torch.isfinite(us) & ~eq
    has_l = torch.isfinite(ls) & ~eq
    fu, fl, fe = has_u.to(dt), has_l.to(dt), eq.to(dt)
    us_f = torch.where(torch.isfinite(us), us, torch.zeros_like(us))
    ls_f = torch.where(torch.isfinite(ls), ls, torch.zeros_like(ls))
    n_comp = (fu + fl).sum(dim=-1).clamp(min=1.0)
    eye = torch.eye(n, dtype=dt, device=gs.device)
    invD, invE, inv_c = 1.0 / D, 1.0 / E, (1.0 / c).squeeze(-1)

    one = torch.ones_like(us)
    if init is None:
        x = x0
        Cx = _mv(Cs, x)
        s_u = torch.where(has_u, (us_f - Cx).clamp(min=1.0), one)
        s_l = torch.where(has_l, (Cx - ls_f).clamp(min=1.0), one)
        lam_u, lam_l = fu.clone(), fl.clone()
        y_e = torch.zeros_like(us)
    else:
        x, s_u, s_l, lam_u, lam_l, y_e = (t.to(dt) for t in init)
    iters = torch.full((B,), max_iter, dtype=torch.int64, device=gs.device)
    converged = torch.zeros_like(done)
    done = done.clone()
    best_x = x
    best_y = torch.zeros_like(us)
    best_state = (x, s_u, s_l, lam_u, lam_l, y_e)
    best_merit = torch.full((B,), float("inf"), dtype=dt, device=gs.device)

    for k in range(max_iter + 1):
        Cx = _mv(Cs, x)
        Hx = _mv(Hs, x)
        y = lam_u - lam_l + fe * y_e
        Aty = _mv(Cst, y)
        r_d = Hx + gs + Aty
        r_pu = fu * (Cx + s_u - us_f)
        r_pl = fl * (Cx - s_l - ls_f)
        r_e = fe * (Cx - us_f)
        mu = (fu * s_u * lam_u + fl * s_l * lam_l).sum(dim=-1) / n_comp

        # termination on the unscaled problem: stationarity, feasibility, complementarity
        r_dual = _inf_norm(r_d * invD) * inv_c
        n_dual = inv_c * torch.maximum(
            torch.maximum(_inf_norm(Hx * invD), _inf_norm(Aty * invD)), _inf_norm(gs * invD)
        )
        prim = torch.maximum(_inf_norm(r_pu * invE), _inf_norm(r_pl * invE))
        prim = torch.maximum(prim, _inf_norm(r_e * invE))
        n_prim = _inf_norm(torch.where(has_u | has_l | eq, Cx * invE, torch.zeros_like(Cx)))
        # complementarity as in kkt_residual: min(multiplier, slack) per bound, unscaled
        lam_scale = E * inv_c.unsqueeze(-1)
        gap_u = fu * torch.minimum(lam_u * lam_scale, s_u * invE)
        gap = torch.maximum(gap_u, fl * torch.minimum(lam_l * lam_scale, s_l * invE)).amax(dim=-1)
        ok = (r_dual <= eps_abs + eps_rel * n_dual) & (prim <= eps_abs + eps_rel * n_prim)
        ok = ok & (gap <= eps_abs + eps_rel * torch.maximum(n_dual, n_prim))
        newly = ok & ~done
        converged = converged | newly
        # keep the best iterate: in float32 late Newton steps can be spoiled by cancellation
        merit = torch.maximum(torch.maximum(r_dual, prim), gap)
        better = (merit < best_merit) & ~done
        best_merit = torch.where(better, merit, best_merit)
        best_x = torch.where(better.unsqueeze(-1), x, best_x)
        best_y = torch.where(better.unsqueeze(-1), y, best_y)
        b1 = better.unsqueeze(-1)
        best_state = tuple(
            torch.where(b1, v, bv) for v, bv in zip((x, s_u, s_l, lam_u, lam_l, y_e), best_state, strict=True)
        )
        iters = torch.where(newly, torch.full_like(iters, k), iters)
        done = done | newly
        if k == max_iter:
            break

        sig_u = fu * lam_u / s_u
        sig_l = fl * lam_l / s_l
        dvec = sig_u + sig_l + fe / delta_eq
        M = Hs + reg_primal * eye + Cst @ (dvec.unsqueeze(-1) * Cs)
        L, _ = torch.linalg.cholesky_ex(M)

        ctx = (L, Cs, Cst, r_d, r_pu, r_pl, r_e, s_u, s_l, lam_u, lam_l, sig_u, sig_l, fu, fl, fe, delta_eq)

        # predictor (affine scaling) step
        dx, ds_u, dl_u, ds_l, dl_l, dy_e = _ipm_newton(ctx, s_u * lam_u, s_l * lam_l)
        a_p = torch.minimum(_step_to_boundary(s_u, ds_u, has_u), _step_to_boundary(s_l, ds_l, has_l))
        a_d = torch.minimum(_step_to_boundary(lam_u, dl_u, has_u), _step_to_boundary(lam_l, dl_l, has_l))
        a = torch.minimum(a_p, a_d).unsqueeze(-1)
        mu_aff = (
            fu * (s_u + a * ds_u) * (lam_u + a * dl_u) + fl * (s_l + a * ds_l) * (lam_l + a * dl_l)
        ).sum(dim=-1) / n_comp
        sigma_c = (mu_aff / mu.clamp(min=1e-300)).clamp(0.0, 1.0) ** 3
        smu = (sigma_c * mu).unsqueeze(-1)
        # corrector with Mehrotra's second-order term
        dx, ds_u2, dl_u2, ds_l2, dl_l2, dy_e = _ipm_newton(
            ctx, s_u * lam_u + ds_u * dl_u - smu, s_l * lam_l + ds_l * dl_l - smu
        )
        a_p = torch.minimum(_step_to_boundary(s_u, ds_u2, has_u), _step_to_boundary(s_l, ds_l2, has_l))
        a_d = torch.minimum(_step_to_boundary(lam_u, dl_u2, has_u), _step_to_boundary(lam_l, dl_l2, has_l))
        a = (tau * torch.minimum(a_p, a_d)).clamp(max=1.0)
        a = torch.where(done, torch.zeros_like(a), a)
        step_ok = torch.isfinite(dx).all(dim=-1) & torch.isfinite(dl_u2).all(dim=-1)
        step_ok = step_ok & torch.isfinite(dl_l2).all(dim=-1)
        a = torch.where(step_ok, a, torch.zeros_like(a)).unsqueeze(-1)
        x = x + a * torch.nan_to_num(dx)
        s_u = torch.where(has_u, s_u + a * torch.nan_to_num(ds_u2), one)
        s_l = torch.where(has_l, s_l + a * torch.nan_to_num(ds_l2), one)
        lam_u = fu * (lam_u + a * torch.nan_to_num(dl_u2))
        lam_l = fl * (lam_l + a * torch.nan_to_num(dl_l2))
        y_e = fe * (y_e + a * torch.nan_to_num(dy_e))
    return best_x, best_y, converged, iters, best_state


def _guess_active(y: Tensor, Cx: Tensor, ls: Tensor, us: Tensor, eq: Tensor) -> tuple[Tensor, Tensor]:
    """Active set from the semismooth complementarity rule: upper if y + (Cx - u) > 0, lower if
    y + (Cx - l) < 0 (OSQP's polishing guess when Cx is the ADMM z). Equalities are always active."""
    upper = (y + Cx - us > 0) | eq
    lower = (y + Cx - ls < 0) & ~upper
    active = upper | lower
    us_f = torch.where(torch.isinf(us), torch.zeros_like(us), us)
    ls_f = torch.where(torch.isinf(ls), torch.zeros_like(ls), ls)
    bound = torch.where(upper, us_f, torch.where(lower, ls_f, torch.zeros_like(us)))
    return active, bound


def solve_qp(
    H: Tensor,
    g: Tensor,
    C: Tensor,
    l: Tensor,
    u: Tensor,
    *,
    method: str = "ipm",
    max_iter: int | None = None,
    eps_abs: float | None = None,
    eps_rel: float | None = None,
    eps_prim_inf: float = 1e-5,
    eps_dual_inf: float = 1e-5,
    rho: float = 0.1,
    sigma: float = 1e-6,
    alpha: float = 1.6,
    check_interval: int = 10,
    adaptive_rho_interval: int = 25,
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
    z0: Tensor | None = None,
    y0: Tensor | None = None,
) -> QPResult:
    """Solve a batch of convex QPs ``min 1/2 x^T H x + g^T x  s.t.  l <= Cx <= u``.

    All elements run exactly ``max_iter`` iterations and ``polish_passes`` polishing passes: an element
    that meets its tolerances earlier is frozen by masking, so the call is free of host synchronisation
    and data-dependent control flow and can be captured in a CUDA graph (the Python ``if`` statements
    below depend only on the iteration counter and on arguments).

    Args:
        H, g, C, l, u: problem data, [B,n,n], [B,n], [B,m,n], [B,m], [B,m]; same dtype (float32 or
            float64) and device. H is symmetrised. Use l = u for equalities and +-inf for missing bounds.
        method: "ipm" (interior point, default) or "admm".
        max_iter: fixed iteration count (default 30 for ipm, 200 for admm).
        eps_abs, eps_rel: termination tolerances on the unscaled problem (OSQP's form; default 1e-9 in
            float64, 1e-6 in float32). Also decide SOLVED vs MAX_ITER for the returned point.
        eps_prim_inf, eps_dual_inf: tolerances of the infeasibility certificates.
        rho, sigma, alpha, check_interval, adaptive_rho_interval: ADMM only (initial step size for
            inequality rows, proximal weight, relaxation, test interval, rho-adaptation interval).
        scaling_iters: Ruiz equilibration iterations (0 disables scaling).
        polish, polish_passes, polish_delta, polish_refine_iters, polish_float64: active-set polishing.
        ipm_delta_eq, ipm_reg_primal, ipm_tau: interior point regularisations and fraction to boundary.
        ipm_float64_iters: float64 Newton steps appended to a float32 interior point run (0 disables).
        x0: optional warm start [B,n] (both methods); z0 = Cx, y0 [B,m]: ADMM only.

    Returns:
        :class:`QPResult`.
    """
    if H.dim() != 3 or g.dim() != 2 or C.dim() != 3 or l.dim() != 2 or u.dim() != 2:
        raise ValueError("solve_qp expects H [B,n,n], g [B,n], C [B,m,n], l [B,m], u [B,m]")
    B, n = g.shape
    m_user = C.shape[1]
    if H.shape != (B, n, n) or C.shape != (B, m_user, n) or l.shape != (B, m_user) or u.shape != (B, m_user):
        raise ValueError(
            f"inconsistent shapes H {tuple(H.shape)}, g {tuple(g.shape)}, C {tuple(C.shape)}, "
            f"l {tuple(l.shape)}, u {tuple(u.shape)}"
        )
    if not H.is_floating_point() or len({H.dtype, g.dtype, C.dtype, l.dtype, u.dtype}) != 1:
        raise ValueError("H, g, C, l, u must share one floating dtype")
    dtype, device = g.dtype, g.device
    if max_iter is None:
        max_iter = 30 if method == "ipm" else 200
    f64 = dtype == torch.float64
    if eps_abs is None:
        eps_abs = 1e-9 if f64 else 1e-6
    if eps_rel is None:
        eps_rel = 1e-9 if f64 else 1e-6
    if ipm_delta_eq is None:
        ipm_delta_eq = 1e-9 if f64 else 1e-6
    if ipm_reg_primal is None:
        ipm_reg_primal = 1e-10 if f64 else 1e-7
    if m_user == 0:  # one free row keeps every tensor non-empty
        C = torch.zeros(B, 1, n, dtype=dtype, device=device)
        l = torch.full((B, 1), float("-inf"), dtype=dtype, device=device)
        u = torch.full((B, 1), float("inf"), dtype=dtype, device=device)

    # ---- input validation, per element (no host sync) ----
    H = 0.5 * (H + H.transpose(-1, -2))
    finite_data = (
        torch.isfinite(H).flatten(1).all(dim=1)
        & torch.isfinite(g).all(dim=1)
        & torch.isfinite(C).flatten(1).all(dim=1)
    )
    bad_bounds = torch.isnan(l) | torch.isnan(u) | (l == float("inf")) | (u == float("-inf"))
    invalid = ~finite_data | bad_bounds.any(dim=1)
    crossed = (l > u).any(dim=1) & ~invalid
    H = torch.where(invalid.view(B, 1, 1), torch.zeros_like(H), H)
    g = torch.where(invalid.unsqueeze(-1), torch.zeros_like(g), g)
    C = torch.where(invalid.view(B, 1, 1), torch.zeros_like(C), C)
    bad_rows = invalid.unsqueeze(-1) | crossed.unsqueeze(-1)
    l = torch.where(bad_rows, torch.full_like(l, float("-inf")), l)
    u = torch.where(bad_rows, torch.full_like(u, float("inf")), u)

    # ---- scaling ----
    Hs, gs, Cs, D, E, c = _ruiz(H, g, C, scaling_iters)
    ls, us = E * l, E * u
    Cst = Cs.transpose(-1, -2)

    # ---- convexity: Cholesky of Hs + tol I (Hs is equilibrated, so ||Hs|| ~ 1) ----
    tol = 10.0 * torch.finfo(dtype).eps ** 0.5
    eye = torch.eye(n, dtype=dtype, device=device)
    _, info = torch.linalg.cholesky_ex(Hs + tol * (1.0 + Hs.abs().amax(dim=(-2, -1), keepdim=True)) * eye)
    non_convex = (info != 0) & ~invalid
    Hs = torch.where(non_convex.view(B, 1, 1), torch.zeros_like(Hs), Hs)

    eq = ((u - l).abs() <= 1e-9 * (1.0 + u.abs())) & torch.isfinite(u)
    free = torch.isinf(l) & torch.isinf(u)
    done0 = invalid | crossed | non_convex
    status = torch.full((B,), int(MAX_ITER), dtype=torch.int64, device=device)
    status = torch.where(invalid, torch.full_like(status, int(INVALID_INPUT)), status)
    status = torch.where(crossed, torch.full_like(status, int(PRIMAL_INFEASIBLE)), status)
    status = torch.where(non_convex, torch.full_like(status, int(NON_CONVEX)), status)
    inv_c = 1.0 / c
    inv_c1 = inv_c.squeeze(-1)
    invD = 1.0 / D
    invE = 1.0 / E
    us_fin = torch.where(torch.isinf(us), torch.zeros_like(us), us)
    ls_fin = torch.where(torch.isinf(ls), torch.zeros_like(ls), ls)
    u_inf, l_inf = torch.isinf(us), torch.isinf(ls)
    xs0 = torch.zeros_like(g) if x0 is None else x0.to(dtype) / D

    if method == "ipm":
        x, y, conv, iters, state = _ipm(
            Hs, gs, Cs, ls, us, eq, done0, D, E, c, xs0, max_iter, eps_abs, eps_rel, ipm_delta_eq,
            ipm_reg_primal, ipm_tau,
        )
        if not f64 and ipm_float64_iters > 0:
            # mixed precision: a float32 interior point stalls near mu ~ 1e-6, where weakly active rows
            # are not yet told apart; a few float64 Newton steps from its best iterate finish the job
            d64 = torch.float64
            x64, y64, conv64, it64, _ = _ipm(
                Hs.to(d64), gs.to(d64), Cs.to(d64), ls.to(d64), us.to(d64), eq, done0, D.to(d64), E.to(d64),
                c.to(d64), xs0.to(d64), ipm_float64_iters, 1e-10, 1e-10, 1e-9, 1e-10, ipm_tau, init=state,
            )
            x, y = x64.to(dtype), y64.to(dtype)
            conv = conv | conv64
            iters = iters + it64
        status = torch.where(conv, torch.full_like(status, int(SOLVED)), status)
        iters = torch.where(done0, torch.zeros_like(iters), iters)
        z = torch.minimum(torch.maximum(_mv(Cs, x), ls), us)
        # Farkas certificates from the (diverging) iterates of elements that did not converge
        yn = torch.where(u_inf, y.clamp(max=0.0), y)
        yn = torch.where(l_inf, yn.clamp(min=0.0), yn)
        ny = _inf_norm(E * yn)
        supp = (us_fin * yn.clamp(min=0.0) + ls_fin * yn.clamp(max=0.0)).sum(dim=-1)
        p_inf = (ny > 1e-30) & (_inf_norm(invD * _mv(Cst, yn)) <= eps_prim_inf * ny)
        p_inf = p_inf & (supp <= -eps_prim_inf * ny)
        p_inf = p_inf & ~conv & ~done0
        status = torch.where(p_inf, torch.full_like(status, int(PRIMAL_INFEASIBLE)), status)
        # unboundedness: the iterate runs off along a direction d with Hd = 0, g^T d < 0, Cd in the
        # recession cone of [l, u]
        nx = _inf_norm(D * x)
        Cd = _mv(Cs, x) * invE
        thr = (eps_dual_inf * nx).unsqueeze(-1)
        in_cone = torch.where(u_inf, Cd >= -thr, torch.where(l_inf, Cd <= thr, Cd.abs() <= thr)) | free
        d_inf = (
            (nx > 1e-30)
            & (_inf_norm(invD * _mv(Hs, x)) * inv_c1 <= eps_dual_inf * nx)
            & ((gs * x).sum(dim=-1) * inv_c1 <= -eps_dual_inf * nx)
            & in_cone.all(dim=-1)
            & ~conv
            & ~done0
            & ~p_inf
        )
        status = torch.where(d_inf, torch.full_like(status, int(DUAL_INFEASIBLE)), status)
    elif method == "admm":
        # ---- rho per constraint ----
        rho_pattern = torch.where(eq, torch.full_like(l, _RHO_EQ_FACTOR), torch.ones_like(l))
        rho_b = torch.full((B, 1), rho, dtype=dtype, device=device)

        def rho_vec(rb: Tensor) -> Tensor:
            rv_ = (rb * rho_pattern).clamp(_RHO_MIN, _RHO_MAX)
            return torch.where(free, torch.full_like(l, _RHO_MIN), rv_)

        rv = rho_vec(rho_b)
        W = _admm_operator(Hs, Cs, rv, sigma)
        HC = torch.cat([Hs, Cs], dim=-2)

        # ---- initial iterate (scaled variables: x = D xs, z = zs / E, y = E ys / c) ----
        x = xs0
        if z0 is not None:
            z = E * z0.to(dtype)
        else:
            z = _mv(Cs, x)
        z = torch.minimum(torch.maximum(z, ls), us)
        y = torch.zeros_like(l) if y0 is None else c * y0.to(dtype) / E

        done = done0
        iters = torch.full((B,), max_iter, dtype=torch.int64, device=device)
        iters = torch.where(done, torch.zeros_like(iters), iters)

        for k in range(max_iter):
            hc = _mv(HC, x)
            Hx, Cx = hc[:, :n], hc[:, n:]
            check = k > 0 and k % check_interval == 0
            adapt = adaptive_rho_interval > 0 and k > 0 and k % adaptive_rho_interval == 0
            if check or adapt:
                # termination test of the current iterate (x, z, y), OSQP's criteria on the unscaled problem
                Aty = _mv(Cst, y)
                r_prim = _inf_norm((Cx - z) * invE)
                r_dual = _inf_norm((Hx + gs + Aty) * invD) * inv_c1
                n_prim = torch.maximum(_inf_norm(Cx * invE), _inf_norm(z * invE))
                n_dual = inv_c1 * torch.maximum(
                    torch.maximum(_inf_norm(Hx * invD), _inf_norm(Aty * invD)), _inf_norm(gs * invD)
                )
                converged = (r_prim <= eps_abs + eps_rel * n_prim) & (r_dual <= eps_abs + eps_rel * n_dual)
                newly = ~done & converged
                status = torch.where(newly, torch.full_like(status, int(SOLVED)), status)
                iters = torch.where(newly, torch.full_like(iters, k), iters)
                done = done | newly
            if adapt:
                ratio = (r_prim / (n_prim + 1e-30)) / (r_dual / (n_dual + 1e-30) + 1e-30)
                factor = ratio.clamp(1e-12, 1e12).sqrt().unsqueeze(-1)
                change = ((factor > 5.0) | (factor < 0.2)) & (~done).unsqueeze(-1)
                rho_b = torch.where(change, (rho_b * factor).clamp(_RHO_MIN, _RHO_MAX), rho_b)
                rv = rho_vec(rho_b)
                W = _admm_operator(Hs, Cs, rv, sigma)

            # x-update in residual form: K (xt - x) = -(Hx + g + C^T y) + C^T rho (z - Cx)
            r = -(Hx + gs) - _mv(Cst, y + rv * (Cx - z))
            w = _mv(W, r)
            xt = x + w[:, :n]
            zt = Cx + w[:, n:]
            xn = alpha * xt + (1.0 - alpha) * x
            zr = alpha * zt + (1.0 - alpha) * z
            zn = torch.minimum(torch.maximum(zr + y / rv, ls), us)
            yn = y + rv * (zr - zn)

            if check:
                # primal infeasibility certificate: C^T dy = 0 and u^T dy+ + l^T dy- < 0
                dy = yn - y
                dy = torch.where(u_inf, dy.clamp(max=0.0), dy)
                dy = torch.where(l_inf, dy.clamp(min=0.0), dy)
                ndy = _inf_norm(E * dy)
                supp = (us_fin * dy.clamp(min=0.0) + ls_fin * dy.clamp(max=0.0)).sum(dim=-1)
                p_inf = (
                    (ndy > 1e-30)
                    & (_inf_norm(invD * _mv(Cst, dy)) <= eps_prim_inf * ndy)
                    & (supp <= -eps_prim_inf * ndy)
                )
                # dual infeasibility certificate: H dx = 0, g^T dx < 0 and C dx in the recession cone
                dx = xn - x
                ndx = _inf_norm(D * dx)
                hcdx = _mv(HC, dx)
                Adx = hcdx[:, n:] * invE
                thr = (eps_dual_inf * ndx).unsqueeze(-1)
                in_cone = torch.where(u_inf, Adx >= -thr, torch.where(l_inf, Adx <= thr, Adx.abs() <= thr))
                d_inf = (
                    (ndx > 1e-30)
                    & (_inf_norm(invD * hcdx[:, :n]) * inv_c1 <= eps_dual_inf * ndx)
                    & ((gs * dx).sum(dim=-1) * inv_c1 <= -eps_dual_inf * ndx)
                    & (in_cone | free).all(dim=-1)
                )
                new_pinf = ~done & p_inf
                new_dinf = ~done & ~p_inf & d_inf
                status = torch.where(new_pinf, torch.full_like(status, int(PRIMAL_INFEASIBLE)), status)
                status = torch.where(new_dinf, torch.full_like(status, int(DUAL_INFEASIBLE)), status)
                iters = torch.where(new_pinf | new_dinf, torch.full_like(iters, k + 1), iters)

            run_c = (~done).unsqueeze(-1)
            x = torch.where(run_c, xn, x)
            z = torch.where(run_c, zn, z)
            y = torch.where(run_c, yn, y)
            if check:
                done = done | new_pinf | new_dinf

    else:
        raise ValueError(f"unknown method {method!r} (expected 'ipm' or 'admm')")

    # ---- unscale the ADMM answer ----
    x_best = D * x
    y_best = E * y * inv_c
    feasible_run = ~(invalid | crossed | non_convex) & (status != int(PRIMAL_INFEASIBLE)) & (
        status != int(DUAL_INFEASIBLE)
    )
    best_res = kkt_residual(H, g, C, l, u, x_best, y_best)

    if polish and polish_passes > 0:
        pdt = torch.float64 if polish_float64 else dtype
        Cx_s = z  # first guess from the ADMM z, then from the polished iterate
        y_s = y
        for _ in range(polish_passes):
            active, bound = _guess_active(y_s, Cx_s, ls, us, eq)
            xp_s, yp_s = _polish_solve(
                Hs.to(pdt), gs.to(pdt), Cs.to(pdt), bound.to(pdt), active, polish_delta, polish_refine_iters
            )
            xp_s, yp_s = xp_s.to(dtype), yp_s.to(dtype)
            xp = D * xp_s
            yp = E * yp_s * inv_c
            res = kkt_residual(H, g, C, l, u, xp, yp)
            ok = torch.isfinite(xp).all(dim=-1) & torch.isfinite(yp).all(dim=-1) & torch.isfinite(res)
            better = ok & feasible_run & (res < best_res)
            x_best = torch.where(better.unsqueeze(-1), xp, x_best)
            y_best = torch.where(better.unsqueeze(-1), yp, y_best)
            best_res = torch.where(better, res, best_res)
            Cx_s = torch.where(ok.unsqueeze(-1), _mv(Cs, torch.nan_to_num(xp_s)), Cx_s)
            y_s = torch.where(ok.unsqueeze(-1), torch.nan_to_num(yp_s), y_s)

    # ---- final status from the returned point ----
    # SOLVED if ADMM met its test or the returned point meets the same tolerances on all three parts.
    stat, prim, comp = kkt_residual_parts(H, g, C, l, u, x_best, y_best)
    Cx = _mv(C, x_best)
    n_prim = _inf_norm(torch.where(free, torch.zeros_like(Cx), Cx))
    n_dual = torch.maximum(
        torch.maximum(_inf_norm(_mv(H, x_best)), _inf_norm(_mv(C.transpose(-1, -2), y_best))), _inf_norm(g)
    )
    tol_p = eps_abs + eps_rel * n_prim
    tol_d = eps_abs + eps_rel * n_dual
    meets = (prim <= tol_p) & (stat <= tol_d) & (comp <= torch.maximum(tol_p, tol_d))
    meets = meets | (status == int(SOLVED))
    status = torch.where(feasible_run & meets, torch.full_like(status, int(SOLVED)), status)
    status = torch.where(feasible_run & ~meets, torch.full_like(status, int(MAX_ITER)), status)

    zero_x = (invalid | non_convex).unsqueeze(-1)
    x_out = torch.where(zero_x, torch.zeros_like(x_best), torch.nan_to_num(x_best, 0.0, 0.0, 0.0))
    y_out = torch.where(zero_x, torch.zeros_like(y_best), torch.nan_to_num(y_best, 0.0, 0.0, 0.0))
    stat, prim, _ = kkt_residual_parts(H, g, C, l, u, x_out, y_out)
    if m_user == 0:
        y_out = y_out[:, :0]
    return QPResult(
        x=x_out, status=status, iterations=iters, primal_residual=prim, dual_residual=stat, y=y_out
    )
