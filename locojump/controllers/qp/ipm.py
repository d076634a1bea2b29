"""Mehrotra predictor-corrector primal-dual interior point on a scaled batch of QPs, fixed iteration count.

Each finite bound of an inequality row gets a slack and a multiplier (u - Cx = s_u, Cx - l = s_l); equality
rows are handled by a primal-dual regularisation (C_e dx - delta dy_e = -r_e), whose fixed point satisfies
C_e x = b exactly, and H gets a proximal term reg_primal I in the Newton matrix, so the one n x n Cholesky
per iteration is well defined for singular H.

Why an interior point: the stance QP's Hessian has curvatures spread over ~1e6 (the small ``reg`` term
alone acts on the 6-dimensional null space of the wrench map), on which first-order methods (OSQP's ADMM,
tried first) need 250-1700 iterations to find the active set, while these Newton steps converge in 10-20
whatever the conditioning. Why a float64 finish for float32 input: a float32 interior point stalls near
mu ~ 1e-6, before weakly active rows are told apart.
"""

from __future__ import annotations

from typing import NamedTuple

import torch
from torch import Tensor

from locojump.controllers.qp.linalg import cholesky_solve, inf_norm, mv
from locojump.controllers.qp.scaling import ScaledQP


class IPMState(NamedTuple):
    """An interior iterate in scaled variables (also used for a Newton direction, field by field)."""

    x: Tensor
    """[B,n] primal."""
    s_u: Tensor
    """[B,m] slack of the upper bounds (1 where a row has none)."""
    s_l: Tensor
    """[B,m] slack of the lower bounds (1 where a row has none)."""
    lam_u: Tensor
    """[B,m] multiplier of the upper bounds (0 where a row has none)."""
    lam_l: Tensor
    """[B,m] multiplier of the lower bounds (0 where a row has none)."""
    y_e: Tensor
    """[B,m] multiplier of the equality rows (0 elsewhere)."""


class IPMSettings(NamedTuple):
    """Iteration count, tolerances and regularisations of one interior point run."""

    max_iter: int
    eps_abs: float
    eps_rel: float
    delta_eq: float
    """Primal-dual regularisation of the equality rows."""
    reg_primal: float
    """Proximal term on H in the Newton matrix."""
    tau: float
    """Fraction to the boundary."""


class IPMResult(NamedTuple):
    """Best iterate of a run, in scaled variables."""

    x: Tensor
    """[B,n]"""
    y: Tensor
    """[B,m] multipliers in the sign convention of :class:`~locojump.controllers.qp.status.QPResult`."""
    converged: Tensor
    """[B] bool, met the tolerances."""
    iterations: Tensor
    """[B] int64, iterations until converged (max_iter if never)."""
    state: IPMState
    """The best iterate, to continue from."""


class _Rows(NamedTuple):
    """Which bounds each row has, fixed for a run: masks, their 0/1 floats and the finite bounds."""

    has_u: Tensor
    has_l: Tensor
    eq: Tensor
    fu: Tensor
    fl: Tensor
    fe: Tensor
    us_f: Tensor
    """Upper bounds, 0 where infinite."""
    ls_f: Tensor
    """Lower bounds, 0 where infinite."""


class _Residuals(NamedTuple):
    """Products, dual (stationarity) and primal residuals of an iterate."""

    Hx: Tensor
    Cx: Tensor
    Aty: Tensor
    """C^T y."""
    r_d: Tensor
    r_pu: Tensor
    r_pl: Tensor
    r_e: Tensor


class _Inverses(NamedTuple):
    """1 / D [B,n], 1 / E [B,m] and 1 / c [B] of the scaling, to measure residuals in unscaled units."""

    invD: Tensor
    invE: Tensor
    inv_c: Tensor


class _Linearisation(NamedTuple):
    """The Newton system at one iterate, shared by its predictor and its corrector."""

    L: Tensor
    """Cholesky factor of Hs + reg_primal I + Cs^T diag(sig_u + sig_l + fe / delta_eq) Cs."""
    sig_u: Tensor
    sig_l: Tensor
    res: _Residuals
    state: IPMState


def _rows(qp: ScaledQP, eq: Tensor) -> _Rows:
    dt = qp.gs.dtype
    has_u = torch.isfinite(qp.us) & ~eq
    has_l = torch.isfinite(qp.ls) & ~eq
    us_f = torch.where(torch.isfinite(qp.us), qp.us, torch.zeros_like(qp.us))
    ls_f = torch.where(torch.isfinite(qp.ls), qp.ls, torch.zeros_like(qp.ls))
    return _Rows(has_u, has_l, eq, has_u.to(dt), has_l.to(dt), eq.to(dt), us_f, ls_f)


def _initial_state(qp: ScaledQP, rows: _Rows, x0: Tensor) -> IPMState:
    """x0 with slacks of at least 1 and unit multipliers, so that the first iterate is well inside."""
    one = torch.ones_like(qp.us)
    Cx = mv(qp.Cs, x0)
    s_u = torch.where(rows.has_u, (rows.us_f - Cx).clamp(min=1.0), one)
    s_l = torch.where(rows.has_l, (Cx - rows.ls_f).clamp(min=1.0), one)
    return IPMState(x0, s_u, s_l, rows.fu.clone(), rows.fl.clone(), torch.zeros_like(qp.us))


def _direction(qp: ScaledQP, rows: _Rows, lin: _Linearisation, delta_eq: float, r_cu: Tensor,
               r_cl: Tensor) -> IPMState:
    """One Newton direction for complementarity right-hand sides r_cu, r_cl.

    Slacks and multipliers are eliminated, leaving (H + C^T diag(d) C) dx = rhs with the Cholesky factor L
    of that matrix, shared by the predictor and the corrector.
    """
    Cst = qp.Cs.transpose(-1, -2)
    fu, fl, fe = rows.fu, rows.fl, rows.fe
    r_d, r_pu, r_pl, r_e = lin.res.r_d, lin.res.r_pu, lin.res.r_pl, lin.res.r_e
    st = lin.state
    w = fu * (-r_cu / st.s_u + lin.sig_u * r_pu) + fl * (r_cl / st.s_l + lin.sig_l * r_pl) + fe * r_e / delta_eq
    rhs = -r_d - mv(Cst, w)
    dx = cholesky_solve(lin.L, rhs)
    Cdx = mv(qp.Cs, dx)
    ds_u = fu * (-r_pu - Cdx)
    dl_u = fu * (-r_cu - st.lam_u * ds_u) / st.s_u
    ds_l = fl * (r_pl + Cdx)
    dl_l = fl * (-r_cl - st.lam_l * ds_l) / st.s_l
    dy_e = fe * (Cdx + r_e) / delta_eq
    return IPMState(dx, ds_u, ds_l, dl_u, dl_l, dy_e)


def _step_to_boundary(v: Tensor, dv: Tensor, mask: Tensor) -> Tensor:
    """Largest a in (0, 1] with v + a dv >= 0 on the masked entries, [B]."""
    neg = mask & (dv < 0)
    ratio = torch.where(neg, -v / torch.where(neg, dv, -torch.ones_like(dv)), torch.ones_like(v))
    return ratio.amin(dim=-1).clamp(max=1.0)


def _max_steps(rows: _Rows, st: IPMState, d: IPMState) -> tuple[Tensor, Tensor]:
    """Largest primal and dual step lengths [B] that keep slacks and multipliers non-negative."""
    a_p = torch.minimum(_step_to_boundary(st.s_u, d.s_u, rows.has_u), _step_to_boundary(st.s_l, d.s_l, rows.has_l))
    a_d = torch.minimum(_step_to_boundary(st.lam_u, d.lam_u, rows.has_u),
                        _step_to_boundary(st.lam_l, d.lam_l, rows.has_l))
    return a_p, a_d


def _mehrotra_step(qp: ScaledQP, rows: _Rows, lin: _Linearisation, mu: Tensor, n_comp: Tensor, done: Tensor,
                   cfg: IPMSettings) -> IPMState:
    """The next iterate: affine predictor, centring by Mehrotra's rule, corrector with the second-order term."""
    st = lin.state
    fu, fl, fe = rows.fu, rows.fl, rows.fe
    s_u, s_l, lam_u, lam_l = st.s_u, st.s_l, st.lam_u, st.lam_l
    aff = _direction(qp, rows, lin, cfg.delta_eq, s_u * lam_u, s_l * lam_l)
    a = torch.minimum(*_max_steps(rows, st, aff)).unsqueeze(-1)
    mu_aff = (
        fu * (s_u + a * aff.s_u) * (lam_u + a * aff.lam_u) + fl * (s_l + a * aff.s_l) * (lam_l + a * aff.lam_l)
    ).sum(dim=-1) / n_comp
    sigma_c = (mu_aff / mu.clamp(min=1e-300)).clamp(0.0, 1.0) ** 3
    smu = (sigma_c * mu).unsqueeze(-1)
    d = _direction(qp, rows, lin, cfg.delta_eq, s_u * lam_u + aff.s_u * aff.lam_u - smu,
                   s_l * lam_l + aff.s_l * aff.lam_l - smu)
    a = (cfg.tau * torch.minimum(*_max_steps(rows, st, d))).clamp(max=1.0)
    a = torch.where(done, torch.zeros_like(a), a)
    step_ok = torch.isfinite(d.x).all(dim=-1) & torch.isfinite(d.lam_u).all(dim=-1)
    step_ok = step_ok & torch.isfinite(d.lam_l).all(dim=-1)
    a = torch.where(step_ok, a, torch.zeros_like(a)).unsqueeze(-1)
    one = torch.ones_like(s_u)
    return IPMState(
        x=st.x + a * torch.nan_to_num(d.x),
        s_u=torch.where(rows.has_u, s_u + a * torch.nan_to_num(d.s_u), one),
        s_l=torch.where(rows.has_l, s_l + a * torch.nan_to_num(d.s_l), one),
        lam_u=fu * (lam_u + a * torch.nan_to_num(d.lam_u)),
        lam_l=fl * (lam_l + a * torch.nan_to_num(d.lam_l)),
        y_e=fe * (st.y_e + a * torch.nan_to_num(d.y_e)),
    )


def _termination(qp: ScaledQP, inv: _Inverses, rows: _Rows, st: IPMState, res: _Residuals,
                 cfg: IPMSettings) -> tuple[Tensor, Tensor]:
    """(meets the tolerances [B], merit [B]) on the unscaled problem: stationarity, feasibility and
    complementarity, the merit being the largest of the three."""
    invD, invE, inv_c = inv
    Hx, Cx, Aty = res.Hx, res.Cx, res.Aty
    r_dual = inf_norm(res.r_d * invD) * inv_c
    n_dual = inv_c * torch.maximum(
        torch.maximum(inf_norm(Hx * invD), inf_norm(Aty * invD)), inf_norm(qp.gs * invD)
    )
    prim = torch.maximum(inf_norm(res.r_pu * invE), inf_norm(res.r_pl * invE))
    prim = torch.maximum(prim, inf_norm(res.r_e * invE))
    n_prim = inf_norm(torch.where(rows.has_u | rows.has_l | rows.eq, Cx * invE, torch.zeros_like(Cx)))
    # complementarity as in kkt_residual: min(multiplier, slack) per bound, unscaled
    lam_scale = qp.E * inv_c.unsqueeze(-1)
    gap_u = rows.fu * torch.minimum(st.lam_u * lam_scale, st.s_u * invE)
    gap = torch.maximum(gap_u, rows.fl * torch.minimum(st.lam_l * lam_scale, st.s_l * invE)).amax(dim=-1)
    ok = (r_dual <= cfg.eps_abs + cfg.eps_rel * n_dual) & (prim <= cfg.eps_abs + cfg.eps_rel * n_prim)
    ok = ok & (gap <= cfg.eps_abs + cfg.eps_rel * torch.maximum(n_dual, n_prim))
    return ok, torch.maximum(torch.maximum(r_dual, prim), gap)


def _run_ipm(qp: ScaledQP, eq: Tensor, done: Tensor, x0: Tensor, cfg: IPMSettings,
             init: IPMState | None = None) -> IPMResult:
    """``cfg.max_iter`` interior point iterations from x0 (or from the interior iterate ``init``).

    Elements in ``done`` are frozen from the start; an element that meets the tolerances on the unscaled
    problem is frozen from then on (masked early exit, no host sync). The best iterate by the largest of the
    three unscaled residuals is returned, since in float32 late Newton steps can be spoiled by cancellation.
    """
    B, n = qp.gs.shape
    dt = qp.gs.dtype
    Hs, gs, Cs = qp.Hs, qp.gs, qp.Cs
    Cst = Cs.transpose(-1, -2)
    rows = _rows(qp, eq)
    fu, fl, fe = rows.fu, rows.fl, rows.fe
    n_comp = (fu + fl).sum(dim=-1).clamp(min=1.0)
    eye = torch.eye(n, dtype=dt, device=gs.device)
    inv = _Inverses(1.0 / qp.D, 1.0 / qp.E, (1.0 / qp.c).squeeze(-1))

    st = _initial_state(qp, rows, x0) if init is None else IPMState(*(t.to(dt) for t in init))
    iters = torch.full((B,), cfg.max_iter, dtype=torch.int64, device=gs.device)
    converged = torch.zeros_like(done)
    done = done.clone()
    best_x = st.x
    best_y = torch.zeros_like(qp.us)
    best_state = st
    best_merit = torch.full((B,), float("inf"), dtype=dt, device=gs.device)

    for k in range(cfg.max_iter + 1):
        x, s_u, s_l, lam_u, lam_l, y_e = st
        Cx = mv(Cs, x)
        Hx = mv(Hs, x)
        y = lam_u - lam_l + fe * y_e
        Aty = mv(Cst, y)
        res = _Residuals(
            Hx=Hx,
            Cx=Cx,
            Aty=Aty,
            r_d=Hx + gs + Aty,
            r_pu=fu * (Cx + s_u - rows.us_f),
            r_pl=fl * (Cx - s_l - rows.ls_f),
            r_e=fe * (Cx - rows.us_f),
        )
        mu = (fu * s_u * lam_u + fl * s_l * lam_l).sum(dim=-1) / n_comp

        ok, merit = _termination(qp, inv, rows, st, res, cfg)
        newly = ok & ~done
        converged = converged | newly
        better = (merit < best_merit) & ~done
        b1 = better.unsqueeze(-1)
        best_merit = torch.where(better, merit, best_merit)
        best_x = torch.where(b1, x, best_x)
        best_y = torch.where(b1, y, best_y)
        best_state = IPMState(*(torch.where(b1, v, bv) for v, bv in zip(st, best_state, strict=True)))
        iters = torch.where(newly, torch.full_like(iters, k), iters)
        done = done | newly
        if k == cfg.max_iter:
            break

        sig_u = fu * lam_u / s_u
        sig_l = fl * lam_l / s_l
        dvec = sig_u + sig_l + fe / cfg.delta_eq
        M = Hs + cfg.reg_primal * eye + Cst @ (dvec.unsqueeze(-1) * Cs)
        L, _ = torch.linalg.cholesky_ex(M)
        st = _mehrotra_step(qp, rows, _Linearisation(L, sig_u, sig_l, res, st), mu, n_comp, done, cfg)
    return IPMResult(best_x, best_y, converged, iters, best_state)


def interior_point(qp: ScaledQP, eq: Tensor, done: Tensor, x0: Tensor, cfg: IPMSettings,
                   float64_iters: int) -> IPMResult:
    """:func:`_run_ipm` in the dtype of ``qp``; a float32 run is finished by ``float64_iters`` float64 Newton
    steps from its best iterate (0 disables them). The returned x, y have the dtype of ``qp``."""
    res = _run_ipm(qp, eq, done, x0, cfg)
    if qp.gs.dtype == torch.float64 or float64_iters <= 0:
        return res
    d64 = torch.float64
    fine = IPMSettings(float64_iters, 1e-10, 1e-10, 1e-9, 1e-10, cfg.tau)
    res64 = _run_ipm(qp.to(d64), eq, done, x0.to(d64), fine, init=res.state)
    dtype = qp.gs.dtype
    return IPMResult(res64.x.to(dtype), res64.y.to(dtype), res.converged | res64.converged,
                     res.iterations + res64.iterations, res64.state)
