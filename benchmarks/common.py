"""Shared helpers for the benchmark scripts: device names, JSON output and the controller's options."""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import sys
from pathlib import Path

import torch

from locojump.controllers.locojump_controller import ControllerConfig


def device_name(device: str) -> str:
    if device.startswith("cuda"):
        return torch.cuda.get_device_name(torch.device(device))
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return f"CPU: {line.split(':', 1)[1].strip()} ({os.cpu_count()} cores)"
    except OSError:
        pass
    return f"CPU: {platform.processor() or platform.machine()} ({os.cpu_count()} cores)"


# The controller's alternatives to its default step, as benchmark flags: flag -> (cfg.controller field, what it
# does). Each is off by default in the config and here.
CONTROLLER_OPTIONS = {
    "--two-pass-qp": ("qp_deferred_cold_solves",
                      "the controller step as a warm pass, then a cold pass over the envs that need one"),
    "--group-threads": ("qp_group_threads",
                        "alike envs side by side in the controller kernel's warps, regrouped every policy step"),
    "--warm-across-switches": ("qp_warm_across_leg_switches",
                               "warm-start the stance QP across touchdowns and lift-offs too"),
}
QP_SOLVER_FLAGS = {"--fused-qp": "fused", "--tiled-qp": "tiled", "--lanes-qp": "lanes"}
"""The stance QP by one thread ("fused"), one block of threads ("tiled") or four lanes ("lanes") per env, as
cfg.controller.qp_solver; without a flag, the config's default (what a run gets)."""


def add_controller_options(parser: argparse.ArgumentParser) -> None:
    """The flags of CONTROLLER_OPTIONS, and one of QP_SOLVER_FLAGS."""
    for flag, (field, what) in CONTROLLER_OPTIONS.items():
        parser.add_argument(flag, dest=field, action="store_true", help=f"{what} (cfg.controller.{field})")
    solvers = parser.add_mutually_exclusive_group()
    default = ControllerConfig().qp_solver
    for flag, solver in QP_SOLVER_FLAGS.items():
        solvers.add_argument(flag, dest="qp_solver", action="store_const", const=solver, default=default,
                             help=f"the stance QP of cfg.controller.qp_solver '{solver}' (default '{default}')")


def controller_options(args: argparse.Namespace) -> dict[str, bool | str]:
    """cfg.controller field -> value, as the flags of add_controller_options set them."""
    options: dict[str, bool | str] = {field: getattr(args, field) for field, _ in CONTROLLER_OPTIONS.values()}
    options["qp_solver"] = args.qp_solver
    return options


def comma_separated(kind: type = int):
    """An argparse ``type`` for "1,2,3": the list of `kind` values ([] for "")."""
    return lambda text: [kind(v) for v in text.split(",") if v]


def emit(result: dict) -> None:
    json.dump(result, sys.stdout, indent=2)
    sys.stdout.write("\n")
    sys.stdout.flush()


def time_cuda_graph(graph, repeats: int) -> list[float]:
    """Seconds of each of `repeats` replays of a captured CUDA graph (CUDA events), after 3 warm-up ones."""
    for _ in range(3):
        graph.replay()
    torch.cuda.synchronize()
    start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)
    times = []
    for _ in range(repeats):
        start.record()
        graph.replay()
        end.record()
        torch.cuda.synchronize()
        times.append(start.elapsed_time(end) / 1e3)
    return times


EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "sequences"


def example_world(name: str, num_envs: int, device: str, controller_cfg=None, capture_graph: bool = False):
    """A TrackedGo2 of `num_envs` robots on example sequence `name` (examples/sequences/<name>.yaml), reset,
    as `python -m locojump.evaluate` builds it (all envs on the one reference). Returns (world, its
    reference length in steps). Eager stepping by default, so that one controller step can be timed
    alone."""
    from locojump.envs.sim import SimConfig
    from locojump.envs.tracking import TrackedGo2, TrackingConfig
    from locojump.reference import ReferenceConfig, ReferenceLibrary, build_reference, build_references, load_sequence

    path = EXAMPLES / f"{name}.yaml"
    if not path.is_file():
        raise SystemExit(f"no example {name!r} (examples/sequences/{name}.yaml)")
    sequence = load_sequence(path)
    if importlib.util.find_spec("casadi") is None:
        # the GPU machines' image has no CasADi: there the transitions come from its batched torch twin,
        # which agrees with it to the solver's tolerance (tests/test_transition.py)
        reference = build_references([sequence], cfg=ReferenceConfig(), batched=True)[0]
    else:
        reference = build_reference(sequence, cfg=ReferenceConfig())
    library = ReferenceLibrary.from_references([reference], device=device)
    world = TrackedGo2(library, SimConfig(num_envs=num_envs, device=device, overflow="warn"), controller_cfg,
                       tracking=TrackingConfig(capture_graph=capture_graph))
    world.reset()
    return world, int(library.lengths[0])
