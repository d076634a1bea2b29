"""Solve time of the batched stance-force QP: solve_qp on CUDA (graph-captured) and CPU vs proxsuite.

Prints one JSON object. Instances are random Go2 stance problems (random feet, contacts, desired
accelerations up to CAJun's clips), built by build_centroidal_qp. proxsuite (dense, eps_abs 1e-9, on
the CPU) solves a sample of them one by one; its time per instance is extrapolated to each batch size.

    python benchmarks/controller_qp.py            # B in {1024, 4096, 16384}
    python benchmarks/controller_qp.py --quick    # B = 256 on the CPU only, few repeats
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import time_cuda_graph  # noqa: E402

from locojump.controllers.centroidal_qp import CentroidalQPParams, build_centroidal_qp  # noqa: E402
from locojump.controllers.qp_solver import QPStatus, kkt_residual, solve_qp
from locojump.controllers.rotations import rpy_to_matrix

MASS = 15.0


def instances(B: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    gen = torch.Generator().manual_seed(seed)

    def U(*s):
        return torch.rand(*s, generator=gen, dtype=torch.float64)

    nominal = torch.tensor(
        [[0.19, 0.14, -0.28], [0.19, -0.14, -0.28], [-0.19, 0.14, -0.28], [-0.19, -0.14, -0.28]],
        dtype=torch.float64,
    )
    feet = nominal + (U(B, 4, 3) - 0.5) * torch.tensor([0.12, 0.1, 0.1], dtype=torch.float64)
    contact = U(B, 4) < 0.7
    lo = torch.tensor([-30.0, -30.0, -10.0, -20.0, -20.0, -20.0], dtype=torch.float64)
    hi = torch.tensor([30.0, 30.0, 30.0, 20.0, 20.0, 20.0], dtype=torch.float64)
    acc = lo + (hi - lo) * U(B, 6)
    R = rpy_to_matrix((U(B, 3) - 0.5) * torch.tensor([0.4, 0.4, 6.28], dtype=torch.float64))
    inertia = R @ torch.diag(torch.tensor([0.1, 0.25, 0.3], dtype=torch.float64)) @ R.mT
    return build_centroidal_qp(feet, contact, acc, inertia,
                               CentroidalQPParams(mass=MASS, mu=0.6, f_min=10.0, f_max=80.0 + 70.0 * U(B, 4)))


def time_proxsuite(H, g, C, l, u) -> float | None:
    """Seconds per instance (setup + solve, one by one, in Newton units)."""
    try:
        import proxsuite
    except ImportError as e:   # say so: the JSON's null comparison would otherwise go unexplained
        print(f"controller_qp: proxsuite not importable ({e}); no proxsuite comparison", file=sys.stderr)
        return None
    scale = 1.0 / (MASS * 9.81) ** 2
    Hn, gn, Cn, ln, un = (t.numpy() for t in (H, g, C, l, u))
    t0 = time.perf_counter()
    for b in range(len(gn)):
        e = ln[b] == un[b]
        ie = ~e & ~(np.isinf(ln[b]) & np.isinf(un[b]))
        qp = proxsuite.proxqp.dense.QP(12, int(e.sum()), int(ie.sum()))
        qp.settings.eps_abs = 1e-9
        qp.settings.eps_rel = 0.0
        qp.settings.verbose = False
        lo = np.where(np.isinf(ln[b][ie]), -1e20, ln[b][ie])
        hi = np.where(np.isinf(un[b][ie]), 1e20, un[b][ie])
        qp.init(Hn[b] / scale, gn[b] / scale, Cn[b][e], ln[b][e], Cn[b][ie], lo, hi)
        qp.solve()
    return (time.perf_counter() - t0) / len(gn)


def quality(data64, res) -> dict:
    kkt = kkt_residual(*data64, res.x.cpu().double(), res.y.cpu().double())
    return {
        "solved_fraction": float((res.status.cpu() == QPStatus.SOLVED).double().mean()),
        "kkt_max": float(kkt.max()),
        "kkt_median": float(kkt.median()),
        "mean_iterations": float(res.iterations.double().mean()),
    }


def bench_cpu(data64, repeats: int) -> dict:
    data = [t.float() for t in data64]
    solve_qp(*[t[:8] for t in data])
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        res = solve_qp(*data)
        times.append(time.perf_counter() - t0)
    return {"seconds": min(times), **quality(data64, res)}


def bench_cuda(data64, repeats: int) -> dict:
    static = [t.float().cuda() for t in data64]
    s = torch.cuda.Stream()
    s.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(s):
        for _ in range(2):
            solve_qp(*static)
    torch.cuda.current_stream().wait_stream(s)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        out = solve_qp(*static)
    times = time_cuda_graph(graph, repeats)
    t0 = time.perf_counter()
    eager = solve_qp(*static)
    torch.cuda.synchronize()
    eager_s = time.perf_counter() - t0
    assert torch.equal(eager.status, out.status)
    return {"seconds": min(times), "seconds_median": float(np.median(times)), "eager_seconds": eager_s,
            **quality(data64, out)}


def run(quick: bool = False, cpu_repeats: int | None = None) -> dict:
    sizes = [256] if quick else [1024, 4096, 16384]
    repeats = 2 if quick else 5
    cpu_repeats = repeats if cpu_repeats is None else cpu_repeats
    cuda = torch.cuda.is_available() and not quick
    report: dict = {
        "problem": "Go2 stance-force QP, n=12, m=20, float32, solve_qp defaults (IPM + polish)",
        "torch": torch.__version__,
        "cpu": platform.processor() or platform.machine(),
        "cpu_threads": torch.get_num_threads(),
        "cuda_device": torch.cuda.get_device_name() if cuda else None,
        "results": [],
    }
    sample = instances(128 if quick else 512, seed=1)
    per_instance = time_proxsuite(*sample)
    report["proxsuite_seconds_per_instance"] = per_instance
    for B in sizes:
        data64 = instances(B)
        row: dict = {"B": B, "cpu": bench_cpu(data64, cpu_repeats)}
        if cuda:
            row["cuda"] = bench_cuda(data64, repeats * 4)
        if per_instance is not None:
            row["proxsuite_cpu_seconds_extrapolated"] = per_instance * B
        report["results"].append(row)
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="small CPU-only run")
    print(json.dumps(run(ap.parse_args().quick), indent=2))


if __name__ == "__main__":
    main()
