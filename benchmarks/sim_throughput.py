"""Physics throughput of the Go2 on MuJoCo Warp: steps/s per world count. Prints JSON.

    python benchmarks/sim_throughput.py                      # GPU sizes if cuda, plus a small CPU case
    python benchmarks/sim_throughput.py --quick              # CPU only, 16 worlds

The robot stands on joint PD + gravity compensation computed inside the timed loop (as a
controller would), so contacts are active; the step is one captured graph of `substeps` steps.
This is the physics limit that every later throughput figure is compared with.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import device_name, emit  # noqa: E402

from locojump.envs.sim import Go2Sim, SimConfig  # noqa: E402


def measure(num_envs: int, device: str, seconds: float, substeps: int) -> dict:
    sim = Go2Sim(SimConfig(num_envs=num_envs, device=device))
    sim.ctrl.zero_()
    sim.step(substeps)  # capture and warm up
    for _ in range(3):
        sim.step(substeps)
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        sim.step(substeps)
        calls += 1
    if device.startswith("cuda"):
        torch.cuda.synchronize()
    wall = time.perf_counter() - start
    steps = calls * substeps
    return {"num_envs": num_envs, "device": device, "steps": steps, "wall_s": round(wall, 4),
            "physics_steps_per_s": round(steps * num_envs / wall), "sim_seconds_per_s": round(steps * sim.dt / wall, 3),
            "overflow_worlds": sim.overflow_count}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="CPU only, small")
    parser.add_argument("--sizes", type=int, nargs="*", default=[1024, 4096, 16384, 32768])
    parser.add_argument("--cpu-sizes", type=int, nargs="*", default=[16, 64])
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--substeps", type=int, default=5, help="physics steps per captured graph (500 Hz / 100 Hz)")
    args = parser.parse_args()
    results = []
    if torch.cuda.is_available() and not args.quick:
        for n in args.sizes:
            results.append(measure(n, "cuda:0", args.seconds, args.substeps))
    for n in ([16] if args.quick else args.cpu_sizes):
        results.append(measure(n, "cpu", 2.0 if args.quick else args.seconds, args.substeps))
    emit({"benchmark": "sim_throughput", "gpu": device_name("cuda:0") if torch.cuda.is_available() else None,
          "cpu": device_name("cpu"), "substeps_per_call": args.substeps, "results": results})


if __name__ == "__main__":
    main()
