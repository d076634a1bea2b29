"""Controller step: the torch LocoJumpController against the one-kernel WarpLocoJumpController. JSON.

    python benchmarks/warp_controller.py            # CPU B = 16; on CUDA also B in {1024, 4096, 16384}
    python benchmarks/warp_controller.py --quick    # CPU only, fewer repeats
    python benchmarks/warp_controller.py --no-cpu   # CUDA only
    python benchmarks/warp_controller.py --closed-loop single_pronk parkour   # along example rollouts (CPU)

Both run what TrackedGo2.physics_step runs before the physics step: the reference at the tracker pointer and
its contact horizon, the gait schedule, PD law, stance QP (torque rows on), swing legs over the terrain,
torque limits. Inputs are synthetic but in every phase: envs spread over a trot -> step-up jump -> gap jump
reference, robot near the reference state with noise, feet touching where the reference says so. Times are
per controller step for the whole batch, after warm-up; on CUDA each figure is the mean over `repeats` steps
between two torch.cuda.synchronize calls:

  * torch, eager (CPU) / replayed from a captured CUDA graph (CUDA): tracker.current + horizon + compute;
  * warp, launch: WarpLocoJumpController.step (one kernel launch on torch's current stream);
  * warp, graph: the same step captured in a torch CUDA graph and replayed.
These repeat one frozen state, so from the second step on the stance QP's warm start (the previous step's
active set) is always right: each warp row is timed with it on (the default) and off.

--closed-loop: the Warp controller step along a closed-loop rollout of example sequences (what
`python -m locojump.evaluate --sequence examples/sequences/<name>.yaml --policy zero` runs, stepped eagerly).
Two twins of the rollout's controller, one with the warm start and one without, get its robot state at every
physics step and are timed one after the other (alternating which goes first; on the CPU a launch runs to
completion): seconds per step (median, mean), and how each solve with a stance leg used the warm start
(accepted: the polish on the previous set passed, no interior point; rejected: then solved cold; none: the
first solve, a touchdown or lift-off, or the previous answer not verified by the polish).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import torch
import warp as wp

wp.config.log_level = wp.LOG_WARNING  # the start-up banner and module-load lines would go to stdout, into the JSON
sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import device_name, emit, example_world  # noqa: E402

from locojump.assets import go2_description  # noqa: E402
from locojump.controllers.locojump_controller import (  # noqa: E402
    ControllerConfig,
    LocoJumpController,
    ReferenceCommand,
    RobotState,
)
from locojump.controllers.stance_qp_kernel import WarmStart  # noqa: E402
from locojump.controllers.warp_controller import WarpLocoJumpController  # noqa: E402
from locojump.envs.terrain import ground_height  # noqa: E402
from locojump.envs.tracking import TrackingConfig  # noqa: E402
from locojump.reference.library import OMEGA, POS, RPY, VEL, ReferenceLibrary  # noqa: E402
from locojump.reference.tracker import ReferenceTracker  # noqa: E402

SEQUENCE = {"primitives": [{"type": "trot", "duration": 1.0, "speed": 0.8},
                           {"type": "jump", "distance": 0.6, "height": 0.1},
                           {"type": "jump", "distance": 0.9, "gap": 0.3}]}


def _rpy_to_quat(rpy: torch.Tensor) -> torch.Tensor:
    """roll, pitch, yaw [..., 3] -> wxyz [..., 4]. Why here: the package reads orientations as quaternions
    only from the simulator, so this benchmark's made-up states are its one user."""
    half = 0.5 * rpy
    cr, sr = half[..., 0].cos(), half[..., 0].sin()
    cp, sp = half[..., 1].cos(), half[..., 1].sin()
    cy, sy = half[..., 2].cos(), half[..., 2].sin()
    return torch.stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
                        cr * cp * sy - sr * sp * cy], dim=-1)


class Scene:
    """B robots near their references (tracker pointers spread over the whole reference)."""

    def __init__(self, library: ReferenceLibrary, B: int, device: str, tracking: TrackingConfig) -> None:
        gen = torch.Generator(device="cpu").manual_seed(0)
        d = go2_description()
        lib = ReferenceLibrary(library.states.to(device), library.contact.to(device), library.lengths.to(device),
                               library.dt, library.terrain.to(device), library.terrain_mask.to(device),
                               library.segments)
        self.library = lib
        self.tracker = ReferenceTracker(lib, B, device, tracking.horizon_steps, tracking.horizon_spacing,
                                        tracking.touchdown_window)
        length = int(library.lengths[0])
        self.tracker.ptr.copy_(torch.randint(0, length, (B,), generator=gen).to(device))
        state = self.tracker.current()["state"].cpu()
        contact = self.tracker.current()["contact"].cpu()
        noise = lambda *shape, s: s * torch.randn(*shape, generator=gen)  # noqa: E731
        com_offset = torch.tensor(d.com_offset_stand, dtype=torch.float32)
        base_pos = state[:, POS] - com_offset + noise(B, 3, s=0.01)
        quat = _rpy_to_quat(state[:, RPY] + noise(B, 3, s=0.02))
        lin_vel = state[:, VEL] + noise(B, 3, s=0.05)
        ang_vel = state[:, OMEGA] + noise(B, 3, s=0.1)
        q = torch.tensor(d.stand_joint_pos, dtype=torch.float32) + noise(B, 12, s=0.05)
        dq = noise(B, 12, s=0.5)
        bias = noise(B, 12, s=0.3)
        force = torch.where(contact, 40.0, 0.0) + noise(B, 4, s=1.0).abs()
        move = lambda t: t.to(device).contiguous()  # noqa: E731
        self.base_pos, self.base_quat, self.base_lin_vel, self.base_ang_vel = map(move, (base_pos, quat, lin_vel,
                                                                                         ang_vel))
        self.joint_pos, self.joint_vel, self.bias, self.foot_force = map(move, (q, dq, bias, force))
        self.delta_state = move(noise(B, 12, s=0.02))
        self.delta_feet = move(noise(B, 4, 3, s=0.01))
        self.tracking = tracking
        self.dt = library.dt
        self.terrain, self.mask = lib.terrain, lib.terrain_mask

    def feet(self, controller: LocoJumpController) -> torch.Tensor:
        from locojump.controllers.rotations import quat_to_matrix

        return controller.kinematics.foot_position_in_world(self.base_pos, quat_to_matrix(self.base_quat),
                                                            self.joint_pos)

    def torch_step(self, controller: LocoJumpController):
        """TrackedGo2.reference_command + LocoJumpController.compute (as physics_step calls them)."""
        tr = self.tracker
        current = tr.current()
        _, horizon_contact = tr.horizon()
        s = current["state"]
        contact = torch.cat([current["contact"].unsqueeze(1), horizon_contact], dim=1)
        ref = ReferenceCommand(s[:, 0:3], s[:, 3:6], s[:, 6:9], s[:, 9:12], s[:, 12:15], contact,
                               self.tracking.horizon_spacing * self.dt)
        robot = RobotState(self.base_pos, self.base_quat, self.base_lin_vel, self.base_ang_vel, self.joint_pos,
                           self.joint_vel, self.bias, self.foot_force > self.tracking.contact_threshold)
        blocks, mask = self.terrain[tr.ref], self.mask[tr.ref]
        return controller.compute(robot, ref, self.delta_state, self.delta_feet,
                                  lambda xy: ground_height(blocks, mask, xy[..., 0]))

    def warp_step(self, controller: WarpLocoJumpController):
        return controller.step(self.base_pos, self.base_quat, self.base_lin_vel, self.base_ang_vel, self.joint_pos,
                               self.joint_vel, self.bias, self.foot_force, self.tracker.ref, self.tracker.ptr,
                               self.delta_state, self.delta_feet)


def _timed(fn, repeats: int, sync) -> float:
    sync()
    start = time.perf_counter()
    for _ in range(repeats):
        fn()
    sync()
    return (time.perf_counter() - start) / repeats


def _capture(fn, device: str) -> torch.cuda.CUDAGraph:
    """fn() recorded in a torch CUDA graph, after warm-up on a side stream (lazy init must not be captured)."""
    stream = torch.cuda.Stream(device=device)
    stream.wait_stream(torch.cuda.current_stream(device))
    with torch.cuda.stream(stream):
        for _ in range(3):
            fn()
    torch.cuda.current_stream(device).wait_stream(stream)
    graph = torch.cuda.CUDAGraph()
    with torch.cuda.graph(graph):
        fn()
    graph.replay()
    return graph


def run(B: int, device: str, library: ReferenceLibrary, repeats: int) -> list[dict]:
    tracking = TrackingConfig()
    scene = Scene(library, B, device, tracking)
    cuda = device.startswith("cuda")
    sync = (lambda: torch.cuda.synchronize(device)) if cuda else (lambda: None)
    rows = []
    base = {"B": B, "device": device, "name": device_name(device)}

    torch_ctrl = LocoJumpController(B, device=device, control_dt=library.dt)
    torch_ctrl.reset(None, scene.feet(torch_ctrl))
    if cuda:
        graph = _capture(lambda: scene.torch_step(torch_ctrl), device)
        t = _timed(graph.replay, repeats, sync)
        rows.append({**base, "impl": "torch", "mode": "graph", "step_s": t, "per_env_us": 1e6 * t / B})
    else:
        t = _timed(lambda: scene.torch_step(torch_ctrl), max(3, repeats // 20), sync)
        rows.append({**base, "impl": "torch", "mode": "eager", "step_s": t, "per_env_us": 1e6 * t / B})

    for warm in (True, False):
        torch_ctrl.reset(None, scene.feet(torch_ctrl))
        start = time.perf_counter()
        warp_ctrl = WarpLocoJumpController(B, scene.library, ControllerConfig(qp_warm_start=warm), device=device,
                                           horizon_steps=tracking.horizon_steps,
                                           horizon_spacing=tracking.horizon_spacing,
                                           contact_threshold=tracking.contact_threshold, control_dt=library.dt)
        load_s = time.perf_counter() - start
        warp_ctrl.reset(None, scene.feet(torch_ctrl))
        for _ in range(3):
            out_t = scene.torch_step(torch_ctrl)
            out_w = scene.warp_step(warp_ctrl)
        sync()
        agree = {"torque_max_abs_diff": float((out_t.torque - out_w.torque).abs().max()),
                 "qp_status_equal": bool(torch.equal(out_t.qp_status, out_w.qp_status)),
                 "qp_solved_fraction": float((out_w.qp_status == 1).float().mean())}
        row = {**base, "impl": "warp", "qp_warm_start": warm}
        t = _timed(lambda: scene.warp_step(warp_ctrl), repeats, sync)  # noqa: B023 (called here, in this pass)
        rows.append({**row, "mode": "launch", "step_s": t, "per_env_us": 1e6 * t / B, "module_load_s": load_s,
                     **agree})
        if cuda:
            graph = _capture(lambda: scene.warp_step(warp_ctrl), device)  # noqa: B023
            t = _timed(graph.replay, repeats, sync)
            rows.append({**row, "mode": "graph", "step_s": t, "per_env_us": 1e6 * t / B})
    return rows


def closed_loop(name: str, num_envs: int) -> list[dict]:
    """The Warp controller step timed along a closed-loop rollout of example `name` on the CPU, with the warm
    start and without, and the warm hit counts (see the module docstring)."""
    world, length = example_world(name, num_envs, "cpu")
    # Two twins of the world's controller, fed its state at every step (as in tests/test_warp_controller.py),
    # timed in alternating order: this machine's speed drifts by tens of percent within a minute, so two
    # separate rollouts would not compare
    twins = {warm: WarpLocoJumpController.from_tracked(world, ControllerConfig(qp_warm_start=warm))
             for warm in (True, False)}
    stats = {warm: {"times": [], "outcomes": torch.zeros(len(WarmStart), dtype=torch.long), "iterations": 0,
                    "solves": 0, "not_solved": 0} for warm in twins}
    for twin in twins.values():
        twin.reset(None, world.sim.foot_pos.clone())
    for step in range(int(1.5 * length)):
        for warm in ((True, False) if step % 2 == 0 else (False, True)):
            start = time.perf_counter()
            twins[warm].step_tracked(world, world.delta_state, world.delta_feet, write_ctrl=False)
            stats[warm]["times"].append(time.perf_counter() - start)
        world.step(1)
        for warm, twin in twins.items():
            st = stats[warm]
            has_qp = twin.forces[..., 2].abs().sum(-1) > 0  # a stance leg carries at least f_min
            st["outcomes"] += torch.bincount(twin.qp_warm[has_qp].long(), minlength=len(WarmStart))
            st["iterations"] += int(twin.qp_iterations[has_qp].sum())
            st["solves"] += int(has_qp.sum())
            st["not_solved"] += int((twin.qp_status != 1).sum())
        if bool(world.tracker.done.all()):
            break
    rows = []
    for warm, st in stats.items():
        t = torch.tensor(st["times"], dtype=torch.float64)
        counts = {w.name.lower(): int(st["outcomes"][w]) for w in WarmStart}
        solves = max(st["solves"], 1)
        rows.append({"example": name, "num_envs": num_envs, "qp_warm_start": warm, "physics_steps": len(t),
                     "controller_step_s_median": float(t.median()), "controller_step_s_mean": float(t.mean()),
                     "solves_with_stance_legs": st["solves"], "warm_outcomes": counts,
                     "warm_hit_rate": counts["accepted"] / solves, "iterations_mean": st["iterations"] / solves,
                     "qp_not_solved": st["not_solved"]})
    rows[0]["speedup_median"] = rows[1]["controller_step_s_median"] / rows[0]["controller_step_s_median"]
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="CPU only, fewer repeats")
    parser.add_argument("--no-cpu", action="store_true", help="CUDA sizes only")
    parser.add_argument("--sizes", type=int, nargs="*", default=[1024, 4096, 16384], help="CUDA batch sizes")
    parser.add_argument("--repeats", type=int, default=None)
    parser.add_argument("--closed-loop", type=str, nargs="+", default=None, metavar="NAME",
                        help="instead: time the controller along closed-loop rollouts of these examples (CPU)")
    parser.add_argument("--envs", type=int, default=16, help="envs of a --closed-loop rollout")
    args = parser.parse_args()
    if args.closed_loop:
        report = {"benchmark": "warp_controller_closed_loop", "cpu": device_name("cpu"), "torch": torch.__version__,
                  "torch_threads": torch.get_num_threads(), "rows": []}
        for name in args.closed_loop:
            for row in closed_loop(name, args.envs):
                print(json.dumps(row), file=sys.stderr, flush=True)
                report["rows"].append(row)
        emit(report)
        return
    cuda = torch.cuda.is_available() and not args.quick
    library = ReferenceLibrary.build([SEQUENCE], device="cpu")
    report = {"benchmark": "warp_controller", "cpu": device_name("cpu"),
              "gpu": device_name("cuda:0") if cuda else None, "torch": torch.__version__,
              "torch_threads": torch.get_num_threads(), "rows": []}
    jobs = [(B, "cuda:0", args.repeats or 50) for B in (args.sizes if cuda else [])]
    if not args.no_cpu:
        jobs.append((16, "cpu", args.repeats or (50 if args.quick else 200)))
    for B, device, repeats in jobs:
        rows = run(B, device, library, repeats)
        for row in rows:  # as they come, on stderr: a run cut short still reports what it measured
            print(json.dumps(row), file=sys.stderr, flush=True)
        report["rows"] += rows
    emit(report)


if __name__ == "__main__":
    main()
