"""The stance-force QP of :func:`~locojump.controllers.centroidal_qp.build_centroidal_qp` as one fused Warp
kernel: one thread per environment builds its QP from the raw data and solves it, in float64. (Over 1000
lines: the solver is written out in one function on purpose, see `solve_stance_qp`, beside its types.)

Why: :func:`~locojump.controllers.qp_solver.solve_qp` is batched torch, ~17,000 tiny ops per call, so it is
launch-bound (155 ms eager per step on an H100). The problem is tiny (12 forces, at most 48 one-sided rows)
and every constraint acts on one leg, so one thread solves it alone in microseconds; the whole batch is
then one kernel launch, capturable in a CUDA graph, with no host synchronisation.

The problem, per environment (exactly the one ``build_centroidal_qp`` builds, without the gyroscopic
term): forces f [4 legs x (x, y, z)], world frame,

    minimise  (||A f - b||_Q^2 + reg ||f||^2) / (m g)^2,
    A f = (sum f_i, sum r_i x f_i),   b = (m (a_lin + g e_z), I_world a_ang),   Q = diag(weights),

    stance leg i:  |f_x| <= mu f_z,  |f_y| <= mu f_z,  f_min_i <= f_z <= f_max_i,
                   optionally min(lower, 0) <= M_i f_i <= max(upper, 0)   (joint torques, M_i = -J_i^T R^T),
    swing leg i:   f_i = 0 (its three variables are eliminated; the result is exactly 0).

Algorithm (:func:`solve_stance_qp`):

1. Scaling: forces in units of m g, the objective divided by its largest curvature, every row normalised,
   so that one set of tolerances fits every instance. Stance legs are compacted (a trot solves 6 variables)
   and only the rows with a finite bound are kept (<= 12 per stance leg: 4 friction, 2 normal force,
   6 joint torque), each stored once as (unit normal, bound).
2. Mehrotra predictor-corrector primal-dual interior point on these one-sided rows. The Newton matrix is
   H + C^T W C with C^T W C block-diagonal (3 x 3 per leg, each row acts on one leg), factored by a dense
   Cholesky of the packed lower triangle, unrolled for 6 (one or two stance legs) or 12 variables; the
   gradient comes from the 6 x 12 wrench map (2 A^T Q (A f - b) + 2 reg f), not from H. An iteration makes
   three passes over the rows (residuals with the Newton blocks and the predictor's right-hand side; the
   predictor's step with mu_aff and the corrector's right-hand side; the corrector's step) and one update.
3. Active-set polish as soon as the interior point is loosely converged (``polish_tol``; from iteration
   ``_POLISH_LATE`` on, stationarity and feasibility alone suffice, see there): the equality QP of
   the guessed active set is solved by an augmented Lagrangian and the guess corrected one row at a time
   (a drop with the Goldfarb-Idnani ratio test, else the most violated row added) until the answer is
   feasible with multipliers >= 0 (see the comments in :func:`solve_stance_qp`); if it never succeeds the
   interior point runs on to ``tol``. A leg whose rows contradict each other is caught by a Farkas
   certificate of its multipliers after a few iterations (PRIMAL_INFEASIBLE). Each thread exits as soon as
   it is done.
4. Warm start (optional): consecutive 500 Hz QPs of one environment are nearly the same, so the last
   active set is almost always still right. Each solve returns the active set its polish verified as one
   int64 word (``active_set``: bit 12 leg + kind for each active row, kinds _FX_UP .. _TAU_LO + 2; bits
   48 + leg for the stance legs; 0 for none). Given back as ``warm_set``, and if it fits this problem
   (the same stance legs, every row it names present; see the comment in :func:`solve_stance_qp`), the
   polish runs on it first, from the initial point with multipliers 0, without the interior point. Its
   answer must pass the polish's own acceptance test (stationary, primal feasible, active rows met,
   multipliers >= 0: a KKT point, so the optimum the cold solve finds, to rounding); a rejected try
   leaves no trace and the cold solve (1. - 3.) runs from its start, bit for bit as without a warm set.
   ``iterations`` is 0 and ``warm`` ACCEPTED where the warm start was taken. The caller keeps the words
   (one int64 per environment, written in place) and zeroes them when an environment is reset. Along the
   examples' closed loops 96-99 % of the solves take it and the mean interior point iterations drop from
   ~5 to ~0.1-0.4; on the CPU the QP alone runs 1.5x (16 envs, launch included) to 2.4x (1024 envs)
   faster, the controller step 1.4-1.6x (benchmarks/RESULTS.md). On a GPU a warp waits for its slowest
   thread, so one cold solve (or rejected try) among 32 costs the warp about a cold solve: the gain there
   depends on how often all 32 hit, which a GPU run of benchmarks/stance_qp.py measures.

A kernel that calls :func:`solve_stance_qp` should be declared ``@wp.kernel(enable_backward=False)``: the
solver has no useful gradient, and its adjoint code would triple the compile time.

Why float64 inside, float32 outside: the Hessian's curvatures span ~1e6 (``reg`` alone acts on the
6-dimensional null space of A), and a float32 interior point stalls before weakly active rows are told
apart; one-thread-per-env is latency-bound, so float64 costs little even on a GPU. Why an interior point
rather than an active-set method alone: 6-15 Newton steps whatever the conditioning or degeneracy (three
friction rows and a torque row meeting at one point), with no combinatorial worst case; the polish then
makes the answer exact on the active set it identified.

Status values are those of :class:`~locojump.controllers.qp_solver.QPStatus`: SOLVED (1), MAX_ITER (2, the
last iterate), PRIMAL_INFEASIBLE (3: f_min > f_max on a stance leg, forces 0; or a Farkas certificate of one
leg's rows at the end of the budget, the last iterate), INVALID_INPUT (6: NaN/inf in the data, NaN in the
torque bounds, or mass <= 0, mu < 0, reg < 0, a negative weight; forces 0). The forces are always finite.
How the warm start went is a :class:`WarmStart` value (NONE, ACCEPTED, REJECTED).

Use from torch through :class:`FusedStanceQP` (``warm_start=True`` for a loop); from a larger Warp kernel
call :func:`solve_stance_qp` (see its docstring for the argument types; the controller kernel of
warp_controller.py keeps each environment's word in its state).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence

import torch
import warp as wp

from locojump.controllers.centroidal_qp import CAJUN_WEIGHTS, GRAVITY, ROWS_PER_LEG
from locojump.controllers.qp_solver import QPStatus
from locojump.warp_streams import current_warp_stream

__all__ = [
    "DEFERRED",
    "NO_WARM_SET",
    "NUM_DUALS",
    "check_int_or_none",
    "env_inputs_valid",
    "FusedStanceQP",
    "StanceQPBatch",
    "StanceQPParams",
    "StanceQPSolution",
    "WarmStart",
    "leg_curvature",
    "make_stance_qp_params",
    "mat43f",
    "mehrotra_sigma",
    "mat123f",
    "params_valid",
    "solve_stance_qp",
    "stance_qp_kernel",
    "vec6f",
    "vec12f",
    "vec32f",
    "warm_set_on_legs",
]

NUM_DUALS = 4 * ROWS_PER_LEG + 12
"""Multipliers returned per environment: the rows of ``build_centroidal_qp`` with its 12 torque rows."""

# ---- Warp types of the interface (float32) and of the internals (float64) ----
vec6f = wp.types.vector(length=6, dtype=wp.float32)
vec12f = wp.types.vector(length=12, dtype=wp.float32)
vec32f = wp.types.vector(length=NUM_DUALS, dtype=wp.float32)
mat43f = wp.types.matrix(shape=(4, 3), dtype=wp.float32)
mat123f = wp.types.matrix(shape=(12, 3), dtype=wp.float32)

vec12d = wp.types.vector(length=12, dtype=wp.float64)
vec48d = wp.types.vector(length=48, dtype=wp.float64)
vec48i = wp.types.vector(length=48, dtype=wp.int32)
vec78d = wp.types.vector(length=78, dtype=wp.float64)  # packed lower triangle of a 12 x 12 matrix
mat43d = wp.types.matrix(shape=(4, 3), dtype=wp.float64)
mat123d = wp.types.matrix(shape=(12, 3), dtype=wp.float64)



class WarmStart(enum.IntEnum):
    """How a solve used its warm start (:attr:`StanceQPSolution.warm`, :attr:`FusedStanceQP.warm`)."""

    NONE = 0
    """Solved cold: no warm set given (0: none, or reset), or it does not fit (other stance legs, or it
    names a row this problem lacks), or nothing to solve (flight, invalid input)."""
    ACCEPTED = 1
    """The polish on the warm set passed the polish's acceptance test: no interior point (iterations 0)."""
    REJECTED = 2
    """Tried and rejected: then solved cold from the start, exactly as without a warm set."""


_SOLVED = wp.constant(int(QPStatus.SOLVED))
_MAX_ITER = wp.constant(int(QPStatus.MAX_ITER))
_PRIMAL_INFEASIBLE = wp.constant(int(QPStatus.PRIMAL_INFEASIBLE))
_INVALID_INPUT = wp.constant(int(QPStatus.INVALID_INPUT))
_WARM_NONE = wp.constant(int(WarmStart.NONE))
_WARM_ACCEPTED = wp.constant(int(WarmStart.ACCEPTED))
_WARM_REJECTED = wp.constant(int(WarmStart.REJECTED))
DEFERRED = -1
"""``StanceQPSolution.status`` of a solve called with ``defer_cold`` that needs the interior point: nothing
was solved (forces 0). It never leaves a kernel: the caller solves that environment again without
``defer_cold`` in a second launch (see the controller kernel's two passes)."""
_DEFERRED = wp.constant(DEFERRED)
# The two a caller's kernel compares a solution with (the controller kernel's passes), as Warp constants
WP_DEFERRED = _DEFERRED
WP_WARM_REJECTED = _WARM_REJECTED
WP_WARM_NONE = _WARM_NONE

# Kinds of one-sided row (``rid``), per stance leg.
_FX_UP = wp.constant(0)  # f_x - mu f_z <= 0
_FX_LO = wp.constant(1)  # -f_x - mu f_z <= 0
_FY_UP = wp.constant(2)  # f_y - mu f_z <= 0
_FY_LO = wp.constant(3)  # -f_y - mu f_z <= 0
_FZ_UP = wp.constant(4)  # f_z <= f_max
_FZ_LO = wp.constant(5)  # -f_z <= -f_min
_TAU_UP = wp.constant(6)  # 6 + c: tau_c <= upper_c
_TAU_LO = wp.constant(9)  # 9 + c: -tau_c <= -lower_c

_TAU_STEP = wp.constant(wp.float64(0.995))
"""Fraction to the boundary of the interior point step."""
_S0 = wp.constant(wp.float64(1.0))
"""Smallest initial slack (in units of m g, the scaled force); the multipliers start at 1."""
_TORQUE_ROW_MIN = wp.constant(wp.float64(1e-9))
"""A torque-map row shorter than this (m) is no constraint (0 is inside the widened bounds)."""
_CERT_TOL = wp.constant(wp.float64(1e-6))
"""Relative size of |sum_j lam_j a_j| and -sum_j lam_j beta_j in the per-leg Farkas certificate."""
_FARKAS_FROM = wp.constant(6)
"""Interior point iteration from which a primal infeasible iterate is tested for a Farkas certificate."""
_RHO = wp.constant(wp.float64(1e3))
"""Penalty of the augmented-Lagrangian polish. Larger converges faster (error x ~1 / (1 + _RHO / 4) per
iteration) but floors the multipliers' accuracy at ~1e-16 _RHO, which the reg-only curvature (~1e-5)
amplifies in the forces; 1e3 reaches that floor in 3-4 iterations."""
_POLISH_ITERS = wp.constant(4)
"""Augmented-Lagrangian iterations per active-set guess of the polish."""
_NEG_FLOOR = wp.constant(wp.float64(1e-13))
"""Smallest tolerance on a negative polish multiplier (the rounding of _RHO-scaled updates)."""
_POLISH_PASSES = wp.constant(16)
"""Active-set guesses per polish attempt (each drops one row or adds one, see the polish). Why 16: a pass
changes one row, and a guess of the interior point can miss ~6 rows, which then come one by one, some
followed by a drop; on 81920 random instances (tests/qp_instances, 5 seeds) the longest polish took 13
passes (one instance; 12: 3), on the 11072 states of three closed-loop rollouts 12."""
_POLISH_ATTEMPTS = wp.constant(2)
"""Polish attempts (at most one per interior point iteration once the loose test passes) before giving
up; an attempt is made only if its guess differs from the previous one's (the same guess fails the same
way: 16 of 16 such repeats among 2000 random instances before this rule)."""
_POLISH_LATE = wp.constant(12)
"""Interior point iteration from which the polish is tried without waiting for the complementarity test.
Why: the Mehrotra iterate can cycle with one row's s and lam both ~1e-2 while stationarity and primal
feasibility converge (~1 instance in 10000 random ones); it then ran to max_iter (MAX_ITER, forces off
by up to 20 %), while the polish, whose acceptance test does not rest on the interior point's, solves it.
No attempt came later than iteration 14 on 32768 random instances."""
_WARM_PASSES = wp.constant(3)
"""Active-set guesses of a warm try: its own set, then up to two corrections. Why fewer than the polish's:
a rejected try is paid on top of the cold solve, and on a GPU a warp waits for its slowest thread. Along
a closed-loop rollout (trot <-> jump example) 98.6 % of the accepted tries take one guess and 0.2 % more
than three; on the CPU 1, 2, 3 or 6 guesses time the same within noise."""

# ---- warm start: an active set as one int64 word (see solve_stance_qp's warm_set) ----
_KINDS_PER_LEG = wp.constant(12)
"""Row kinds of one stance leg (_FX_UP .. _TAU_LO + 2): the bits of one leg in an active-set word."""
_STANCE_SHIFT = wp.constant(wp.int64(4 * _KINDS_PER_LEG))
"""Bit of leg 0 in the word's stance-leg field (bits 48-51, one per leg); the row bits are 0-47."""
_ROW_BITS = wp.constant(wp.int64((1 << (4 * _KINDS_PER_LEG)) - 1))
_LEG_ROW_BITS = wp.constant(wp.int64((1 << _KINDS_PER_LEG) - 1))
"""The row bits of leg 0 (those of leg `leg` are these shifted by 12 leg)."""
NO_WARM_SET = wp.constant(wp.int64(0))
"""The ``warm_set`` of a cold solve (and the ``active_set`` of one whose answer the polish did not verify)."""
_GUESS_IP = wp.constant(1)
"""Polish guess from the interior point's iterate (active where lam > s)."""
_GUESS_WARM = wp.constant(2)
"""Polish guess from the previous step's active set."""


@wp.struct
class StanceQPParams:
    """Constants of the stance QP, shared by all environments (make one with :func:`make_stance_qp_params`)."""

    mass: wp.float32
    """Body mass, kg (> 0)."""
    gravity: wp.float32
    """Magnitude of gravity, m/s^2; g_vec = (0, 0, -gravity)."""
    mu: wp.float32
    """Friction coefficient of the pyramid (>= 0)."""
    f_min: wp.vec4
    """Normal-force lower bound per leg, N (-inf: none)."""
    f_max: wp.vec4
    """Normal-force upper bound per leg, N (+inf: none)."""
    weights: vec6f
    """Diagonal of Q on (force x, y, z, torque x, y, z), >= 0."""
    reg: wp.float32
    """Weight of ||f||^2 (>= 0; > 0 makes the minimiser unique)."""
    max_iter: wp.int32
    """Interior point iteration budget (each thread stops as soon as it is done)."""
    tol: wp.float32
    """Relative tolerance on stationarity, feasibility and complementarity of the scaled problem."""
    polish_tol: wp.float32
    """The active-set polish is tried once the interior point's residuals are below this (>= tol)."""


@wp.struct
class StanceQPSolution:
    """Result of :func:`solve_stance_qp` for one environment."""

    forces: mat43f
    """Ground-reaction forces, row = leg (FL, FR, RL, RR), world frame, N. Swing legs exactly 0."""
    duals: vec32f
    """Multipliers in the row order and sign convention of ``build_centroidal_qp`` (20 rows, then its 12
    torque rows, zero when these are not used), for its default cost scale 1 / (m g)^2: stationarity reads
    H f + g + C^T y = 0, y > 0 at an upper bound, y < 0 at a lower bound."""
    status: wp.int32
    """A :class:`~locojump.controllers.qp_solver.QPStatus` value (or :data:`DEFERRED`, see ``defer_cold``)."""
    iterations: wp.int32
    """Interior point iterations done (0 when the warm start was accepted, or in flight)."""
    active_set: wp.int64
    """The active set of the answer as a warm start for the next, similar problem (``warm_set``): bit
    12 leg + kind for each active row of stance leg `leg` (kind: _FX_UP .. _TAU_LO + 2), bit 48 + leg for
    each stance leg. NO_WARM_SET (0) unless the polish verified it (SOLVED through the polish; a SOLVED by
    the interior point alone, rare, gives no set, so the next solve is cold)."""
    warm: wp.int32
    """A :class:`WarmStart` value: how the solve went (no warm start / accepted / rejected)."""


# ---------------------------------------------------------------------------------------------------
# float64 helpers. Loops over legs and rows have run-time bounds (the generated code stays small whatever
# the calling module's max_unroll, and a trot or a leg without torque rows does less work); the 12 x 12
# Cholesky and its solves are unrolled with wp.static, which does not depend on max_unroll either.
# ---------------------------------------------------------------------------------------------------


def _tri(i: int, j: int) -> int:
    """Index of entry (i, j), j <= i, of a packed lower triangle (Python, for wp.static indices)."""
    return i * (i + 1) // 2 + j


def _cholesky_of_size(size: int, packed: type = vec78d, vector: type = vec12d):
    """(factor, solve) of the leading `size` x `size` block of a packed matrix (Warp functions, fully unrolled
    for this size): see _cholesky_packed and _cholesky_solve, which pick a size of a 12 x 12 (`packed` vec78d,
    `vector` vec12d); stance_qp_lanes factors a 6 x 6 (vec21d, vec6d)."""

    def factor(M):
        ok = wp.int32(1)
        for j in range(wp.static(size)):
            d = M[wp.static(_tri(j, j))]
            for k in range(wp.static(j)):
                d = d - M[wp.static(_tri(j, k))] * M[wp.static(_tri(j, k))]
            if not (d > wp.float64(0.0)) or not wp.isfinite(d):
                ok = wp.int32(0)
                d = wp.float64(1.0)
            inv = wp.float64(1.0) / wp.sqrt(d)
            M[wp.static(_tri(j, j))] = inv
            for i in range(wp.static(j + 1), wp.static(size)):
                v = M[wp.static(_tri(i, j))]
                for k in range(wp.static(j)):
                    v = v - M[wp.static(_tri(i, k))] * M[wp.static(_tri(j, k))]
                M[wp.static(_tri(i, j))] = v * inv
        return M, ok

    def solve(L, b):
        y = b
        for i in range(wp.static(size)):
            v = y[i]
            for k in range(wp.static(i)):
                v = v - L[wp.static(_tri(i, k))] * y[k]
            y[i] = v * L[wp.static(_tri(i, i))]
        for ii in range(wp.static(size)):
            v = y[wp.static(size - 1 - ii)]
            for k in range(wp.static(size - ii), wp.static(size)):
                v = v - L[wp.static(_tri(k, size - 1 - ii))] * y[k]
            y[wp.static(size - 1 - ii)] = v * L[wp.static(_tri(size - 1 - ii, size - 1 - ii))]
        return y

    # the storage types as annotations (this module's string annotations cannot name closure variables)
    factor.__annotations__ = {"M": packed}
    solve.__annotations__ = {"L": packed, "b": vector, "return": vector}
    return wp.func(factor), wp.func(solve)


_cholesky_6, _cholesky_solve_6 = _cholesky_of_size(6)
_cholesky_12, _cholesky_solve_12 = _cholesky_of_size(12)


@wp.func
def _cholesky_packed(M: vec78d, n: int):
    """L L^T = M for a packed symmetric 12 x 12 matrix whose rows and columns from n on (n = 3 n_st) are
    those of the identity, as _newton_matrix builds them. Returns (L, ok), L packed with the reciprocals of
    its diagonal in place of the diagonal (the solves multiply; a float64 division costs ~10 operations on a
    GPU); ok = 0 if a pivot is not positive and finite (L is then garbage and the caller stops).

    Why fully unrolled (wp.static loops, constant indices): with run-time indices the factorisation costs
    ~2.5x more on the CPU (every access through memory), and on a GPU constant indices let the compiler keep
    the factor in registers instead of local memory. Why two sizes, the leading 6 x 6 block for one or two
    stance legs (a trot) and the whole 12 x 12 otherwise: the factor of the identity part is the identity,
    entries left as M has them (1 on the diagonal, exact zeros below it and beside the stance block), so the
    6 x 6 factor of a trot is bit for bit the 12 x 12 one at ~1/8 of its multiply-adds; each size is one
    straight-line block (a run-time test per leg block inside one unrolled 12 x 12 left ptxas spilling 1.5 KB
    more per thread), and a warp runs both only where its threads have both kinds of stance.
    """
    if n <= 6:
        return _cholesky_6(M)
    return _cholesky_12(M)


@wp.func
def _cholesky_solve(L: vec78d, b: vec12d, n: int) -> vec12d:
    """x with L L^T x = b (forward then backward substitution, unrolled; L from _cholesky_packed with the
    same n). Entries n.. of b must be +0 (they are: the right-hand sides write the stance entries only);
    those of x are then +0, as the full 12 x 12 substitution gives them (its terms from row n on are exact
    zeros, which leave every other entry unchanged), so the 6-variable solve of _cholesky_packed's small
    size gives the same bits."""
    if n <= 6:
        return _cholesky_solve_6(L, b)
    return _cholesky_solve_12(L, b)


@wp.func
def _leg(v: vec12d, p: int) -> wp.vec3d:
    return wp.vec3d(v[3 * p], v[3 * p + 1], v[3 * p + 2])


@wp.func
def _inf_norm3(v: wp.vec3d) -> wp.float64:
    return wp.max(wp.abs(v[0]), wp.max(wp.abs(v[1]), wp.abs(v[2])))


@wp.func
def _step_limit(v: wp.float64, dv: wp.float64, alpha: wp.float64) -> wp.float64:
    """min(alpha, largest a with v + a dv >= 0)."""
    if v + alpha * dv < wp.float64(0.0):  # divide only where the row limits the step
        return -v / dv
    return alpha


@wp.func
def _tau_c(j: int) -> int:
    """Joint (0, 1, 2) of a torque row of kind j; 0 for the other kinds (whose normal ignores the row)."""
    if j >= _TAU_LO:
        return j - _TAU_LO
    if j >= _TAU_UP:
        return j - _TAU_UP
    return 0


@wp.func
def _normal(j: int, t: wp.vec3d, c1: wp.float64, c2: wp.float64) -> wp.vec3d:
    """Unit normal of a row of kind j: friction (c1 = 1 / sqrt(1 + mu^2), c2 = mu c1), normal force, or
    +-t, t the unit torque-map row of joint _tau_c(j) of the leg.

    Why decoded from the kind instead of stored per row: a 48 x 3 float64 table (1152 B) was the largest
    local array of each thread; the friction and normal-force normals are constants and a leg's torque
    normals are 3 rows, so the table shrinks to 12 x 3 (tn) for the same bits (-(row / n) = -row / n)."""
    if j == _FX_UP:
        return wp.vec3d(c1, wp.float64(0.0), -c2)
    if j == _FX_LO:
        return wp.vec3d(-c1, wp.float64(0.0), -c2)
    if j == _FY_UP:
        return wp.vec3d(wp.float64(0.0), c1, -c2)
    if j == _FY_LO:
        return wp.vec3d(wp.float64(0.0), -c1, -c2)
    if j == _FZ_UP:
        return wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(1.0))
    if j == _FZ_LO:
        return wp.vec3d(wp.float64(0.0), wp.float64(0.0), wp.float64(-1.0))
    if j < _TAU_LO:
        return t
    return -t


@wp.func
def _row_bit(leg: int, kind: int) -> wp.int64:
    """The bit of row kind `kind` (0 .. 11) of leg `leg` (0 .. 3) in an active-set word.

    Why by (leg, kind) and not by the row's place in the compacted list: the place shifts whenever an
    earlier row comes or goes (a stance leg, a torque row with an infinite bound), the pair names the same
    constraint from one step to the next."""
    return wp.int64(1) << wp.int64(_KINDS_PER_LEG * leg + kind)


@wp.func
def _stance_bits(contact: wp.vec4i) -> wp.int64:
    """The stance-leg field of an active-set word: bit 48 + leg for each leg with contact[leg] != 0."""
    bits = wp.int64(0)
    for leg in range(4):
        if contact[leg] != 0:
            bits = bits | (wp.int64(1) << (_STANCE_SHIFT + wp.int64(leg)))
    return bits


@wp.func
def warm_set_on_legs(warm_set: wp.int64, contact: wp.vec4i) -> wp.int64:
    """An active-set word moved to the stance legs `contact`: its rows of the legs still in stance, and the
    stance field of `contact` (a leg that touched down starts with none of its rows active); NO_WARM_SET
    without a stance leg or without a set. The same word where the stance legs have not changed.

    Why: :func:`solve_stance_qp` tries a warm set only for the stance legs it was made for, so every touchdown
    and lift-off solves cold; given this word instead it tries the old set there too (accepted at 71 % of the
    leg switches of a trot <-> jump rollout, at 49 % in tests/test_warp_controller.py's loop with random
    residuals). ControllerConfig.qp_warm_across_leg_switches uses it; off, since it did not pay on a GPU."""
    if warm_set == NO_WARM_SET:
        return NO_WARM_SET
    rows = wp.int64(0)
    for leg in range(4):
        if contact[leg] != 0:
            rows = rows | (_LEG_ROW_BITS << wp.int64(_KINDS_PER_LEG * leg))
    stance = _stance_bits(contact)
    if stance == wp.int64(0):
        return NO_WARM_SET
    return (warm_set & rows) | stance


@wp.func
def params_valid(params: StanceQPParams) -> bool:
    """The constants are usable (INVALID_INPUT otherwise): mass > 0, finite gravity, mu >= 0, reg >= 0,
    finite weights >= 0, no NaN force bound. (Every stance-QP kernel checks them per env.)"""
    w = params.weights
    valid = wp.isfinite(params.mass) and params.mass > 0.0
    valid = valid and wp.isfinite(params.gravity) and wp.isfinite(params.mu) and params.mu >= 0.0
    valid = valid and wp.isfinite(params.reg) and params.reg >= 0.0
    valid = valid and wp.isfinite(w) and wp.min(w) >= 0.0
    return valid and not wp.isnan(params.f_min) and not wp.isnan(params.f_max)


@wp.func
def env_inputs_valid(
    params: StanceQPParams,
    b: int,
    foot_pos_rel: wp.array2d(dtype=wp.vec3),
    desired_acc: wp.array2d(dtype=wp.float32),
    inertia_world: wp.array(dtype=wp.mat33),
    use_torque_rows: wp.int32,
    torque_blocks: wp.array2d(dtype=wp.mat33),
    torque_lower: wp.array2d(dtype=wp.float32),
    torque_upper: wp.array2d(dtype=wp.float32),
) -> bool:
    """Env b's problem is usable (INVALID_INPUT otherwise): the constants (:func:`params_valid`), finite feet,
    accelerations and inertia, and with torque rows finite torque maps and no NaN torque bound (an infinite
    bound is no row). The kernels that read their problem from the arrays themselves (tiled, lanes) call it;
    solve_stance_qp checks the same values as it is given them."""
    valid = params_valid(params)
    for leg in range(4):
        valid = valid and wp.isfinite(foot_pos_rel[b, leg])
    for i in range(6):
        valid = valid and wp.isfinite(desired_acc[b, i])
    valid = valid and wp.isfinite(inertia_world[b])
    if use_torque_rows != 0:
        for leg in range(4):
            valid = valid and wp.isfinite(torque_blocks[b, leg])
        for i in range(12):
            valid = valid and not wp.isnan(torque_lower[b, i]) and not wp.isnan(torque_upper[b, i])
    return valid


@wp.func
def leg_curvature(pr: wp.vec3d, ql: wp.vec3d, qa: wp.vec3d, reg: wp.float64) -> wp.float64:
    """The largest diagonal entry of stance leg p's Hessian block 2 (Q_lin + S^T Q_ang S + reg I), S = skew(r_p)
    (the objective is divided by the largest over the stance legs)."""
    hx = ql[0] + qa[1] * pr[2] * pr[2] + qa[2] * pr[1] * pr[1]
    hy = ql[1] + qa[0] * pr[2] * pr[2] + qa[2] * pr[0] * pr[0]
    hz = ql[2] + qa[0] * pr[1] * pr[1] + qa[1] * pr[0] * pr[0]
    return wp.float64(2.0) * (wp.max(hx, wp.max(hy, hz)) + reg)


@wp.func
def mehrotra_sigma(mu_aff: wp.float64, mu: wp.float64) -> wp.float64:
    """Mehrotra's centring parameter (mu_aff / mu)^3, clipped to [0, 1]; 0 when mu is 0."""
    sigma = wp.float64(0.0)
    if mu > wp.float64(0.0):
        sigma = wp.min(wp.max(mu_aff / mu, wp.float64(0.0)), wp.float64(1.0))
        sigma = sigma * sigma * sigma
    return sigma


@wp.func
def _weighted_wrench_error(x: vec12d, n_st: int, r: mat43d, wl_q: wp.vec3d, wa_q: wp.vec3d, bl: wp.vec3d,
                           ba: wp.vec3d):
    """Q (A x - b) split into its force and moment parts: the wrench the stance legs' forces x make about
    the COM, minus the one asked for, weighted."""
    fsum = wp.vec3d()
    tsum = wp.vec3d()
    for p in range(n_st):
        xl = _leg(x, p)
        fsum = fsum + xl
        tsum = tsum + wp.cross(r[p], xl)
    return wp.cw_mul(wl_q, fsum - bl), wp.cw_mul(wa_q, tsum - ba)


@wp.func
def _gradient(x: vec12d, n_st: int, r: mat43d, wl_q: wp.vec3d, wa_q: wp.vec3d, kreg: wp.float64, bl: wp.vec3d,
              ba: wp.vec3d) -> vec12d:
    """Gradient of the scaled objective, 2 kappa (A^T Q (A x - b) + reg x), through the 6 x 12 wrench map."""
    el, ea = _weighted_wrench_error(x, n_st, r, wl_q, wa_q, bl, ba)
    out = vec12d()
    for p in range(n_st):
        gl = el + wp.cross(ea, r[p]) + kreg * _leg(x, p)  # S_p^T ea = ea x r_p
        for c in range(3):
            out[3 * p + c] = gl[c]
    return out


@wp.func
def _newton_matrix(n_st: int, r: mat43d, wl_q: wp.vec3d, wa_q: wp.vec3d, kreg: wp.float64,
                   dblk: mat123d) -> vec78d:
    """Packed H + blockdiag(dblk): the scaled Hessian 2 kappa (A^T Q A + reg I) of the stance variables
    (block (p, q) is 2 kappa (Q_lin + S_p^T Q_ang S_q + reg I [p = q]), S_p = skew(r_p)) plus the 3 x 3 block
    rows 3p .. 3p + 2 of dblk on the diagonal of stance leg p; the variables after the 3 n_st stance ones
    (none when four legs are down) get identity rows, so their steps are exactly 0.

    Why rebuilt for every factorisation, fully unrolled (wp.static loops, constant indices), instead of
    copying a stored Hessian and adding to it at run-time indices: a packed 12 x 12 indexed at run time must
    live in local memory, and the stored Hessian, its modified copies (interior point and polish) and their
    factors were 5 x 624 B of each thread's stack, more than the L2 holds at 16384 envs. With constant
    indices the matrix is a set of scalars the compiler can keep in registers and factor in place; the
    rebuild costs ~300 flops per factorisation, a fraction of the Cholesky's ~650. (The sums are those of
    the former stored Hessian plus its diagonal blocks, in the same order, so the result is bit-identical.)
    """
    M = vec78d()
    for p in range(wp.static(4)):
        if p < n_st:
            sp_t = wp.transpose(wp.skew(r[p]))
            for q in range(wp.static(p + 1)):
                blk = wp.diag(wl_q) + sp_t @ wp.diag(wa_q) @ wp.skew(r[q])
                if wp.static(p == q):
                    blk = blk + wp.diag(wp.vec3d(kreg, kreg, kreg))
                    for ca in range(wp.static(3)):
                        for cb in range(wp.static(ca + 1)):
                            M[wp.static(_tri(3 * p + ca, 3 * p + cb))] = blk[ca, cb] + dblk[wp.static(3 * p + ca), cb]
                else:
                    for ca in range(wp.static(3)):
                        for cb in range(wp.static(3)):
                            M[wp.static(_tri(3 * p + ca, 3 * q + cb))] = blk[ca, cb]
        else:
            for c in range(wp.static(3)):
                M[wp.static(_tri(3 * p + c, 3 * p + c))] = wp.float64(1.0)
    return M


# ---------------------------------------------------------------------------------------------------
# the solver for one environment
# ---------------------------------------------------------------------------------------------------


@wp.func
def solve_stance_qp(
    params: StanceQPParams,
    foot_pos_rel: mat43f,
    contact: wp.vec4i,
    acc_lin: wp.vec3,
    acc_ang: wp.vec3,
    inertia_world: wp.mat33,
    use_torque_rows: wp.int32,
    torque_blocks: mat123f,
    torque_lower: vec12f,
    torque_upper: vec12f,
    warm_set: wp.int64 = NO_WARM_SET,
    defer_cold: wp.int32 = 0,
) -> StanceQPSolution:
    """Build and solve the stance-force QP of one environment (callable from any Warp kernel).

    Args:
        params: the constants (:class:`StanceQPParams`).
        foot_pos_rel: ``mat43f`` (``wp.types.matrix((4, 3), wp.float32)``), row = leg FL, FR, RL, RR:
            foot position minus COM, world frame, m.
        contact: ``wp.vec4i``, nonzero for a stance leg.
        acc_lin: desired COM acceleration without gravity, world frame (``desired_acc[:3]``).
        acc_ang: desired angular acceleration, world frame (``desired_acc[3:]``).
        inertia_world: inertia about the COM in the world frame, R I_body R^T.
        use_torque_rows: nonzero to add the joint-torque rows (else the three next arguments are unused).
        torque_blocks: ``mat123f`` (``wp.types.matrix((12, 3), wp.float32)``): rows 3 i .. 3 i + 2 are the
            3 x 3 block M_i of leg i with tau_i = M_i f_i (M_i = -J_i^T R^T: the diagonal blocks of
            ``build_centroidal_qp``'s torque_map).
        torque_lower, torque_upper: ``vec12f`` joint-torque bounds (leg-major, as torque_map's rows); they
            are widened to contain 0 (min(lower, 0), max(upper, 0)); +-inf means no bound, NaN is invalid.
        warm_set: the ``active_set`` of the previous solve of this environment (0: none, solve cold). If it
            fits this problem (same stance legs; every row it names present) the polish is tried on it
            first, without the interior point; the answer is taken only if it passes the polish's own
            acceptance test, so it is the optimum the cold solve finds, and otherwise the cold solve runs
            from the start, unchanged (see "warm start" in the body).
        defer_cold: nonzero to stop where the interior point would start (no warm try, or a rejected one)
            and return status :data:`DEFERRED` (``warm`` says which), leaving the cold solve to a later call
            without it. Why: on a GPU a warp waits for its slowest thread, so one cold solve among 32 warm
            ones costs the warp a cold solve; solving the deferred few in a second launch over a compacted
            list of environments lets the warm ones finish at warm-start cost. A rejected warm try leaves
            no trace, so the later call may pass ``warm_set`` 0 and gets the same answer.

    Returns:
        :class:`StanceQPSolution` (forces, duals, status, iterations).
    """
    sol = StanceQPSolution()
    sol.forces = mat43f()
    sol.duals = vec32f()
    sol.status = _INVALID_INPUT
    sol.iterations = 0
    sol.active_set = wp.int64(0)
    sol.warm = _WARM_NONE

    # ---- validation: INVALID_INPUT leaves zero forces ----
    w = params.weights
    valid = params_valid(params)
    valid = valid and wp.isfinite(foot_pos_rel) and wp.isfinite(acc_lin) and wp.isfinite(acc_ang)
    valid = valid and wp.isfinite(inertia_world)
    if use_torque_rows != 0:
        valid = valid and wp.isfinite(torque_blocks)
        valid = valid and not wp.isnan(torque_lower) and not wp.isnan(torque_upper)
    if not valid:
        return sol

    zero = wp.float64(0.0)
    one = wp.float64(1.0)
    two = wp.float64(2.0)

    # ---- scaling: forces in units of F = m g, objective with unit largest curvature ----
    m = wp.float64(params.mass)
    g = wp.float64(params.gravity)
    F = m * wp.max(g, one)
    invF = one / F
    bl = (m * invF) * (wp.vec3d(acc_lin) + wp.vec3d(zero, zero, g))
    ba = invF * (wp.mat33d(inertia_world) @ wp.vec3d(acc_ang))
    ql = wp.vec3d(wp.float64(w[0]), wp.float64(w[1]), wp.float64(w[2]))
    qa = wp.vec3d(wp.float64(w[3]), wp.float64(w[4]), wp.float64(w[5]))
    reg = wp.float64(params.reg)
    r_all = mat43d(foot_pos_rel)
    fmax = params.f_max
    fmin = params.f_min

    # ---- stance legs, compacted: legs[p] is the leg of stance index p ----
    legs = wp.vec4i()
    r = mat43d()
    n_st = wp.int32(0)
    hdiag = zero
    for leg in range(4):
        if contact[leg] != 0:
            if fmin[leg] > fmax[leg]:
                sol.status = _PRIMAL_INFEASIBLE
                return sol
            legs[n_st] = leg
            pr = r_all[leg]
            r[n_st] = pr
            n_st += 1
            hdiag = wp.max(hdiag, leg_curvature(pr, ql, qa, reg))
    stance_bits = _stance_bits(contact)
    n_var = 3 * n_st  # the stance variables: the Newton systems are solved on these alone
    kappa = one
    if hdiag > zero:
        kappa = one / hdiag
    k2 = two * kappa
    wl_q = k2 * ql  # 2 kappa Q_lin
    wa_q = k2 * qa  # 2 kappa Q_ang
    kreg = k2 * reg

    # ---- rows with a finite bound, per stance leg: kind rid[k] (its unit normal: _normal), bound brow[k] ----
    muv = wp.float64(params.mu)
    c1 = one / wp.sqrt(one + muv * muv)
    c2 = muv * c1
    brow = vec48d()
    rid = vec48i()
    off = wp.vec4i()
    cnt = wp.vec4i()
    tnorm = vec12d()  # length of each torque-map row (its multiplier is unscaled by it)
    tn = mat123d()  # the unit torque-map rows of the stance legs (see _normal)
    n_rows = wp.int32(0)
    for p in range(n_st):
        leg = legs[p]
        off[p] = n_rows
        rid[n_rows] = _FX_UP
        rid[n_rows + 1] = _FX_LO
        rid[n_rows + 2] = _FY_UP
        rid[n_rows + 3] = _FY_LO
        n_rows += 4
        if wp.isfinite(fmax[leg]):
            brow[n_rows] = wp.float64(fmax[leg]) * invF
            rid[n_rows] = _FZ_UP
            n_rows += 1
        if wp.isfinite(fmin[leg]):
            brow[n_rows] = -wp.float64(fmin[leg]) * invF
            rid[n_rows] = _FZ_LO
            n_rows += 1
        if use_torque_rows != 0:
            for c in range(3):
                row = wp.vec3d(torque_blocks[3 * leg + c])
                nrm = wp.length(row)
                if nrm > _TORQUE_ROW_MIN:
                    tnorm[3 * p + c] = nrm
                    tn[3 * p + c] = row / nrm
                    up = wp.max(torque_upper[3 * leg + c], 0.0)
                    lo = wp.min(torque_lower[3 * leg + c], 0.0)
                    if wp.isfinite(up):
                        brow[n_rows] = wp.float64(up) * invF / nrm
                        rid[n_rows] = _TAU_UP + c
                        n_rows += 1
                    if wp.isfinite(lo):
                        brow[n_rows] = -wp.float64(lo) * invF / nrm
                        rid[n_rows] = _TAU_LO + c
                        n_rows += 1
        cnt[p] = n_rows - off[p]

    # ---- initial point: the stance legs share the weight; its slacks and multipliers are set where the
    # interior point starts (below), since a warm try that is accepted needs neither ----
    x = vec12d()
    s = vec48d()
    lam = vec48d()
    for p in range(n_st):
        z0 = wp.max(bl[2], zero) / wp.float64(n_st)
        leg = legs[p]
        if wp.isfinite(fmax[leg]):
            z0 = wp.min(z0, wp.float64(fmax[leg]) * invF)
        if wp.isfinite(fmin[leg]):
            z0 = wp.max(z0, wp.float64(fmin[leg]) * invF)
        x[3 * p + 2] = z0
    inv_rows = one / wp.float64(wp.max(n_rows, 1))
    tol = wp.float64(params.tol)
    polish_tol = wp.max(wp.float64(params.polish_tol), tol)

    converged = wp.int32(0)
    infeasible = wp.int32(0)
    iters = wp.int32(0)
    attempts = wp.int32(0)
    last_guess = wp.int64(0)
    rp = vec48d()  # primal residual C x + s - beta, then the corrector's slack step (in the polish: see there)
    inv_s = vec48d()  # 1 / s (a product is cheaper than a float64 division, on a GPU by far)
    corr = vec48d()  # Mehrotra's second-order term ds_aff dlam_aff, then the corrector's multiplier step
    lp = vec48d()  # the polish's multipliers
    dblk = mat123d()  # rows 3p .. 3p + 2: sum_j w_j a_j a_j^T of stance leg p (in the polish: rho_j)
    # (Everything is written out in this one function: a helper taking these arrays by value would get
    # its own copies of them in local memory on a GPU.)

    # ---- warm start: does the previous step's active set fit this problem? ----
    # It fits when it was made for the same stance legs and every row it names is one of this problem's
    # rows. Why the same stance legs: a touchdown or lift-off changes the variables and moves load between
    # the legs, so the old set is often wrong there, and a rejected try costs ~0.6 of a cold solve on top
    # of it (3 guesses); starting those steps cold keeps a solve where the legs change at one cold solve.
    # (Measured alternative: the set with the swing legs' bits dropped was accepted at 71 % of the leg
    # switches of a trot <-> jump rollout and rejected at 28 %.) Why every named row present: a torque row
    # whose bound became infinite is no constraint, its bit cannot be honoured. Either test only saves
    # work: correctness never rests on it, since a warm answer is accepted only by the polish's own test
    # (and the cold solve follows if not).
    new_set = wp.int64(0)
    warm_try = wp.int32(0)
    if warm_set != wp.int64(0) and n_rows > 0 and (warm_set & ~_ROW_BITS) == stance_bits:
        named = warm_set & _ROW_BITS
        for p in range(n_st):
            for k in range(off[p], off[p] + cnt[p]):
                bit = _row_bit(legs[p], rid[k])
                if (named & bit) != wp.int64(0):
                    named = named ^ bit
        if named == wp.int64(0):
            warm_try = 1
    if defer_cold != 0 and warm_try == 0 and n_rows > 0:
        sol.status = _DEFERRED
        return sol
    warm_outcome = _WARM_NONE
    # The interior point's iteration `it` (a while loop: a rejected warm try runs iteration 0 again, cold).
    # rd, rhs: the row pass's r_d and the Newton right-hand side, written in place (entries 3 n_st.. stay 0).
    # Why not rebuilt in each iteration: assigned inside the `if` below they would be copied at its end
    # (192 B more local memory per thread on a GPU).
    rd = vec12d()
    rhs = vec12d()
    it = wp.int32(0)
    while True:
        iters = it
        # the row pass's scalar results (the warm try needs none of them: it goes straight to the polish)
        n_rd = zero
        prim = zero
        comp = zero
        mu_sum = zero
        d_scale = one
        p_scale = one
        if warm_try == 0:
            if it == 0:
                # the interior point's start (first cold iteration; x is still the initial point, which a
                # rejected warm try leaves as it was): slacks >= _S0, multipliers 1
                for p in range(n_st):
                    xl = _leg(x, p)
                    for k in range(off[p], off[p] + cnt[p]):
                        s[k] = wp.max(brow[k] - wp.dot(_normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2), xl),
                                      _S0)
                        lam[k] = one
            # ---- one pass over the rows: residuals r_d = grad + C^T lam and r_p = C x + s - beta,
            # complementarity, the Newton matrix's diagonal blocks and the predictor's right-hand side ----
            g_x = _gradient(x, n_st, r, wl_q, wa_q, kreg, bl, ba)
            n_grad = zero
            n_ctl = zero
            n_rd = zero
            n_x = zero
            prim = zero
            comp = zero
            mu_sum = zero
            for p in range(n_st):
                xl = _leg(x, p)
                ctl = wp.vec3d()
                vp = wp.vec3d()
                blk = wp.mat33d()
                for k in range(off[p], off[p] + cnt[p]):
                    a = _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                    sk = s[k]
                    lk = lam[k]
                    ctl = ctl + lk * a
                    rpk = wp.dot(a, xl) + sk - brow[k]
                    rp[k] = rpk
                    prim = wp.max(prim, wp.abs(rpk))
                    comp = wp.max(comp, wp.min(sk, lk))
                    mu_sum = mu_sum + sk * lk
                    isk = one / sk
                    wk = lk * isk
                    inv_s[k] = isk
                    blk = blk + wk * wp.outer(a, a)
                    vp = vp + (wk * (rpk - sk)) * a  # predictor (r_c = s lam): lam (r_p - s) / s
                gl = _leg(g_x, p)
                rdl = gl + ctl
                for c in range(3):
                    rd[3 * p + c] = rdl[c]
                    rhs[3 * p + c] = -rdl[c] - vp[c]
                    dblk[3 * p + c] = blk[c]
                n_rd = wp.max(n_rd, _inf_norm3(rdl))
                n_grad = wp.max(n_grad, _inf_norm3(gl))
                n_ctl = wp.max(n_ctl, _inf_norm3(ctl))
                n_x = wp.max(n_x, _inf_norm3(xl))
            d_scale = one + wp.max(n_grad, n_ctl)
            p_scale = one + n_x

        # ---- active-set polish, once the interior point is loosely converged ----
        # Why: the interior point alone stops at a complementarity of ~tol, and the reg-only curvature
        # (~1e-5 scaled) of A's null space turns a leftover multiplier of 1e-9 into a force error of ~1e-4
        # relative; for the same reason a row can be active with a multiplier of ~1e-6 while its slack is
        # still large, so the usual guess (active where lam > s) can miss it. The equality QP of a guessed
        # active set has the exact answer: it is solved by an augmented Lagrangian (penalty _RHO on the
        # active rows, one factorisation per guess, steps in residual form), which copes with dependent
        # active rows. Up to _POLISH_PASSES guesses are tried, each correcting the previous one by one row,
        # as the dual active-set method of Goldfarb and Idnani does: if a multiplier is negative, the
        # multipliers go from those of the last guess that had none negative (rp: those of the interior
        # point at first) towards this guess's until the first reaches 0, and that row is dropped; else
        # the most violated row is added. Why one row at a time: dropping every negative row and adding
        # every violated one at once (as before) cycled where the guess was far off (the unconstrained
        # answer violates rows that are inactive at the optimum, and dropping a wrongly added row together
        # with a truly active one): the slowest solves ran 4 attempts of up to 6 guesses, mostly from the
        # same guess, and some fell back on the interior point; one row at a time, no attempt failed on
        # 81920 random and 11072 closed-loop instances (see _POLISH_PASSES), and most take one guess as
        # before. The answer is accepted only if it is
        # stationary and primal feasible to tol, meets its active rows as equalities to tol and its
        # multipliers are >= 0 (to tol kreg: see tol_neg): a KKT point, so the optimum (reg > 0 makes it
        # unique). (Meeting the active rows was not tested before the warm start, whose multipliers start
        # far off; from the interior point's it failed in 2 of 8 100 random instances, whose forces the
        # next pass then brought from 5.7e-4 to 4e-5 N of proxsuite's.)
        # corr is free here (the predictor below recomputes it) and holds the active rows' penalties; rp
        # too (rebuilt if the polish fails) and holds the multipliers the drops start from.
        # The warm try is the same polish on the previous step's set, its multipliers from 0 (as those of
        # the rows a pass adds; where 4 iterations leave an active row unmet, the next pass goes on).
        guess = wp.int32(0)
        if warm_try != 0:
            guess = _GUESS_WARM
        elif n_rows > 0 and attempts < _POLISH_ATTEMPTS:
            loose = n_rd <= polish_tol * d_scale and prim <= polish_tol * p_scale
            if loose and (comp <= polish_tol or it >= _POLISH_LATE):
                # the guess: active where lam > s (rows as bits of their place k), tried if it is new
                guess_rows = wp.int64(0)
                for k in range(n_rows):
                    if lam[k] > s[k]:
                        guess_rows = guess_rows | (wp.int64(1) << wp.int64(k))
                if attempts == 0 or guess_rows != last_guess:
                    guess = _GUESS_IP
                    last_guess = guess_rows
        if guess != 0:
            n_passes = wp.int32(_POLISH_PASSES)
            if guess == _GUESS_WARM:
                n_passes = wp.int32(_WARM_PASSES)
                for p in range(n_st):
                    for k in range(off[p], off[p] + cnt[p]):
                        corr[k] = zero
                        lp[k] = zero
                        rp[k] = zero
                        if (warm_set & _row_bit(legs[p], rid[k])) != wp.int64(0):
                            corr[k] = _RHO
            else:
                attempts += 1
                for k in range(n_rows):
                    corr[k] = zero
                    lp[k] = zero
                    rp[k] = zero
                    if lam[k] > s[k]:
                        corr[k] = _RHO
                        lp[k] = lam[k]
                        rp[k] = lam[k]
            xp = x
            accepted = wp.int32(0)
            for _pass in range(n_passes):
                for p in range(n_st):
                    blk = wp.mat33d()
                    for k in range(off[p], off[p] + cnt[p]):
                        a = _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                        blk = blk + corr[k] * wp.outer(a, a)
                    for c in range(3):
                        dblk[3 * p + c] = blk[c]
                Lp, okp = _cholesky_packed(_newton_matrix(n_st, r, wl_q, wa_q, kreg, dblk), n_var)
                if okp == 0:
                    break
                for _t in range(wp.int32(_POLISH_ITERS)):
                    # minimise the augmented Lagrangian for the current multipliers (one exact Newton
                    # step), then update them
                    gvec = _gradient(xp, n_st, r, wl_q, wa_q, kreg, bl, ba)
                    rhs_p = vec12d()
                    for p in range(n_st):
                        xl = _leg(xp, p)
                        v = wp.vec3d()
                        for k in range(off[p], off[p] + cnt[p]):
                            if corr[k] > zero:
                                a = _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                                v = v + (lp[k] + _RHO * (wp.dot(a, xl) - brow[k])) * a
                        for c in range(3):
                            rhs_p[3 * p + c] = -gvec[3 * p + c] - v[c]
                    xp = xp + _cholesky_solve(Lp, rhs_p, n_var)
                    for p in range(n_st):
                        xl = _leg(xp, p)
                        for k in range(off[p], off[p] + cnt[p]):
                            if corr[k] > zero:
                                a = _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                                lp[k] = lp[k] + _RHO * (wp.dot(a, xl) - brow[k])
                # acceptance: stationarity, then primal feasibility of every row, the active rows met and the
                # multipliers' sign
                gvec = _gradient(xp, n_st, r, wl_q, wa_q, kreg, bl, ba)
                p_rd = zero
                p_grad = zero
                p_ctl = zero
                p_x = zero
                for p in range(n_st):
                    ctl = wp.vec3d()
                    for k in range(off[p], off[p] + cnt[p]):
                        if corr[k] > zero:
                            ctl = ctl + lp[k] * _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                    gl = _leg(gvec, p)
                    p_rd = wp.max(p_rd, _inf_norm3(gl + ctl))
                    p_grad = wp.max(p_grad, _inf_norm3(gl))
                    p_ctl = wp.max(p_ctl, _inf_norm3(ctl))
                    p_x = wp.max(p_x, _inf_norm3(_leg(xp, p)))
                if not wp.isfinite(xp) or not wp.isfinite(lp) or p_rd > tol * (one + wp.max(p_grad, p_ctl)):
                    break
                tol_p = tol * (one + p_x)
                # a multiplier of -eps moves x by up to eps / kreg along the reg-only directions: judge
                # its sign on that scale, floored at the rounding of the _RHO-scaled updates
                tol_neg = wp.max(tol * kreg, _NEG_FLOOR)
                changed = wp.int32(0)
                unmet = wp.int32(0)
                k_drop = wp.int32(-1)
                t_drop = one
                k_add = wp.int32(-1)
                v_add = tol_p
                for p in range(n_st):
                    xl = _leg(xp, p)
                    for k in range(off[p], off[p] + cnt[p]):
                        j = rid[k]
                        viol = wp.dot(_normal(j, tn[3 * p + _tau_c(j)], c1, c2), xl) - brow[k]
                        if corr[k] > zero:
                            if lp[k] < -tol_neg:  # pulls the wrong way: not active
                                # where on the way from rp (>= 0) to lp this multiplier crosses 0 (ties:
                                # the most negative, e.g. rows added or warm, whose rp is 0)
                                t = rp[k] / (rp[k] - lp[k])
                                if k_drop < 0 or t < t_drop or (t == t_drop and lp[k] < lp[k_drop]):
                                    k_drop = k
                                    t_drop = t
                            elif wp.abs(viol) > tol_p:
                                # an active row not yet met as an equality (the augmented Lagrangian
                                # has not converged: multipliers started far off): another pass, same set
                                unmet = 1
                        elif viol > v_add:
                            k_add = k  # the most violated row
                            v_add = viol
                if k_drop >= 0:
                    # drop one row: the multipliers go from rp towards lp until the first reaches 0 (its
                    # row is dropped); the next guess starts from there (rp, and lp for its iterations)
                    for k in range(n_rows):
                        if corr[k] > zero:
                            rp[k] = wp.max(rp[k] + t_drop * (lp[k] - rp[k]), zero)
                            lp[k] = rp[k]
                    corr[k_drop] = zero
                    lp[k_drop] = zero
                    rp[k_drop] = zero
                    changed = 1
                elif unmet != 0:
                    changed = 1  # the same guess again, its augmented Lagrangian goes on
                elif k_add >= 0:
                    # multipliers >= 0: the point later drops start from; add the most violated row
                    for k in range(n_rows):
                        rp[k] = wp.max(lp[k], zero)
                    corr[k_add] = _RHO  # violated: active
                    changed = 1
                if changed == 0:
                    accepted = 1
                    break
            if accepted != 0:
                x = xp
                new_set = stance_bits  # the verified active set, the next step's warm start
                for p in range(n_st):
                    for k in range(off[p], off[p] + cnt[p]):
                        lam[k] = wp.max(lp[k], zero)
                        if corr[k] > zero:
                            new_set = new_set | _row_bit(legs[p], rid[k])
                if guess == _GUESS_WARM:
                    warm_outcome = _WARM_ACCEPTED
                converged = 1
                break
            if guess == _GUESS_WARM:
                if defer_cold != 0:
                    sol.status = _DEFERRED
                    sol.warm = _WARM_REJECTED
                    return sol
                # rejected: iteration 0 again, cold. The warm try changed only corr, lp, rp and dblk, which
                # the row pass rebuilds (and sets the slacks and multipliers from the unchanged x), so the
                # cold solve is exactly the one without a warm set.
                warm_try = 0
                warm_outcome = _WARM_REJECTED
                continue
            # rejected: the polish used dblk for its penalty blocks and rp for multipliers; rebuild the
            # interior point's sum_j w_j a_j a_j^T and r_p exactly as the row pass did (same order, same
            # bits). Why not second arrays: they would add 672 B to every thread's local memory, while
            # this runs at most _POLISH_ATTEMPTS times per solve.
            for p in range(n_st):
                xl = _leg(x, p)
                blk = wp.mat33d()
                for k in range(off[p], off[p] + cnt[p]):
                    a = _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                    rp[k] = wp.dot(a, xl) + s[k] - brow[k]
                    blk = blk + (lam[k] * inv_s[k]) * wp.outer(a, a)
                for c in range(3):
                    dblk[3 * p + c] = blk[c]
        if n_rd <= tol * d_scale and prim <= tol * p_scale and comp <= tol:
            converged = 1
            break
        # ---- Farkas certificate of one leg: lam >= 0 with sum_j lam_j a_j ~ 0 and sum_j lam_j beta_j < 0.
        # The rows of different legs are independent, so the problem is infeasible exactly when one leg's
        # are; the multipliers of such a leg grow along a certificate, so more iterations cannot help ----
        if it >= _FARKAS_FROM and prim > polish_tol * p_scale:
            for p in range(n_st):
                v = wp.vec3d()
                lmax = zero
                lb = zero
                for k in range(off[p], off[p] + cnt[p]):
                    v = v + lam[k] * _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                    lmax = wp.max(lmax, lam[k])
                    lb = lb + lam[k] * brow[k]
                if lmax > zero and _inf_norm3(v) <= _CERT_TOL * lmax and lb < -_CERT_TOL * lmax:
                    infeasible = 1
            if infeasible != 0:
                break
        if it == params.max_iter:
            break
        mu = mu_sum * inv_rows

        # ---- Newton step: (H + C^T W C) dx = rhs, W = lam / s; predictor (affine scaling) first ----
        L, ok = _cholesky_packed(_newton_matrix(n_st, r, wl_q, wa_q, kreg, dblk), n_var)
        if ok == 0:
            break
        dx = _cholesky_solve(L, rhs, n_var)
        # its step length, with the sums for mu_aff and the corrector's right-hand side, which is
        # -r_d - sum_j a_j (lam r_p - r_c) / s with r_c = s lam + ds dlam - sigma mu: the part without
        # sigma (v1) and the factor of sigma mu (v2) are summed now, sigma is known after the pass
        alpha = one
        s2 = zero  # sum ds dlam
        v2 = vec12d()
        for p in range(n_st):
            dxl = _leg(dx, p)
            v1l = wp.vec3d()
            v2l = wp.vec3d()
            for k in range(off[p], off[p] + cnt[p]):
                a = _normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2)
                ds = -rp[k] - wp.dot(a, dxl)   # the row's slack step, then its multiplier's
                sk = s[k]
                lk = lam[k]
                isk = inv_s[k]
                dl = -lk - lk * isk * ds
                alpha = _step_limit(sk, ds, alpha)
                alpha = _step_limit(lk, dl, alpha)
                dsdl = ds * dl  # (not c2: that name holds mu c1 for _normal to the end)
                corr[k] = dsdl
                s2 = s2 + dsdl
                v1l = v1l + ((lk * (rp[k] - sk) - dsdl) * isk) * a
                v2l = v2l + isk * a
            for c in range(3):
                rhs[3 * p + c] = -rd[3 * p + c] - v1l[c]
                v2[3 * p + c] = v2l[c]
        # sum (s + a ds)(lam + a dlam) = (1 - a) sum s lam + a^2 sum ds dlam, since s dlam + lam ds = -s lam
        mu_aff = ((one - alpha) * mu_sum + alpha * alpha * s2) * inv_rows
        smu = mehrotra_sigma(mu_aff, mu) * mu

        # ---- corrector, its step length, the update ----
        dx = _cholesky_solve(L, rhs - smu * v2, n_var)
        alpha = one
        for p in range(n_st):
            dxl = _leg(dx, p)
            for k in range(off[p], off[p] + cnt[p]):
                ds = -rp[k] - wp.dot(_normal(rid[k], tn[3 * p + _tau_c(rid[k])], c1, c2), dxl)
                dl = (smu - corr[k] - lam[k] * ds) * inv_s[k] - lam[k]
                rp[k] = ds
                corr[k] = dl
                alpha = _step_limit(s[k], ds, alpha)
                alpha = _step_limit(lam[k], dl, alpha)
        alpha = wp.min(one, _TAU_STEP * alpha)
        if not wp.isfinite(alpha) or not wp.isfinite(dx):
            break
        for k in range(n_rows):
            s[k] = s[k] + alpha * rp[k]
            lam[k] = lam[k] + alpha * corr[k]
        x = x + alpha * dx
        it += 1

    # ---- status ----
    status = wp.int32(_MAX_ITER)
    if converged != 0:
        status = wp.int32(_SOLVED)
    elif infeasible != 0:
        status = wp.int32(_PRIMAL_INFEASIBLE)
    sol.status = status
    sol.iterations = iters
    sol.warm = warm_outcome

    # ---- unscale: forces, and the multipliers of build_centroidal_qp's rows ----
    inv_kF = one / (kappa * F)
    el, ea = _weighted_wrench_error(x, n_st, r, wl_q, wa_q, bl, ba)
    forces = mat43f()
    duals = vec32f()
    for leg in range(4):
        if contact[leg] == 0:
            # swing leg: build_centroidal_qp's rows f_x = 0, f_y = 0, f_z = 0 carry minus the gradient
            grad = inv_kF * (el + wp.cross(ea, r_all[leg]))
            duals[5 * leg + 0] = wp.float32(-grad[0])
            duals[5 * leg + 2] = wp.float32(-grad[1])
            duals[5 * leg + 4] = wp.float32(-grad[2])
    yf = inv_kF * c1  # friction rows were divided by sqrt(1 + mu^2)
    for p in range(n_st):
        leg = legs[p]
        forces[leg] = wp.vec3(F * _leg(x, p))
        for k in range(off[p], off[p] + cnt[p]):
            j = rid[k]
            lk = lam[k]
            if j == _FX_UP or j == _FY_UP:
                duals[5 * leg + j] = wp.float32(yf * lk)
            elif j == _FX_LO or j == _FY_LO:
                duals[5 * leg + j] = wp.float32(-yf * lk)
            elif j == _FZ_UP:
                duals[5 * leg + 4] = duals[5 * leg + 4] + wp.float32(inv_kF * lk)
            elif j == _FZ_LO:
                duals[5 * leg + 4] = duals[5 * leg + 4] - wp.float32(inv_kF * lk)
            elif j < _TAU_LO:
                c = j - _TAU_UP
                duals[20 + 3 * leg + c] = duals[20 + 3 * leg + c] + wp.float32(inv_kF * lk / tnorm[3 * p + c])
            else:
                c = j - _TAU_LO
                duals[20 + 3 * leg + c] = duals[20 + 3 * leg + c] - wp.float32(inv_kF * lk / tnorm[3 * p + c])
    if not wp.isfinite(forces) or not wp.isfinite(duals):
        forces = mat43f()
        duals = vec32f()
        new_set = wp.int64(0)
        if status == _SOLVED:
            sol.status = _MAX_ITER
    sol.active_set = new_set
    sol.forces = forces
    sol.duals = duals
    return sol


@wp.kernel(enable_backward=False)
def stance_qp_kernel(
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
    """One thread per environment b: forces[b] [4] vec3, status[b], iterations[b], duals[b] [32], warm[b]
    (a WarmStart value).

    Inputs: foot_pos_rel [B,4] vec3, contact [B,4] bool, desired_acc [B,6], inertia_world [B] mat33; torque
    rows (read only when use_torque_rows != 0): torque_blocks [B,4] mat33, torque_lower/upper [B,12].
    active_set [B]: read as the warm start when warm_start != 0, then overwritten with this solve's (always,
    so that a cold run also leaves the sets for a later warm one).
    """
    b = wp.tid()
    feet = mat43f()
    legs = wp.vec4i()
    for leg in range(4):
        feet[leg] = foot_pos_rel[b, leg]
        if contact[b, leg]:
            legs[leg] = 1
    acc_lin = wp.vec3(desired_acc[b, 0], desired_acc[b, 1], desired_acc[b, 2])
    acc_ang = wp.vec3(desired_acc[b, 3], desired_acc[b, 4], desired_acc[b, 5])
    blocks = mat123f()
    lower = vec12f()
    upper = vec12f()
    if use_torque_rows != 0:
        for leg in range(4):
            blk = torque_blocks[b, leg]
            for c in range(3):
                blocks[3 * leg + c] = blk[c]
        for i in range(12):
            lower[i] = torque_lower[b, i]
            upper[i] = torque_upper[b, i]
    warm_set = wp.int64(0)
    if warm_start != 0:
        warm_set = active_set[b]
    sol = solve_stance_qp(params, feet, legs, acc_lin, acc_ang, inertia_world[b], use_torque_rows, blocks,
                          lower, upper, warm_set)
    for leg in range(4):
        forces[b, leg] = sol.forces[leg]
    status[b] = wp.int64(sol.status)
    iterations[b] = sol.iterations
    for i in range(NUM_DUALS):
        duals[b, i] = sol.duals[i]
    active_set[b] = sol.active_set
    warm[b] = sol.warm


# ---------------------------------------------------------------------------------------------------
# torch-facing wrapper
# ---------------------------------------------------------------------------------------------------


def _per_leg_floats(value: float | Sequence[float] | torch.Tensor, name: str) -> tuple[float, ...]:
    if isinstance(value, torch.Tensor):
        value = value.detach().cpu().double().flatten().tolist()
    if isinstance(value, (int, float)):
        return (float(value),) * 4
    out = tuple(float(v) for v in value)
    if len(out) != 4:
        raise ValueError(f"{name} must be a scalar or 4 values (one per leg), got {len(out)}")
    return out


def check_int_or_none(value: object, name: str, lo: int, hi: int, what: str) -> None:
    """ValueError unless `value` is None or an int (not a bool) in lo .. hi; `what` says what it counts (the
    kernels' CUDA variants: register caps, blocks per SM)."""
    if value is not None and (isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi):
        raise ValueError(f"{name} must be an integer {lo} .. {hi} ({what}) or None, got {value!r}")


def make_stance_qp_params(
    mass: float,
    mu: float = 0.6,
    f_min: float | Sequence[float] | torch.Tensor = 10.0,
    f_max: float | Sequence[float] | torch.Tensor = 130.0,
    weights: Sequence[float] | torch.Tensor = CAJUN_WEIGHTS,
    reg: float = 1e-4,
    gravity: float = GRAVITY,
    max_iter: int = 50,
    tol: float = 1e-9,
    polish_tol: float = 1e-4,
) -> StanceQPParams:
    """A :class:`StanceQPParams` from Python values (the defaults of ``build_centroidal_qp``), validated.

    Why validate here: the kernel flags bad constants per environment as INVALID_INPUT, but a wrong
    configuration is a programming error better reported once, at construction.
    """
    fmin = _per_leg_floats(f_min, "f_min")
    fmax = _per_leg_floats(f_max, "f_max")
    if isinstance(weights, torch.Tensor):
        weights = weights.detach().cpu().double().flatten().tolist()
    w = tuple(float(v) for v in weights)
    if len(w) != 6:
        raise ValueError(f"weights must have 6 entries, got {len(w)}")
    if not (math.isfinite(mass) and mass > 0.0):
        raise ValueError(f"mass must be positive, got {mass}")
    if not (math.isfinite(mu) and mu >= 0.0):
        raise ValueError(f"mu must be >= 0, got {mu}")
    if not (math.isfinite(reg) and reg >= 0.0):
        raise ValueError(f"reg must be >= 0, got {reg}")
    if not all(math.isfinite(v) and v >= 0.0 for v in w):
        raise ValueError(f"weights must be finite and >= 0, got {w}")
    if any(math.isnan(v) for v in fmin + fmax):
        raise ValueError("f_min and f_max must not be NaN")
    if max_iter < 1:
        raise ValueError(f"max_iter must be >= 1, got {max_iter}")
    p = StanceQPParams()
    p.mass = float(mass)
    p.gravity = float(gravity)
    p.mu = float(mu)
    p.f_min = wp.vec4(*fmin)
    p.f_max = wp.vec4(*fmax)
    p.weights = vec6f(*w)
    p.reg = float(reg)
    p.max_iter = int(max_iter)
    p.tol = float(tol)
    p.polish_tol = float(polish_tol)
    return p


_CUDA_BLOCK_DIM = 32
"""CUDA threads per block. Why one warp: the kernel is latency-bound (one long-running thread per env, 255
registers each, so at most 8 warps fit on an SM anyway), and single-warp blocks spread any batch evenly
over all SMs (16384 envs: ~4 warps on each of an H100's 132 SMs; 1024 envs: 32 SMs busy instead of 4 with
256-thread blocks). One size for every batch also means one compiled variant of the module (Warp builds
one per block size)."""


def default_block_dim(device: torch.device, num_envs: int) -> int:
    """Threads per block: _CUDA_BLOCK_DIM on CUDA; on the CPU the launch is a serial loop (1)."""
    return _CUDA_BLOCK_DIM if device.type == "cuda" else 1


class StanceQPBatch:
    """What a batched stance-QP solver of ``num_envs`` environments shares, whichever kernel solves it
    (:class:`FusedStanceQP`, :class:`~locojump.controllers.stance_qp_tiled.TiledStanceQP`,
    :class:`~locojump.controllers.stance_qp_lanes.LanesStanceQP`): the constants (:func:`make_stance_qp_params`),
    the device, the preallocated outputs (``forces`` [B,4,3] float32, ``status`` [B] int64, ``iterations`` [B]
    int32, ``duals`` [B,32] float32, ``warm`` [B] int32 :class:`WarmStart`, ``active_set`` [B] int64), the checked
    kernel inputs of :meth:`solve`'s arguments, and :meth:`solve` itself.

    A subclass sets ``kernel`` (and ``block_dim``) and calls :meth:`warm_up`; :meth:`solve` launches it with
    the interface of :data:`stance_qp_kernel` over ``num_envs * threads_per_env`` threads, unless the subclass
    overrides :meth:`_launch` (the tiled kernel, which has another interface)."""

    threads_per_env = 1
    """Threads the kernel launches per environment."""

    def __init__(self, num_envs: int, device: str | torch.device,
                 constants: dict[str, float | Sequence[float] | torch.Tensor]) -> None:
        if num_envs < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs}")
        self.num_envs = num_envs
        self.device = torch.device(device)
        if self.device.type == "cuda" and self.device.index is None:
            self.device = torch.device("cuda", torch.cuda.current_device())
        self.params = make_stance_qp_params(**constants)
        wp.init()
        self.wp_device = wp.device_from_torch(self.device)
        B, dev = num_envs, self.device
        self.forces = torch.zeros(B, 4, 3, dtype=torch.float32, device=dev)
        self.status = torch.zeros(B, dtype=torch.int64, device=dev)
        self.iterations = torch.zeros(B, dtype=torch.int32, device=dev)
        self.duals = torch.zeros(B, NUM_DUALS, dtype=torch.float32, device=dev)
        self.warm = torch.zeros(B, dtype=torch.int32, device=dev)  # WarmStart.NONE
        self.active_set = torch.zeros(B, dtype=torch.int64, device=dev)
        # stand-ins for the torque rows when they are not used (never read by the kernels)
        self._no_blocks = wp.zeros((1, 4), dtype=wp.mat33, device=self.wp_device)
        self._no_bounds = wp.zeros((1, 12), dtype=wp.float32, device=self.wp_device)
        self.warm_start = False
        self._wp_active_set = wp.from_torch(self.active_set)
        self._wp_out = [
            wp.from_torch(self.forces, dtype=wp.vec3),
            wp.from_torch(self.status),
            wp.from_torch(self.iterations),
            wp.from_torch(self.duals),
            wp.from_torch(self.warm),
        ]
        self.kernel = None
        self.block_dim = 1

    def warm_up(self) -> None:
        """Compile (or load from the kernel cache) and load the kernel's module for this device and block size
        (a CUDA graph capture would refuse a module load)."""
        wp.load_module(self.kernel.module, device=self.wp_device, block_dim=self.block_dim)

    def solve(
        self,
        foot_pos_rel: torch.Tensor,
        contact: torch.Tensor,
        desired_acc: torch.Tensor,
        inertia_world: torch.Tensor,
        torque_map_blocks: torch.Tensor | None = None,
        torque_lower: torch.Tensor | None = None,
        torque_upper: torch.Tensor | None = None,
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Solve all environments; returns ``(forces [B,4,3] float32, status [B] int64)``, the preallocated
        tensors ``self.forces`` and ``self.status`` (overwritten by the next call; clone to keep).

        Args:
            foot_pos_rel: [B,4,3] foot minus COM, world frame.
            contact: [B,4] bool, True for stance legs.
            desired_acc: [B,6] COM linear acceleration (no gravity) and angular acceleration, world frame.
            inertia_world: [B,3,3] inertia about the COM, world frame.
            torque_map_blocks: optional [B,4,3,3], block i maps leg i's force to its joint torques
                (-J_i^T R^T); with it torque_lower and torque_upper [B,12] are required.
        """
        self._launch(self._problem_inputs(foot_pos_rel, contact, desired_acc, inertia_world, torque_map_blocks,
                                          torque_lower, torque_upper))
        return self.forces, self.status

    def _launch(self, problem: list) -> None:
        """One launch of ``kernel`` (stance_qp_kernel's interface) on the problem's inputs, on torch's stream."""
        wp.launch(self.kernel, dim=self.num_envs * self.threads_per_env,
                  inputs=[*problem, int(self.warm_start), self._wp_active_set, *self._wp_out],
                  device=self.wp_device, stream=current_warp_stream(self.device), block_dim=self.block_dim)

    def reset_warm_start(self, env_ids: torch.Tensor | None = None) -> None:
        """Forget the active sets of these environments (None: all; int indices or a [B] bool mask), so
        that their next solve is cold. In place and graph-safe (no host sync) for indices and masks."""
        if env_ids is None:
            self.active_set.zero_()
            return
        ids = env_ids.to(self.device)
        if ids.dtype == torch.bool:
            if ids.shape != (self.num_envs,):
                raise ValueError(f"a reset mask must be [{self.num_envs}], got {tuple(ids.shape)}")
            self.active_set.masked_fill_(ids, 0)
        else:
            self.active_set.index_fill_(0, ids.long().reshape(-1), 0)

    def _input(self, t: torch.Tensor, shape: tuple[int, ...], name: str, dtype: torch.dtype = torch.float32):
        if tuple(t.shape) != shape:
            raise ValueError(f"{name} must have shape {shape}, got {tuple(t.shape)}")
        if t.dtype != dtype or t.device != self.device or not t.is_contiguous():
            t = t.to(device=self.device, dtype=dtype).contiguous()  # a copy: pass float32 to avoid it
        return t

    def _problem_inputs(
        self,
        foot_pos_rel: torch.Tensor,
        contact: torch.Tensor,
        desired_acc: torch.Tensor,
        inertia_world: torch.Tensor,
        torque_map_blocks: torch.Tensor | None,
        torque_lower: torch.Tensor | None,
        torque_upper: torch.Tensor | None,
    ) -> list:
        """The kernels' first arguments, in their order: params, feet, contact, desired_acc, inertia,
        use_torque_rows, torque blocks, lower and upper bounds (see :meth:`FusedStanceQP.solve`)."""
        B = self.num_envs
        feet = self._input(foot_pos_rel, (B, 4, 3), "foot_pos_rel")
        cont = self._input(contact, (B, 4), "contact", torch.bool)
        acc = self._input(desired_acc, (B, 6), "desired_acc")
        inertia = self._input(inertia_world, (B, 3, 3), "inertia_world")
        if torque_map_blocks is not None:
            if torque_lower is None or torque_upper is None:
                raise ValueError("torque_map_blocks needs torque_lower and torque_upper")
            blocks = wp.from_torch(self._input(torque_map_blocks, (B, 4, 3, 3), "torque_map_blocks"),
                                   dtype=wp.mat33)
            lower = wp.from_torch(self._input(torque_lower, (B, 12), "torque_lower"))
            upper = wp.from_torch(self._input(torque_upper, (B, 12), "torque_upper"))
            use_torque = 1
        else:
            blocks, lower, upper, use_torque = self._no_blocks, self._no_bounds, self._no_bounds, 0
        return [
            self.params,
            wp.from_torch(feet, dtype=wp.vec3),
            wp.from_torch(cont),
            wp.from_torch(acc),
            wp.from_torch(inertia, dtype=wp.mat33),
            use_torque,
            blocks,
            lower,
            upper,
        ]


class FusedStanceQP(StanceQPBatch):
    """Solves the stance QP of ``num_envs`` environments with one launch of :data:`stance_qp_kernel`.

    The results are written in place into preallocated tensors (``forces`` [B,4,3] float32, ``status`` [B]
    int64, ``iterations`` [B] int32, ``duals`` [B,32] float32, ``warm`` [B] int32 :class:`WarmStart`), so
    :meth:`solve` allocates no tensor (for float32 contiguous inputs on the right device), does no host
    synchronisation and no host-to-device copy, and can be captured in a CUDA graph: on CUDA it launches on
    torch's current stream. The module is compiled and loaded in ``__init__`` (capture would refuse a
    module load).

    Warm start: every solve writes each environment's verified active set into ``active_set`` [B] int64
    (0: none). With ``warm_start`` True the next solve tries the polish on it first (see
    :func:`solve_stance_qp`), which pays when consecutive calls solve nearly the same problems (a control
    loop); :meth:`reset_warm_start` forgets the sets (an episode reset). ``warm_start`` is read at each
    :meth:`solve` (a captured graph keeps the value it had at capture). Off by default: the same answers
    either way, but unrelated batches (tests, benchmarks of random instances) only pay for tries that fail.

    The constants are those of :func:`make_stance_qp_params`; ``block_dim`` (CUDA threads per block)
    defaults to one warp (see _CUDA_BLOCK_DIM).
    """

    def __init__(self, num_envs: int, device: str | torch.device = "cpu", *, block_dim: int | None = None,
                 warm_start: bool = False, **constants: float | Sequence[float] | torch.Tensor) -> None:
        """`constants`: the keyword arguments of :func:`make_stance_qp_params` (mass is required)."""
        super().__init__(num_envs, device, constants)
        self.warm_start = bool(warm_start)
        self.block_dim = default_block_dim(self.device, num_envs) if block_dim is None else int(block_dim)
        self.kernel = stance_qp_kernel
        self.warm_up()
