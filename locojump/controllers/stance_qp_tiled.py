"""The stance-force QP of :mod:`~locojump.controllers.stance_qp_kernel` solved by one block of threads per
environment (Warp tiles), instead of one thread.

Why: one thread per environment is latency-bound. A cold solve is a long serial chain (~340 µs alone on an
H100), and at 16384 envs only ~4 warps share an SM, each thread with ~6 KB of local memory, so the batch
takes ~6 ms (benchmarks/RESULTS.md). Here the rows of one environment are spread over the lanes of a
block, the sums over rows are block reductions, and the 12 x 12 Newton system is factored by the block
together (``wp.tile_cholesky``, cuSolverDx on CUDA, which needs >= 32 threads). The per-row state lives in
global scratch arrays, each row owned by one lane; the 12-vectors in shared tiles.

The problem is exactly that of :func:`~locojump.controllers.stance_qp_kernel.solve_stance_qp` (same
scaling, rows, unit normals and multiplier convention), so the two give the same optimum: forces in units
of m g, the objective divided by its largest curvature, one-sided rows with unit normals

    stance leg:  4 friction rows, f_z <= f_max, -f_z <= -f_min, and optionally the joint-torque rows
                 min(lower, 0) <= M_i f_i <= max(upper, 0), each with a finite bound;
    swing leg:   f_i = 0 (its variables keep an identity row in the Newton matrix, their step is 0).

Algorithm: Mehrotra predictor-corrector interior point from solve_stance_qp's start, with its
augmented-Lagrangian polish once loosely converged (the equality QP of a guessed active set, accepted only
as a KKT point: stationary, feasible, its rows met, multipliers >= 0; a rejected guess changes one row, the
most negative multiplier's dropped, else the most violated added, up to _POLISH_PASSES guesses an attempt,
_POLISH_ATTEMPTS attempts). It stops there, when stationarity, primal feasibility and complementarity are
all below ``params.tol``, at ``params.max_iter`` (MAX_ITER), or on a Farkas certificate of one leg's rows
(PRIMAL_INFEASIBLE: lam >= 0 with sum lam_j a_j ~ 0 and sum lam_j beta_j < 0). No warm start: every solve
is cold, and a block has no other environment's branches to wait for. tests/test_stance_qp_kernel.py holds
it to the fused kernel's tests (proxsuite to 1e-4 relative, KKT of the float32 output <= 1e-4, the torch
solver, infeasible legs, the instances where the interior point cycles).

Layout of one block: lane ``lane`` of ``block_dim`` owns the row kinds ``lane, lane + block_dim, ...`` of
every leg (on CUDA one kind of each leg, lanes 12.. hold no row; on the CPU Warp runs a tiled block as
one lane, which then owns all 48 rows, so the CPU runs this very kernel). Every reduction is a
``wp.tile`` of per-lane partial sums reduced over the block; the reduced values are read by every lane,
which then takes the same decisions, so that all reach each cooperative tile call. Entry-wise work on the
12-vectors is shared out over the lanes (lane-strided, the same trip count for every lane).

Status values are those of :class:`~locojump.controllers.qp_solver.QPStatus`, as in stance_qp_kernel
(SOLVED, MAX_ITER, PRIMAL_INFEASIBLE, INVALID_INPUT); forces are always finite, swing legs exactly 0.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import torch
import warp as wp

from locojump.controllers.stance_qp_kernel import (
    NUM_DUALS,
    StanceQPBatch,
    StanceQPParams,
    check_int_or_none,
    env_inputs_valid,
    leg_curvature,
    mat43f,
    mehrotra_sigma,
)
from locojump.warp_streams import current_warp_stream

__all__ = ["TILED_BLOCK_DIM", "TiledStanceQP", "tiled_qp_kernel", "tiled_stance_qp_kernel"]

_KINDS = wp.constant(12)
"""Row kinds of one stance leg, as in stance_qp_kernel: 0-3 friction (x up, x low, y up, y low), 4 f_z <= f_max,
5 -f_z <= -f_min, 6-8 torque upper, 9-11 torque lower (joint 0, 1, 2)."""
_ROWS = 48
"""Row slots of one environment: 4 legs x 12 kinds (slot 12 leg + kind), a slot unused where its row is absent."""
_PER_LEG = 14
"""Sums per leg of the first reduction: Newton block (6, packed lower), predictor rhs part (3), C^T lam (3),
sum lam beta and sum lam (the Farkas test)."""

_TAU_STEP = wp.constant(wp.float64(0.995))
"""Fraction to the boundary of the interior point step (as stance_qp_kernel)."""
_S0 = wp.constant(wp.float64(1.0))
"""Smallest initial slack (units of m g); multipliers start at 1 (as stance_qp_kernel)."""
_TORQUE_ROW_MIN = wp.constant(wp.float64(1e-9))
"""A torque-map row shorter than this is no constraint (as stance_qp_kernel)."""
_CERT_TOL = wp.constant(wp.float64(1e-6))
"""Relative size of |sum_j lam_j a_j| and -sum_j lam_j beta_j in a leg's Farkas certificate."""
_FARKAS_FROM = wp.constant(6)
"""Iteration from which a primal infeasible iterate is tested for a Farkas certificate."""
_FARKAS_PRIM = wp.constant(wp.float64(1e-4))
"""The certificate is tested only while the primal residual exceeds this (relative): a feasible problem's
iterate is primal feasible to far better by then."""

_RHO = wp.constant(wp.float64(1e3))
"""Penalty of the augmented-Lagrangian polish (as solve_stance_qp's)."""
_POLISH_ITERS = wp.constant(4)
"""Augmented-Lagrangian iterations of a polish attempt (one factorisation)."""
_POLISH_ATTEMPTS = wp.constant(4)
"""Polish attempts, each on a guess that differs from the previous one's."""
_POLISH_PASSES = wp.constant(8)
"""Guesses of one attempt: the interior point's, then each with one row changed (see the polish)."""
_POLISH_LATE = wp.constant(12)
"""Iteration from which the polish is tried without the complementarity test (see solve_stance_qp's)."""
_NEG_FLOOR = wp.constant(wp.float64(1e-13))
"""Smallest tolerance on a negative polish multiplier."""

_SOLVED = wp.constant(1)
_MAX_ITER = wp.constant(2)
_PRIMAL_INFEASIBLE = wp.constant(3)
_INVALID_INPUT = wp.constant(6)

vec2d = wp.types.vector(length=2, dtype=wp.float64)
vec6d = wp.types.vector(length=6, dtype=wp.float64)
vec14d = wp.types.vector(length=_PER_LEG, dtype=wp.float64)
vec32f = wp.types.vector(length=NUM_DUALS, dtype=wp.float32)

TILED_BLOCK_DIM = 32
"""CUDA threads per environment: one warp. Why: the block's Cholesky (cuSolverDx, through wp.tile_cholesky)
needs at least 32 threads, and more are slower (H200, f7d094f, 16 384 random cold QPs: 9.3 / 15.4 / 24.8 ms
with 32 / 64 / 128 threads per env; benchmarks/stance_qp.py --tiled --tiled-block-dims)."""


@wp.func
def _normal_and_bound(kind: int, c1: wp.float64, c2: wp.float64, fmin: float, fmax: float, invF: wp.float64,
                      trow: wp.vec3d, lo: float, up: float, use_torque: int):
    """Unit normal, bound and presence (1/0) of row `kind` of a stance leg (as solve_stance_qp's rows). trow:
    the leg's torque-map row of this kind's joint, lo / up: that joint's torque bounds (widened to contain 0)."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    n = wp.vec3d()
    b = zero
    present = wp.int32(0)
    if kind == 0:
        n = wp.vec3d(c1, zero, -c2)
        present = 1
    elif kind == 1:
        n = wp.vec3d(-c1, zero, -c2)
        present = 1
    elif kind == 2:
        n = wp.vec3d(zero, c1, -c2)
        present = 1
    elif kind == 3:
        n = wp.vec3d(zero, -c1, -c2)
        present = 1
    elif kind == 4:
        if wp.isfinite(fmax):
            n = wp.vec3d(zero, zero, one)
            b = wp.float64(fmax) * invF
            present = 1
    elif kind == 5:
        if wp.isfinite(fmin):
            n = wp.vec3d(zero, zero, -one)
            b = -wp.float64(fmin) * invF
            present = 1
    elif use_torque != 0:
        nrm = wp.length(trow)
        if nrm > _TORQUE_ROW_MIN:
            if kind < 9:
                bound = wp.max(up, 0.0)
                if wp.isfinite(bound):
                    n = trow / nrm
                    b = wp.float64(bound) * invF / nrm
                    present = 1
            else:
                bound = wp.min(lo, 0.0)
                if wp.isfinite(bound):
                    n = -trow / nrm
                    b = -wp.float64(bound) * invF / nrm
                    present = 1
    return n, b, present


@wp.func
def _step_limit(v: wp.float64, dv: wp.float64, alpha: wp.float64) -> wp.float64:
    """min(alpha, largest a with v + a dv >= 0)."""
    if v + alpha * dv < wp.float64(0.0):
        return -v / dv
    return alpha


@wp.func
def _corrector_step(a: wp.vec3d, s: wp.float64, lam: wp.float64, rp: wp.float64, dx: wp.vec3d, dx_aff: wp.vec3d,
                    smu: wp.float64):
    """The corrector's slack and multiplier steps of one row: ds = -r_p - a^T dx and, from
    s dlam + lam ds = -s lam + sigma mu - ds_aff dlam_aff, dlam (the predictor's steps from dx_aff)."""
    ds_aff = -rp - wp.dot(a, dx_aff)
    dl_aff = -lam - (lam / s) * ds_aff
    ds = -rp - wp.dot(a, dx)
    return ds, (smu - ds_aff * dl_aff - lam * ds) / s - lam


@wp.func_native(snippet="WP_TILE_SYNC();")
def _sync():
    """Barrier of the block (CUDA __syncthreads; nothing on the CPU, where a block is one lane)."""
    ...


@wp.func
def _t3(t: Any, i0: int) -> wp.vec3d:
    """Entries i0 .. i0 + 2 of a tile of float64 as a vector."""
    return wp.vec3d(wp.tile_extract(t, i0), wp.tile_extract(t, i0 + 1), wp.tile_extract(t, i0 + 2))


@wp.func
def _foot(foot_pos_rel: wp.array2d(dtype=wp.vec3), b: int, leg: int) -> wp.vec3d:
    """r_leg, foot minus COM, read again where needed rather than held in registers by every lane."""
    return wp.vec3d(foot_pos_rel[b, leg])


@wp.func
def _wrench_error(x_t: Any, stance: wp.vec4i, foot_pos_rel: wp.array2d(dtype=wp.vec3), b: int, wl_q: wp.vec3d,
                  wa_q: wp.vec3d, bl: wp.vec3d, ba: wp.vec3d):
    """2 kappa Q (A x - b), force and moment parts (swing legs' x are 0 and add nothing)."""
    fsum = wp.vec3d()
    tsum = wp.vec3d()
    for leg in range(4):
        if stance[leg] != 0:
            xl = _t3(x_t, 3 * leg)
            fsum = fsum + xl
            tsum = tsum + wp.cross(_foot(foot_pos_rel, b, leg), xl)
    return wp.cw_mul(wl_q, fsum - bl), wp.cw_mul(wa_q, tsum - ba)


@wp.func
def _gradient_entry(e: int, x_t: Any, el: wp.vec3d, ea: wp.vec3d, foot_pos_rel: wp.array2d(dtype=wp.vec3),
                    b: int, kreg: wp.float64) -> wp.float64:
    """Entry e of the scaled gradient 2 kappa (A^T Q (A x - b) + reg x) of a stance leg's variable."""
    leg = e // 3
    c = e - 3 * leg
    g = el + wp.cross(ea, _foot(foot_pos_rel, b, leg))  # S_leg^T ea = ea x r_leg
    return g[c] + kreg * wp.tile_extract(x_t, e)


@wp.func
def _hessian_entry(i: int, j: int, stance: wp.vec4i, foot_pos_rel: wp.array2d(dtype=wp.vec3), b: int,
                   wl_q: wp.vec3d, wa_q: wp.vec3d, kreg: wp.float64) -> wp.float64:
    """Entry (i, j) of the scaled Hessian 2 kappa (A^T Q A + reg I): block (p, q) = 2 kappa (Q_lin +
    S_p^T Q_ang S_q + reg I [p = q]), S_p = skew(r_p); identity rows and columns for swing legs."""
    p = i // 3
    q = j // 3
    ca = i - 3 * p
    cb = j - 3 * q
    if stance[p] == 0 or stance[q] == 0:
        if i == j:
            return wp.float64(1.0)
        return wp.float64(0.0)
    sp = wp.skew(_foot(foot_pos_rel, b, p))
    sq = wp.skew(_foot(foot_pos_rel, b, q))
    h = wp.float64(0.0)
    for k in range(3):
        h = h + sp[k, ca] * wa_q[k] * sq[k, cb]
    if ca == cb:
        h = h + wl_q[ca]
        if p == q:
            h = h + kreg
    return h


@wp.func
def _newton_block_index(e: int) -> int:
    """Flat index in the 12 x 12 tile of entry e (0 .. 35) of the block diagonal: leg e // 9, (ca, cb)."""
    p = e // 9
    ca = (e - 9 * p) // 3
    cb = e - 9 * p - 3 * ca
    return (3 * p + ca) * 12 + 3 * p + cb


@wp.func
def _packed(ca: int, cb: int) -> int:
    """Index of (ca, cb) in a packed symmetric 3 x 3 (xx, yx, yy, zx, zy, zz)."""
    i = wp.max(ca, cb)
    j = wp.min(ca, cb)
    return i * (i + 1) // 2 + j


@wp.func
def _lane_entry(k: int, lane: int, lanes: int, n: int):
    """Entry k lanes + lane of n shared out over the lanes (the k-th of each lane's), clamped to 0 where it
    is past the end, and whether it is one: every lane runs the same count of k, so all reach each
    cooperative tile call inside the loop."""
    e = k * lanes + lane
    ok = e < n
    return wp.where(ok, e, 0), ok


@wp.func
def _scatter_newton_blocks(dblk: Any, sums: Any, stride: int, lane: int, lanes: int):
    """Write the 4 legs' packed symmetric 3 x 3 blocks, at sums[stride leg ..], onto the block diagonal of the
    12 x 12 tile dblk (flat), the lanes sharing the 36 entries."""
    for k in range((36 + lanes - 1) // lanes):
        ec, ok = _lane_entry(k, lane, lanes, 36)
        p = ec // 9
        ca = (ec - 9 * p) // 3
        cb = ec - 9 * p - 3 * ca
        wp.tile_scatter_masked(dblk, _newton_block_index(ec), wp.tile_extract(sums, stride * p + _packed(ca, cb)),
                               ok)


@wp.func
def _is_in(bits: wp.int64, slot: int) -> bool:
    return (bits & (wp.int64(1) << wp.int64(slot))) != wp.int64(0)


# grid_stride=False: launch_tiled starts one block per env, so the grid-stride loop is never taken, and without it
# ptxas (sm_90) keeps a 696 B stack per lane instead of 1 944 B (spills 332 / 812 B instead of 1 820 / 3 524 B)
@wp.kernel(enable_backward=False, grid_stride=False)
def tiled_stance_qp_kernel(
    params: StanceQPParams,
    foot_pos_rel: wp.array2d(dtype=wp.vec3),
    contact: wp.array2d(dtype=wp.bool),
    desired_acc: wp.array2d(dtype=wp.float32),
    inertia_world: wp.array(dtype=wp.mat33),
    use_torque_rows: wp.int32,
    torque_blocks: wp.array2d(dtype=wp.mat33),
    torque_lower: wp.array2d(dtype=wp.float32),
    torque_upper: wp.array2d(dtype=wp.float32),
    # per-row scratch [B, 48], slot 12 leg + kind (each written and read by the lane that owns it)
    row_normal: wp.array2d(dtype=wp.vec3d),
    row_bound: wp.array2d(dtype=wp.float64),
    row_present: wp.array2d(dtype=wp.int32),
    row_s: wp.array2d(dtype=wp.float64),
    row_lam: wp.array2d(dtype=wp.float64),
    row_y: wp.array2d(dtype=wp.float64),
    # outputs
    forces: wp.array2d(dtype=wp.vec3),
    status: wp.array(dtype=wp.int64),
    iterations: wp.array(dtype=wp.int32),
    duals: wp.array2d(dtype=wp.float32),
):
    """Block b solves environment b (launch with ``wp.launch_tiled(dim=[B], block_dim=...)``). Inputs and
    outputs as stance_qp_kernel's (forces [B,4] vec3, status [B], iterations [B], duals [B,32]).

    Why the 12-vectors (x, the steps, the right-hand sides) live in shared tiles and the feet are read again
    from foot_pos_rel where needed: held in every lane's registers, with the scaling constants, they took all
    255 registers and spilled ~2-4 KB per thread (ptxas, sm_90); a lane reads the entries it uses, and the
    entry-wise work (gradient, right-hand side, update) is shared out over the lanes. A lane writes a shared
    entry only after a barrier that every read of it precedes (the block's reductions, or _sync)."""
    b, lane = wp.tid()
    lanes = wp.block_dim()
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    two = wp.float64(2.0)
    n_legs = wp.int32(4)  # a run-time bound: the leg loops stay loops (smaller code, fewer live registers)
    n_vec = (12 + lanes - 1) // lanes  # entries of a 12-vector per lane (lane-strided, the same count for all)

    # ---- validation (every lane reads the same data, so all take the same branch) ----
    w = params.weights
    valid = env_inputs_valid(params, b, foot_pos_rel, desired_acc, inertia_world, use_torque_rows, torque_blocks,
                             torque_lower, torque_upper)
    acc = wp.vec3(desired_acc[b, 0], desired_acc[b, 1], desired_acc[b, 2])
    acc_ang = wp.vec3(desired_acc[b, 3], desired_acc[b, 4], desired_acc[b, 5])
    inertia = inertia_world[b]
    stance = wp.vec4i()
    n_st = wp.int32(0)
    for leg in range(4):
        if contact[b, leg]:
            stance[leg] = 1
            n_st += 1
    fmin = params.f_min
    fmax = params.f_max
    failed = wp.int32(0)  # a status to return at once, with zero forces (none: 0)
    if not valid:
        failed = _INVALID_INPUT
    else:
        for leg in range(4):
            if stance[leg] != 0 and fmin[leg] > fmax[leg]:
                failed = _PRIMAL_INFEASIBLE
    if failed != 0:
        if lane == 0:
            for leg in range(4):
                forces[b, leg] = wp.vec3()
            for i in range(NUM_DUALS):
                duals[b, i] = 0.0
            status[b] = wp.int64(failed)
            iterations[b] = 0
        return

    # ---- scaling, as solve_stance_qp: forces in units of F = m g, objective with unit largest curvature ----
    m = wp.float64(params.mass)
    g = wp.float64(params.gravity)
    F = m * wp.max(g, one)
    invF = one / F
    bl = (m * invF) * (wp.vec3d(acc) + wp.vec3d(zero, zero, g))
    ba = invF * (wp.mat33d(inertia) @ wp.vec3d(acc_ang))
    ql = wp.vec3d(wp.float64(w[0]), wp.float64(w[1]), wp.float64(w[2]))
    qa = wp.vec3d(wp.float64(w[3]), wp.float64(w[4]), wp.float64(w[5]))
    reg = wp.float64(params.reg)
    hdiag = zero
    for leg in range(4):
        if stance[leg] != 0:
            pr = _foot(foot_pos_rel, b, leg)
            hdiag = wp.max(hdiag, leg_curvature(pr, ql, qa, reg))
    kappa = one
    if hdiag > zero:
        kappa = one / hdiag
    k2 = two * kappa
    wl_q = k2 * ql
    wa_q = k2 * qa
    kreg = k2 * reg
    inv_kF = one / (kappa * F)
    muv = wp.float64(params.mu)
    c1 = one / wp.sqrt(one + muv * muv)
    c2 = muv * c1

    x_t = wp.tile_zeros(shape=12, dtype=wp.float64, storage="shared")  # the iterate, scaled forces

    # ---- flight: nothing to solve; the swing legs' rows f = 0 carry minus the gradient at 0 ----
    if n_st == 0:
        if lane == 0:
            el, ea = _wrench_error(x_t, stance, foot_pos_rel, b, wl_q, wa_q, bl, ba)
            for leg in range(4):
                forces[b, leg] = wp.vec3()
                grad = inv_kF * (el + wp.cross(ea, _foot(foot_pos_rel, b, leg)))
                for k in range(5):
                    duals[b, 5 * leg + k] = 0.0
                duals[b, 5 * leg + 0] = wp.float32(-grad[0])
                duals[b, 5 * leg + 2] = wp.float32(-grad[1])
                duals[b, 5 * leg + 4] = wp.float32(-grad[2])
            for i in range(20, NUM_DUALS):
                duals[b, i] = 0.0
            status[b] = wp.int64(_SOLVED)
            iterations[b] = 0
        return

    # ---- initial point: the stance legs share the weight ----
    for k in range(n_vec):
        ec, ok = _lane_entry(k, lane, lanes, 12)
        leg = ec // 3
        z0 = zero
        if stance[leg] != 0 and ec - 3 * leg == 2:
            z0 = wp.max(bl[2], zero) / wp.float64(n_st)
            if wp.isfinite(fmax[leg]):
                z0 = wp.min(z0, wp.float64(fmax[leg]) * invF)
            if wp.isfinite(fmin[leg]):
                z0 = wp.max(z0, wp.float64(fmin[leg]) * invF)
        wp.tile_scatter_masked(x_t, ec, z0, ok)

    # ---- the rows this lane owns: normal, bound, start slack (>= _S0) and multiplier (1) ----
    rows_here = zero
    for leg in range(n_legs):
        xl = _t3(x_t, 3 * leg)
        for kind in range(lane, _KINDS, lanes):
            slot = _KINDS * leg + kind
            present = wp.int32(0)
            if stance[leg] != 0:
                c = wp.int32(0)
                if kind >= 9:
                    c = kind - 9
                elif kind >= 6:
                    c = kind - 6
                trow = wp.vec3d()
                lo = wp.float32(0.0)
                up = wp.float32(0.0)
                if use_torque_rows != 0:
                    trow = wp.vec3d(torque_blocks[b, leg][c])
                    lo = torque_lower[b, 3 * leg + c]
                    up = torque_upper[b, 3 * leg + c]
                n, bound, present = _normal_and_bound(kind, c1, c2, fmin[leg], fmax[leg], invF, trow, lo,
                                                           up, use_torque_rows)
                row_normal[b, slot] = n
                row_bound[b, slot] = bound
                if present != 0:
                    row_s[b, slot] = wp.max(bound - wp.dot(n, xl), _S0)
                    row_lam[b, slot] = one
                    rows_here = rows_here + one
            row_present[b, slot] = present
    n_rows = wp.tile_extract(wp.tile_sum(wp.tile(rows_here)), 0)
    inv_rows = one / wp.max(n_rows, one)

    # ---- the Hessian (fixed for this solve) and the block-diagonal part of the Newton matrix, 12 x 12 ----
    hess = wp.tile_zeros(shape=144, dtype=wp.float64, storage="shared")
    for k in range((144 + lanes - 1) // lanes):
        ec, ok = _lane_entry(k, lane, lanes, 144)
        wp.tile_scatter_masked(hess, ec, _hessian_entry(ec // 12, ec - 12 * (ec // 12), stance, foot_pos_rel, b,
                                                         wl_q, wa_q, kreg), ok)
    dblk = wp.tile_zeros(shape=144, dtype=wp.float64, storage="shared")
    rhs_t = wp.tile_zeros(shape=12, dtype=wp.float64, storage="shared")
    # the polish's own: iterate, right-hand side, sums (penalty blocks 6 per leg, then A^T-sums 3 per leg), so
    # that a rejected attempt leaves the interior point's iteration as it was
    xp_t = wp.tile_zeros(shape=12, dtype=wp.float64, storage="shared")
    prhs_t = wp.tile_zeros(shape=12, dtype=wp.float64, storage="shared")
    psums = wp.tile_zeros(shape=36, dtype=wp.float64, storage="shared")
    sums = wp.tile_zeros(shape=56, dtype=wp.float64, storage="shared")  # per-leg sums (4 x _PER_LEG)
    sums2 = wp.tile_zeros(shape=24, dtype=wp.float64, storage="shared")

    tol = wp.float64(params.tol)
    polish_tol = wp.max(wp.float64(params.polish_tol), tol)
    tol_neg = wp.max(tol * kreg, _NEG_FLOOR)
    converged = wp.int32(0)
    infeasible = wp.int32(0)
    iters = wp.int32(0)
    attempts = wp.int32(0)
    last_guess = wp.int64(0)
    for it in range(params.max_iter + 1):
        iters = it
        # ---- reduction 1: residuals, the Newton blocks sum_j w_j a_j a_j^T, the predictor's rhs part
        # sum_j a_j lam_j (r_p - s) / s, C^T lam and the Farkas sums, per leg; max |r_p| and max min(s, lam) ----
        mu_part = zero
        worst = vec2d()
        for leg in range(n_legs):
            xl = _t3(x_t, 3 * leg)
            blk = wp.vec3d()  # diagonal of the block
            off = wp.vec3d()  # (yx, zx, zy)
            vp = wp.vec3d()
            ctl = wp.vec3d()
            lb = zero
            lsum = zero
            for kind in range(lane, _KINDS, lanes):
                slot = _KINDS * leg + kind
                if row_present[b, slot] != 0:
                    a = row_normal[b, slot]
                    sk = row_s[b, slot]
                    lk = row_lam[b, slot]
                    rpk = wp.dot(a, xl) + sk - row_bound[b, slot]
                    worst[0] = wp.max(worst[0], wp.abs(rpk))
                    worst[1] = wp.max(worst[1], wp.min(sk, lk))
                    mu_part = mu_part + sk * lk
                    wk = lk / sk
                    blk = blk + wk * wp.cw_mul(a, a)
                    off = off + wk * wp.vec3d(a[1] * a[0], a[2] * a[0], a[2] * a[1])
                    vp = vp + (wk * (rpk - sk)) * a
                    ctl = ctl + lk * a
                    lb = lb + lk * row_bound[b, slot]
                    lsum = lsum + lk
            leg_part = vec14d(blk[0], off[0], blk[1], off[1], off[2], blk[2], vp[0], vp[1], vp[2], ctl[0], ctl[1],
                              ctl[2], lb, lsum)
            wp.tile_assign(sums, wp.tile_sum(wp.tile(leg_part), axis=1), offset=(_PER_LEG * leg,))
        mu_sum = wp.tile_extract(wp.tile_sum(wp.tile(mu_part)), 0)
        worsts = wp.tile_reduce(wp.max, wp.tile(worst), axis=1)
        prim = wp.tile_extract(worsts, 0)
        comp = wp.tile_extract(worsts, 1)

        # ---- stationarity r_d = grad + C^T lam and the predictor's right-hand side, entry by entry over the
        # lanes (rhs_t); the norms of r_d, grad, C^T lam and x (max over the block) ----
        el, ea = _wrench_error(x_t, stance, foot_pos_rel, b, wl_q, wa_q, bl, ba)
        norms = wp.vec4d()
        for k in range(n_vec):
            ec, ok = _lane_entry(k, lane, lanes, 12)
            leg = ec // 3
            c = ec - 3 * leg
            val = zero
            if ok and stance[leg] != 0:
                gl = _gradient_entry(ec, x_t, el, ea, foot_pos_rel, b, kreg)
                ctl_e = wp.tile_extract(sums, _PER_LEG * leg + 9 + c)
                rdl = gl + ctl_e
                val = -rdl - wp.tile_extract(sums, _PER_LEG * leg + 6 + c)
                norms[0] = wp.max(norms[0], wp.abs(rdl))
                norms[1] = wp.max(norms[1], wp.abs(gl))
                norms[2] = wp.max(norms[2], wp.abs(ctl_e))
                norms[3] = wp.max(norms[3], wp.abs(wp.tile_extract(x_t, ec)))
            wp.tile_scatter_masked(rhs_t, ec, val, ok)
        norms_t = wp.tile_reduce(wp.max, wp.tile(norms), axis=1)
        n_rd = wp.tile_extract(norms_t, 0)
        d_scale = one + wp.max(wp.tile_extract(norms_t, 1), wp.tile_extract(norms_t, 2))
        p_scale = one + wp.tile_extract(norms_t, 3)
        cert = wp.int32(0)
        for leg in range(n_legs):
            if stance[leg] != 0:
                base = _PER_LEG * leg
                lsum = wp.tile_extract(sums, base + 13)
                lb = wp.tile_extract(sums, base + 12)
                ctl = _t3(sums, base + 9)
                nct = wp.max(wp.abs(ctl[0]), wp.max(wp.abs(ctl[1]), wp.abs(ctl[2])))
                if lsum > zero and nct <= _CERT_TOL * lsum and lb < -_CERT_TOL * lsum:
                    cert = 1
        if n_rd <= tol * d_scale and prim <= tol * p_scale and comp <= tol:
            converged = 1
            break
        if it >= _FARKAS_FROM and prim > _FARKAS_PRIM * p_scale and cert != 0:
            infeasible = 1
            break
        if it == params.max_iter:
            break
        mu = mu_sum * inv_rows

        # ---- polish, once the interior point is loosely converged (as solve_stance_qp's): the equality QP of
        # a guessed active set by an augmented Lagrangian ----
        # Why: the reg-only curvature (~1e-5 scaled) of A's null space turns a stationarity residual of tol
        # into a force error of ~1e-4 relative, and the interior point's Newton matrix degrades before it gets
        # much further; the equality QP of the right active set has the exact answer. An attempt starts from
        # the interior point's guess (lam > s) and, while the answer is rejected, changes it one row at a time.
        loose = n_rd <= polish_tol * d_scale and prim <= polish_tol * p_scale
        if attempts < _POLISH_ATTEMPTS and loose and (comp <= polish_tol or it >= _POLISH_LATE):
            bits = wp.int64(0)
            for leg in range(n_legs):
                for kind in range(lane, _KINDS, lanes):
                    slot = _KINDS * leg + kind
                    if row_present[b, slot] != 0:
                        if row_lam[b, slot] > row_s[b, slot]:
                            bits = bits | (wp.int64(1) << wp.int64(slot))
            guess = wp.tile_extract(wp.tile_sum(wp.tile(bits)), 0)  # disjoint bits: the sum is the union
            if attempts == 0 or guess != last_guess:
                attempts += 1
                last_guess = guess
                wp.tile_assign(xp_t, x_t, offset=(0,))
                # (a run-time bound: Warp unrolls a loop over a constant range, and a break in it would leave
                # the enclosing interior point loop)
                for _pass in range(wp.int32(_POLISH_PASSES)):
                    # the penalty blocks sum_{j in guess} rho a_j a_j^T; multipliers from the interior point's
                    for leg in range(n_legs):
                        blk = wp.vec3d()
                        off = wp.vec3d()
                        for kind in range(lane, _KINDS, lanes):
                            slot = _KINDS * leg + kind
                            y = zero
                            if _is_in(guess, slot):
                                a = row_normal[b, slot]
                                blk = blk + _RHO * wp.cw_mul(a, a)
                                off = off + _RHO * wp.vec3d(a[1] * a[0], a[2] * a[0], a[2] * a[1])
                                y = row_lam[b, slot]
                            if row_present[b, slot] != 0:
                                row_y[b, slot] = y
                        leg_blk = vec6d(blk[0], off[0], blk[1], off[1], off[2], blk[2])
                        wp.tile_assign(psums, wp.tile_sum(wp.tile(leg_blk), axis=1), offset=(6 * leg,))
                    _scatter_newton_blocks(dblk, psums, 6, lane, lanes)
                    pchol = wp.tile_cholesky(wp.tile_reshape(wp.tile_map(wp.add, hess, dblk), shape=(12, 12)))
                    for _t in range(wp.int32(_POLISH_ITERS)):
                        # one exact Newton step on the augmented Lagrangian, then the multiplier update
                        for leg in range(n_legs):
                            xl = _t3(xp_t, 3 * leg)
                            vl = wp.vec3d()
                            for kind in range(lane, _KINDS, lanes):
                                slot = _KINDS * leg + kind
                                if _is_in(guess, slot):
                                    a = row_normal[b, slot]
                                    vl = vl + (row_y[b, slot] + _RHO * (wp.dot(a, xl) - row_bound[b, slot])) * a
                            wp.tile_assign(psums, wp.tile_sum(wp.tile(vl), axis=1), offset=(24 + 3 * leg,))
                        pel, pea = _wrench_error(xp_t, stance, foot_pos_rel, b, wl_q, wa_q, bl, ba)
                        for k in range(n_vec):
                            ec, ok = _lane_entry(k, lane, lanes, 12)
                            val = zero
                            if ok and stance[ec // 3] != 0:
                                val = -_gradient_entry(ec, xp_t, pel, pea, foot_pos_rel, b, kreg)
                                val = val - wp.tile_extract(psums, 24 + ec)
                            wp.tile_scatter_masked(prhs_t, ec, val, ok)
                        pdx = wp.tile_cholesky_solve(pchol, prhs_t)
                        for k in range(n_vec):
                            ec, ok = _lane_entry(k, lane, lanes, 12)
                            wp.tile_scatter_masked(xp_t, ec, wp.tile_extract(xp_t, ec) + wp.tile_extract(pdx, ec), ok)
                        for leg in range(n_legs):
                            xl = _t3(xp_t, 3 * leg)
                            for kind in range(lane, _KINDS, lanes):
                                slot = _KINDS * leg + kind
                                if _is_in(guess, slot):
                                    a = row_normal[b, slot]
                                    row_y[b, slot] = row_y[b, slot] + _RHO * (wp.dot(a, xl) - row_bound[b, slot])
                    # acceptance: stationary, primal feasible, active rows met, multipliers >= 0 (a KKT point)
                    worst3 = wp.vec3d()  # max violation, max |residual| of an active row, max -y
                    for leg in range(n_legs):
                        xl = _t3(xp_t, 3 * leg)
                        vl = wp.vec3d()
                        for kind in range(lane, _KINDS, lanes):
                            slot = _KINDS * leg + kind
                            if row_present[b, slot] != 0:
                                a = row_normal[b, slot]
                                c_k = wp.dot(a, xl) - row_bound[b, slot]
                                worst3[0] = wp.max(worst3[0], c_k)
                                if _is_in(guess, slot):
                                    y = row_y[b, slot]
                                    vl = vl + y * a
                                    worst3[1] = wp.max(worst3[1], wp.abs(c_k))
                                    worst3[2] = wp.max(worst3[2], -y)
                        wp.tile_assign(psums, wp.tile_sum(wp.tile(vl), axis=1), offset=(24 + 3 * leg,))
                    pw = wp.tile_reduce(wp.max, wp.tile(worst3), axis=1)
                    pel, pea = _wrench_error(xp_t, stance, foot_pos_rel, b, wl_q, wa_q, bl, ba)
                    pnorm = wp.vec2d()  # max |r_d|, max |x|
                    for k in range(n_vec):
                        ec, ok = _lane_entry(k, lane, lanes, 12)
                        if ok and stance[ec // 3] != 0:
                            rd = _gradient_entry(ec, xp_t, pel, pea, foot_pos_rel, b, kreg)
                            rd = rd + wp.tile_extract(psums, 24 + ec)
                            pnorm[0] = wp.max(pnorm[0], wp.abs(rd))
                            pnorm[1] = wp.max(pnorm[1], wp.abs(wp.tile_extract(xp_t, ec)))
                    pn = wp.tile_reduce(wp.max, wp.tile(pnorm), axis=1)
                    p_rd = wp.tile_extract(pn, 0)
                    ps = one + wp.tile_extract(pn, 1)
                    ok_p = p_rd <= tol * d_scale and wp.tile_extract(pw, 0) <= tol * ps
                    ok_p = ok_p and wp.tile_extract(pw, 1) <= tol * ps and wp.tile_extract(pw, 2) <= tol_neg
                    if ok_p and wp.isfinite(p_rd) and wp.isfinite(ps):
                        wp.tile_assign(x_t, xp_t, offset=(0,))
                        for leg in range(n_legs):
                            for kind in range(lane, _KINDS, lanes):
                                slot = _KINDS * leg + kind
                                if row_present[b, slot] != 0:
                                    y = zero
                                    if _is_in(guess, slot):
                                        y = wp.max(row_y[b, slot], zero)
                                    row_lam[b, slot] = y
                        converged = 1
                        break
                    if p_rd > tol * d_scale or wp.tile_extract(pw, 1) > tol * ps:
                        break  # the augmented Lagrangian did not meet its rows: give the attempt up
                    # the next guess, one row changed: the most negative multiplier's row dropped, else the most
                    # violated row added (the fused kernel's polish drops by a ratio test instead)
                    worst_y = wp.tile_extract(pw, 2)
                    worst_c = wp.tile_extract(pw, 0)
                    flip = wp.int64(0)
                    for leg in range(n_legs):
                        xl = _t3(xp_t, 3 * leg)
                        for kind in range(lane, _KINDS, lanes):
                            slot = _KINDS * leg + kind
                            if row_present[b, slot] != 0:
                                if worst_y > tol_neg:
                                    if _is_in(guess, slot) and -row_y[b, slot] >= worst_y:
                                        flip = flip | (wp.int64(1) << wp.int64(slot))
                                elif wp.dot(row_normal[b, slot], xl) - row_bound[b, slot] >= worst_c:
                                    flip = flip | (wp.int64(1) << wp.int64(slot))
                    guess = guess ^ wp.tile_extract(wp.tile_sum(wp.tile(flip)), 0)
                if converged != 0:
                    break

        # ---- Newton matrix H + blockdiag(sum_j w_j a_j a_j^T), factored by the block; predictor step ----
        _scatter_newton_blocks(dblk, sums, _PER_LEG, lane, lanes)
        chol = wp.tile_cholesky(wp.tile_reshape(wp.tile_map(wp.add, hess, dblk), shape=(12, 12)))
        dx_aff = wp.tile_cholesky_solve(chol, rhs_t)

        # ---- predictor's step length; sums for mu_aff and for the corrector's right-hand side, which is
        # rhs + sum_j a_j (ds dlam)_j / s_j - sigma mu sum_j a_j / s_j (v1, v2: per leg) ----
        alpha_part = one
        s2_part = zero
        for leg in range(n_legs):
            dxl = _t3(dx_aff, 3 * leg)
            xl = _t3(x_t, 3 * leg)
            v1 = wp.vec3d()
            v2 = wp.vec3d()
            for kind in range(lane, _KINDS, lanes):
                slot = _KINDS * leg + kind
                if row_present[b, slot] != 0:
                    a = row_normal[b, slot]
                    sk = row_s[b, slot]
                    lk = row_lam[b, slot]
                    rpk = wp.dot(a, xl) + sk - row_bound[b, slot]
                    ds = -rpk - wp.dot(a, dxl)
                    dl = -lk - (lk / sk) * ds
                    alpha_part = _step_limit(sk, ds, alpha_part)
                    alpha_part = _step_limit(lk, dl, alpha_part)
                    dsdl = ds * dl
                    s2_part = s2_part + dsdl
                    v1 = v1 + (dsdl / sk) * a
                    v2 = v2 + (one / sk) * a
            leg_v = vec6d(v1[0], v1[1], v1[2], v2[0], v2[1], v2[2])
            wp.tile_assign(sums2, wp.tile_sum(wp.tile(leg_v), axis=1), offset=(6 * leg,))
        alpha = wp.tile_extract(wp.tile_min(wp.tile(alpha_part)), 0)
        s2 = wp.tile_extract(wp.tile_sum(wp.tile(s2_part)), 0)
        # sum (s + a ds)(lam + a dlam) = (1 - a) sum s lam + a^2 sum ds dlam, since s dlam + lam ds = -s lam
        mu_aff = ((one - alpha) * mu_sum + alpha * alpha * s2) * inv_rows
        smu = mehrotra_sigma(mu_aff, mu) * mu

        # ---- corrector: the same factor (rhs_t updated entry by entry), its step length, the update ----
        for k in range(n_vec):
            ec, ok = _lane_entry(k, lane, lanes, 12)
            leg = ec // 3
            c = ec - 3 * leg
            val = wp.tile_extract(rhs_t, ec) + wp.tile_extract(sums2, 6 * leg + c)
            val = val - smu * wp.tile_extract(sums2, 6 * leg + 3 + c)
            wp.tile_scatter_masked(rhs_t, ec, val, ok)
        dx = wp.tile_cholesky_solve(chol, rhs_t)
        alpha_part = one
        finite = wp.int32(1)
        for leg in range(n_legs):
            dxl = _t3(dx, 3 * leg)
            dxa = _t3(dx_aff, 3 * leg)
            xl = _t3(x_t, 3 * leg)
            if not wp.isfinite(dxl):
                finite = 0
            for kind in range(lane, _KINDS, lanes):
                slot = _KINDS * leg + kind
                if row_present[b, slot] != 0:
                    a = row_normal[b, slot]
                    sk = row_s[b, slot]
                    lk = row_lam[b, slot]
                    ds, dl = _corrector_step(a, sk, lk, wp.dot(a, xl) + sk - row_bound[b, slot], dxl, dxa, smu)
                    alpha_part = _step_limit(sk, ds, alpha_part)
                    alpha_part = _step_limit(lk, dl, alpha_part)
        alpha = wp.min(one, _TAU_STEP * wp.tile_extract(wp.tile_min(wp.tile(alpha_part)), 0))
        if not wp.isfinite(alpha) or finite == 0:
            break
        for leg in range(n_legs):
            dxl = _t3(dx, 3 * leg)
            dxa = _t3(dx_aff, 3 * leg)
            xl = _t3(x_t, 3 * leg)
            for kind in range(lane, _KINDS, lanes):
                slot = _KINDS * leg + kind
                if row_present[b, slot] != 0:
                    a = row_normal[b, slot]
                    sk = row_s[b, slot]
                    lk = row_lam[b, slot]
                    ds, dl = _corrector_step(a, sk, lk, wp.dot(a, xl) + sk - row_bound[b, slot], dxl, dxa, smu)
                    row_s[b, slot] = sk + alpha * ds
                    row_lam[b, slot] = lk + alpha * dl
        _sync()  # every lane has read x_t for its rows before any entry changes
        for k in range(n_vec):
            ec, ok = _lane_entry(k, lane, lanes, 12)
            wp.tile_scatter_masked(x_t, ec, wp.tile_extract(x_t, ec) + alpha * wp.tile_extract(dx, ec), ok)

    # ---- unscale: the multipliers of build_centroidal_qp's rows (each lane adds its own rows) ----
    yf = inv_kF * c1  # friction rows were divided by sqrt(1 + mu^2)
    dual_part = vec32f()
    for leg in range(n_legs):
        for kind in range(lane, _KINDS, lanes):
            slot = _KINDS * leg + kind
            if row_present[b, slot] != 0:
                lk = row_lam[b, slot]
                if kind == 0 or kind == 2:
                    dual_part[5 * leg + kind] = wp.float32(yf * lk)
                elif kind == 1 or kind == 3:
                    dual_part[5 * leg + kind] = wp.float32(-yf * lk)
                elif kind == 4:
                    dual_part[5 * leg + 4] = dual_part[5 * leg + 4] + wp.float32(inv_kF * lk)
                elif kind == 5:
                    dual_part[5 * leg + 4] = dual_part[5 * leg + 4] - wp.float32(inv_kF * lk)
                else:
                    c = kind - 6
                    sign = one
                    if kind >= 9:
                        c = kind - 9
                        sign = -one
                    nrm = wp.length(wp.vec3d(torque_blocks[b, leg][c]))
                    j = 20 + 3 * leg + c
                    dual_part[j] = dual_part[j] + wp.float32(sign * inv_kF * lk / nrm)
    dual_sum = wp.tile_sum(wp.tile(dual_part), axis=1)
    if lane == 0:
        state = wp.int32(_MAX_ITER)
        if converged != 0:
            state = wp.int32(_SOLVED)
        elif infeasible != 0:
            state = wp.int32(_PRIMAL_INFEASIBLE)
        el, ea = _wrench_error(x_t, stance, foot_pos_rel, b, wl_q, wa_q, bl, ba)
        out_f = mat43f()
        out_d = vec32f()
        for i in range(NUM_DUALS):
            out_d[i] = wp.tile_extract(dual_sum, i)
        for leg in range(4):
            if stance[leg] != 0:
                out_f[leg] = wp.vec3(F * _t3(x_t, 3 * leg))
            else:
                # swing leg: build_centroidal_qp's rows f_x = 0, f_y = 0, f_z = 0 carry minus the gradient
                grad = inv_kF * (el + wp.cross(ea, _foot(foot_pos_rel, b, leg)))
                out_d[5 * leg + 0] = wp.float32(-grad[0])
                out_d[5 * leg + 2] = wp.float32(-grad[1])
                out_d[5 * leg + 4] = wp.float32(-grad[2])
        if not wp.isfinite(out_f) or not wp.isfinite(out_d):
            out_f = mat43f()
            out_d = vec32f()
            if state == _SOLVED:
                state = wp.int32(_MAX_ITER)
        for leg in range(4):
            forces[b, leg] = out_f[leg]
        for i in range(NUM_DUALS):
            duals[b, i] = out_d[i]
        status[b] = wp.int64(state)
        iterations[b] = iters


_REGISTER_CAPPED_KERNELS: dict[int, Any] = {}


def tiled_qp_kernel(max_registers: int | None = None):
    """:data:`tiled_stance_qp_kernel`, or with ``max_registers`` the same code compiled with CUDA's
    ``__maxnreg__(max_registers)`` in a module of its own (the CPU build ignores the cap), for benchmarks. At
    255 registers per lane an SM holds 8 single-warp blocks, at 128 16, for more spills (ptxas, sm_90: a
    1 160 B stack per lane instead of 696 B). Measured (H200, f7d094f, 16 384 random cold QPs): the spills
    cost more than the occupancy gains, 12.3 / 14.9 / 17.0 ms at 128 / 96 / 64 registers against 9.3 ms."""
    if max_registers is None:
        return tiled_stance_qp_kernel
    check_int_or_none(max_registers, "the tiled QP's max_registers", 32, 255, "CUDA's registers per thread")
    if max_registers not in _REGISTER_CAPPED_KERNELS:
        _REGISTER_CAPPED_KERNELS[max_registers] = wp.kernel(
            tiled_stance_qp_kernel.func, name=f"tiled_stance_qp_kernel_maxreg{max_registers}",
            enable_backward=False, grid_stride=False, cuda_max_registers=max_registers, module="unique")
    return _REGISTER_CAPPED_KERNELS[max_registers]


def default_tiled_block_dim(device: torch.device) -> int:
    """Threads per environment: TILED_BLOCK_DIM on CUDA; on the CPU Warp runs a tiled block as one lane."""
    return TILED_BLOCK_DIM if device.type == "cuda" else 1


class TiledStanceQP(StanceQPBatch):
    """Solves the stance QP of ``num_envs`` environments with one launch of :data:`tiled_stance_qp_kernel`,
    one block of ``block_dim`` threads per environment.

    The interface of :class:`~locojump.controllers.stance_qp_kernel.FusedStanceQP` (its constants, its
    :meth:`solve`, its output tensors ``forces`` [B,4,3], ``status`` [B], ``iterations`` [B], ``duals`` [B,32]
    written in place; no allocation, no host sync, capturable), without the warm start: every solve is the
    interior point from its start (``warm`` stays WarmStart.NONE and ``active_set`` 0).
    """

    def __init__(self, num_envs: int, device: str | torch.device = "cpu", *, block_dim: int | None = None,
                 max_registers: int | None = None, **constants: float | Sequence[float] | torch.Tensor) -> None:
        """`constants`: the keyword arguments of :func:`make_stance_qp_params` (mass is required).
        `max_registers`: a CUDA register cap per lane (see :func:`tiled_qp_kernel`); None: ptxas's own choice
        (255 on sm_90)."""
        super().__init__(num_envs, device, constants)
        self.kernel = tiled_qp_kernel(max_registers)
        self.max_registers = max_registers
        self.block_dim = default_tiled_block_dim(self.device) if block_dim is None else int(block_dim)
        if self.block_dim < 1:
            raise ValueError(f"block_dim must be >= 1, got {self.block_dim}")
        if self.device.type == "cuda" and not 32 <= self.block_dim <= 1024:
            raise ValueError(f"block_dim on CUDA must be 32 .. 1024 (the block's Cholesky is cuSolverDx's), "
                             f"got {self.block_dim}")
        self.scratch = TiledQPScratch(num_envs, self.wp_device)
        self.warm_up()

    def _launch(self, problem: list) -> None:
        """One tiled launch, a block per env (no warm start: the outputs without ``warm``)."""
        inputs = [*problem, *self.scratch.arrays(), *self._wp_out[:4]]
        wp.launch_tiled(self.kernel, dim=[self.num_envs], inputs=inputs, device=self.wp_device,
                        stream=current_warp_stream(self.device), block_dim=self.block_dim)


class TiledQPScratch:
    """The per-row scratch arrays of :data:`tiled_stance_qp_kernel` for ``num_envs`` environments (row
    normal, bound, presence, slack, multiplier, polish multiplier; [B, 48] each, ~2.7 KB per environment),
    allocated once."""

    def __init__(self, num_envs: int, wp_device) -> None:
        shape = (num_envs, _ROWS)
        self.normal = wp.zeros(shape, dtype=wp.vec3d, device=wp_device)
        self.bound = wp.zeros(shape, dtype=wp.float64, device=wp_device)
        self.present = wp.zeros(shape, dtype=wp.int32, device=wp_device)
        self.s = wp.zeros(shape, dtype=wp.float64, device=wp_device)
        self.lam = wp.zeros(shape, dtype=wp.float64, device=wp_device)
        self.y = wp.zeros(shape, dtype=wp.float64, device=wp_device)

    def arrays(self) -> list:
        """The kernel's scratch arguments, in order."""
        return [self.normal, self.bound, self.present, self.s, self.lam, self.y]
