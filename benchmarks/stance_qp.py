"""Solve time of the fused Warp stance QP (locojump.controllers.stance_qp_kernel), with its quality. JSON.

    python benchmarks/stance_qp.py                    # cuda (if any): B in {16, 1024, 4096, 16384}, plain
                                                      # launches and a captured CUDA graph; cpu: B in {16, 1024}
    python benchmarks/stance_qp.py --quick            # cpu only, B = 16
    python benchmarks/stance_qp.py --block-dims 32,64,128,256   # also sweep CUDA threads per block
    python benchmarks/stance_qp.py --warm-example parkour      # the warm-start rows' closed loop (default
                                                               # trot_jump_transitions)
    python benchmarks/stance_qp.py --warm-only                 # the warm-start rows alone (--no-warm: without)
    python benchmarks/stance_qp.py --per-instance 1000 [--device cpu]   # each instance's work alone, its spread
    python benchmarks/stance_qp.py --tiled 4096,16384 --tiled-block-dims 32,64   # TiledStanceQP beside it
    python benchmarks/stance_qp.py --lanes 4096,16384 --lanes-max-registers 168,128   # LanesStanceQP beside it

Instances are the QP tests' random Go2 stance problems (tests/qp_instances.stance_instances) with the
controller's weights and joint-torque rows (joint angles around the standing pose, base orientations, Go2
torque limits scaled down and biased so that the torque rows bind; contact patterns with swing legs, trots
and flight; accelerations up to the CAJun clips).
Quality is measured on the float32 output against build_centroidal_qp in float64: the KKT residual
(qp_solver.kkt_residual, with the kernel's multipliers) and the fraction reported SOLVED. For comparison,
the torch solver (solve_centroidal_qp, float32, the controller's max_iter) is timed at B = 16 on the CPU.

Warm start (``warm_start_*`` rows): sequences of consecutive QPs, each solved by a FusedStanceQP with the
warm start (the previous solve's active set) and by one without, timed one solve at a time (on CUDA a
captured graph of each, inputs copied in between), with how the warm start went (accepted: no interior
point; rejected: then solved cold; none: nothing to start from) and the largest relative difference of the
forces (where both are SOLVED). The first QP of a sequence primes the sets and is not counted. Two sources:

  * ``closed_loop``: the stance QPs of a closed-loop rollout of an example sequence (``--warm-example``),
    recorded at every physics step from the fused QP's inputs under the torch composition of the
    controller (1 env, CPU, the controller's constants); B envs replay it from B start steps spread
    evenly over the rollout (as the envs of a training batch are in different phases), each going on
    through consecutive steps;
  * ``perturbed``: tests/qp_instances.stance_sequence, the random instances above moved a small random
    step per QP (joint angles ~2 mrad, accelerations ~1 % of their range, a leg switching between swing and
    stance with probability 0.01).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
from collections.abc import Iterable, Iterator
from pathlib import Path

import numpy as np
import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # warp's start-up banner and module-load lines would go to stdout, into the JSON
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from common import comma_separated, device_name, emit, example_world, time_cuda_graph  # noqa: E402
from qp_instances import KERNEL_ARGS as ARGS  # noqa: E402
from qp_instances import STANCE_CONSTANTS as CONSTANTS  # noqa: E402
from qp_instances import stance_instances, stance_problem, stance_sequence  # noqa: E402

from locojump.controllers.centroidal_qp import (  # noqa: E402
    CentroidalQPParams,
    build_centroidal_qp,
    solve_centroidal_qp,
)
from locojump.controllers.qp_solver import QPStatus, kkt_residual  # noqa: E402
from locojump.controllers.stance_qp_kernel import FusedStanceQP, WarmStart  # noqa: E402
from locojump.controllers.stance_qp_lanes import LanesStanceQP  # noqa: E402
from locojump.controllers.stance_qp_tiled import TiledStanceQP  # noqa: E402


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


def cpu_solve_times(qp: FusedStanceQP, args: list[torch.Tensor], repeats: int) -> list[float]:
    """Seconds of each of `repeats` solves of `args`, after one untimed solve (first touch)."""
    qp.solve(*args)
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        qp.solve(*args)
        times.append(time.perf_counter() - t0)
    return times


def captured_solve(qp: FusedStanceQP, args: list[torch.Tensor], warmups: int = 3) -> torch.cuda.CUDAGraph:
    """One solve of `args` captured as a CUDA graph, after `warmups` solves off the capture stream."""
    side = torch.cuda.Stream()
    side.wait_stream(torch.cuda.current_stream())
    with torch.cuda.stream(side):  # warm-up off the capture stream
        for _ in range(warmups):
            qp.solve(*args)
    torch.cuda.current_stream().wait_stream(side)
    torch.cuda.synchronize()
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        qp.solve(*args)
    return graph


def bench_cpu(B: int, repeats: int) -> dict:
    row = bench_cpu_solver(B, repeats)
    for key in ("solver", "device", "forces"):
        del row[key]
    return row


def bench_cuda(B: int, repeats: int, block_dim: int | None = None, solver: type = FusedStanceQP,
               **solver_options: int) -> dict:
    data = instances(B)
    dev = [v.cuda() for v in (data[k] for k in ARGS)]
    qp = solver(B, "cuda", block_dim=block_dim, **solver_options, **CONSTANTS)
    graph = captured_solve(qp, dev)   # one solve, replays timed with CUDA events below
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
    times = time_cuda_graph(graph, repeats)
    return {"B": B, "solver": solver.__name__, "block_dim": qp.block_dim, **solver_options,
            "graph_seconds": min(times),
            "graph_seconds_median": float(np.median(times)), "launch_seconds": launches,
            "launch_synced_seconds_median": float(np.median(synced)), **quality(data, qp),
            "forces": qp.forces.detach().cpu().clone()}


def bench_cpu_solver(B: int, repeats: int, solver: type = FusedStanceQP) -> dict:
    """bench_cpu's row for any of the kernels, with the forces (for bench_beside_fused's comparison)."""
    data = instances(B)
    qp = solver(B, "cpu", **CONSTANTS)
    times = cpu_solve_times(qp, [data[k] for k in ARGS], repeats)
    return {"B": B, "solver": solver.__name__, "device": "cpu", "seconds": min(times),
            "seconds_median": float(np.median(times)), **quality(data, qp), "forces": qp.forces.clone()}


def max_relative_difference(forces: torch.Tensor, ref: torch.Tensor) -> float:
    """max over instances of ||forces - ref||_inf / max(1, ||ref||_inf) ([B,4,3] each)."""
    B = ref.shape[0]
    err = (forces - ref).abs().reshape(B, -1).amax(-1) / ref.abs().reshape(B, -1).amax(-1).clamp(min=1.0)
    return float(err.max())


def bench_beside_fused(solver: type, sizes: list[int], block_dims: list[int], repeats: int = 30,
                       device: str = "cuda", max_registers: tuple[int, ...] = (),
                       options: tuple[dict, ...] = ()) -> list[dict]:
    """Another stance-QP kernel (TiledStanceQP, LanesStanceQP) beside the one-thread-per-env kernel on the same
    random cold instances: CUDA-graph replay times (on the CPU: solve times of its CPU build), quality, and
    the largest relative difference of the forces. `block_dims`: CUDA block sizes to time it at (for the
    tiled kernel the threads per env); `max_registers`: register caps per thread to time as well, at the
    first of `block_dims`; `options`: more variants, each the solver's keyword arguments (e.g. LanesStanceQP's
    ``lanes`` or ``smem_spill_blocks``), at the first of `block_dims`."""
    rows = []
    if device == "cpu":
        for B in sizes:
            base = bench_cpu_solver(B, repeats)
            ref = base.pop("forces")
            row = bench_cpu_solver(B, repeats, solver)
            f = row.pop("forces")
            row["max_relative_difference_to_fused"] = max_relative_difference(f, ref)
            rows += [base, row]
        return rows
    for B in sizes:
        base = bench_cuda(B, repeats)
        ref = base.pop("forces")
        rows.append(base)
        print(json.dumps(base), file=sys.stderr, flush=True)
        variants = [(bd, {}) for bd in block_dims] + [(block_dims[0], {"max_registers": r}) for r in max_registers]
        variants += [(block_dims[0], dict(o)) for o in options]
        for bd, variant in variants:
            row = bench_cuda(B, repeats, bd, solver, **variant)
            f = row.pop("forces")
            row["max_relative_difference_to_fused"] = max_relative_difference(f, ref)
            rows.append(row)
            print(json.dumps(row), file=sys.stderr, flush=True)
    return rows


def per_instance(N: int, device: str, replicas: int = 32, repeats: int = 3) -> dict:
    """The work of each of the first N instances alone: replicated `replicas` times in one launch (on CUDA
    one warp), best of `repeats`; on the CPU the launch divided by `replicas` (its threads run one after
    another), on CUDA the launch itself (one thread's time: all solve the same problem). Why: a GPU launch
    lasts as long as its slowest thread, so the tail of this distribution sets a batch's time, not its mean."""
    data = instances(N)
    qp = FusedStanceQP(replicas, device, **CONSTANTS)
    cuda = device.startswith("cuda")
    start, end = (torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)) if cuda else (0, 0)
    us, iterations = [], []
    for i in range(N):
        args = [data[k][i:i + 1].expand(replicas, *data[k].shape[1:]).contiguous().to(device) for k in ARGS]
        qp.solve(*args)  # warm-up (first-touch)
        best = float("inf")
        for _ in range(repeats):
            if cuda:
                start.record()
                qp.solve(*args)
                end.record()
                torch.cuda.synchronize()
                best = min(best, start.elapsed_time(end) * 1e3)
            else:
                t0 = time.perf_counter()
                qp.solve(*args)
                best = min(best, (time.perf_counter() - t0) * 1e6 / replicas)
        us.append(best)
        iterations.append(int(qp.iterations[0]))
    t = np.array(us)
    slowest = [{"instance": int(i), "us": float(t[i]), "iterations": iterations[i]} for i in np.argsort(-t)[:10]]
    return {"device": device_name(device), "instances": N, "replicas": replicas,
            "us_median": float(np.median(t)), "us_p90": float(np.percentile(t, 90)),
            "us_p99": float(np.percentile(t, 99)), "us_max": float(t.max()), "slowest": slowest}


def grouped_order(contact: torch.Tensor, iterations: torch.Tensor | None = None) -> torch.Tensor:
    """A permutation [B] that puts alike problems side by side: by contact pattern, then (if given) by the
    interior point iterations a solve of each took. Why: a warp's 32 threads run the union of their
    branches one after another (stance legs, warm or cold, polish attempts), so a launch of mixed problems
    can take several times its slowest problem alone (`per_instance`); grouping them is what an env loop
    could do with an index, and this measures how much it would buy."""
    pattern = (contact.long().cpu() * torch.tensor([1, 2, 4, 8])).sum(-1)
    work = torch.zeros_like(pattern) if iterations is None else iterations.long().cpu()
    return torch.argsort(pattern * 4096 + work, stable=True)


def _solve_seconds(qp: FusedStanceQP, args: list[torch.Tensor], repeats: int) -> float:
    """Median seconds of one solve of `args`: CUDA graph replays on a GPU, plain calls on the CPU."""
    if qp.device.type != "cuda":
        return float(np.median(cpu_solve_times(qp, args, repeats)))
    return float(np.median(time_cuda_graph(captured_solve(qp, args), repeats)))


def bench_grouped(B: int, repeats: int, device: str) -> dict:
    """One batch of B random instances, cold (no warm start), solved as drawn and reordered by
    `grouped_order`: the same problems, so any difference in time is the threads' divergence."""
    data = instances(B)
    qp = FusedStanceQP(B, device, **CONSTANTS)
    args = [data[k].to(qp.device) for k in ARGS]
    qp.solve(*args)
    iterations = qp.iterations.clone()
    orders = {"as_drawn": torch.arange(B), "by_contact": grouped_order(data["contact"]),
              "by_contact_and_iterations": grouped_order(data["contact"], iterations)}
    seconds = {}
    for name, order in orders.items():
        index = order.to(qp.device)
        seconds[name] = _solve_seconds(qp, [a[index].contiguous() for a in args], repeats)
    return {"B": B, "device": device_name(str(qp.device)), "seconds_median": seconds,
            "speedup_by_contact_and_iterations": seconds["as_drawn"] / seconds["by_contact_and_iterations"],
            "iterations_median": float(iterations.double().median()), "iterations_max": int(iterations.max())}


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


def record_closed_loop(name: str) -> tuple[list[torch.Tensor], dict]:
    """The stance QPs of a closed-loop rollout of example `name` (see the module docstring): the inputs of
    FusedStanceQP.solve stacked over the physics steps ([T, ...] each), and the controller's QP constants."""
    from locojump.controllers.locojump_controller import ControllerConfig

    world, length = example_world(name, 1, "cpu", ControllerConfig(backend="torch"))
    qp = world.controller.stance_qp
    solve, steps = qp.solve, []

    def recording(*args):
        steps.append([a.detach().clone() for a in args])
        return solve(*args)

    qp.solve = recording  # LocoJumpController looks the method up at each step
    for _ in range(int(1.5 * length)):
        world.step(1)
        if bool(world.tracker.done.all()):
            break
    p = world.controller.qp.params
    constants = dict(mass=p.mass, mu=p.mu, f_min=p.f_min, f_max=p.f_max, weights=p.weights, reg=p.reg,
                     gravity=p.gravity)
    return [torch.cat([step[i] for step in steps]) for i in range(len(steps[0]))], constants


def replayed(record: list[torch.Tensor], B: int, steps: int, device: str) -> Iterator[list[torch.Tensor]]:
    """`steps` consecutive QP batches from a recording (made one at a time): env b starts at step b T / B
    and goes on one step per batch (wrapping around at the end)."""
    T = record[0].shape[0]
    record = [r.to(device) for r in record]
    start = (torch.arange(B, device=device) * T) // B
    for t in range(steps):
        yield [r[(start + t) % T].contiguous() for r in record]


def perturbed(B: int, steps: int, device: str) -> Iterator[list[torch.Tensor]]:
    """`steps` batches of tests/qp_instances.stance_sequence (float32, in FusedStanceQP.solve's order)."""
    for inst in stance_sequence(B, steps, seed=0):
        yield [inst[k].to(device, torch.float32) if inst[k].is_floating_point() else inst[k].to(device)
               for k in ARGS]


def _warm_summary(source: str, B: int, batches: Iterable[list[torch.Tensor]], warm: FusedStanceQP,
                  cold: FusedStanceQP, solve_warm, solve_cold) -> dict:
    """Solve the batches in order with both solvers (solve_* solve the current inputs and return the time
    in seconds); counts and differences from the second batch on."""
    t_warm, t_cold, worst, it_warm, it_cold, solves = [], [], 0.0, 0, 0, 0
    outcomes = torch.zeros(len(WarmStart), dtype=torch.long)
    for t, args in enumerate(batches):
        if t % 2 == 0:  # alternating which goes first: a shared machine's speed drifts
            tc, tw = solve_cold(args), solve_warm(args)
        else:
            tw, tc = solve_warm(args), solve_cold(args)
        if t == 0:
            continue
        t_cold.append(tc)
        t_warm.append(tw)
        has_qp = args[1].any(-1).cpu()
        outcomes += torch.bincount(warm.warm.cpu()[has_qp].long(), minlength=len(WarmStart))
        it_warm += int(warm.iterations.cpu()[has_qp].sum())
        it_cold += int(cold.iterations.cpu()[has_qp].sum())
        solves += int(has_qp.sum())
        fw, fc = warm.forces.cpu().reshape(B, 12).double(), cold.forces.cpu().reshape(B, 12).double()
        both = (warm.status.cpu() == QPStatus.SOLVED) & (cold.status.cpu() == QPStatus.SOLVED)
        rel = (fw - fc).abs().amax(-1) / fc.abs().amax(-1).clamp(min=1.0)
        worst = max(worst, float(rel[both].max()) if both.any() else 0.0)
    counts = {w.name.lower(): int(outcomes[w]) for w in WarmStart}
    med_w, med_c = float(np.median(t_warm)), float(np.median(t_cold))
    return {"source": source, "B": B, "steps": len(t_warm), "warm_seconds_median": med_w,
            "cold_seconds_median": med_c, "warm_seconds_mean": float(np.mean(t_warm)),
            "cold_seconds_mean": float(np.mean(t_cold)), "speedup_median": med_c / med_w,
            "solves_with_stance_legs": solves, "warm_outcomes": counts,
            "warm_hit_rate": counts["accepted"] / max(solves, 1),
            "iterations_mean_warm": it_warm / max(solves, 1), "iterations_mean_cold": it_cold / max(solves, 1),
            "max_rel_force_diff_where_both_solved": worst}


def bench_warm_cpu(source: str, batches: Iterator[list[torch.Tensor]], constants: dict) -> dict:
    first = next(batches)
    batches = itertools.chain([first], batches)
    B = first[0].shape[0]
    warm = FusedStanceQP(B, "cpu", warm_start=True, **constants)
    cold = FusedStanceQP(B, "cpu", **constants)

    def timer(qp: FusedStanceQP):
        def solve(args: list[torch.Tensor]) -> float:
            start = time.perf_counter()
            qp.solve(*args)
            return time.perf_counter() - start
        return solve

    return {"device": "cpu", **_warm_summary(source, B, batches, warm, cold, timer(warm), timer(cold))}


def bench_warm_cuda(source: str, batches: Iterator[list[torch.Tensor]], constants: dict) -> dict:
    first = next(batches)
    batches = itertools.chain([first], batches)
    B = first[0].shape[0]
    static = [a.clone() for a in first]
    solvers, replays = {}, {}
    for warm_start in (True, False):
        qp = FusedStanceQP(B, "cuda", warm_start=warm_start, **constants)
        graph = captured_solve(qp, static, warmups=1)
        torch.cuda.synchronize()
        qp.reset_warm_start()  # the warm-up and capture solved the first batch: start the sequence afresh
        solvers[warm_start], replays[warm_start] = qp, graph

    def timer(graph: torch.cuda.CUDAGraph):
        start, end = torch.cuda.Event(enable_timing=True), torch.cuda.Event(enable_timing=True)

        def solve(args: list[torch.Tensor]) -> float:
            for dst, src in zip(static, args, strict=True):
                dst.copy_(src)
            start.record()
            graph.replay()
            end.record()
            torch.cuda.synchronize()
            return start.elapsed_time(end) / 1e3
        return solve

    return {"device": device_name("cuda"), **_warm_summary(source, B, batches, solvers[True], solvers[False],
                                                           timer(replays[True]), timer(replays[False]))}


def warm_start_rows(example: str, quick: bool, cuda: bool) -> dict:
    """The warm-start rows (see the module docstring): CPU, and with `cuda` the GPU sizes."""
    record, constants = record_closed_loop(example)
    source = f"closed_loop:{example}"
    T = record[0].shape[0]
    rows: dict = {"closed_loop_recorded_steps": T}
    cpu_steps = 200 if quick else T
    rows["warm_start_cpu"] = [bench_warm_cpu(source, replayed(record, 16, cpu_steps + 1, "cpu"), constants)]
    for B, steps in ((256, 10),) if quick else ((1024, 30),):
        rows["warm_start_cpu"].append(bench_warm_cpu("perturbed", perturbed(B, steps + 1, "cpu"), CONSTANTS))
    if cuda:
        rows["warm_start_cuda"] = []
        for B in (16, 1024, 4096, 16384):
            for row in (bench_warm_cuda(source, replayed(record, B, 201, "cuda"), constants),
                        bench_warm_cuda("perturbed", perturbed(B, 51, "cuda"), CONSTANTS)):
                print(json.dumps(row), file=sys.stderr, flush=True)  # as they come: a cut-off run keeps them
                rows["warm_start_cuda"].append(row)
    return rows


def _without_forces(row: dict) -> dict:
    row.pop("forces", None)
    return row


def run(quick: bool = False, block_dims: list[int] | None = None, warm_example: str = "trot_jump_transitions",
        warm: bool = True, others: bool = True) -> dict:
    cuda = torch.cuda.is_available() and not quick
    report: dict = {
        "problem": "Go2 stance-force QP with joint-torque rows (n=12, up to 48 one-sided rows), fused Warp "
                   "kernel, one thread per env, float64 inside",
        "torch": torch.__version__,
        "cpu": device_name("cpu"),
        "cpu_threads": torch.get_num_threads(),
        "cuda_device": device_name("cuda") if cuda else None,
    }
    if others:
        report["cpu_results"] = [bench_cpu(B, 200 if B <= 16 else 10) for B in ([16] if quick else [16, 1024])]
        report["torch_solve_qp_cpu"] = bench_torch_cpu(16, 3 if quick else 10)
    if cuda and others:
        report["cuda_results"] = [_without_forces(bench_cuda(B, 50)) for B in (16, 1024, 4096, 16384)]
        if block_dims:
            report["cuda_block_dim_sweep"] = [_without_forces(bench_cuda(B, 30, bd)) for B in (4096, 16384)
                                              for bd in block_dims]
    if warm:
        report.update(warm_start_rows(warm_example, quick, cuda))
    return report


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="CPU only, B = 16")
    ap.add_argument("--block-dims", type=comma_separated(), default="",
                    help="comma-separated CUDA block sizes to sweep")
    ap.add_argument("--warm-example", type=str, default="trot_jump_transitions",
                    help="example sequence whose closed-loop QPs the warm-start rows replay")
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--warm-only", action="store_true", help="only the warm-start rows")
    group.add_argument("--no-warm", action="store_true", help="without the warm-start rows")
    ap.add_argument("--per-instance", type=int, default=0, metavar="N",
                    help="only the per-instance work of N instances (see per_instance)")
    ap.add_argument("--grouped", type=comma_separated(), default="", metavar="B,B,...",
                    help="only the divergence rows: batches of B random instances as drawn and grouped alike "
                         "(see bench_grouped)")
    ap.add_argument("--tiled", type=comma_separated(), default="", metavar="B,B,...",
                    help="only the one-block-per-env kernel (TiledStanceQP) beside the fused one (--device)")
    ap.add_argument("--tiled-block-dims", type=comma_separated(), default="32,64", help="threads per env for --tiled")
    ap.add_argument("--tiled-max-registers", type=comma_separated(), default="", metavar="R,R,...",
                    help="for --tiled: register caps per lane to time as well (CUDA, first block dim)")
    ap.add_argument("--lanes", type=comma_separated(), default="", metavar="B,B,...",
                    help="only the four-lanes-per-env kernel (LanesStanceQP) beside the fused one (--device)")
    ap.add_argument("--lanes-block-dims", type=comma_separated(), default="32",
                    help="CUDA threads per block for --lanes")
    ap.add_argument("--lanes-max-registers", type=comma_separated(), default="", metavar="R,R,...",
                    help="for --lanes: register caps per thread to time as well (CUDA, first block dim)")
    ap.add_argument("--lanes-smem-spill-blocks", type=comma_separated(), default="", metavar="N,N,...",
                    help="for --lanes: spills in shared memory for N single-warp blocks per SM, as well")
    ap.add_argument("--lanes-per-env", type=comma_separated(), default="", metavar="L,L,...",
                    help="for --lanes: other lanes per env to time as well (2: two legs a lane)")
    ap.add_argument("--lanes-polish-tol", type=comma_separated(float), default="", metavar="T,T,...",
                    help="for --lanes: other polish_tol values (StanceQPParams) to time as well")
    ap.add_argument("--lanes-carveout", type=comma_separated(), default="", metavar="P,P,...",
                    help="for --lanes: also with each shared-memory carveout (percent of L1/shared memory; 0: most L1; "
                         "-1: the driver's choice, as when none is set)")
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu",
                    help="for --per-instance, --grouped, --tiled and --lanes")
    args = ap.parse_args()
    device = "cpu" if args.device == "cpu" else "cuda"
    lanes_options = tuple([{"smem_spill_blocks": n} for n in args.lanes_smem_spill_blocks]
                          + [{"lanes": n} for n in args.lanes_per_env]
                          + [{"polish_tol": t} for t in args.lanes_polish_tol]
                          + [{"shared_memory_carveout": c} for c in args.lanes_carveout])
    for name, solver, options in (("tiled", TiledStanceQP, ()), ("lanes", LanesStanceQP, lanes_options)):
        sizes = getattr(args, name)
        if sizes:
            emit({name: bench_beside_fused(solver, sizes, getattr(args, f"{name}_block_dims"), device=device,
                                           max_registers=tuple(getattr(args, f"{name}_max_registers")),
                                           options=options),
                  "device": device_name(args.device), "torch": torch.__version__})
            return
    if args.grouped:
        emit({"grouped": [bench_grouped(b, 20, args.device) for b in args.grouped]})
        return
    if args.per_instance:
        emit({"per_instance": per_instance(args.per_instance, args.device)})
        return
    emit(run(args.quick, args.block_dims, args.warm_example, warm=not args.no_warm, others=not args.warm_only))


if __name__ == "__main__":
    main()
