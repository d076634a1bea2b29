"""solve_qp against proxsuite on generic convex QPs, status reporting, and graph-safety (no host sync)."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from graph_safety import OpRecorder, graph_unsafe
from proxsuite_oracle import proxsuite_solve

from locojump.controllers.qp_solver import QPStatus, kkt_residual, kkt_residual_parts, solve_qp


def random_qps(B: int, n: int, m: int, seed: int) -> tuple[np.ndarray, ...]:
    """Feasible convex QPs: PSD H (a quarter of them rank 3), box-like rows around a feasible point,
    ~15 % equality rows, ~20 % of the bounds infinite."""
    rng = np.random.default_rng(seed)
    M = rng.standard_normal((B, n, n))
    H = M @ M.transpose(0, 2, 1) / n + 1e-3 * np.eye(n)
    q = B // 4
    H[:q] = M[:q, :, :3] @ M[:q, :, :3].transpose(0, 2, 1) / n
    g = rng.standard_normal((B, n))
    C = rng.standard_normal((B, m, n))
    Cx = np.einsum("bij,bj->bi", C, rng.standard_normal((B, n)))
    l = Cx - rng.uniform(0, 1, (B, m))
    u = Cx + rng.uniform(0, 1, (B, m))
    eq = rng.uniform(size=(B, m)) < 0.15
    l[eq] = Cx[eq]
    u[eq] = Cx[eq]
    l[(rng.uniform(size=(B, m)) < 0.2) & ~eq] = -np.inf
    u[(rng.uniform(size=(B, m)) < 0.2) & ~eq] = np.inf
    return H, g, C, l, u


@pytest.fixture(scope="module")
def generic():
    data = random_qps(200, 10, 15, seed=0)
    xs, solved = proxsuite_solve(*data)
    return data, xs, solved


def test_generic_float64_matches_proxsuite(generic):
    (H, g, C, l, u), xs, solved = generic
    T = [torch.tensor(a) for a in (H, g, C, l, u)]
    res = solve_qp(*T)
    assert (res.status == QPStatus.SOLVED).all()
    kkt = kkt_residual(*T, res.x, res.y)
    assert kkt.max() <= 1e-6
    assert solved.sum() >= 190
    # compare minimisers only where H is positive definite (rank-3 H have non-unique minimisers)
    # and proxsuite reports success; compare objective values everywhere proxsuite succeeded
    x = res.x.numpy()
    unique = np.arange(len(g)) >= len(g) // 4
    sel = solved & unique
    err = np.abs(x - xs).max(1) / np.maximum(1.0, np.abs(xs).max(1))
    assert err[sel].max() <= 1e-4

    def obj(z):
        return 0.5 * np.einsum("bi,bij,bj->b", z, H, z) + np.einsum("bi,bi->b", g, z)

    assert (obj(x)[solved] <= obj(xs)[solved] + 1e-6 * np.maximum(1.0, np.abs(obj(xs)[solved]))).all()


def test_generic_float32():
    H, g, C, l, u = random_qps(200, 10, 15, seed=0)
    T64 = [torch.tensor(a) for a in (H, g, C, l, u)]
    res = solve_qp(*[t.float() for t in T64])
    assert res.x.dtype == torch.float32
    kkt = kkt_residual(*T64, res.x.double(), res.y.double())
    assert (res.status == QPStatus.SOLVED).float().mean() >= 0.98
    assert kkt.max() <= 1e-3
    assert torch.quantile(kkt, 0.9) <= 1e-4


def _status_problems(dtype):
    """0: infeasible (x1 >= 1 and x1 <= 0); 1: non-convex H; 2: feasible; 3: NaN in g; 4: l > u;
    5: unbounded (H = 0, g = (-1, 0.5), x >= 0)."""
    B = 6
    H = torch.eye(2, dtype=dtype).repeat(B, 1, 1)
    g = torch.ones(B, 2, dtype=dtype)
    C = torch.tensor([[1.0, 0.0], [1.0, 0.0], [0.0, 1.0]], dtype=dtype).repeat(B, 1, 1)
    inf = float("inf")
    l = torch.tensor([[1.0, -inf, -1.0]], dtype=dtype).repeat(B, 1)
    u = torch.tensor([[inf, 0.0, 1.0]], dtype=dtype).repeat(B, 1)
    H[1] = torch.tensor([[1.0, 0.0], [0.0, -1.0]], dtype=dtype)
    l[2, 0] = -5.0
    g[3, 0] = float("nan")
    l[4, 2], u[4, 2] = 2.0, 1.0
    H[5] = 0.0
    g[5] = torch.tensor([-1.0, 0.5], dtype=dtype)
    l[5] = torch.tensor([0.0, -inf, 0.0], dtype=dtype)
    u[5] = torch.tensor([inf, inf, inf], dtype=dtype)
    return H, g, C, l, u


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_status_codes_and_finite_x(dtype):
    res = solve_qp(*_status_problems(dtype))
    expected = [
        QPStatus.PRIMAL_INFEASIBLE,
        QPStatus.NON_CONVEX,
        QPStatus.SOLVED,
        QPStatus.INVALID_INPUT,
        QPStatus.PRIMAL_INFEASIBLE,
        QPStatus.DUAL_INFEASIBLE,
    ]
    assert res.status.tolist() == [int(s) for s in expected]
    assert torch.isfinite(res.x).all() and torch.isfinite(res.y).all()
    # the feasible element: min 1/2|x|^2 + x1 + x2 with x1 in [-5, 0], x2 in [-1, 1] -> x = (-1, -1)
    torch.testing.assert_close(res.x[2], torch.tensor([-1.0, -1.0], dtype=dtype), atol=1e-5, rtol=0)


def test_kkt_residual_detects_wrong_answers():
    H = torch.eye(2, dtype=torch.float64)[None]
    g = torch.tensor([[-2.0, 0.0]], dtype=torch.float64)
    C = torch.tensor([[[1.0, 0.0]]], dtype=torch.float64)
    l = torch.tensor([[-1.0]], dtype=torch.float64)
    u = torch.tensor([[1.0]], dtype=torch.float64)
    x_opt, y_opt = torch.tensor([[1.0, 0.0]], dtype=torch.float64), torch.tensor([[1.0]], dtype=torch.float64)
    assert kkt_residual(H, g, C, l, u, x_opt, y_opt).item() == 0.0
    stat, prim, comp = kkt_residual_parts(H, g, C, l, u, torch.tensor([[2.0, 0.0]], dtype=torch.float64),
                                          torch.zeros(1, 1, dtype=torch.float64))
    assert prim.item() == pytest.approx(1.0) and stat.item() == pytest.approx(0.0)
    # a multiplier of the wrong sign (pushing from the lower bound while at the upper one)
    _, _, comp = kkt_residual_parts(H, g, C, l, u, x_opt, -y_opt)
    assert comp.item() == pytest.approx(1.0)


def test_warm_start_and_no_constraints():
    H, g, C, l, u = (torch.tensor(a) for a in random_qps(16, 6, 8, seed=3))
    cold = solve_qp(H, g, C, l, u)
    warm = solve_qp(H, g, C, l, u, x0=cold.x)
    torch.testing.assert_close(warm.x, cold.x, atol=1e-7, rtol=1e-7)
    Hpd = H[4:] + torch.eye(6, dtype=H.dtype)
    res = solve_qp(Hpd, g[4:], C[4:, :0], l[4:, :0], u[4:, :0])
    torch.testing.assert_close(res.x, torch.linalg.solve(Hpd, -g[4:]), atol=1e-8, rtol=1e-8)
    assert res.y.shape == (12, 0)


def test_no_host_sync_and_data_independent_schedule():
    """The op sequence must not depend on the data (fixed iteration count, masked early exit) and
    must contain no device-to-host read (`.item()`, `bool(tensor)` both dispatch _local_scalar_dense)
    and no tensor made from host data (`torch.tensor`, an indexed write of a Python scalar: lift_fresh),
    which on cuda is a host-to-device copy that CUDA graph capture refuses."""
    easy = [t[2:3].repeat(4, *([1] * (t.dim() - 1))) for t in _status_problems(torch.float64)]
    hard = [t[:4] for t in _status_problems(torch.float64)]
    recs = []
    for data in (easy, hard):
        rec = OpRecorder()
        with rec:
            solve_qp(*data, max_iter=12)
        recs.append(rec.ops)
    assert recs[0] == recs[1]
    assert not graph_unsafe(recs[0])
    assert len(recs[0]) > 100


@pytest.mark.skipif(not torch.cuda.is_available(), reason="needs CUDA")
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_cuda_graph_capture(dtype):
    H, g, C, l, u = (torch.tensor(a, dtype=dtype, device="cuda") for a in random_qps(256, 10, 15, seed=1))
    static = [t.clone() for t in (H, g, C, l, u)]
    ref = solve_qp(*static)
    s = torch.cuda.Stream()
    s.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(s):
        solve_qp(*static)  # warm-up outside capture (library handles, kernels)
    torch.cuda.current_stream().wait_stream(s)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        out = solve_qp(*static)
    new = random_qps(256, 10, 15, seed=2)
    H2, g2, C2, l2, u2 = (torch.tensor(a, dtype=dtype, device="cuda") for a in new)
    for dst, src in zip(static, (H2, g2, C2, l2, u2), strict=True):
        dst.copy_(src)
    graph.replay()
    torch.cuda.synchronize()
    direct = solve_qp(H2, g2, C2, l2, u2)
    torch.testing.assert_close(out.x, direct.x, atol=1e-4, rtol=1e-4)
    assert torch.equal(out.status, direct.status)
    assert not torch.equal(out.x, ref.x)
