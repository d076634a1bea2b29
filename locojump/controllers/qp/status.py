"""Per-element outcome of a QP solve: input screening, infeasibility certificates, KKT residuals, final status.

Everything is decided per batch element by masks (no host sync), so a bad element never stops the others.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum
from typing import NamedTuple

import torch
from torch import Tensor

from locojump.controllers.qp.linalg import inf_norm, mv
from locojump.controllers.qp.scaling import ScaledQP


class QPStatus(IntEnum):
    """Per-element outcome of :func:`~locojump.controllers.qp_solver.solve_qp` (int64 in ``QPResult.status``)."""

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
    """[B] int64, interior point iterations until the element met its termination test (all of them if
    never; 0 for an element rejected before the iterations)."""
    primal_residual: Tensor
    """[B] ||Cx - clip(Cx, l, u)||_inf of the returned x."""
    dual_residual: Tensor
    """[B] ||Hx + g + C^T y||_inf of the returned (x, y)."""
    y: Tensor
    """[B, m] constraint multipliers (zero for inactive rows after polishing)."""


class QPData(NamedTuple):
    """A batch of problems ``min 1/2 x^T H x + g^T x  s.t.  l <= Cx <= u``."""

    H: Tensor
    """[B,n,n]"""
    g: Tensor
    """[B,n]"""
    C: Tensor
    """[B,m,n]"""
    l: Tensor
    """[B,m]"""
    u: Tensor
    """[B,m]"""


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
    Cx = mv(C, x)
    stat = inf_norm(mv(H, x) + g + mv(C.transpose(-1, -2), y))
    prim = inf_norm(Cx - torch.minimum(torch.maximum(Cx, l), u))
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


def screen_input(problem: QPData) -> tuple[QPData, Tensor, Tensor]:
    """(problem made harmless, invalid [B], crossed [B]): H symmetrised; an element with non-finite data
    or impossible bounds (invalid), or with some l > u (crossed), gets free rows (and, if invalid, zero
    data), so that the iterations stay finite on it while the others are solved."""
    H, g, C, l, u = problem
    B = g.shape[0]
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
    return QPData(H, g, C, l, u), invalid, crossed


def non_convex(Hs: Tensor) -> Tensor:
    """[B] H not positive semidefinite, by a Cholesky of Hs + tol I (Hs is equilibrated, so ||Hs|| ~ 1)."""
    n = Hs.shape[-1]
    tol = 10.0 * torch.finfo(Hs.dtype).eps ** 0.5
    eye = torch.eye(n, dtype=Hs.dtype, device=Hs.device)
    _, info = torch.linalg.cholesky_ex(Hs + tol * (1.0 + Hs.abs().amax(dim=(-2, -1), keepdim=True)) * eye)
    return info != 0


def initial_status(invalid: Tensor, crossed: Tensor, nonconvex: Tensor) -> Tensor:
    """[B] int64: MAX_ITER for the elements to solve, else why an element is rejected."""
    status = torch.full(invalid.shape, int(QPStatus.MAX_ITER), dtype=torch.int64, device=invalid.device)
    status = torch.where(invalid, torch.full_like(status, int(QPStatus.INVALID_INPUT)), status)
    status = torch.where(crossed, torch.full_like(status, int(QPStatus.PRIMAL_INFEASIBLE)), status)
    return torch.where(nonconvex, torch.full_like(status, int(QPStatus.NON_CONVEX)), status)


def certificate_status(qp: ScaledQP, xs: Tensor, ys: Tensor, free: Tensor, unsettled: Tensor, status: Tensor,
                       eps_prim_inf: float, eps_dual_inf: float) -> Tensor:
    """``status`` with PRIMAL_INFEASIBLE or DUAL_INFEASIBLE where the scaled iterate (xs, ys) of an
    unsettled element (neither converged nor rejected) certifies it: a diverging iterate runs off along
    its certificate.

    Primal (Farkas): C^T y = 0 and u^T y+ + l^T y- < 0. Dual (unbounded): a direction d with Hd = 0,
    g^T d < 0 and Cd in the recession cone of [l, u].
    """
    us, ls, E, D = qp.us, qp.ls, qp.E, qp.D
    invD, invE, inv_c1 = 1.0 / D, 1.0 / E, (1.0 / qp.c).squeeze(-1)
    u_inf, l_inf = torch.isinf(us), torch.isinf(ls)
    us_fin = torch.where(u_inf, torch.zeros_like(us), us)
    ls_fin = torch.where(l_inf, torch.zeros_like(ls), ls)
    yn = torch.where(u_inf, ys.clamp(max=0.0), ys)
    yn = torch.where(l_inf, yn.clamp(min=0.0), yn)
    ny = inf_norm(E * yn)
    supp = (us_fin * yn.clamp(min=0.0) + ls_fin * yn.clamp(max=0.0)).sum(dim=-1)
    p_inf = (ny > 1e-30) & (inf_norm(invD * mv(qp.Cs.transpose(-1, -2), yn)) <= eps_prim_inf * ny)
    p_inf = p_inf & (supp <= -eps_prim_inf * ny)
    p_inf = p_inf & unsettled
    status = torch.where(p_inf, torch.full_like(status, int(QPStatus.PRIMAL_INFEASIBLE)), status)
    nx = inf_norm(D * xs)
    Cd = mv(qp.Cs, xs) * invE
    thr = (eps_dual_inf * nx).unsqueeze(-1)
    in_cone = torch.where(u_inf, Cd >= -thr, torch.where(l_inf, Cd <= thr, Cd.abs() <= thr)) | free
    d_inf = (
        (nx > 1e-30)
        & (inf_norm(invD * mv(qp.Hs, xs)) * inv_c1 <= eps_dual_inf * nx)
        & ((qp.gs * xs).sum(dim=-1) * inv_c1 <= -eps_dual_inf * nx)
        & in_cone.all(dim=-1)
        & unsettled
        & ~p_inf
    )
    return torch.where(d_inf, torch.full_like(status, int(QPStatus.DUAL_INFEASIBLE)), status)


def final_status(problem: QPData, x: Tensor, y: Tensor, free: Tensor, solvable: Tensor, status: Tensor,
                 eps_abs: float, eps_rel: float) -> Tensor:
    """``status`` of the solvable elements set from the returned point: SOLVED if the iterations met their
    test or (x, y) meets the same tolerances on all three KKT parts, else MAX_ITER."""
    H, g, C, l, u = problem
    stat, prim, comp = kkt_residual_parts(H, g, C, l, u, x, y)
    Cx = mv(C, x)
    n_prim = inf_norm(torch.where(free, torch.zeros_like(Cx), Cx))
    n_dual = torch.maximum(torch.maximum(inf_norm(mv(H, x)), inf_norm(mv(C.transpose(-1, -2), y))), inf_norm(g))
    tol_p = eps_abs + eps_rel * n_prim
    tol_d = eps_abs + eps_rel * n_dual
    meets = (prim <= tol_p) & (stat <= tol_d) & (comp <= torch.maximum(tol_p, tol_d))
    meets = meets | (status == int(QPStatus.SOLVED))
    status = torch.where(solvable & meets, torch.full_like(status, int(QPStatus.SOLVED)), status)
    return torch.where(solvable & ~meets, torch.full_like(status, int(QPStatus.MAX_ITER)), status)
