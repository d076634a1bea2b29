"""The stance-force QP of :mod:`~locojump.controllers.stance_qp_kernel` solved by four lanes of one GPU warp per
environment, one lane per leg, which exchange sums by warp shuffles.

Why: one thread per environment is latency-bound (a cold solve is a serial float64 chain of ~340 µs on an
H100, and 16 384 envs fill only ~4 warps of each SM), and one block per environment
(:mod:`~locojump.controllers.stance_qp_tiled`) pays ~80 µs per iteration for block-wide barriers and
shared-memory reductions (benchmarks/RESULTS.md). The legs of the stance QP are coupled only through the
6-D wrench: every row acts on one leg, so the Newton matrix is

    K = D + A^T Q A,   D = blockdiag(D_1 .. D_4),   D_l = kreg I + sum_j w_j a_j a_j^T   (3 x 3, leg l),

with A = [A_1 .. A_4], A_l = [I; skew(r_l)] the wrench map of leg l. By the Woodbury identity, with
Y_l = L_l^-1 A_l^T Q^(1/2) (L_l L_l^T = D_l) and S = I + sum_l Y_l^T Y_l (6 x 6, >= I),

    K dx = rhs:  u_l = D_l^-1 rhs_l,  y = S^-1 Q^(1/2) sum_l A_l u_l,  dx_l = D_l^-1 (rhs_l - A_l^T Q^(1/2) y).

So a lane factors its own 3 x 3 block, the four lanes sum 21 numbers (S) and 6 numbers per solve, and
every lane factors the same 6 x 6 S: no 12 x 12 Cholesky, a quarter of the per-row state per thread (a
leg's 12 rows), four times the warps at a given env count, and 8 envs in a warp instead of 32 to wait for.
Every other sum and decision of the solver is a reduction over the four lanes, after which the lanes hold
the same bits and take the same branches, so that all reach each shuffle.

The problem and the algorithm are exactly those of :func:`~locojump.controllers.stance_qp_kernel.
solve_stance_qp` (the same scaling, rows, unit normals, Mehrotra interior point, augmented-Lagrangian
polish one row at a time, Farkas test, warm start from an active-set word, statuses and multiplier
convention); only the Newton systems are solved as above, so the answers agree to rounding. ``reg`` must
be > 0: a leg's block D_l must be invertible on its own (solve_stance_qp only needs K to be).

Measured (H100, benchmarks/RESULTS.md): 0.74 ms for 16 384 random cold QPs and 0.39 ms for 4 096, against
5.5 and 2.6 ms for the fused kernel, with the same iteration counts (1.12 and 0.47 ms at 0639e14, before the
row loops over set bits and blocks of 128 threads). On the CPU (2 cores) it takes 47 ms for 4 000 random QPs,
the fused kernel 50 ms.

CPU: Warp runs a kernel's threads one after another, so lanes cannot exchange values there; the CPU build
is the same kernel with one lane that owns all four legs (``lanes=1``). The sums are taken in the same order
either way (each lane's partial from 0, then the lanes' partials in lane order), so the CPU build computes
the very sums the CUDA one does. The CUDA-only part is the shuffle itself (:func:`_shfl_f64` and its
twins), tested on a GPU against the CPU (tests/test_stance_qp_kernel.py).
"""
# (No ``from __future__ import annotations``: the kernel factory's Warp functions are annotated with types
# made in the factory, which Warp resolves only from evaluated annotations.)

from collections.abc import Sequence
from typing import Any

import torch
import warp as wp

from locojump.controllers.stance_qp_kernel import (
    _CERT_TOL,
    _FARKAS_FROM,
    _FX_LO,
    _FX_UP,
    _FY_LO,
    _FY_UP,
    _FZ_LO,
    _FZ_UP,
    _GUESS_IP,
    _GUESS_WARM,
    _INVALID_INPUT,
    _MAX_ITER,
    _NEG_FLOOR,
    _POLISH_ATTEMPTS,
    _POLISH_ITERS,
    _POLISH_LATE,
    _POLISH_PASSES,
    _PRIMAL_INFEASIBLE,
    _RHO,
    _ROW_BITS,
    _S0,
    _SOLVED,
    _TAU_LO,
    _TAU_STEP,
    _TAU_UP,
    _TORQUE_ROW_MIN,
    _WARM_ACCEPTED,
    _WARM_NONE,
    _WARM_PASSES,
    _WARM_REJECTED,
    NO_WARM_SET,
    StanceQPBatch,
    StanceQPParams,
    _cholesky_of_size,
    _inf_norm3,
    _normal,
    _stance_bits,
    _step_limit,
    _tau_c,
    _tri,
    check_int_or_none,
    env_inputs_valid,
    leg_curvature,
    mat43d,
    mehrotra_sigma,
)
from locojump.cuda_kernel_attributes import set_shared_memory_carveout

__all__ = ["CUDA_BLOCK_DIM", "CUDA_LANES", "LanesStanceQP", "default_lanes", "default_lanes_block_dim",
           "lanes_qp_kernel"]

CUDA_LANES = 4
"""Lanes per environment on CUDA: one per leg."""
CUDA_BLOCK_DIM = 128
"""CUDA threads per block (32 envs). Why not 32 (one warp, 8 envs), which the kernel needs no more of: for
16 384 random cold QPs an H100 took 0.74 ms with 128, 0.84 ms with 32 and 0.75 ms with 256 (1.04 against
1.12 ms at c158daa; benchmarks/RESULTS.md)."""

_WARP = wp.constant(32)
"""CUDA threads per warp: a group of lanes never straddles one (blocks are whole warps)."""

vec6d = wp.types.vector(length=6, dtype=wp.float64)
vec21d = wp.types.vector(length=21, dtype=wp.float64)  # packed lower triangle of a 6 x 6 matrix
mat63d = wp.types.matrix(shape=(6, 3), dtype=wp.float64)
_cholesky_s6, _cholesky_solve_s6 = _cholesky_of_size(6, vec21d, vec6d)


# ---- the lanes' exchange: CUDA warp shuffles; on the CPU one lane, which reads its own value ----
_SHUFFLE = """
#if defined(__CUDA_ARCH__)
return __shfl_sync(group_mask, v, src);
#else
return v;
#endif
"""


@wp.func_native(_SHUFFLE)
def _shfl_f64(v: wp.float64, src: wp.int32, group_mask: wp.uint32) -> wp.float64:
    """Lane `src`'s `v` (CUDA __shfl_sync within the lanes of `group_mask`; the CPU's one lane: `v`)."""
    ...


@wp.func_native(_SHUFFLE)
def _shfl_i64(v: wp.int64, src: wp.int32, group_mask: wp.uint32) -> wp.int64:
    """_shfl_f64 for an int64."""
    ...


_LOWEST_ROW = """
#if defined(__CUDA_ARCH__)
return __ffs(bits) - 1;
#else
return __builtin_ctz((unsigned int)bits);
#endif
"""


@wp.func_native(_LOWEST_ROW)
def _lowest_row(bits: wp.int32) -> wp.int32:
    """The lowest set bit's index of a nonzero row-presence word (CUDA __ffs - 1; the CPU's count of
    trailing zeros)."""
    ...


@wp.func
def _pop_row(bits: wp.int32):
    """The lowest row kind of a nonzero presence word, and the word without it."""
    return _lowest_row(bits), bits & (bits - 1)


@wp.func_native(_SHUFFLE)
def _shfl_i32(v: wp.int32, src: wp.int32, group_mask: wp.uint32) -> wp.int32:
    """_shfl_f64 for an int32."""
    ...


# ---- per-leg algebra (no exchange) ----


@wp.func
def _cholesky3(d00: wp.float64, d10: wp.float64, d11: wp.float64, d20: wp.float64, d21: wp.float64,
               d22: wp.float64):
    """L L^T = D for a symmetric 3 x 3 (its lower triangle), packed (1 / l00, l10, 1 / l11, l20, l21, 1 / l22)
    (reciprocal pivots: the solves multiply); ok = 0 if a pivot is not positive and finite."""
    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    ok = wp.int32(1)
    p0 = d00
    if not (p0 > zero) or not wp.isfinite(p0):
        ok = 0
        p0 = one
    i0 = one / wp.sqrt(p0)
    l10 = d10 * i0
    l20 = d20 * i0
    p1 = d11 - l10 * l10
    if not (p1 > zero) or not wp.isfinite(p1):
        ok = 0
        p1 = one
    i1 = one / wp.sqrt(p1)
    l21 = (d21 - l20 * l10) * i1
    p2 = d22 - l20 * l20 - l21 * l21
    if not (p2 > zero) or not wp.isfinite(p2):
        ok = 0
        p2 = one
    i2 = one / wp.sqrt(p2)
    return vec6d(i0, l10, i1, l20, l21, i2), ok


@wp.func
def _forward3(L: vec6d, b: wp.vec3d) -> wp.vec3d:
    """L^-1 b (L packed by _cholesky3)."""
    y0 = b[0] * L[0]
    y1 = (b[1] - L[1] * y0) * L[2]
    y2 = (b[2] - L[3] * y0 - L[4] * y1) * L[5]
    return wp.vec3d(y0, y1, y2)


@wp.func
def _solve3(L: vec6d, b: wp.vec3d) -> wp.vec3d:
    """D^-1 b for D = L L^T (L packed by _cholesky3)."""
    y = _forward3(L, b)
    u2 = y[2] * L[5]
    u1 = (y[1] - L[4] * u2) * L[2]
    u0 = (y[0] - L[1] * u1 - L[3] * u2) * L[0]
    return wp.vec3d(u0, u1, u2)


@wp.func
def _leg_schur(L: vec6d, r: wp.vec3d, sl: wp.vec3d, sa: wp.vec3d) -> vec21d:
    """Y^T Y, packed, for Y = L^-1 A_l^T Q^(1/2) (3 x 6): column c < 3 is L^-1 (sl_c e_c), column 3 + c is
    L^-1 (sa_c e_c x r) (A_l^T maps a wrench (f, t) to f + t x r)."""
    zero = wp.float64(0.0)
    cols = mat63d()
    for c in range(wp.static(3)):
        e = wp.vec3d()
        e[c] = wp.float64(1.0)
        cols[c] = _forward3(L, sl[c] * e)
        cols[3 + c] = _forward3(L, wp.cross(sa[c] * e, r))
    out = vec21d()
    for i in range(wp.static(6)):
        for j in range(wp.static(i + 1)):
            out[wp.static(_tri(i, j))] = zero + wp.dot(cols[i], cols[j])
    return out


@wp.func
def _has_row(bits: wp.int32, kind: int) -> bool:
    return ((bits >> kind) & 1) != 0


def _make_kernel(lanes: int, max_registers: int | None, smem_spill_blocks: int | None):
    """The kernel for `lanes` lanes per environment (1: the CPU build, each thread all four legs; 4: CUDA, one
    leg a lane), optionally compiled under CUDA's ``__maxnreg__(max_registers)``, or with register spills to
    shared memory for `smem_spill_blocks` single-warp blocks per SM (``__launch_bounds__(32, blocks)``)."""
    lpl = 4 // lanes  # legs per lane
    rows_t = wp.types.vector(length=12 * lpl, dtype=wp.float64)  # row 12 q + kind of the lane's leg q
    legs3_t = wp.types.matrix(shape=(lpl, 3), dtype=wp.float64)  # one 3-vector per leg of the lane
    blocks_t = wp.types.matrix(shape=(3 * lpl, 3), dtype=wp.float64)  # rows 3 q .. 3 q + 2: leg q
    v3_t = wp.types.vector(length=3 * lpl, dtype=wp.float64)
    fac_t = wp.types.vector(length=6 * lpl, dtype=wp.float64)  # a packed 3 x 3 factor per leg
    ileg_t = wp.types.vector(length=lpl, dtype=wp.int32)
    force_t = wp.types.matrix(shape=(lpl, 3), dtype=wp.float32)  # the lane's legs' forces
    dual_t = wp.types.matrix(shape=(lpl, 8), dtype=wp.float32)  # leg q: its 5 rows of build_centroidal_qp, 3 torques

    # Reductions over the lanes of one environment, in lane order from lane 0's value: the CPU's one lane
    # returns its own. Why gather in order rather than a butterfly: the same order on every lane and on
    # the CPU, so that the lanes and both builds hold the same bits.
    @wp.func
    def lane_sum(v: wp.float64, base: wp.int32, gm: wp.uint32) -> wp.float64:
        t = _shfl_f64(v, base, gm)
        for j in range(1, wp.static(lanes)):
            t = t + _shfl_f64(v, base + j, gm)
        return t

    @wp.func
    def lane_max(v: wp.float64, base: wp.int32, gm: wp.uint32) -> wp.float64:
        t = _shfl_f64(v, base, gm)
        for j in range(1, wp.static(lanes)):
            t = wp.max(t, _shfl_f64(v, base + j, gm))
        return t

    @wp.func
    def lane_min(v: wp.float64, base: wp.int32, gm: wp.uint32) -> wp.float64:
        t = _shfl_f64(v, base, gm)
        for j in range(1, wp.static(lanes)):
            t = wp.min(t, _shfl_f64(v, base + j, gm))
        return t

    @wp.func
    def lane_or(v: wp.int64, base: wp.int32, gm: wp.uint32) -> wp.int64:
        t = _shfl_i64(v, base, gm)
        for j in range(1, wp.static(lanes)):
            t = t | _shfl_i64(v, base + j, gm)
        return t

    @wp.func
    def lane_sum_i(v: wp.int32, base: wp.int32, gm: wp.uint32) -> wp.int32:
        t = _shfl_i32(v, base, gm)
        for j in range(1, wp.static(lanes)):
            t = t + _shfl_i32(v, base + j, gm)
        return t

    @wp.func
    def lane_min_i(v: wp.int32, base: wp.int32, gm: wp.uint32) -> wp.int32:
        t = _shfl_i32(v, base, gm)
        for j in range(1, wp.static(lanes)):
            t = wp.min(t, _shfl_i32(v, base + j, gm))
        return t

    @wp.func
    def lane_sum3(v: wp.vec3d, base: wp.int32, gm: wp.uint32) -> wp.vec3d:
        return wp.vec3d(lane_sum(v[0], base, gm), lane_sum(v[1], base, gm), lane_sum(v[2], base, gm))

    @wp.func
    def wrench_error(x: legs3_t, st: ileg_t, r: legs3_t, wl_q: wp.vec3d, wa_q: wp.vec3d, bl: wp.vec3d,
                     ba: wp.vec3d, base: wp.int32, gm: wp.uint32):
        """Q (A x - b), force and moment parts (solve_stance_qp's _weighted_wrench_error), over the lanes."""
        fsum = wp.vec3d()
        tsum = wp.vec3d()
        for q in range(wp.static(lpl)):
            if st[q] != 0:
                fsum = fsum + x[q]
                tsum = tsum + wp.cross(r[q], x[q])
        fsum = lane_sum3(fsum, base, gm)
        tsum = lane_sum3(tsum, base, gm)
        return wp.cw_mul(wl_q, fsum - bl), wp.cw_mul(wa_q, tsum - ba)

    @wp.func
    def newton_factor(st: ileg_t, r: legs3_t, dblk: blocks_t, kreg: wp.float64, sl: wp.vec3d, sa: wp.vec3d,
                      base: wp.int32, gm: wp.uint32):
        """The factors of K = D + A^T Q A (see the module docstring): each leg's D_l = kreg I + dblk_l and the
        6 x 6 S, which every lane factors alike; ok = 0 if a pivot fails on any lane."""
        fac = fac_t()
        part = vec21d()
        ok = wp.int32(1)
        for q in range(wp.static(lpl)):
            if st[q] != 0:
                L, okl = _cholesky3(kreg + dblk[3 * q, 0], dblk[3 * q + 1, 0], kreg + dblk[3 * q + 1, 1],
                                    dblk[3 * q + 2, 0], dblk[3 * q + 2, 1], kreg + dblk[3 * q + 2, 2])
                ok = wp.min(ok, okl)
                for i in range(wp.static(6)):
                    fac[6 * q + i] = L[i]
                part = part + _leg_schur(L, r[q], sl, sa)
        S = vec21d()
        for i in range(wp.static(21)):
            S[i] = lane_sum(part[i], base, gm)
        for i in range(wp.static(6)):
            S[wp.static(_tri(i, i))] = S[wp.static(_tri(i, i))] + wp.float64(1.0)
        S, ok_s = _cholesky_s6(S)
        return fac, S, wp.min(lane_min_i(ok, base, gm), ok_s)

    @wp.func
    def newton_solve(st: ileg_t, r: legs3_t, fac: fac_t, S: vec21d, rhs: legs3_t, sl: wp.vec3d, sa: wp.vec3d,
                     base: wp.int32, gm: wp.uint32) -> legs3_t:
        """dx with K dx = rhs (the Woodbury solve of the module docstring); swing legs' entries 0."""
        z_f = wp.vec3d()
        z_t = wp.vec3d()
        for q in range(wp.static(lpl)):
            if st[q] != 0:
                L = vec6d(fac[6 * q], fac[6 * q + 1], fac[6 * q + 2], fac[6 * q + 3], fac[6 * q + 4], fac[6 * q + 5])
                u = _solve3(L, rhs[q])
                z_f = z_f + wp.cw_mul(sl, u)
                z_t = z_t + wp.cw_mul(sa, wp.cross(r[q], u))
        z_f = lane_sum3(z_f, base, gm)
        z_t = lane_sum3(z_t, base, gm)
        y = _cholesky_solve_s6(S, vec6d(z_f[0], z_f[1], z_f[2], z_t[0], z_t[1], z_t[2]))
        y_f = wp.cw_mul(sl, wp.vec3d(y[0], y[1], y[2]))
        y_t = wp.cw_mul(sa, wp.vec3d(y[3], y[4], y[5]))
        dx = legs3_t()
        for q in range(wp.static(lpl)):
            if st[q] != 0:
                L = vec6d(fac[6 * q], fac[6 * q + 1], fac[6 * q + 2], fac[6 * q + 3], fac[6 * q + 4], fac[6 * q + 5])
                dx[q] = _solve3(L, rhs[q] - (y_f + wp.cross(y_t, r[q])))
        return dx

    @wp.func
    def write_zero(b: int, lane: int, code: int, forces: wp.array2d(dtype=wp.vec3),
                   status: wp.array(dtype=wp.int64), iterations: wp.array(dtype=wp.int32),
                   duals: wp.array2d(dtype=wp.float32), active_set: wp.array(dtype=wp.int64),
                   warm: wp.array(dtype=wp.int32)):
        """Zero forces and multipliers for the lane's legs, status `code` (lane 0): INVALID_INPUT, or
        PRIMAL_INFEASIBLE of crossed normal-force bounds."""
        for q in range(wp.static(lpl)):
            leg = lane * wp.static(lpl) + q
            forces[b, leg] = wp.vec3()
            for i in range(5):
                duals[b, 5 * leg + i] = 0.0
            for c in range(3):
                duals[b, 20 + 3 * leg + c] = 0.0
        if lane == 0:
            status[b] = wp.int64(code)
            iterations[b] = 0
            active_set[b] = NO_WARM_SET
            warm[b] = _WARM_NONE

    @wp.kernel(enable_backward=False, grid_stride=False, module="unique")
    def lanes_stance_qp_kernel(
        params: StanceQPParams,
        foot_pos_rel: wp.array2d(dtype=wp.vec3),
        contact: wp.array2d(dtype=wp.bool),
        desired_acc: wp.array2d(dtype=wp.float32),
        inertia_world: wp.array(dtype=wp.mat33),
        use_torque_rows: wp.int32,
        torque_blocks: wp.array2d(dtype=wp.mat33),
        torque_lower: wp.array2d(dtype=wp.float32),
        torque_upper: wp.array2d(dtype=wp.float32),
        warm_start: wp.int32,
        active_set: wp.array(dtype=wp.int64),
        forces: wp.array2d(dtype=wp.vec3),
        status: wp.array(dtype=wp.int64),
        iterations: wp.array(dtype=wp.int32),
        duals: wp.array2d(dtype=wp.float32),
        warm: wp.array(dtype=wp.int32),
    ):
        """Lane `lane` of env b = tid / lanes (the inputs and outputs of stance_qp_kernel)."""
        tid = wp.tid()
        b = tid // wp.static(lanes)
        lane = tid - b * wp.static(lanes)
        warp_lane = tid % _WARP
        base = warp_lane - lane  # lane 0 of this env in the warp
        gm = wp.uint32((1 << wp.static(lanes)) - 1) << wp.uint32(base)
        zero = wp.float64(0.0)
        one = wp.float64(1.0)
        two = wp.float64(2.0)
        warm_set = NO_WARM_SET
        if warm_start != 0:
            warm_set = active_set[b]

        # ---- the env's data; every lane checks all of it, so that they leave together ----
        w = params.weights
        feet = mat43d()
        cont = wp.vec4i()
        for leg in range(4):
            feet[leg] = wp.vec3d(foot_pos_rel[b, leg])
            if contact[b, leg]:
                cont[leg] = 1
        acc_lin = wp.vec3(desired_acc[b, 0], desired_acc[b, 1], desired_acc[b, 2])
        acc_ang = wp.vec3(desired_acc[b, 3], desired_acc[b, 4], desired_acc[b, 5])
        inertia = inertia_world[b]
        if not env_inputs_valid(params, b, foot_pos_rel, desired_acc, inertia_world, use_torque_rows, torque_blocks,
                                torque_lower, torque_upper):
            write_zero(b, lane, _INVALID_INPUT, forces, status, iterations, duals, active_set, warm)
            return
        fmax = params.f_max
        fmin = params.f_min
        for leg in range(4):
            if cont[leg] != 0 and fmin[leg] > fmax[leg]:
                write_zero(b, lane, _PRIMAL_INFEASIBLE, forces, status, iterations, duals, active_set, warm)
                return

        # ---- scaling (solve_stance_qp's): forces in units of m g, objective with unit largest curvature ----
        m = wp.float64(params.mass)
        g = wp.float64(params.gravity)
        F = m * wp.max(g, one)
        invF = one / F
        bl = (m * invF) * (wp.vec3d(acc_lin) + wp.vec3d(zero, zero, g))
        ba = invF * (wp.mat33d(inertia) @ wp.vec3d(acc_ang))
        ql = wp.vec3d(wp.float64(w[0]), wp.float64(w[1]), wp.float64(w[2]))
        qa = wp.vec3d(wp.float64(w[3]), wp.float64(w[4]), wp.float64(w[5]))
        reg = wp.float64(params.reg)
        n_st = wp.int32(0)
        hdiag = zero
        for leg in range(4):
            if cont[leg] != 0:
                n_st += 1
                pr = feet[leg]
                hdiag = wp.max(hdiag, leg_curvature(pr, ql, qa, reg))
        stance_bits = _stance_bits(cont)
        kappa = one
        if hdiag > zero:
            kappa = one / hdiag
        k2 = two * kappa
        wl_q = k2 * ql
        wa_q = k2 * qa
        kreg = k2 * reg
        sl = wp.vec3d(wp.sqrt(wl_q[0]), wp.sqrt(wl_q[1]), wp.sqrt(wl_q[2]))  # Q^(1/2), force part
        sa = wp.vec3d(wp.sqrt(wa_q[0]), wp.sqrt(wa_q[1]), wp.sqrt(wa_q[2]))  # and moment part
        muv = wp.float64(params.mu)
        c1 = one / wp.sqrt(one + muv * muv)
        c2 = muv * c1

        # ---- the lane's legs: presence bits of their 12 row kinds, bounds, unit torque rows ----
        st = ileg_t()
        pres = ileg_t()
        # The row loops visit the set bits of a presence word (pres, or the polish's act) in increasing kind,
        # `rows_left` cleared a bit at a time: the rows a loop over all kinds would take, in the same order.
        # Why run-time row loops rather than unrolled ones (wp.static): unrolled, a leg's row state was kept
        # in registers and ptxas (sm_90) spilled it, a 6.5 KB stack per lane; as arrays indexed at run time
        # it is 0.75 KB of local memory. Why over the set bits rather than `for j < top: if present`: Warp
        # writes such an `if` as a select of every value the body assigns, so each row paid ~30 selects and
        # kept both copies live; the stack went from 1.7 to 1.2 KB and the spills halved (ptxas_report.py).
        # top: 1 + the last row kind present (6 without torque rows, 0 for a swing leg), for the two loops
        # that also touch absent rows.
        top = ileg_t()
        r = legs3_t()
        brow = rows_t()
        tn = blocks_t()
        tnorm = v3_t()
        own_rows = wp.int32(0)
        own_bits = wp.int64(0)
        for q in range(wp.static(lpl)):
            leg = lane * wp.static(lpl) + q
            r[q] = feet[leg]
            if cont[leg] != 0:
                st[q] = 1
                bits = wp.int32(15)  # the four friction rows
                if wp.isfinite(fmax[leg]):
                    brow[12 * q + 4] = wp.float64(fmax[leg]) * invF
                    bits = bits | (1 << 4)
                if wp.isfinite(fmin[leg]):
                    brow[12 * q + 5] = -wp.float64(fmin[leg]) * invF
                    bits = bits | (1 << 5)
                if use_torque_rows != 0:
                    tb = torque_blocks[b, leg]
                    for c in range(wp.static(3)):
                        row = wp.vec3d(tb[c])
                        nrm = wp.length(row)
                        if nrm > _TORQUE_ROW_MIN:
                            tnorm[3 * q + c] = nrm
                            tn[3 * q + c] = row / nrm
                            up = wp.max(torque_upper[b, 3 * leg + c], 0.0)
                            lo = wp.min(torque_lower[b, 3 * leg + c], 0.0)
                            if wp.isfinite(up):
                                brow[12 * q + 6 + c] = wp.float64(up) * invF / nrm
                                bits = bits | (1 << (6 + c))
                            if wp.isfinite(lo):
                                brow[12 * q + 9 + c] = -wp.float64(lo) * invF / nrm
                                bits = bits | (1 << (9 + c))
                pres[q] = bits
                for j in range(wp.static(12)):
                    if _has_row(bits, j):
                        own_rows += 1
                        top[q] = j + 1
                own_bits = own_bits | (wp.int64(bits) << wp.int64(12 * leg))
        n_rows = lane_sum_i(own_rows, base, gm)
        all_rows = lane_or(own_bits, base, gm)  # every row of the env as a bit 12 leg + kind

        # ---- initial point: the stance legs share the weight ----
        x = legs3_t()
        for q in range(wp.static(lpl)):
            leg = lane * wp.static(lpl) + q
            if st[q] != 0:
                z0 = wp.max(bl[2], zero) / wp.float64(n_st)
                if wp.isfinite(fmax[leg]):
                    z0 = wp.min(z0, wp.float64(fmax[leg]) * invF)
                if wp.isfinite(fmin[leg]):
                    z0 = wp.max(z0, wp.float64(fmin[leg]) * invF)
                x[q] = wp.vec3d(zero, zero, z0)
        inv_rows = one / wp.float64(wp.max(n_rows, 1))
        tol = wp.float64(params.tol)
        polish_tol = wp.max(wp.float64(params.polish_tol), tol)

        converged = wp.int32(0)
        infeasible = wp.int32(0)
        iters = wp.int32(0)
        attempts = wp.int32(0)
        last_guess = wp.int64(0)
        s = rows_t()
        lam = rows_t()
        rp = rows_t()  # r_p, then the corrector's slack step; in the polish the multipliers drops start from
        corr = rows_t()  # ds_aff dlam_aff, then the corrector's multiplier step; in the polish its multipliers
        dblk = blocks_t()  # sum_j w_j a_j a_j^T per leg (in the polish: _RHO a a^T of its active rows)
        rd = legs3_t()
        rhs = legs3_t()
        v2 = legs3_t()
        act = ileg_t()  # the polish's active rows, presence bits per leg

        # ---- warm start: the same stance legs and every named row present (see solve_stance_qp) ----
        new_set = wp.int64(0)
        warm_try = wp.int32(0)
        if warm_set != NO_WARM_SET and n_rows > 0 and (warm_set & ~_ROW_BITS) == stance_bits:
            if ((warm_set & _ROW_BITS) & ~all_rows) == wp.int64(0):
                warm_try = 1
        warm_outcome = _WARM_NONE
        it = wp.int32(0)
        # The row pass's scalar results (kept across a polish that failed, whose iteration then goes on from the
        # convergence test: `resume`).
        n_rd = zero
        prim = zero
        comp = zero
        mu_sum = zero
        d_scale = one
        p_scale = one
        resume = wp.int32(0)
        # Why the polish is outside the interior point's loop (the same steps in the same order as solve_stance_qp,
        # which tries it inside): on a GPU the envs of a warp that reach their polish at different iterations would
        # each run it while the others wait; here an env that wants its polish leaves the loop and waits at its
        # end, so a warp's envs polish together.
        while True:
            guess = wp.int32(0)
            while True:
                iters = it
                if resume == 0:
                    n_rd = zero
                    prim = zero
                    comp = zero
                    mu_sum = zero
                    d_scale = one
                    p_scale = one
                    if warm_try == 0:
                        if it == 0:
                            for q in range(wp.static(lpl)):
                                if st[q] != 0:
                                    rows_left = pres[q]
                                    while rows_left != 0:
                                        j, rows_left = _pop_row(rows_left)
                                        a = _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                                        s[12 * q + j] = wp.max(brow[12 * q + j] - wp.dot(a, x[q]), _S0)
                                        lam[12 * q + j] = one
                        # ---- the row pass: r_d, r_p, complementarity, Newton blocks, predictor right-hand side ----
                        el, ea = wrench_error(x, st, r, wl_q, wa_q, bl, ba, base, gm)
                        n_grad = zero
                        n_ctl = zero
                        n_x = zero
                        mu_own = zero
                        for q in range(wp.static(lpl)):
                            if st[q] != 0:
                                xl = x[q]
                                ctl = wp.vec3d()
                                vp = wp.vec3d()
                                blk = wp.mat33d()
                                mu_leg = zero
                                rows_left = pres[q]
                                while rows_left != 0:
                                    j, rows_left = _pop_row(rows_left)
                                    k = 12 * q + j
                                    a = _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                                    sk = s[k]
                                    lk = lam[k]
                                    ctl = ctl + lk * a
                                    rpk = wp.dot(a, xl) + sk - brow[k]
                                    rp[k] = rpk
                                    prim = wp.max(prim, wp.abs(rpk))
                                    comp = wp.max(comp, wp.min(sk, lk))
                                    mu_leg = mu_leg + sk * lk
                                    isk = one / sk
                                    wk = lk * isk
                                    blk = blk + wk * wp.outer(a, a)
                                    vp = vp + (wk * (rpk - sk)) * a
                                gl = el + wp.cross(ea, r[q]) + kreg * xl
                                rdl = gl + ctl
                                rd[q] = rdl
                                rhs[q] = -rdl - vp
                                for c in range(wp.static(3)):
                                    dblk[3 * q + c] = blk[c]
                                n_rd = wp.max(n_rd, _inf_norm3(rdl))
                                n_grad = wp.max(n_grad, _inf_norm3(gl))
                                n_ctl = wp.max(n_ctl, _inf_norm3(ctl))
                                n_x = wp.max(n_x, _inf_norm3(xl))
                                mu_own = mu_own + mu_leg
                        n_rd = lane_max(n_rd, base, gm)
                        prim = lane_max(prim, base, gm)
                        comp = lane_max(comp, base, gm)
                        mu_sum = lane_sum(mu_own, base, gm)
                        d_scale = one + lane_max(wp.max(n_grad, n_ctl), base, gm)
                        p_scale = one + lane_max(n_x, base, gm)

                    # ---- the polish's guess: the warm set, or the rows with lam > s once loosely converged ----
                    if warm_try != 0:
                        guess = _GUESS_WARM
                    elif n_rows > 0 and attempts < _POLISH_ATTEMPTS:
                        loose = n_rd <= polish_tol * d_scale and prim <= polish_tol * p_scale
                        if loose and (comp <= polish_tol or it >= _POLISH_LATE):
                            guess_own = wp.int64(0)
                            for q in range(wp.static(lpl)):
                                leg = lane * wp.static(lpl) + q
                                if st[q] != 0:
                                    rows_left = pres[q]
                                    while rows_left != 0:
                                        j, rows_left = _pop_row(rows_left)
                                        if lam[12 * q + j] > s[12 * q + j]:
                                            guess_own = guess_own | (wp.int64(1) << wp.int64(12 * leg + j))
                            guess_rows = lane_or(guess_own, base, gm)
                            if attempts == 0 or guess_rows != last_guess:
                                guess = _GUESS_IP
                                last_guess = guess_rows
                    if guess != 0:
                        break
                resume = 0
                if n_rd <= tol * d_scale and prim <= tol * p_scale and comp <= tol:
                    converged = 1
                    break
                # ---- Farkas certificate of one leg's rows ----
                if it >= _FARKAS_FROM and prim > polish_tol * p_scale:
                    cert = wp.int32(0)
                    for q in range(wp.static(lpl)):
                        if st[q] != 0:
                            v = wp.vec3d()
                            lmax = zero
                            lb = zero
                            rows_left = pres[q]
                            while rows_left != 0:
                                j, rows_left = _pop_row(rows_left)
                                k = 12 * q + j
                                v = v + lam[k] * _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                                lmax = wp.max(lmax, lam[k])
                                lb = lb + lam[k] * brow[k]
                            if lmax > zero and _inf_norm3(v) <= _CERT_TOL * lmax and lb < -_CERT_TOL * lmax:
                                cert = 1
                    infeasible = lane_sum_i(cert, base, gm)
                    if infeasible != 0:
                        break
                if it == params.max_iter:
                    break
                mu = mu_sum * inv_rows

                # ---- Newton step, predictor first ----
                fac, S, ok = newton_factor(st, r, dblk, kreg, sl, sa, base, gm)
                if ok == 0:
                    break
                dx = newton_solve(st, r, fac, S, rhs, sl, sa, base, gm)
                alpha = one
                s2_own = zero
                for q in range(wp.static(lpl)):
                    if st[q] != 0:
                        dxl = dx[q]
                        v1l = wp.vec3d()
                        v2l = wp.vec3d()
                        s2_leg = zero
                        rows_left = pres[q]
                        while rows_left != 0:
                            j, rows_left = _pop_row(rows_left)
                            k = 12 * q + j
                            a = _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                            ds = -rp[k] - wp.dot(a, dxl)
                            sk = s[k]
                            lk = lam[k]
                            isk = one / sk  # (the row pass's 1 / s: s is unchanged since)
                            dl = -lk - lk * isk * ds
                            alpha = _step_limit(sk, ds, alpha)
                            alpha = _step_limit(lk, dl, alpha)
                            dsdl = ds * dl
                            corr[k] = dsdl
                            s2_leg = s2_leg + dsdl
                            v1l = v1l + ((lk * (rp[k] - sk) - dsdl) * isk) * a
                            v2l = v2l + isk * a
                        rhs[q] = -rd[q] - v1l
                        v2[q] = v2l
                        s2_own = s2_own + s2_leg
                alpha = lane_min(alpha, base, gm)
                s2 = lane_sum(s2_own, base, gm)
                mu_aff = ((one - alpha) * mu_sum + alpha * alpha * s2) * inv_rows
                smu = mehrotra_sigma(mu_aff, mu) * mu

                # ---- corrector, its step length, the update ----
                dx = newton_solve(st, r, fac, S, rhs - smu * v2, sl, sa, base, gm)
                alpha = one
                for q in range(wp.static(lpl)):
                    if st[q] != 0:
                        dxl = dx[q]
                        rows_left = pres[q]
                        while rows_left != 0:
                            j, rows_left = _pop_row(rows_left)
                            k = 12 * q + j
                            ds = -rp[k] - wp.dot(_normal(j, tn[3 * q + _tau_c(j)], c1, c2), dxl)
                            dl = (smu - corr[k] - lam[k] * ds) * (one / s[k]) - lam[k]
                            rp[k] = ds
                            corr[k] = dl
                            alpha = _step_limit(s[k], ds, alpha)
                            alpha = _step_limit(lam[k], dl, alpha)
                alpha = wp.min(one, _TAU_STEP * lane_min(alpha, base, gm))
                finite = wp.int32(1)
                if not wp.isfinite(dx):
                    finite = 0
                if lane_min_i(finite, base, gm) == 0 or not wp.isfinite(alpha):
                    break
                for q in range(wp.static(lpl)):
                    if st[q] != 0:
                        rows_left = pres[q]
                        while rows_left != 0:
                            j, rows_left = _pop_row(rows_left)
                            k = 12 * q + j
                            s[k] = s[k] + alpha * rp[k]
                            lam[k] = lam[k] + alpha * corr[k]
                        x[q] = x[q] + alpha * dx[q]
                it += 1
            if guess == 0:
                break  # the interior point ended: converged, infeasible, at its budget, or a step failed
            # ---- active-set polish (solve_stance_qp's, one row at a time) ----
            n_passes = wp.int32(_POLISH_PASSES)
            if guess == _GUESS_WARM:
                n_passes = wp.int32(_WARM_PASSES)
            else:
                attempts += 1
            for q in range(wp.static(lpl)):
                leg = lane * wp.static(lpl) + q
                bits = wp.int32(0)
                if st[q] != 0:
                    for j in range(top[q]):
                        k = 12 * q + j
                        corr[k] = zero
                        rp[k] = zero
                        if _has_row(pres[q], j):
                            if guess == _GUESS_WARM:
                                if ((warm_set >> wp.int64(12 * leg + j)) & wp.int64(1)) != wp.int64(0):
                                    bits = bits | (1 << j)
                            elif lam[k] > s[k]:
                                bits = bits | (1 << j)
                                corr[k] = lam[k]
                                rp[k] = lam[k]
                act[q] = bits
            xp = x
            accepted = wp.int32(0)
            for _pass in range(n_passes):
                for q in range(wp.static(lpl)):
                    if st[q] != 0:
                        blk = wp.mat33d()
                        rows_left = act[q]
                        while rows_left != 0:
                            j, rows_left = _pop_row(rows_left)
                            a = _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                            blk = blk + _RHO * wp.outer(a, a)
                        for c in range(wp.static(3)):
                            dblk[3 * q + c] = blk[c]
                fac, S, okp = newton_factor(st, r, dblk, kreg, sl, sa, base, gm)
                if okp == 0:
                    break
                for _t in range(wp.int32(_POLISH_ITERS)):
                    el, ea = wrench_error(xp, st, r, wl_q, wa_q, bl, ba, base, gm)
                    rhs_p = legs3_t()
                    for q in range(wp.static(lpl)):
                        if st[q] != 0:
                            xl = xp[q]
                            v = wp.vec3d()
                            rows_left = act[q]
                            while rows_left != 0:
                                j, rows_left = _pop_row(rows_left)
                                a = _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                                v = v + (corr[12 * q + j] + _RHO * (wp.dot(a, xl) - brow[12 * q + j])) * a
                            rhs_p[q] = -(el + wp.cross(ea, r[q]) + kreg * xl) - v
                    xp = xp + newton_solve(st, r, fac, S, rhs_p, sl, sa, base, gm)
                    for q in range(wp.static(lpl)):
                        if st[q] != 0:
                            xl = xp[q]
                            rows_left = act[q]
                            while rows_left != 0:
                                j, rows_left = _pop_row(rows_left)
                                a = _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                                k = 12 * q + j
                                corr[k] = corr[k] + _RHO * (wp.dot(a, xl) - brow[k])
                # acceptance: stationary, primal feasible, active rows met, multipliers >= 0
                el, ea = wrench_error(xp, st, r, wl_q, wa_q, bl, ba, base, gm)
                p_rd = zero
                p_grad = zero
                p_ctl = zero
                p_x = zero
                finite = wp.int32(1)
                for q in range(wp.static(lpl)):
                    if st[q] != 0:
                        ctl = wp.vec3d()
                        for j in range(top[q]):
                            if _has_row(act[q], j):
                                ctl = ctl + corr[12 * q + j] * _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                            if not wp.isfinite(corr[12 * q + j]):
                                finite = 0
                        gl = el + wp.cross(ea, r[q]) + kreg * xp[q]
                        p_rd = wp.max(p_rd, _inf_norm3(gl + ctl))
                        p_grad = wp.max(p_grad, _inf_norm3(gl))
                        p_ctl = wp.max(p_ctl, _inf_norm3(ctl))
                        p_x = wp.max(p_x, _inf_norm3(xp[q]))
                        if not wp.isfinite(xp[q]):
                            finite = 0
                p_rd = lane_max(p_rd, base, gm)
                p_scale_d = one + lane_max(wp.max(p_grad, p_ctl), base, gm)
                p_x = lane_max(p_x, base, gm)
                finite = lane_min_i(finite, base, gm)
                if finite == 0 or p_rd > tol * p_scale_d:
                    break
                tol_p = tol * (one + p_x)
                tol_neg = wp.max(tol * kreg, _NEG_FLOOR)
                # this lane's candidates, scanned in row order as solve_stance_qp does
                unmet = wp.int32(0)
                k_drop = wp.int32(-1)
                t_drop = one
                l_drop = zero
                k_add = wp.int32(-1)
                v_add = tol_p
                for q in range(wp.static(lpl)):
                    leg = lane * wp.static(lpl) + q
                    if st[q] != 0:
                        xl = xp[q]
                        rows_left = pres[q]
                        while rows_left != 0:
                            j, rows_left = _pop_row(rows_left)
                            k = 12 * q + j
                            viol = wp.dot(_normal(j, tn[3 * q + _tau_c(j)], c1, c2), xl) - brow[k]
                            if _has_row(act[q], j):
                                if corr[k] < -tol_neg:
                                    t = rp[k] / (rp[k] - corr[k])
                                    if k_drop < 0 or t < t_drop or (t == t_drop and corr[k] < l_drop):
                                        k_drop = 12 * leg + j
                                        t_drop = t
                                        l_drop = corr[k]
                                elif wp.abs(viol) > tol_p:
                                    unmet = 1
                            elif viol > v_add:
                                k_add = 12 * leg + j
                                v_add = viol
                # the env's choice: the lanes' candidates in lane order, by the same comparisons
                kd = _shfl_i32(k_drop, base, gm)
                td = _shfl_f64(t_drop, base, gm)
                ld = _shfl_f64(l_drop, base, gm)
                ka = _shfl_i32(k_add, base, gm)
                va = _shfl_f64(v_add, base, gm)
                for jl in range(1, wp.static(lanes)):
                    kj = _shfl_i32(k_drop, base + jl, gm)
                    tj = _shfl_f64(t_drop, base + jl, gm)
                    lj = _shfl_f64(l_drop, base + jl, gm)
                    if kj >= 0 and (kd < 0 or tj < td or (tj == td and lj < ld)):
                        kd = kj
                        td = tj
                        ld = lj
                    kaj = _shfl_i32(k_add, base + jl, gm)
                    vaj = _shfl_f64(v_add, base + jl, gm)
                    if kaj >= 0 and (ka < 0 or vaj > va):
                        ka = kaj
                        va = vaj
                unmet = lane_sum_i(unmet, base, gm)
                changed = wp.int32(0)
                if kd >= 0:
                    # drop one row: the multipliers go from rp towards the polish's until the first is 0
                    for q in range(wp.static(lpl)):
                        leg = lane * wp.static(lpl) + q
                        if st[q] != 0:
                            rows_left = act[q]
                            while rows_left != 0:
                                j, rows_left = _pop_row(rows_left)
                                k = 12 * q + j
                                rp[k] = wp.max(rp[k] + td * (corr[k] - rp[k]), zero)
                                corr[k] = rp[k]
                                if 12 * leg + j == kd:
                                    act[q] = act[q] & ~(1 << j)
                                    corr[k] = zero
                                    rp[k] = zero
                    changed = 1
                elif unmet != 0:
                    changed = 1
                elif ka >= 0:
                    for q in range(wp.static(lpl)):
                        leg = lane * wp.static(lpl) + q
                        if st[q] != 0:
                            rows_left = pres[q]
                            while rows_left != 0:
                                j, rows_left = _pop_row(rows_left)
                                rp[12 * q + j] = wp.max(corr[12 * q + j], zero)
                                if 12 * leg + j == ka:
                                    act[q] = act[q] | (1 << j)
                    changed = 1
                if changed == 0:
                    accepted = 1
                    break
            if accepted != 0:
                x = xp
                set_own = wp.int64(0)
                for q in range(wp.static(lpl)):
                    leg = lane * wp.static(lpl) + q
                    if st[q] != 0:
                        rows_left = pres[q]
                        while rows_left != 0:
                            j, rows_left = _pop_row(rows_left)
                            lam[12 * q + j] = wp.max(corr[12 * q + j], zero)
                        set_own = set_own | (wp.int64(act[q]) << wp.int64(12 * leg))
                new_set = stance_bits | lane_or(set_own, base, gm)
                if guess == _GUESS_WARM:
                    warm_outcome = _WARM_ACCEPTED
                converged = 1
                break
            if guess == _GUESS_WARM:
                # rejected: iteration 0 again, cold (the try changed only corr, rp and dblk)
                warm_try = 0
                warm_outcome = _WARM_REJECTED
                continue
            # rejected: rebuild the interior point's r_p and Newton blocks (the row pass's bits)
            for q in range(wp.static(lpl)):
                if st[q] != 0:
                    xl = x[q]
                    blk = wp.mat33d()
                    rows_left = pres[q]
                    while rows_left != 0:
                        j, rows_left = _pop_row(rows_left)
                        k = 12 * q + j
                        a = _normal(j, tn[3 * q + _tau_c(j)], c1, c2)
                        rp[k] = wp.dot(a, xl) + s[k] - brow[k]
                        blk = blk + (lam[k] * (one / s[k])) * wp.outer(a, a)
                    for c in range(wp.static(3)):
                        dblk[3 * q + c] = blk[c]
            resume = 1  # the polish failed: its iteration goes on from the convergence test

        # ---- status ----
        code = wp.int32(_MAX_ITER)
        if converged != 0:
            code = wp.int32(_SOLVED)
        elif infeasible != 0:
            code = wp.int32(_PRIMAL_INFEASIBLE)

        # ---- unscale: forces, and the multipliers of build_centroidal_qp's rows ----
        inv_kF = one / (kappa * F)
        el, ea = wrench_error(x, st, r, wl_q, wa_q, bl, ba, base, gm)
        yf = inv_kF * c1
        out_f = force_t()
        out_d = dual_t()
        finite = wp.int32(1)
        for q in range(wp.static(lpl)):
            if st[q] == 0:
                grad = inv_kF * (el + wp.cross(ea, r[q]))
                out_d[q, 0] = wp.float32(-grad[0])
                out_d[q, 2] = wp.float32(-grad[1])
                out_d[q, 4] = wp.float32(-grad[2])
            else:
                out_f[q] = wp.vec3(F * x[q])
                rows_left = pres[q]
                while rows_left != 0:
                    j, rows_left = _pop_row(rows_left)
                    lk = lam[12 * q + j]
                    if j == _FX_UP or j == _FY_UP:
                        out_d[q, j] = wp.float32(yf * lk)
                    elif j == _FX_LO or j == _FY_LO:
                        out_d[q, j] = wp.float32(-yf * lk)
                    elif j == _FZ_UP:
                        out_d[q, 4] = out_d[q, 4] + wp.float32(inv_kF * lk)
                    elif j == _FZ_LO:
                        out_d[q, 4] = out_d[q, 4] - wp.float32(inv_kF * lk)
                    elif j < _TAU_LO:
                        c = j - _TAU_UP
                        out_d[q, 5 + c] = out_d[q, 5 + c] + wp.float32(inv_kF * lk / tnorm[3 * q + c])
                    else:
                        c = j - _TAU_LO
                        out_d[q, 5 + c] = out_d[q, 5 + c] - wp.float32(inv_kF * lk / tnorm[3 * q + c])
        if not wp.isfinite(out_f) or not wp.isfinite(out_d):
            finite = 0
        if lane_min_i(finite, base, gm) == 0:
            out_f = force_t()
            out_d = dual_t()
            new_set = wp.int64(0)
            if code == _SOLVED:
                code = wp.int32(_MAX_ITER)
        for q in range(wp.static(lpl)):
            leg = lane * wp.static(lpl) + q
            forces[b, leg] = out_f[q]
            for i in range(wp.static(5)):
                duals[b, 5 * leg + i] = out_d[q, i]
            for c in range(wp.static(3)):
                duals[b, 20 + 3 * leg + c] = out_d[q, 5 + c]
        if lane == 0:
            status[b] = wp.int64(code)
            iterations[b] = iters
            active_set[b] = new_set
            warm[b] = warm_outcome

    kernel = lanes_stance_qp_kernel
    if max_registers is not None:
        return wp.kernel(kernel.func, name=f"{kernel.key}_maxreg{max_registers}", enable_backward=False,
                         grid_stride=False, cuda_max_registers=max_registers, module="unique")
    if smem_spill_blocks is not None:
        return wp.kernel(kernel.func, name=f"{kernel.key}_smem{smem_spill_blocks}", enable_backward=False,
                         grid_stride=False, launch_bounds=(_WARP, smem_spill_blocks), enable_cuda_smem_spilling=True,
                         module="unique")
    return kernel


_KERNELS: dict[tuple[int, int | None, int | None], Any] = {}


def lanes_qp_kernel(lanes: int, max_registers: int | None = None, smem_spill_blocks: int | None = None):
    """The stance-QP kernel with `lanes` lanes per environment (1: the CPU build; :data:`CUDA_LANES` on
    CUDA), built once per variant; launch it over ``num_envs * lanes`` threads, in blocks of 32 for the
    variants. For benchmarks, the CUDA build under ``__maxnreg__(max_registers)``, or (``smem_spill_blocks``)
    with its register spills in shared memory for that many single-warp blocks per SM (CUDA 13's
    ``enable_smem_spilling`` under ``__launch_bounds__(32, smem_spill_blocks)``); not both."""
    if lanes not in (1, 2, CUDA_LANES):
        raise ValueError(f"lanes must be 1 (the CPU build), 2 (two legs a lane) or {CUDA_LANES} (one leg a lane), "
                         f"got {lanes!r}")
    check_int_or_none(max_registers, "max_registers", 32, 255, "CUDA's registers per thread")
    check_int_or_none(smem_spill_blocks, "smem_spill_blocks", 1, 32, "single-warp blocks per SM")
    if max_registers is not None and smem_spill_blocks is not None:
        raise ValueError("give max_registers or smem_spill_blocks, not both (launch bounds set the registers)")
    key = (lanes, max_registers, smem_spill_blocks)
    if key not in _KERNELS:
        _KERNELS[key] = _make_kernel(lanes, max_registers, smem_spill_blocks)
    return _KERNELS[key]


def default_lanes_block_dim(device: torch.device) -> int:
    """Threads per block: :data:`CUDA_BLOCK_DIM` on CUDA, 1 on the CPU (a serial loop)."""
    return CUDA_BLOCK_DIM if device.type == "cuda" else 1


def default_lanes(device: torch.device) -> int:
    """Lanes per environment: :data:`CUDA_LANES` on CUDA, 1 on the CPU (where threads run one after another)."""
    return CUDA_LANES if device.type == "cuda" else 1


class LanesStanceQP(StanceQPBatch):
    """Solves the stance QP of ``num_envs`` environments with one launch of :func:`lanes_qp_kernel`, four lanes
    of a warp per environment on CUDA (one thread on the CPU).

    The interface of :class:`~locojump.controllers.stance_qp_kernel.FusedStanceQP`: its constants, its
    :meth:`solve`, its output tensors written in place (no allocation, no host sync, capturable), and its warm
    start (``warm_start``, ``active_set``, ``warm``, :meth:`reset_warm_start`). ``reg`` must be > 0 (each
    leg's Newton block is inverted on its own). ``block_dim`` (CUDA threads per block, a multiple of 32: a
    group of lanes never straddles a warp) defaults to :data:`CUDA_BLOCK_DIM` (32 with ``smem_spill_blocks``,
    whose launch bounds are single-warp blocks); ``lanes`` (per env, CUDA: 2 or the default 4; the sums are
    then taken in another order than on the CPU), ``max_registers``, ``smem_spill_blocks``: see
    :func:`lanes_qp_kernel`; ``shared_memory_carveout`` (CUDA, for benchmarks; a percent, -1 the driver's
    choice; default: not set): the L1 / shared-memory split the kernel asks for
    (:func:`~locojump.cuda_kernel_attributes.set_shared_memory_carveout`; an attribute of the kernel, so the
    last solver made with it sets it for every solver of the same kernel variant and block size). With the
    most L1 (0) an H100 took 2 % less time at c158daa and none with the row loops over set bits
    (benchmarks/RESULTS.md).
    """

    def __init__(self, num_envs: int, device: str | torch.device = "cpu", *, block_dim: int | None = None,
                 warm_start: bool = False, lanes: int | None = None, max_registers: int | None = None,
                 smem_spill_blocks: int | None = None, shared_memory_carveout: int | None = None,
                 **constants: float | Sequence[float] | torch.Tensor) -> None:
        super().__init__(num_envs, device, constants)
        if not self.params.reg > 0.0:
            raise ValueError(f"the lanes stance QP needs reg > 0 (each leg's Newton block is inverted on its "
                             f"own), got {self.params.reg}")
        self.lanes = default_lanes(self.device) if lanes is None else lanes
        if self.device.type != "cuda" and self.lanes != 1:
            raise ValueError(f"lanes must be 1 on the CPU (its threads run one after another), got {self.lanes}")
        self.kernel = lanes_qp_kernel(self.lanes, max_registers, smem_spill_blocks)
        self.max_registers = max_registers
        self.smem_spill_blocks = smem_spill_blocks
        self.warm_start = bool(warm_start)
        if block_dim is None:
            block_dim = _WARP if smem_spill_blocks is not None else default_lanes_block_dim(self.device)
        self.block_dim = int(block_dim)
        if self.device.type == "cuda" and (self.block_dim < _WARP or self.block_dim % _WARP != 0
                                           or self.block_dim > 1024):
            raise ValueError(f"block_dim on CUDA must be a multiple of 32 up to 1024 (whole warps), "
                             f"got {self.block_dim}")
        if self.block_dim < 1:
            raise ValueError(f"block_dim must be >= 1, got {self.block_dim}")
        self.shared_memory_carveout = shared_memory_carveout
        if shared_memory_carveout is not None:  # checked (a percent, a CUDA device) before the module loads
            set_shared_memory_carveout(self.kernel, self.wp_device, self.block_dim, shared_memory_carveout)
        self.warm_up()

    @property
    def threads_per_env(self) -> int:
        """The lanes of an env, each a thread of the launch."""
        return self.lanes
