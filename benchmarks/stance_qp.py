"""Solve time of the fused Warp stance QP (locojump.controllers.stance_qp_kernel), with its quality. JSON.

    python benchmarks/stance_qp.py                    # cuda (if any): B in {16, 1024, 4096, 16384}, plain
                                                      # launches and a captured CUDA graph; cpu: B in {16, 1024}
    python benchmarks/stance_qp.py --quick            # cpu only, B = 16
    python benchmarks/stance_qp.py --block-dims 32,64,128,256   # also sweep CUDA threads per block

Instances are the QP tests' random Go2 stance problems (tests/qp_instances.stance_instances) with the
controller's weights and joint-torque rows (joint angles around the standing pose, base orientations, Go2
torque limits scaled down and biased so that the torque rows bind; contact patterns with swing legs, trots
and flight; accelerations up to the CAJun clips).
Quality is measured on the float32 output against build_centroidal_qp in float64: the KKT residual
(qp_solver.kkt_residual, with the kernel's multipliers) and the fraction reported SOLVED. For comparison,
the torch solver (solve_centroidal_qp, float32, the controller's max_iter) is timed at B = 16 on the CPU.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # warp's start-up banner and module-load lines would go to stdout, into the JSON
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import device_name, emit, time_cuda_graph  # noqa: E402
from qp_instances import KERNEL_ARGS as ARGS  # noqa: E402
from qp_instances import STANCE_CONSTANTS as CONSTANTS  # noqa: E402
from qp_instances import stance_instances, stance_problem  # noqa: E402

from locojump.controllers.centroidal_qp import (  # noqa: E402
    CentroidalQPParams,
    build_centroidal_qp,
    solve_centroidal_qp,
)
from locojump.controllers.qp_solver import QPStatus, kkt_residual  # noqa: E402
from locojump.controllers.stance_qp_kernel import FusedStanceQP  # noqa: E402


def instances(B: int, seed: int = 0) -> dict[str, torch.Tensor]:
    """The tests' random Go2 stance problems with torque rows (float32, CPU); see the module docstring."""
    return {k: v.float() if v.is_floating_point() else v for k, v in stance_instances(B, seed).items()}


def reference_qp(data: dict[str, torch.Tensor]) -> tuple[torch.Tensor, ...]:
    """build_centroidal_qp of the (float32) instances, in float64."""
    d = {k: v.double() if v.is_floating_point() else v for k, v in data.items()}
    params = CentroidalQPParams(**{**CONSTANTS, "f_max": torch.tensor(CONSTANTS["f_max"], dtype=torch.float64)})
    return build_centroidal_qp(stance_problem(d), params)


def quality(data: dict[str, torch.Tensor], qp: FusedStanceQP) -> dict:
    H, g, C, l, u = reference_qp(data)
    B = g.shape[0]
    x = qp.forces.detach().cpu().reshape(B, 12).double()
    kkt = kkt_residual(H, g, C, l, u, x, qp.duals.detach().cpu().double())
    it = qp.iterations.detach().cpu().double()
    return {"solved_fraction": float((qp.status.cpu() == QPStatus.SOLVED).double().mean()),
            "kkt_max": float(kkt.max()), "kkt_median": float(kkt.median()),
            "iterations_mean": float(it.mean()), "iterations_max": int(it.max())}


def bench_cpu(B: int, repeats: int) -> dict:
    data = instances(B)
    qp = FusedStanceQP(B, "cpu", **CONSTANTS)
    args = [data[k] for k in ARGS]
    qp.solve(*args)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        qp.solve(*args)
        times.append(time.perf_counter() - t0)
    return {"B": B, "seconds": min(times), "seconds_median": float(np.median(times)), **quality(data, qp)}


def bench_cuda(B: int, repeats: int, block_dim: int | None = None) -> dict:
    data = instances(B)
    dev = [v.cuda() for v in (data[k] for k in ARGS)]
    qp = FusedStanceQP(B, "cuda", block_dim=block_dim, **CONSTANTS)
    side = torch.cuda.Stream()
    side.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(side):  # warm-up off the capture stream
        for _ in range(3):
            qp.solve(*dev)
    torch.cuda.current_stream().wait_stream(side)
    torch.cuda.synchronize()
    # plain launches (host overhead included): a loop of solves, then one that waits for each
    t0 = time.perf_counter()
    for _ in range(repeats):
        qp.solve(*dev)
    torch.cuda.synchronize()
    launches = (time.perf_counter() - t0) / repeats
    synced = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        qp.solve(*dev)
        torch.cuda.synchronize()
        synced.append(time.perf_counter() - t0)
    # one solve captured in a CUDA graph, replays timed with events
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        qp.solve(*dev)
    times = time_cuda_graph(graph, repeats)
    return {"B": B, "block_dim": qp.block_dim, "graph_seconds": min(times),
            "graph_seconds_median": float(np.median(times)), "launch_seconds": launches,
            "launch_synced_seconds_median": float(np.median(synced)), **quality(data, qp)}


def bench_torch_cpu(B: int, repeats: int) -> dict:
    """The torch solver on the same problems (float32 inputs, the controller's max_iter)."""
    problem = stance_problem(instances(B))
    params = CentroidalQPParams(**{**CONSTANTS, "f_max": torch.tensor(CONSTANTS["f_max"]),
                                   "weights": torch.tensor(CONSTANTS["weights"])})

    def solve():
        return solve_centroidal_qp(problem, params, max_iter=20)

    solve()
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        status = solve().status
        times.append(time.perf_counter() - t0)
    return {"B": B, "seconds": min(times), "seconds_median": float(np.median(times)),
            "solved_fraction": float((status == QPStatus.SOLVED).double().mean())}


def run(quick: bool = False, block_dims: list[int] | None = None) -> dict:
    cuda = torch.cuda.is_available() and not quick
    report: dict = {
        "problem": "Go2 stance-force QP with joint-torque rows (n=12, up to 48 one-sided rows), fused Warp "
                   "kernel, one thread per env, float64 inside",
        "torch": torch.__version__,
        "cpu": device_name("cpu"),
        "cpu_threads": torch.get_num_threads(),
        "cuda_device": device_name("cuda") if cuda else None,
        "cpu_results": [bench_cpu(B, 200 if B <= 16 else 10) for B in ([16] if quick else [16, 1024])],
        "torch_solve_qp_cpu": bench_torch_cpu(16, 3 if quick else 10),
    }
    if cuda:
        report["cuda_results"] = [bench_cuda(B, 50) for B in (16, 1024, 4096, 16384)]
        if block_dims:
            report["cuda_block_dim_sweep"] = [bench_cuda(B, 30, bd) for B in (4096, 16384) for bd in block_dims]
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="CPU only, B = 16")
    ap.add_argument("--block-dims", type=str, default="", help="comma-separated CUDA block sizes to sweep")
    args = ap.parse_args()
    dims = [int(v) for v in args.block_dims.split(",") if v]
    emit(run(args.quick, dims))


if __name__ == "__main__":
    main()
