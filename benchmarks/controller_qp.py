"""Solve time of the batched stance-force QP: solve_qp on CUDA (graph-captured) and CPU vs proxsuite.

Prints one JSON object. Instances are the QP tests' random stance problems (tests/qp_instances: random
feet, contacts, desired accelerations up to CAJun's clips), built by build_centroidal_qp. proxsuite (the
tests' oracle: dense, eps_abs 1e-9, on the CPU) solves a sample of them one by one; its time per instance
is extrapolated to each batch size.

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
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import time_cuda_graph  # noqa: E402
from proxsuite_oracle import proxsuite_solve  # noqa: E402
from qp_instances import SRB_MASS, centroidal_instances  # noqa: E402

from locojump.controllers.centroidal_qp import build_centroidal_qp  # noqa: E402
from locojump.controllers.qp_solver import QPStatus, kkt_residual, solve_qp  # noqa: E402


def instances(B: int, seed: int = 0) -> tuple[torch.Tensor, ...]:
    """build_centroidal_qp of the QP tests' random stance problems (float64)."""
    return build_centroidal_qp(**centroidal_instances(B, seed))


def time_proxsuite(H, g, C, l, u) -> float | None:
    """Seconds per instance (setup + solve, one by one, in Newton units)."""
    try:
        import proxsuite  # noqa: F401
    except ImportError as e:   # say so: the JSON's null comparison would otherwise go unexplained
        print(f"controller_qp: proxsuite not importable ({e}); no proxsuite comparison", file=sys.stderr)
        return None
    t0 = time.perf_counter()
    proxsuite_solve(H, g, C, l, u, cost_scale=1.0 / (SRB_MASS * 9.81) ** 2)
    return (time.perf_counter() - t0) / len(g)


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
