"""Batched torch solver of the transition problem (report eq. 5/6) for thousands of cases at once.

Same problem as `locojump.reference.transition`, solved without an NLP: for a fixed t_f the problem is
a QP in the normalised coefficients d (F = sum_k d_k tau^k), and its value J(t_f) is minimised by a
grid scan over t_f followed by golden-section refinement, all batched.

For a fixed t_f the terminal conditions A d = b(t_f) are met exactly by d = d0 + N y, where d0 is the
least-cost solution (closed form) and N an H-orthonormal basis of the null space of A. Because d0 is
H-orthogonal to that null space, the cost splits as t_f (J0 + ||y||^2): the QP left is the Euclidean
projection of the origin onto the polytope {y : C y <= r} of the path constraints (height band and
F_z >= 0 at the check points, z axis only), whose matrix C does not depend on t_f or on the case.
y = 0 whenever d0 already meets the path constraints (the usual case); the others go to a small
batched Mehrotra interior point. The terminal states are therefore met to rounding error whatever the
QP accuracy. An empty polytope for every t_f in the bounds makes a case infeasible.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
import torch
from torch import Tensor

from locojump.assets.go2_description import GRAVITY
from locojump.reference.transition import (
    STATE_DIM,
    TransitionConfig,
    check_taus,
    force_rows,
    gram_matrix,
    height_rows,
    terminal_map,
)

_INV_PHI = (math.sqrt(5.0) - 1.0) / 2.0


@dataclass
class BatchedTransitionSolution:
    """B transitions; rows with feasible=False carry coeffs 0, t_f NaN and cost +inf."""

    coeffs: Tensor    # [B, K+1, 2] raw coefficients (x, z) of F(t) = sum_k coeffs[:, k] t^k, t in seconds
    t_f: Tensor       # [B]
    cost: Tensor      # [B] int_0^{t_f} ||F||^2 dt
    feasible: Tensor  # [B] bool
    s0: Tensor        # [B, 4]
    s_d: Tensor       # [B, 4]

    def sample(self, t: Tensor) -> tuple[Tensor, Tensor, Tensor]:
        """(p, v, a), each [B, T, 2], at times t [B, T] (clamped to [0, t_f]); a = F - g e_z."""
        t = torch.minimum(t.clamp(min=0.0), self.t_f[:, None]).to(self.coeffs.dtype)
        k = torch.arange(self.coeffs.shape[1], dtype=t.dtype, device=t.device)
        g = torch.tensor([0.0, GRAVITY], dtype=t.dtype, device=t.device)
        tk = t[..., None] ** k                                              # [B, T, K+1]
        f = torch.einsum("btk,bka->bta", tk, self.coeffs)
        tt = t[..., None]
        v = self.s0[:, None, 2:] - g * tt + torch.einsum("btk,bka->bta", tk * tt / (k + 1), self.coeffs)
        p = (self.s0[:, None, :2] + self.s0[:, None, 2:] * tt - 0.5 * g * tt**2
             + torch.einsum("btk,bka->bta", tk * tt**2 / ((k + 1) * (k + 2)), self.coeffs))
        return p, v, f - g


@dataclass(frozen=True)
class _Operators:
    """The case-independent matrices of the problem, on one device/dtype."""

    M: Tensor        # [K+1, 2] least-cost map: d0 = M b
    W: Tensor        # [2, 2]   J0 per axis = t_f b^T W b
    N: Tensor        # [K+1, n] H-orthonormal null-space basis of A
    tau_in: Tensor   # [n_in] interior check points (height constraints)
    phi_in: Tensor   # [n_in, K+1] height rows at the interior points
    psi: Tensor      # [n_check, K+1] force rows at all check points
    C: Tensor        # [2 n_in + n_check, n] constraint matrix in y


@lru_cache(maxsize=16)
def _operators(degree: int, n_check: int, device: str, dtype: torch.dtype) -> _Operators:
    """Built in float64 numpy once per structure: all of it is tiny."""
    H, A = gram_matrix(degree), terminal_map(degree)
    Hinv_At = np.linalg.solve(H, A.T)
    W = np.linalg.inv(A @ Hinv_At)
    M = Hinv_At @ W
    _, _, vt = np.linalg.svd(A)
    N0 = vt[2:].T                                           # [K+1, K-1] null space of A
    if N0.shape[1]:
        L = np.linalg.cholesky(N0.T @ H @ N0)
        N = np.linalg.solve(L, N0.T).T                      # N^T H N = I
    else:
        N = N0
    taus = check_taus(n_check)
    tau_in = taus[1:-1]
    phi_in, psi = height_rows(tau_in, degree), force_rows(taus, degree)
    C = np.concatenate([phi_in @ N, -phi_in @ N, -psi @ N])

    def as_t(x: np.ndarray) -> Tensor:
        return torch.as_tensor(np.ascontiguousarray(x), dtype=dtype, device=device)

    return _Operators(*(as_t(x) for x in (M, W, N, tau_in, phi_in, psi, C)))


def _terminal_rhs(s0: Tensor, s_d: Tensor, t_f: Tensor) -> Tensor:
    """b [P, 2 axes, 2 rows (v, p)], the torch twin of `transition.terminal_rhs`."""
    t = t_f[:, None]
    g = torch.tensor([0.0, GRAVITY], dtype=s0.dtype, device=s0.device)
    b_v = (s_d[:, 2:] - s0[:, 2:]) / t + g
    b_p = (s_d[:, :2] - s0[:, :2] - s0[:, 2:] * t) / t**2 + 0.5 * g
    return torch.stack([b_v, b_p], dim=-1)


def _max_step(x: Tensor, dx: Tensor) -> Tensor:
    """Largest alpha in (0, 1] with x + alpha dx >= 0 (x > 0), per row."""
    ratio = torch.where(dx < 0, -x / dx, torch.full_like(x, math.inf))
    return ratio.amin(-1).clamp(max=1.0)


def project_onto_polytope(
    C: Tensor, r: Tensor, max_iter: int = 60, tol: float = 1e-12
) -> tuple[Tensor, Tensor]:
    """argmin ||y||^2 s.t. C y <= r for each row of r [P, m] (C [m, n] shared); returns (y [P, n], ok [P]).

    A Mehrotra predictor-corrector interior point with a common primal/dual step: n is tiny (degree - 1)
    so each Newton step is an n x n Cholesky. Infeasible-start, so ok=False (no convergence, or a
    non-finite iterate) is how an empty polytope shows up.
    """
    P, m = r.shape
    n = C.shape[1]
    scale = 1.0 + r.abs().amax(-1)
    y = r.new_zeros(P, n)
    s = r.abs().clamp(min=1.0)
    lam = torch.ones_like(r)
    eye = torch.eye(n, dtype=r.dtype, device=r.device)
    done = torch.zeros(P, dtype=torch.bool, device=r.device)
    live = torch.arange(P, device=r.device)       # rows still iterating: the others are left alone
    c_sc = 1.0 + float(C.abs().max()) if m else 1.0
    for _ in range(max_iter):
        yl, sl, ll, rl, sc = y[live], s[live], lam[live], r[live], scale[live]
        rp = yl @ C.T + sl - rl
        rd = yl + ll @ C
        mu = (sl * ll).mean(-1)
        lam_sc = 1.0 + ll.abs().amax(-1)          # rd cannot drop below rounding of lam @ C
        conv = ((rp.abs().amax(-1) <= tol * sc) & (rd.abs().amax(-1) <= 1e3 * tol * lam_sc * c_sc)
                & (mu <= 1e-4 * tol * sc * lam_sc))
        done[live[conv]] = True
        keep = ~conv
        if not bool(keep.any()):
            break
        live, yl, sl, ll, rl, rp, rd, mu = (x[keep] for x in (live, yl, sl, ll, rl, rp, rd, mu))
        w = ll / sl
        L, info = torch.linalg.cholesky_ex(eye + (C.T * w[:, None, :]) @ C)

        def newton(rc: Tensor, w: Tensor = w, L: Tensor = L, rp: Tensor = rp, rd: Tensor = rd,
                   sl: Tensor = sl, ll: Tensor = ll):
            rhs = -rd - (w * (rp - rc / ll)) @ C
            dy = torch.cholesky_solve(rhs[..., None], L)[..., 0]
            dlam = w * (dy @ C.T + rp - rc / ll)
            return dy, (-rc - sl * dlam) / ll, dlam

        dy_a, ds_a, dl_a = newton(sl * ll)
        a_aff = torch.minimum(_max_step(sl, ds_a), _max_step(ll, dl_a))[:, None]
        mu_aff = ((sl + a_aff * ds_a) * (ll + a_aff * dl_a)).mean(-1)
        sigma = (mu_aff / mu).clamp(0.0, 1.0) ** 3
        dy, ds, dl = newton(sl * ll + ds_a * dl_a - (sigma * mu)[:, None])
        alpha = (0.99 * torch.minimum(_max_step(sl, ds), _max_step(ll, dl)))[:, None]
        y_n, s_n, l_n = yl + alpha * dy, sl + alpha * ds, ll + alpha * dl
        finite = ((info == 0) & torch.isfinite(y_n).all(-1) & torch.isfinite(s_n).all(-1)
                  & torch.isfinite(l_n).all(-1))
        live = live[finite]                       # a non-finite step ends that row as failed
        y[live], s[live], lam[live] = y_n[finite], s_n[finite], l_n[finite]
    viol = (y @ C.T - r).amax(-1) if m else r.new_zeros(P)
    return y, done & (viol <= 1e-9 * scale)


def _free_solution(ops: _Operators, s0: Tensor, s_d: Tensor, t_f: Tensor, cfg: TransitionConfig):
    """(J0 [P], d0 [P, K+1, 2], r [P, m]) at fixed t_f [P]: the least-cost profile meeting the boundary
    states, its cost, and the right-hand side of the path constraints C y <= r around it."""
    b = _terminal_rhs(s0, s_d, t_f)                                    # [P, 2, 2]
    d0 = torch.einsum("kr,par->pka", ops.M, b)                         # [P, K+1, 2]
    j0 = t_f * torch.einsum("par,rq,paq->p", b, ops.W, b)
    t = t_f[:, None]
    z_free = s0[:, 1:2] + s0[:, 3:4] * t * ops.tau_in - 0.5 * GRAVITY * (t * ops.tau_in) ** 2
    z_d0 = d0[:, :, 1] @ ops.phi_in.T
    r = torch.cat([(cfg.z_max - z_free) / t**2 - z_d0,
                   (z_free - cfg.z_min) / t**2 + z_d0,
                   d0[:, :, 1] @ ops.psi.T], dim=-1)
    return j0, d0, r


def _evaluate(ops: _Operators, s0: Tensor, s_d: Tensor, t_f: Tensor, cfg: TransitionConfig,
              bound: Tensor | None = None):
    """(cost [P], d [P, K+1, 2], ok [P]) of the QP at fixed t_f [P]; cost = +inf where it is infeasible.

    Rows whose free cost J0 (a lower bound of the QP value) is already >= `bound` are not worth a QP:
    they get +inf too, which is only right for an argmin against that bound.
    """
    j0, d0, r = _free_solution(ops, s0, s_d, t_f, cfg)
    n = ops.C.shape[1]
    y = r.new_zeros(r.shape[0], n)
    ok = torch.ones(r.shape[0], dtype=torch.bool, device=r.device)
    need = (r < 0).any(-1)
    if bound is not None:
        pruned = need & (j0 >= bound)
        ok = ok & ~pruned
        need = need & ~pruned
    if bool(need.any()):
        idx = need.nonzero().squeeze(1)
        if n:
            y_i, ok_i = project_onto_polytope(ops.C, r[idx])
            y[idx] = y_i
            ok[idx] = ok_i
        else:  # degree 1: no freedom left, the least-cost profile is the only one
            ok[idx] = False
    d = d0.clone()
    d[:, :, 1] = d0[:, :, 1] + y @ ops.N.T
    cost = torch.where(ok, j0 + t_f * (y * y).sum(-1), torch.full_like(j0, math.inf))
    return cost, d, ok


def _cost_at(ops: _Operators, s0: Tensor, s_d: Tensor, t_f: Tensor, cfg: TransitionConfig,
             bound: Tensor | None = None) -> Tensor:
    return _evaluate(ops, s0, s_d, t_f, cfg, bound)[0]


def _scan(ops: _Operators, s0: Tensor, s_d: Tensor, grid: Tensor, cfg: TransitionConfig) -> Tensor:
    """QP values [B, G] on the t_f grid, +inf where infeasible or provably not the grid minimum.

    A first cheap pass finds, per case, the best grid value attained by a free profile that already
    meets the path constraints; the QP is then solved only where the free cost beats it.
    """
    B = s0.shape[0]
    bound = torch.full((B,), math.inf, dtype=s0.dtype, device=s0.device)
    for t in grid:
        j0, _, r = _free_solution(ops, s0, s_d, t.expand(B), cfg)
        bound = torch.where((r >= 0).all(-1), torch.minimum(bound, j0), bound)
    return torch.stack([_cost_at(ops, s0, s_d, t.expand(B), cfg, bound) for t in grid], dim=1)


def _validate(s0: Tensor, s_d: Tensor) -> None:
    for name, s in (("s0", s0), ("s_d", s_d)):
        if not isinstance(s, Tensor) or s.ndim != 2 or s.shape[1] != STATE_DIM:
            raise ValueError(f"{name} must be a tensor of shape [B, 4] = [p_x, p_z, v_x, v_z], got "
                             f"{tuple(s.shape) if isinstance(s, Tensor) else type(s).__name__}")
        if not bool(torch.isfinite(s).all()):
            raise ValueError(f"{name} has non-finite entries in rows "
                             f"{(~torch.isfinite(s).all(-1)).nonzero().squeeze(1).tolist()[:10]}")
    if s0.shape != s_d.shape or s0.device != s_d.device:
        raise ValueError(f"s0 and s_d must share shape and device, got {tuple(s0.shape)} on {s0.device} "
                         f"and {tuple(s_d.shape)} on {s_d.device}")


def solve_transitions_batched(
    s0: Tensor, s_d: Tensor, cfg: TransitionConfig | None = None, dtype: torch.dtype = torch.float64
) -> BatchedTransitionSolution:
    """Solve B transition problems at once on the inputs' device: a geometric t_f grid scan, then
    golden-section refinement inside the bracket of the best grid point (J(t_f) is smooth where the
    active set does not change, and the refinement never returns worse than the grid)."""
    cfg = cfg or TransitionConfig()
    _validate(s0, s_d)
    s0, s_d = s0.to(dtype), s_d.to(dtype)
    device = s0.device
    ops = _operators(cfg.degree, cfg.n_check, str(device), dtype)
    in_band = ((s0[:, 1] >= cfg.z_min) & (s0[:, 1] <= cfg.z_max)
               & (s_d[:, 1] >= cfg.z_min) & (s_d[:, 1] <= cfg.z_max))

    grid = torch.as_tensor(np.geomspace(cfg.t_f_min, cfg.t_f_max, cfg.n_scan), dtype=dtype, device=device)
    scan = _scan(ops, s0, s_d, grid, cfg)
    scan = torch.where(in_band[:, None], scan, torch.full_like(scan, math.inf))
    best = scan.argmin(1)
    t_best, j_best = grid[best], scan.gather(1, best[:, None])[:, 0]
    lo = grid[(best - 1).clamp(min=0)]
    hi = grid[(best + 1).clamp(max=cfg.n_scan - 1)]

    # cases with no feasible grid point are not refined: bound -inf skips every QP they would need
    skip = torch.where(torch.isfinite(j_best), math.inf, -math.inf).to(dtype)
    width = float((grid[2:] - grid[:-2]).max())
    c, e = hi - _INV_PHI * (hi - lo), lo + _INV_PHI * (hi - lo)
    jc, je = _cost_at(ops, s0, s_d, c, cfg, skip), _cost_at(ops, s0, s_d, e, cfg, skip)
    for _ in range(max(1, math.ceil(math.log(cfg.refine_tol / width) / math.log(_INV_PHI)))):
        left = jc < je                       # the minimum lies in [lo, e]
        hi = torch.where(left, e, hi)
        lo = torch.where(left, lo, c)
        keep = torch.where(left, c, e)       # the surviving probe, with its value
        j_keep = torch.where(left, jc, je)
        new = torch.where(left, hi - _INV_PHI * (hi - lo), lo + _INV_PHI * (hi - lo))
        j_new = _cost_at(ops, s0, s_d, new, cfg, skip)
        c, jc = torch.where(left, new, keep), torch.where(left, j_new, j_keep)
        e, je = torch.where(left, keep, new), torch.where(left, j_keep, j_new)
    t_ref = torch.where(jc < je, c, e)
    j_ref = torch.minimum(jc, je)
    t_f = torch.where(j_ref < j_best, t_ref, t_best)

    cost, d, ok = _evaluate(ops, s0, s_d, t_f, cfg)
    feasible = ok & in_band & torch.isfinite(cost)
    k = torch.arange(cfg.degree + 1, dtype=dtype, device=device)
    coeffs = d / t_f[:, None, None] ** k[None, :, None]
    zero = torch.zeros_like(coeffs)
    return BatchedTransitionSolution(
        coeffs=torch.where(feasible[:, None, None], coeffs, zero),
        t_f=torch.where(feasible, t_f, torch.full_like(t_f, math.nan)),
        cost=torch.where(feasible, cost, torch.full_like(cost, math.inf)),
        feasible=feasible,
        s0=s0,
        s_d=s_d,
    )
