"""The proxsuite reference the QP tests compare against: dense ProxQP, one instance at a time.

One adapter for every test (it was copied into test_qp_solver.py and test_centroidal_qp.py before), so
the oracle's settings and its reading of the bounds are the same wherever a solver is checked.
"""

from __future__ import annotations

import numpy as np
import pytest

PROXSUITE_BIG = 1e20
"""proxsuite's stand-in for an infinite bound of an inequality row."""


def proxsuite_solve(H, g, C, l, u, cost_scale: float = 1.0, eps_abs: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Solve ``min 1/2 x^T H x + g^T x  s.t.  l <= C x <= u`` for each of the B instances.

    Rows with ``l == u`` become the equalities ``A x = b``; rows with both bounds infinite are dropped; the
    rest are proxsuite's two-sided inequalities, an infinite bound replaced by +-1e20. ``H`` and ``g`` are
    divided by ``cost_scale`` (same minimiser): pass the scale a problem was built with, so that
    proxsuite's absolute tolerance ``eps_abs`` applies in the problem's natural units. Skips the calling
    test when proxsuite is not installed.

    Args:
        H, g, C, l, u: [B,n,n], [B,n], [B,m,n], [B,m], [B,m], numpy arrays or CPU tensors (float64).

    Returns:
        (x [B,n], solved [B] bool): proxsuite's solution and whether it reports PROXQP_SOLVED.
    """
    proxsuite = pytest.importorskip("proxsuite")
    H, g, C, l, u = (np.asarray(a, dtype=np.float64) for a in (H, g, C, l, u))
    B, n = g.shape
    xs, solved = np.zeros((B, n)), np.zeros(B, dtype=bool)
    for b in range(B):
        eq = l[b] == u[b]
        free = np.isinf(l[b]) & np.isinf(u[b])
        ineq = ~eq & ~free
        qp = proxsuite.proxqp.dense.QP(n, int(eq.sum()), int(ineq.sum()))
        qp.settings.eps_abs = eps_abs
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        lo = np.where(np.isinf(l[b][ineq]), -PROXSUITE_BIG, l[b][ineq])
        hi = np.where(np.isinf(u[b][ineq]), PROXSUITE_BIG, u[b][ineq])
        qp.init(H[b] / cost_scale, g[b] / cost_scale, C[b][eq], l[b][eq], C[b][ineq], lo, hi)
        qp.solve()
        xs[b] = qp.results.x
        solved[b] = qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return xs, solved
