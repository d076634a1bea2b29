"""Speed of the transition solvers: CasADi/Ipopt one case at a time against the batched torch solver.

Prints one JSON object. Cases are landing states like those of tests/test_transition.py. Timings are
wall-clock medians over repeats after one warm-up call (which also builds the CasADi solver).

    python benchmarks/transition.py [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import time

import numpy as np
import torch

from locojump.reference.transition import TransitionConfig, solve_transition
from locojump.reference.transition_batched import solve_transitions_batched


def landing_cases(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.uniform
    s0 = np.stack([np.zeros(n), u(0.25, 0.34, n), u(0.0, 1.5, n), u(-1.5, -0.3, n)], 1)
    s_d = np.stack([u(0.1, 0.6, n), u(0.29, 0.31, n), u(0.0, 1.2, n), np.zeros(n)], 1)
    return s0, s_d


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def bench_casadi(n: int, cfg: TransitionConfig) -> dict:
    s0, s_d = landing_cases(n, seed=1)
    solve_transition(s0[0], s_d[0], cfg)  # builds and caches the Ipopt solver
    t = time.perf_counter()
    for a, b in zip(s0, s_d, strict=True):
        solve_transition(a, b, cfg)
    dt = time.perf_counter() - t
    return {"cases": n, "seconds": dt, "solves_per_s": n / dt}


def bench_torch(sizes: list[int], device: torch.device, cfg: TransitionConfig, repeats: int) -> list[dict]:
    out = []
    for B in sizes:
        s0, s_d = (torch.as_tensor(x, device=device) for x in landing_cases(B, seed=2))
        solve_transitions_batched(s0, s_d, cfg)  # warm-up (operator cache, kernels)
        times = []
        for _ in range(repeats):
            if device.type == "cuda":
                torch.cuda.synchronize()
            t = time.perf_counter()
            sol = solve_transitions_batched(s0, s_d, cfg)
            if device.type == "cuda":
                torch.cuda.synchronize()
            times.append(time.perf_counter() - t)
        dt = float(np.median(times))
        out.append({"B": B, "seconds": dt, "solves_per_s": B / dt,
                    "feasible_fraction": float(sol.feasible.double().mean())})
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer CasADi cases, B up to 1000, one repeat")
    parser.add_argument("--degree", type=int, default=3)
    args = parser.parse_args()
    cfg = TransitionConfig(degree=args.degree)
    sizes = [1, 100, 1000] if args.quick else [1, 100, 1000, 10000]
    repeats = 1 if args.quick else 3
    result = {
        "degree": cfg.degree,
        "torch_threads": torch.get_num_threads(),
        "casadi": {"device": cpu_name(), **bench_casadi(20 if args.quick else 200, cfg)},
        "torch": [{"device": cpu_name(), "kind": "cpu",
                   "runs": bench_torch(sizes, torch.device("cpu"), cfg, repeats)}],
    }
    if torch.cuda.is_available():
        result["torch"].append({"device": torch.cuda.get_device_name(), "kind": "cuda",
                                "runs": bench_torch(sizes, torch.device("cuda"), cfg, repeats)})
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
