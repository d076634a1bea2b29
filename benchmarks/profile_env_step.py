"""Where one policy step's time goes: `Go2LocoJumpEnv.step` under torch.profiler. Prints JSON.

    python benchmarks/profile_env_step.py --device cuda --num_envs 4096      # the GPU table
    python benchmarks/profile_env_step.py --device cpu --num_envs 16 --steps 5

Per policy step (zero actions unless `--random-actions`, after the warm-up steps that capture the physics loop):
  * `policy_step_ms`: wall time, without the profiler, synchronised;
  * `host_return_ms`: how long `env.step` takes to return without a final synchronisation, i.e. the
    host's own time when nothing in the step waits for the GPU;
  * `aten_ops` and `host_syncs` (aten ops that make the host wait for a GPU: `nonzero`, `.item()`,
    boolean-mask indexing, host scalars written by index; locojump.host_reads), counted by torch's
    dispatcher on any device, and `host_sync_sites`, the LocoJump lines that issued them;
  * on CUDA, from the profiler: kernel launches issued by the host (runtime and driver API, Warp's
    included) and graph launches, the GPU's busy time (the kernels' summed durations, those inside
    graphs included), and the top kernels by device time;
  * the top host ops by self time;
  * on CUDA, `torch_sync_sites`: the lines of LocoJump whose torch calls synchronised with the GPU in
    one step (torch.cuda.set_sync_debug_mode), with their counts: the profiler counts every
    cudaStreamSynchronize, but only torch's own host reads (`host_syncs`) are aten ops, and a copy
    from host memory to the GPU synchronises too;
  * on CUDA, `stream_sync_callers`: every stream synchronisation of one step (Warp's too) by the innermost
    LocoJump frame and aten op that issued it.
Issue 12 asks for this table wherever a throughput target is missed.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import torch
from torch.autograd import DeviceType
from torch.profiler import ProfilerActivity, profile

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import add_controller_options, controller_options, device_name, emit  # noqa: E402

from locojump.envs.go2_locojump_config import Go2LocoJumpCfg  # noqa: E402
from locojump.envs.locojump_env import NUM_ACTIONS, Go2LocoJumpEnv, build_library  # noqa: E402
from locojump.host_reads import HostReadCounter, innermost_project_site  # noqa: E402

# host API calls that put one kernel on a stream, and those that launch a whole captured graph
KERNEL_LAUNCH_CALLS = ("cudaLaunchKernel", "cudaLaunchKernelExC", "cuLaunchKernel", "cuLaunchKernelEx")
GRAPH_LAUNCH_CALLS = ("cudaGraphLaunch", "cuGraphLaunch")


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def _torch_sync_sites(step: Callable[[], None]) -> dict[str, int]:
    """file:line of the innermost LocoJump frame -> torch calls that synchronised there, over one step."""
    sites: dict[str, int] = defaultdict(int)

    def record(message, category, filename, lineno, file=None, line=None):
        sites[innermost_project_site() or filename] += 1

    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = record
        torch.cuda.set_sync_debug_mode("warn")
        try:
            step()
            torch.cuda.synchronize()
        finally:
            torch.cuda.set_sync_debug_mode("default")
    return dict(sorted(sites.items(), key=lambda kv: -kv[1]))


STREAM_SYNC_CALLS = ("cudaStreamSynchronize", "cuStreamSynchronize")


def _stream_sync_callers(step: Callable[[], None]) -> dict[str, int]:
    """Who issued each stream synchronisation of one step: the innermost LocoJump function, the innermost
    aten op ("no aten op": Warp or MuJoCo Warp, say) and the direct caller around the call (profiler with
    Python stacks). `torch_sync_sites` sees only torch's calls; this sees every one."""
    with profile(activities=[ProfilerActivity.CPU, ProfilerActivity.CUDA], with_stack=True) as prof:
        step()
        torch.cuda.synchronize()
    callers: dict[str, int] = defaultdict(int)
    for event in prof.events():
        if event.name not in STREAM_SYNC_CALLS:
            continue
        frame, op, parent = None, None, event.cpu_parent
        caller = parent.name.rsplit("site-packages/", 1)[-1] if parent is not None else "?"
        while parent is not None:
            if op is None and parent.name.startswith("aten::"):
                op = parent.name
            if frame is None and "locojump/" in parent.name:
                frame = parent.name.split("locojump/", 1)[1]
            parent = parent.cpu_parent
        callers[f"{frame or 'outside locojump'} | {op or 'no aten op'} | {caller}"] += 1
    return dict(sorted(callers.items(), key=lambda kv: -kv[1]))


def _top(rows: dict[str, list[float]], steps: int, top: int, unit_key: str) -> list[dict]:
    """rows: name -> [count, total us]; the `top` largest by total, per policy step."""
    ranked = sorted(rows.items(), key=lambda kv: kv[1][1], reverse=True)[:top]
    return [{"name": name[:120], "calls_per_step": count / steps, unit_key: total / steps / 1e3}
            for name, (count, total) in ranked]


def _launch_times(prof, name: str) -> dict | None:
    """Device time of each launch of the kernels whose name contains `name`: median, 90th percentile and
    largest (ms). In the loop a launch lasts as long as its slowest thread, so the spread over the launches
    of a rollout says how often a hard solve lands in the batch."""
    times = [event.time_range.elapsed_us() / 1e3 for event in prof.events()
             if event.device_type == DeviceType.CUDA and name in event.name]
    if not times:
        return None
    ordered = torch.tensor(sorted(times), dtype=torch.float64)
    return {"launches": len(times), "median_ms": float(ordered.median()),
            "p90_ms": float(ordered[int(0.9 * (len(times) - 1))]), "max_ms": float(ordered[-1])}


def profile_step(num_envs: int, device: str, steps: int, warmup: int, library_size: int, top: int,
                 compile_backend: str | None = None, random_actions: bool = False,
                 controller: dict[str, bool] | None = None) -> dict:
    """`controller`: cfg.controller fields to set (common.controller_options)."""
    controller = controller or {}
    cfg = Go2LocoJumpCfg()
    cfg.env.num_envs = num_envs
    cfg.env.compile_backend = compile_backend
    for field, value in controller.items():
        setattr(cfg.controller, field, value)
    env = Go2LocoJumpEnv(cfg, device, library=build_library(cfg, library_size, device))
    actions = torch.zeros(num_envs, NUM_ACTIONS, device=device)
    if random_actions:
        # a new N(0, 1) draw per env before each step, PPO's initial exploration (std 1), as env_throughput's
        # random rows: the residuals move every env's reference and feet, so the stance QPs are a training
        # batch's, not the zero policy's (one more kernel per step in the tables)
        generator = torch.Generator(device=device).manual_seed(0)

    def step() -> None:
        if random_actions:
            actions.normal_(generator=generator)
        env.step(actions)

    for _ in range(warmup):        # the first steps load the kernels and capture the physics loop
        step()
    _sync(device)

    start = time.perf_counter()
    for _ in range(steps):
        step()
    _sync(device)
    policy_step_ms = (time.perf_counter() - start) / steps * 1e3
    host_return = []
    for _ in range(steps):
        _sync(device)
        start = time.perf_counter()
        step()
        host_return.append(time.perf_counter() - start)
    _sync(device)

    counter = HostReadCounter()
    with counter:
        step()
    _sync(device)

    cuda = device.startswith("cuda")
    sync_sites = _torch_sync_sites(step) if cuda else None
    sync_callers = _stream_sync_callers(step) if cuda else None
    activities = [ProfilerActivity.CPU] + ([ProfilerActivity.CUDA] if cuda else [])
    with profile(activities=activities) as prof:
        for _ in range(steps):
            step()
        _sync(device)

    host_ops: dict[str, list[float]] = defaultdict(lambda: [0, 0.0])
    kernels: dict[str, list[float]] = defaultdict(lambda: [0, 0.0])
    kernel_launches = graph_launches = 0
    for event in prof.events():
        if event.device_type == DeviceType.CUDA:
            row = kernels[event.name]
            row[0] += 1
            row[1] += event.time_range.elapsed_us()
            continue
        if event.name in KERNEL_LAUNCH_CALLS:
            kernel_launches += 1
        elif event.name in GRAPH_LAUNCH_CALLS:
            graph_launches += 1
        row = host_ops[event.name]
        row[0] += 1
        row[1] += event.self_cpu_time_total
    result = {
        "num_envs": num_envs,
        "device": device_name(device),
        "compile_backend": compile_backend,
        **controller,
        "actions": "random N(0, 1), a new draw per step" if random_actions else "zero",
        "torch": torch.__version__,
        "steps_profiled": steps,
        "policy_step_ms": policy_step_ms,
        "policy_steps_per_s": num_envs / policy_step_ms * 1e3,
        "host_return_ms": float(torch.tensor(host_return).median()) * 1e3,
        "aten_ops_per_step": counter.ops,
        "host_syncs_per_step": dict(counter.waits),
        "host_sync_sites": dict(counter.sites),
        "top_host_ops_by_self_time": _top(host_ops, steps, top, "self_ms_per_step"),
    }
    if cuda:
        busy_us = sum(total for _, total in kernels.values())
        result.update({
            "kernel_launches_per_step": kernel_launches / steps,
            "graph_launches_per_step": graph_launches / steps,
            "kernels_run_per_step": sum(count for count, _ in kernels.values()) / steps,
            "gpu_busy_ms_per_step": busy_us / steps / 1e3,
            "gpu_busy_fraction": busy_us / steps / 1e3 / policy_step_ms,
            "top_kernels_by_device_time": _top(kernels, steps, top, "device_ms_per_step"),
            "controller_kernel_per_launch": _launch_times(prof, "controller_step_kernel"),
            # with --tiled-qp or --lanes-qp the stance QP is a launch of its own (and the controller kernel two:
            # its build and apply passes); None otherwise
            "tiled_qp_kernel_per_launch": _launch_times(prof, "tiled_stance_qp_kernel"),
            "lanes_qp_kernel_per_launch": _launch_times(prof, "lanes_stance_qp_kernel"),
            "stream_syncs_per_step": sum(host_ops[name][0] for name in STREAM_SYNC_CALLS) / steps,
            "torch_sync_sites": sync_sites,
            "stream_sync_callers": sync_callers,
        })
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    parser.add_argument("--num_envs", type=int, nargs="+", default=None,
                        help="env counts (default: 4096 on CUDA, 16 on the CPU)")
    parser.add_argument("--steps", type=int, default=20, help="policy steps timed and profiled")
    parser.add_argument("--warmup", type=int, default=3)
    parser.add_argument("--library", type=int, default=64, help="random references in the library")
    parser.add_argument("--top", type=int, default=15, help="rows of each top table")
    parser.add_argument("--compile-backend", default=None, help="cfg.env.compile_backend (default: eager)")
    parser.add_argument("--random-actions", action="store_true",
                        help="a new N(0, 1) action per env at each step instead of zeros (a training batch's QPs)")
    add_controller_options(parser)
    args = parser.parse_args()
    if args.device.startswith("cuda") and not torch.cuda.is_available():
        parser.error("--device cuda: no CUDA device here; allowed on this machine: --device cpu")
    if args.steps < 1 or args.warmup < 1:
        parser.error(f"--steps and --warmup must be >= 1, got {args.steps} and {args.warmup}")
    sizes = args.num_envs or ([4096] if args.device.startswith("cuda") else [16])
    for n in sizes:
        emit({"benchmark": "profile_env_step", **profile_step(n, args.device, args.steps, args.warmup,
                                                              args.library, args.top, args.compile_backend,
                                                              args.random_actions, controller_options(args))})


if __name__ == "__main__":
    main()
