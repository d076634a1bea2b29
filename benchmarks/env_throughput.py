"""Throughput of the whole control loop: `Go2LocoJumpEnv.step` against the physics limit. Prints JSON.

    python benchmarks/env_throughput.py                          # GPU sizes (cuda) + the CPU row
    python benchmarks/env_throughput.py --sizes 4096 --ppo 4096  # a subset
    python benchmarks/env_throughput.py --cpu-only               # the 16-env CPU row alone

Per env count (one JSON object per line as it is measured, so a cut-off run keeps what it had):
  * policy steps/s of `env.step` with zero and with random actions (decimation physics steps each);
  * raw MuJoCo Warp physics steps/s of the same scene and world count (a captured graph of
    `decimation` steps, no controller), divided by `decimation`, and the ratio of the two;
  * one controller step and one stance-QP solve, each replayed from a captured CUDA graph;
  * one MuJoCo Warp forward (what a reset runs), replayed from its graph and eager;
  * peak GPU memory (torch's allocator, and the device-wide use including warp's buffers);
  * with --ppo, one PPO iteration (collection + learning) of rsl-rl at that env count x 24 steps.
The CPU row times one controller step for 16 envs: the Warp kernel (with the config's stance QP), the torch
composition with the fused QP, and the torch composition with the torch QP (`backend="torch",
qp_solver="torch"`, what every step ran before the fused kernels). These repeat one frozen state, where the
stance QP's warm start is always right; its effect on the loop is the last figure: policy steps/s of two
envs, with and without the warm start (`ControllerConfig.qp_warm_start`), stepped in alternation (this shared
machine's speed drifts).
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import add_controller_options, controller_options, device_name, emit  # noqa: E402

from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg  # noqa: E402
from locojump.envs.locojump_env import NUM_ACTIONS, Go2LocoJumpEnv, build_library  # noqa: E402
from locojump.envs.sim import Go2Sim, SimConfig  # noqa: E402


def _sync(device: str) -> None:
    if device.startswith("cuda"):
        torch.cuda.synchronize()


def time_calls(fn: Callable[[], object], device: str, repeats: int) -> float:
    """Seconds per call of fn, after two warm-up calls."""
    fn()
    fn()
    _sync(device)
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    _sync(device)
    return (time.perf_counter() - start) / repeats


def time_graph(fn: Callable[[], object], device: str, repeats: int) -> float:
    """Seconds per replay of fn captured as a CUDA graph (eager on the CPU)."""
    if not device.startswith("cuda"):
        return time_calls(fn, device, repeats)
    import warp as wp

    fn()                                   # loads kernels, initialises lazy torch state
    torch.cuda.synchronize()
    graph, stream = torch.cuda.CUDAGraph(), torch.cuda.Stream()
    with wp.ScopedStream(wp.stream_from_torch(stream)), torch.cuda.graph(graph, stream=stream):
        wp.capture_begin(force_module_load=False, external=True)
        try:
            fn()
        finally:
            wp.capture_end()
    return time_calls(graph.replay, device, repeats)


def make_env(num_envs: int, device: str, library, backend: str = "warp", qp_solver: str | None = None,
             qp_warm_start: bool = True, compile_backend: str | None = None,
             controller: dict[str, bool] | None = None) -> Go2LocoJumpEnv:
    """`qp_solver`: cfg.controller.qp_solver (None: the config's default); `controller`: more cfg.controller
    fields to set (common.controller_options)."""
    cfg = Go2LocoJumpCfg()
    cfg.env.num_envs = num_envs
    cfg.env.compile_backend = compile_backend
    cfg.controller.backend = backend
    if qp_solver is not None:
        cfg.controller.qp_solver = qp_solver
    cfg.controller.qp_warm_start = qp_warm_start
    for field, value in (controller or {}).items():
        setattr(cfg.controller, field, value)
    return Go2LocoJumpEnv(cfg, device, library=library)


def warm_start_policy_steps(num_envs: int, library, steps: int) -> dict:
    """Policy steps/s (zero actions, CPU) of an env with the stance QP's warm start and one without, one
    step of each in turn (which goes first alternating): medians over `steps` steps each."""
    envs = {warm: make_env(num_envs, "cpu", library, qp_warm_start=warm) for warm in (True, False)}
    actions = torch.zeros(num_envs, NUM_ACTIONS)
    times: dict[bool, list[float]] = {True: [], False: []}
    for env in envs.values():
        env.step(actions)  # the first call captures the loop's graph
    for i in range(steps):
        for warm in ((True, False) if i % 2 == 0 else (False, True)):
            start = time.perf_counter()
            envs[warm].step(actions)
            times[warm].append(time.perf_counter() - start)
    median = {warm: float(torch.tensor(t).median()) for warm, t in times.items()}
    return {"policy_steps_per_s_zero_warm_start": num_envs / median[True],
            "policy_steps_per_s_zero_cold": num_envs / median[False], "warm_start_steps_timed": steps}


def policy_steps_per_s(env: Go2LocoJumpEnv, steps: int, random_actions: bool) -> float:
    gen = torch.Generator(device=env.device).manual_seed(0)
    actions = torch.zeros(env.num_envs, NUM_ACTIONS, device=env.device)

    def one() -> None:
        if random_actions:
            actions.normal_(generator=gen)
        env.step(actions)

    return env.num_envs / time_calls(one, str(env.device), steps)


def physics_limit(num_envs: int, device: str, substeps: int, repeats: int) -> float:
    """Raw physics steps/s of the same scene and world count, `substeps` per captured graph."""
    sim = Go2Sim(SimConfig(num_envs=num_envs, device=device, overflow="warn"))
    per_call = time_calls(lambda: sim.step(substeps), device, repeats)
    return num_envs * substeps / per_call


def forward_times(num_envs: int, device: str, repeats: int) -> dict:
    """Milliseconds of one MuJoCo Warp forward (what a reset runs after writing the new states), replayed from
    its captured graph (`SimConfig.use_graph`, the default) and eager."""
    out = {}
    for use_graph in (True, False):
        sim = Go2Sim(SimConfig(num_envs=num_envs, device=device, use_graph=use_graph, overflow="warn"))
        sim.step(2)
        out["reset_forward_ms" + ("" if use_graph else "_eager")] = 1e3 * time_calls(sim.forward, device, repeats)
    return out


def controller_and_qp_times(env: Go2LocoJumpEnv, repeats: int) -> dict:
    """One controller step on the env's current state, replayed from a captured CUDA graph: the Warp
    kernel the loop runs, and the torch composition it replaced (with the fused QP inside); and the fused
    stance QP alone."""
    world, device = env.world, str(env.device)
    robot, ref = world.robot_state(), world.reference_command()
    torch_step = lambda: world.controller.compute(robot, ref, world.delta_state, world.delta_feet,  # noqa: E731
                                                  world.ground_height)
    out = {"controller_step_ms_torch": 1e3 * time_graph(torch_step, device, repeats)}
    if world.warp_controller is not None:
        warp_step = lambda: world.warp_controller.step_tracked(world, world.delta_state,  # noqa: E731
                                                               world.delta_feet, write_ctrl=False)
        out["controller_step_ms"] = 1e3 * time_graph(warp_step, device, repeats)
    qp_call = world.controller.last_qp_call()
    if qp_call is not None:
        out["stance_qp_ms"] = 1e3 * time_graph(qp_call, device, repeats)
    return out


def ppo_iteration(env: Go2LocoJumpEnv, iterations: int) -> dict:
    """Seconds per rsl-rl PPO iteration (num_steps_per_env from the task config) after one warm-up."""
    from rsl_rl.runners import OnPolicyRunner

    train_cfg = Go2LocoJumpPPOCfg().to_rsl_rl_dict()
    with tempfile.TemporaryDirectory() as log_dir, contextlib.redirect_stdout(sys.stderr):
        runner = OnPolicyRunner(env, train_cfg, log_dir, device=str(env.device))
        runner.learn(1, init_at_random_ep_len=True)
        _sync(str(env.device))
        start = time.perf_counter()
        runner.learn(iterations)
        _sync(str(env.device))
        per_iteration = (time.perf_counter() - start) / iterations
    return {"ppo_iteration_s": per_iteration, "ppo_steps_per_env": train_cfg["num_steps_per_env"]}


def gpu_row(num_envs: int, library, args: argparse.Namespace, first: bool) -> dict:
    """One env count's row. `first`: the process's first GPU row, the only one whose device-wide memory use
    (the driver's free memory before and after) is reported: in a later row the earlier rows' memory goes back
    to the driver while this one runs (seen on an H100 at 5fd721c, with gc.collect() and empty_cache() before
    the row: -0.64 GiB at 16 384 envs after a 32 768-env row), so a later row's is None; torch's peak is
    per row either way."""
    device = "cuda:0"
    torch.cuda.reset_peak_memory_stats()
    free_before, total = torch.cuda.mem_get_info()
    controller = controller_options(args)
    env = make_env(num_envs, device, library, compile_backend=args.compile_backend, controller=controller)
    row: dict = {"num_envs": num_envs, "device": device_name(device), "compile_backend": args.compile_backend,
                 **controller}
    row["policy_steps_per_s_zero"] = policy_steps_per_s(env, args.steps, random_actions=False)
    row["policy_steps_per_s_random"] = policy_steps_per_s(env, args.steps, random_actions=True)
    free_after, _ = torch.cuda.mem_get_info()
    row.update(controller_and_qp_times(env, args.repeats))
    row["peak_torch_memory_gib"] = torch.cuda.max_memory_allocated() / 2**30
    row["device_memory_used_gib"] = (free_before - free_after) / 2**30 if first else None
    if num_envs in args.ppo:
        row.update(ppo_iteration(env, args.ppo_iterations))
    decimation = env.decimation
    del env
    torch.cuda.empty_cache()
    physics = physics_limit(num_envs, device, decimation, args.repeats)
    row.update(forward_times(num_envs, device, args.repeats))
    row["physics_steps_per_s"] = physics
    row["physics_limit_policy_steps_per_s"] = physics / decimation
    row["fraction_of_physics_limit"] = row["policy_steps_per_s_zero"] / (physics / decimation)
    row["decimation"] = decimation
    return row


def cpu_row(num_envs: int, library, repeats: int) -> dict:
    """The controller step for `num_envs` on the CPU: the Warp kernel, the torch composition with the fused
    QP, and the torch composition with the torch QP (what every step ran before the fused kernels)."""
    row: dict = {"num_envs": num_envs, "device": device_name("cpu")}
    env = make_env(num_envs, "cpu", library)
    env.step(torch.zeros(num_envs, NUM_ACTIONS))
    times = controller_and_qp_times(env, repeats)
    row["controller_step_ms_warp"] = times["controller_step_ms"]
    row["controller_step_ms_torch_fused_qp"] = times["controller_step_ms_torch"]
    row["stance_qp_ms"] = times["stance_qp_ms"]
    row["policy_steps_per_s_zero"] = policy_steps_per_s(env, max(4, repeats), random_actions=False)
    env = make_env(num_envs, "cpu", library, backend="torch", qp_solver="torch")
    env.step(torch.zeros(num_envs, NUM_ACTIONS))
    row["controller_step_ms_torch_torch_qp"] = controller_and_qp_times(env, max(2, repeats // 4))[
        "controller_step_ms_torch"]
    row.update(forward_times(num_envs, "cpu", max(4, repeats)))
    row.update(warm_start_policy_steps(num_envs, library, max(20, 5 * repeats)))
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=int, nargs="*", default=[1024, 4096, 16384, 32768],
                        help="GPU env counts")
    parser.add_argument("--ppo", type=int, nargs="*", default=[4096, 16384],
                        help="env counts at which one PPO iteration is timed")
    parser.add_argument("--ppo-iterations", type=int, default=3)
    parser.add_argument("--steps", type=int, default=50, help="timed policy steps per case")
    parser.add_argument("--repeats", type=int, default=50, help="timed replays of the controller and QP")
    parser.add_argument("--library", type=int, default=64, help="random references in the library")
    parser.add_argument("--cpu-envs", type=int, default=16)
    parser.add_argument("--cpu-only", action="store_true")
    parser.add_argument("--compile-backend", default=None,
                        help="cfg.env.compile_backend of the GPU rows (e.g. inductor; default: eager)")
    add_controller_options(parser)   # for the GPU rows
    parser.add_argument("--no-cpu", action="store_true")
    args = parser.parse_args()
    cfg = Go2LocoJumpCfg()
    if torch.cuda.is_available() and not args.cpu_only:
        library = build_library(cfg, args.library, "cuda:0")
        for i, n in enumerate(args.sizes):
            emit({"benchmark": "env_throughput", **gpu_row(n, library, args, first=i == 0)})
    if not args.no_cpu:
        library = build_library(cfg, min(args.library, 8), "cpu")
        emit({"benchmark": "env_throughput", **cpu_row(args.cpu_envs, library, max(4, args.repeats // 5))})


if __name__ == "__main__":
    main()
