"""Plain launches of one stance-QP kernel on the QP benchmark's random cold instances: a target for Nsight
Compute, which profiles kernels one launch at a time (a CUDA graph replay would hide them). Prints one JSON
line with what ran.

    ncu --clock-control none --set full -k regex:lanes_stance --launch-skip 2 --launch-count 1 \\
        python benchmarks/stance_qp_launch.py --num_envs 16384

Why a script of its own: benchmarks/stance_qp.py times graph replays of many variants, which would give
Nsight Compute hundreds of launches to filter; here every launch is the same one (``--solves`` of them, the
first few loading the module and touching memory).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import device_name  # noqa: E402
from qp_instances import KERNEL_ARGS as ARGS  # noqa: E402
from qp_instances import STANCE_CONSTANTS as CONSTANTS  # noqa: E402
from stance_qp import instances  # noqa: E402

from locojump.controllers.stance_qp_kernel import FusedStanceQP  # noqa: E402
from locojump.controllers.stance_qp_lanes import LanesStanceQP  # noqa: E402

SOLVERS = {"lanes": LanesStanceQP, "fused": FusedStanceQP}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--num_envs", type=int, default=16384)
    ap.add_argument("--solver", choices=sorted(SOLVERS), default="lanes")
    ap.add_argument("--solves", type=int, default=4, help="plain launches, one after another")
    ap.add_argument("--shared-memory-carveout", type=int, default=None,
                    help="lanes: the L1 / shared-memory split to ask for (percent shared; 0: most L1)")
    args = ap.parse_args()
    if not torch.cuda.is_available():
        raise SystemExit("error: stance_qp_launch.py profiles a CUDA kernel; no CUDA device is visible")
    if args.num_envs < 1 or args.solves < 1:
        raise SystemExit(f"error: --num_envs and --solves must be >= 1, got {args.num_envs} and {args.solves}")
    if args.shared_memory_carveout is not None and args.solver != "lanes":
        raise SystemExit("error: --shared-memory-carveout is an option of the lanes solver only")
    options = {} if args.shared_memory_carveout is None else {"shared_memory_carveout": args.shared_memory_carveout}
    data = instances(args.num_envs)
    dev = [data[k].cuda() for k in ARGS]
    qp = SOLVERS[args.solver](args.num_envs, "cuda", **options, **CONSTANTS)
    for _ in range(args.solves):
        qp.solve(*dev)
    torch.cuda.synchronize()
    print(json.dumps({"solver": args.solver, "num_envs": args.num_envs, "solves": args.solves, **options,
                      "device": device_name("cuda"), "kernel": qp.kernel.key,
                      "iterations_mean": float(qp.iterations.double().mean())}))


if __name__ == "__main__":
    main()
