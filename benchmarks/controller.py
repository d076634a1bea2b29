"""Controller cost: the batched stance QP against proxsuite, and the full controller step. JSON.

    python benchmarks/controller.py            # QP for B in {1024, 4096, 16384} (cuda + cpu) and
                                               # the full controller step per env
    python benchmarks/controller.py --quick    # small CPU-only run

The QP part is benchmarks/controller_qp.py (random Go2 stance problems; proxsuite solves a sample one
by one on the CPU and its time is extrapolated). The full step is LocoJumpController.compute
(schedule, PD law, stance QP with torque rows, swing legs, IK, limits) on synthetic trot states,
eager and, on cuda, replayed from a captured CUDA graph.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
import controller_qp  # noqa: E402
from common import device_name, emit  # noqa: E402

from locojump.assets import go2_description  # noqa: E402
from locojump.controllers.locojump_controller import (  # noqa: E402
    LocoJumpController,
    ReferenceCommand,
    RobotState,
)


def synthetic_inputs(B: int, device: str) -> tuple[RobotState, ReferenceCommand]:
    """A trotting Go2: standing joints with noise, diagonal contact schedule ahead."""
    gen = torch.Generator(device="cpu").manual_seed(0)
    d = go2_description()
    q = torch.tensor(d.stand_joint_pos, dtype=torch.float32) + 0.05 * torch.randn(B, 12, generator=gen)
    base = torch.tensor([0.0, 0.0, d.stand_base_height]) + 0.01 * torch.randn(B, 3, generator=gen)
    quat = torch.tensor([1.0, 0.0, 0.0, 0.0]).expand(B, 4)
    vel = torch.tensor([0.5, 0.0, 0.0]) + 0.05 * torch.randn(B, 3, generator=gen)
    horizon = torch.zeros(B, 51, 4, dtype=torch.bool)
    phase = torch.arange(51) % 40 < 20
    horizon[:, :, 0] = horizon[:, :, 3] = phase
    horizon[:, :, 1] = horizon[:, :, 2] = ~phase
    robot = RobotState(base, quat, vel, torch.zeros(B, 3), q, torch.zeros(B, 12), torch.zeros(B, 12),
                       horizon[:, 0].clone())
    ref = ReferenceCommand(base + torch.tensor([0.0, 0.0, -0.02]), vel.clone(), torch.zeros(B, 3),
                           torch.zeros(B, 3), torch.zeros(B, 3), horizon, 0.01)
    move = lambda t: t.to(device) if isinstance(t, torch.Tensor) else t  # noqa: E731
    return RobotState(*map(move, robot)), ReferenceCommand(*map(move, ref))


def time_controller(B: int, device: str, repeats: int) -> dict:
    controller = LocoJumpController(B, device=device)
    robot, ref = synthetic_inputs(B, device)
    for _ in range(3):
        controller.compute(robot, ref)
    sync = torch.cuda.synchronize if device.startswith("cuda") else (lambda: None)
    sync()
    start = time.perf_counter()
    for _ in range(repeats):
        out = controller.compute(robot, ref)
    sync()
    eager = (time.perf_counter() - start) / repeats
    row = {"B": B, "device": device, "eager_step_s": eager, "eager_step_per_env_us": 1e6 * eager / B,
           "qp_solved_fraction": float((out.qp_status == 1).float().mean())}
    if device.startswith("cuda"):
        stream = torch.cuda.Stream()
        stream.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(stream):
            for _ in range(2):
                controller.compute(robot, ref)
        torch.cuda.current_stream().wait_stream(stream)
        graph = torch.cuda.CUDAGraph()
        with torch.cuda.graph(graph):
            controller.compute(robot, ref)
        graph.replay()
        sync()
        start = time.perf_counter()
        for _ in range(repeats):
            graph.replay()
        sync()
        captured = (time.perf_counter() - start) / repeats
        row.update({"graph_step_s": captured, "graph_step_per_env_us": 1e6 * captured / B})
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    parser.add_argument("--skip-qp", action="store_true", help="only the full controller step")
    parser.add_argument("--cpu-repeats", type=int, default=None, help="CPU QP repeats (default 5)")
    args = parser.parse_args()
    cuda = torch.cuda.is_available() and not args.quick
    report = {"benchmark": "controller", "cpu": device_name("cpu"),
              "gpu": device_name("cuda:0") if cuda else None, "qp": None, "controller_step": []}
    if not args.skip_qp:
        report["qp"] = controller_qp.run(quick=args.quick, cpu_repeats=args.cpu_repeats)
    sizes = [64] if args.quick else [1024, 4096, 16384]
    for B in sizes:
        if cuda:
            report["controller_step"].append(time_controller(B, "cuda:0", 50))
    for B in ([16] if args.quick else [16, 256]):
        report["controller_step"].append(time_controller(B, "cpu", 5 if args.quick else 10))
    emit(report)


if __name__ == "__main__":
    main()
