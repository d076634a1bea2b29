"""Track a reference sequence with the model-based controller (or a trained residual policy).

    python -m locojump.evaluate --sequence examples/sequences/parkour.yaml --policy zero \
        --num_envs 16 --device cpu --json out.json [--plot out.png] [--video out.mp4] [--trace out.npz]

Metrics (report's: position MSE = mean over time of ||p - p_ref||^2 of the COM, m^2), each the
mean over envs unless named otherwise:
  position_mse, velocity_mse, orientation_mse (rpy error, wrapped, rad^2); falls (envs whose trunk
  touched the ground, whose roll or pitch passed 60 deg or whose base came within 5 cm of the ground:
  locojump.metrics, the same definitions the RL env uses); completed (fraction of envs that reached the end of
  the reference without falling); landing_errors (per jump: COM distance to the jump's target when the
  tracker passes its touchdown, m); max_torque_ratio (max |tau| / tau_max); qp_status_failures (QP
  solves not SOLVED, summed over envs and steps).

`--trace` saves every physics step of every env (arrays [T, N, ...], see TRACE_FIELDS) for diagnosing a
run: what the controller asked for, what the robot did, and the reference it tracked at that moment
(the model-based run only). `--plot` with a policy (--load_run, --policy pretrained) on --sequence draws
its first env, and with --paired the controller alone beside it on the same axes
(locojump.evaluate_policy).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from locojump.atomic import atomic_path, write_text_atomic
from locojump.controllers.qp_solver import QPStatus
from locojump.controllers.rotations import matrix_to_rpy, quat_to_matrix
from locojump.errors import LocoJumpError
from locojump.metrics import FallCriteria, crossed_events, tracking_sq_errors
from locojump.metrics import fallen as is_fall
from locojump.progress import Ticker
from locojump.tracking_plot import check_plot_path, plot_result

TRACE_FIELDS = {
    "rpy": "base roll, pitch, yaw [T,N,3] rad", "rpy_ref": "reference rpy [T,N,3]",
    "joint_pos": "[T,N,12] rad (FL FR RL RR x hip thigh calf)", "joint_vel": "[T,N,12] rad/s",
    "torque": "[T,N,12] commanded N m, after all limits", "forces": "[T,N,4,3] QP ground forces, world, N",
    "foot_pos": "[T,N,4,3] foot centres, world, m", "qp_status": "[T,N] QPStatus",
    "ref_time": "[T,N] time along the reference the tracker stood at, s",
}


def check_trace_path(path: Path) -> Path:
    """`path` as a Path if it names a .npz archive (what a trace is written as), else a LocoJumpError."""
    path = Path(path)
    if path.suffix != ".npz":
        raise LocoJumpError(f"trace files are .npz archives; got {path.name!r}")
    return path


@dataclass
class EvaluationResult:
    metrics: dict
    t: np.ndarray = field(repr=False)            # [T]
    com: np.ndarray = field(repr=False)          # [T, N, 3]
    com_ref: np.ndarray = field(repr=False)      # [T, N, 3]
    vel: np.ndarray = field(repr=False)
    vel_ref: np.ndarray = field(repr=False)
    contact_ref: np.ndarray = field(repr=False)  # [T, N, 4]
    contact: np.ndarray = field(repr=False)      # [T, N, 4]
    terrain: np.ndarray = field(repr=False)      # [n, 3] blocks of the sequence
    frames: list = field(default_factory=list, repr=False)
    trace: dict[str, np.ndarray] = field(default_factory=dict, repr=False)  # TRACE_FIELDS, when asked for
    landing_targets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)), repr=False)  # [J, 3] jumps' p_d

    def save_trace(self, path: Path) -> None:
        """The per-step arrays (and t, com, com_ref, vel, vel_ref, contact, contact_ref) as one .npz."""
        if not self.trace:
            raise LocoJumpError("this evaluation kept no trace: run evaluate_sequence(..., trace=True)")
        arrays = {"t": self.t, "com": self.com, "com_ref": self.com_ref, "vel": self.vel, "vel_ref": self.vel_ref,
                  "contact": self.contact, "contact_ref": self.contact_ref, "terrain": self.terrain, **self.trace}
        with atomic_path(check_trace_path(path)) as tmp:
            np.savez_compressed(tmp, **arrays)


def evaluate_sequence(sequence: str | Path, num_envs: int = 16, device: str = "auto", policy: str = "zero",
                      optimize_transitions: bool = True, video_every: int = 0, max_time_factor: float = 1.5,
                      controller_cfg=None, reference_cfg=None, trace: bool = False,
                      fall_criteria: FallCriteria | None = None, video_envs: int = 1,
                      frame_sink: Callable[[np.ndarray], None] | None = None,
                      video_size: tuple[int, int] = (640, 360)) -> EvaluationResult:
    """Run `num_envs` robots through one sequence's reference (all the same) and measure tracking.

    With `video_every` k, a frame of the first `video_envs` envs (tiled, `video_size` pixels each) every k
    physics steps goes to `frame_sink`, or into the result's `frames` when there is none."""
    from locojump.envs.device import resolve_device
    from locojump.envs.sim import SimConfig
    from locojump.envs.tracking import TrackedGo2
    from locojump.reference import ReferenceConfig, ReferenceLibrary, build_reference, load_sequence

    if policy != "zero":
        raise LocoJumpError(f"unknown policy {policy!r}; allowed: zero (model-based controller alone)")
    device = resolve_device(device)
    spec = load_sequence(sequence)
    if reference_cfg is None:
        reference_cfg = ReferenceConfig()
    reference_cfg.optimize_transitions = optimize_transitions
    reference = build_reference(spec, cfg=reference_cfg)
    library = ReferenceLibrary.from_references([reference], device=device)
    world = TrackedGo2(library, SimConfig(num_envs=num_envs, device=device, overflow="warn"), controller_cfg)
    world.reset()

    sim, tracker = world.sim, world.tracker
    criteria = FallCriteria() if fall_criteria is None else fall_criteria
    length = int(library.lengths[0])
    max_steps = int(length * max_time_factor)
    torque_max = world.controller.torque_max
    touchdown_steps, landing_targets = library.jump_landings()                  # [1, J], [1, J, 3]
    touchdown_steps = touchdown_steps.expand(num_envs, -1)
    landing = [None] * touchdown_steps.shape[1]

    fell = torch.zeros(num_envs, dtype=torch.bool, device=sim.qpos.device)
    finished = torch.zeros_like(fell)
    sq_pos = torch.zeros(num_envs, dtype=torch.float64, device=fell.device)
    sq_vel, sq_rot, n_steps = torch.zeros_like(sq_pos), torch.zeros_like(sq_pos), torch.zeros_like(sq_pos)
    qp_failures, torque_ratio = 0, 0.0
    log = {k: [] for k in ("com", "com_ref", "vel", "vel_ref", "contact_ref", "contact")}
    traced = {k: [] for k in TRACE_FIELDS} if trace else {}
    frames, renderer = [], None
    if video_every:
        from locojump.render.recorder import WorldRecorder

        renderer = WorldRecorder(world, reference, video_envs, video_every, *video_size)

    ticker = Ticker(f"evaluate {Path(str(sequence)).name}")
    for step in range(max_steps):
        ticker.tick(step * library.dt, length * library.dt, " s of reference")
        ptr_before = tracker.ptr.clone()
        out = world.step(1)   # a CUDA graph replay on a GPU
        ref = world.last_reference
        active = ~(fell | finished)
        rpy = matrix_to_rpy(quat_to_matrix(sim.base_quat))
        errors = tracking_sq_errors(out.com_pos, out.com_vel, rpy, ref.pos, ref.vel, ref.rpy)
        err_pos, err_vel, err_rot = errors["position"], errors["velocity"], errors["orientation"]
        sq_pos += torch.where(active, err_pos, 0.0).double()
        sq_vel += torch.where(active, err_vel, 0.0).double()
        sq_rot += torch.where(active, err_rot, 0.0).double()
        n_steps += active.double()
        qp_failures += int(((out.qp_status != QPStatus.SOLVED) & active).sum())
        torque_ratio = max(torque_ratio, float((out.torque.abs() / torque_max).max()))
        passed = crossed_events(ptr_before, tracker.ptr, touchdown_steps) & active[:, None]
        for j in range(len(landing)):
            crossing = passed[:, j]
            if crossing.any():
                if landing[j] is None:
                    landing[j] = torch.full((num_envs,), float("nan"), dtype=torch.float64)
                dist = (out.com_pos - landing_targets[0, j]).norm(dim=-1)
                landing[j][crossing.cpu()] = dist[crossing].double().cpu()
        base_height = sim.base_pos[:, 2] - world.ground_height(sim.base_pos[:, None, :2]).squeeze(-1)
        touching = sim.base_touches_ground() if criteria.base_contact else None
        fell |= active & is_fall(criteria, rpy, base_height, touching)
        finished |= ~fell & tracker.done
        contact = sim.foot_contact(world.tracking.contact_threshold)
        for key, value in (("com", out.com_pos), ("com_ref", ref.pos), ("vel", out.com_vel), ("vel_ref", ref.vel),
                           ("contact_ref", ref.contact_horizon[:, 0]), ("contact", contact)):
            log[key].append(value.detach().cpu().numpy().copy())
        if trace:
            for key, value in (("rpy", rpy), ("rpy_ref", ref.rpy), ("joint_pos", sim.joint_pos),
                               ("joint_vel", sim.joint_vel), ("torque", out.torque), ("forces", out.forces),
                               ("foot_pos", sim.foot_pos), ("qp_status", out.qp_status),
                               ("ref_time", ptr_before * library.dt)):
                traced[key].append(value.detach().cpu().numpy().copy())
        if renderer is not None and step % video_every == 0:
            (frames.append if frame_sink is None else frame_sink)(renderer.render())
        if bool((fell | finished).all()):
            break
    if renderer is not None:
        renderer.close()

    landing_errors = [float(np.nanmean(e.numpy())) if e is not None and np.isfinite(e.numpy()).any() else None
                      for e in landing]
    n = n_steps.clamp(min=1)
    metrics = {
        "sequence": str(sequence), "num_envs": num_envs, "device": device, "policy": policy,
        "optimize_transitions": optimize_transitions,
        "reference_duration_s": length * library.dt, "simulated_s": (step + 1) * library.dt,
        "position_mse": float((sq_pos / n).mean()), "velocity_mse": float((sq_vel / n).mean()),
        "orientation_mse": float((sq_rot / n).mean()),
        "falls": int(fell.sum()), "completed": float(finished.float().mean()),
        "landing_errors": landing_errors, "max_torque_ratio": torque_ratio,
        "qp_status_failures": qp_failures, "overflow_worlds": sim.overflow_count,
    }
    stack = {k: np.stack(v) for k, v in log.items()}
    return EvaluationResult(metrics, np.arange(len(stack["com"])) * library.dt, stack["com"], stack["com_ref"],
                            stack["vel"], stack["vel_ref"], stack["contact_ref"], stack["contact"],
                            reference.terrain.blocks, frames, {k: np.stack(v) for k, v in traced.items()},
                            landing_targets[0].double().cpu().numpy())


def write_json(path: Path, data: dict) -> None:
    write_text_atomic(path, json.dumps(data, indent=2))


def _emit(metrics: dict, json_path: Path | None) -> None:
    """The metrics as JSON on stdout, and in `json_path` when given."""
    print(json.dumps(metrics, indent=2))
    if json_path:
        write_json(json_path, metrics)


def build_parser() -> argparse.ArgumentParser:
    from locojump.evaluate_policy import HELD_OUT_SEED, SAMPLERS

    parser = argparse.ArgumentParser(prog="python -m locojump.evaluate",
                                     description="Tracking of a LocoJump sequence, by the controller alone or with "
                                                 "a trained residual policy")
    what = parser.add_mutually_exclusive_group(required=True)
    what.add_argument("--sequence", type=Path, help="sequence YAML file (examples/sequences/)")
    what.add_argument("--sampled", type=int, default=None,
                      help="N held-out random sequences from the run's sampler (the task's without a run), one "
                           "env each")
    parser.add_argument("--sample_seed", type=int, default=HELD_OUT_SEED,
                        help=f"with --sampled: the sampler's seed (default {HELD_OUT_SEED}; never the training "
                             "library's)")
    parser.add_argument("--sampler", default="run", choices=SAMPLERS,
                        help="with --sampled and a policy: draw from the run's own sampler (default) or the task's "
                             "default one, so that runs trained on different samplers see the same sequences")
    parser.add_argument("--policy", default="zero", choices=("zero", "run", "pretrained"),
                        help="zero: the QP controller alone (default); run: the policy of --load_run; "
                             "pretrained: the policy shipped in resources/policies/")
    parser.add_argument("--load_run", default=None,
                        help="evaluate this trained run's policy (a folder under --log_root/<experiment>; -1: latest)")
    parser.add_argument("--checkpoint", type=int, default=-1, help="with --load_run: model_<K>.pt; -1: the latest")
    parser.add_argument("--paired", action="store_true",
                        help="with --load_run: also run the zero residual on the same reference, side by side")
    parser.add_argument("--log_root", default="logs", help="root of the run folders (default: logs)")
    parser.add_argument("--experiment_name", default=None, help="log folder under --log_root (default: the task)")
    parser.add_argument("--num_envs", type=int, default=16, help="robots tracking the same reference")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N (default: auto)")
    parser.add_argument("--json", type=Path, default=None, help="write the metrics to this JSON file")
    parser.add_argument("--plot", type=Path, default=None,
                        help="write the tracking plot (PNG, PDF, SVG); with a policy: its first env, and with "
                             "--paired the controller alone beside it on the same axes")
    parser.add_argument("--video", type=Path, default=None,
                        help="write a video of env 0 (.gif; .mp4 with imageio-ffmpeg: pip install -e '.[video]')")
    parser.add_argument("--video_envs", type=int, default=1,
                        help="with --video: tile the first K envs side by side (with --paired: the controller "
                             "alone beside the policy)")
    parser.add_argument("--trace", type=Path, default=None,
                        help="save every step of every env (.npz; the model-based run, --policy zero, only)")
    parser.add_argument("--no-optimize-transitions", action="store_true",
                        help="join primitives without the eq. (6) transition NLP")
    return parser


def _evaluate_run(args: argparse.Namespace) -> int:
    """--load_run: the trained policy (and with --paired the zero residual beside it) through the RL env."""
    from locojump.evaluate_policy import evaluate_run_on_sampled, evaluate_run_on_sequence, resolve_run
    from locojump.training.runs import PRETRAINED_RUN

    if args.trace:
        raise LocoJumpError("--trace is for the model-based run (--policy zero) so far")
    if args.video and args.sampled is not None:
        raise LocoJumpError("--video films one sequence: use it with --sequence, not --sampled")
    if args.plot and args.sampled is not None:
        raise LocoJumpError("--plot draws one sequence: use it with --sequence, not --sampled")
    load_run = PRETRAINED_RUN if args.policy == "pretrained" else (args.load_run or "-1")
    run_dir, checkpoint = resolve_run(load_run, args.checkpoint, Path(args.log_root), args.experiment_name)
    if args.sampled is not None:
        metrics = evaluate_run_on_sampled(args.sampled, run_dir, checkpoint, args.sample_seed, args.device,
                                          paired=args.paired, sampler=args.sampler)
    else:
        video, every = None, 0
        if args.video:
            from locojump.render import open_video

            envs = 1 if args.paired else args.video_envs
            every, video = open_video(args.video, envs, args.num_envs)   # fails before the run
        try:
            metrics = evaluate_run_on_sequence(args.sequence, run_dir, checkpoint, args.num_envs, args.device,
                                               paired=args.paired, video=video, video_every=every,
                                               video_envs=args.video_envs, plot=args.plot)
        except BaseException:
            if video is not None:
                video.abort()
            raise
        if video is not None:
            video.close()
    _emit(metrics, args.json)
    return 0


def _evaluate_sampled_zero(args: argparse.Namespace) -> int:
    """--sampled N with the controller alone: the task's default sampler through the RL env, as a run's
    zero half would be."""
    from locojump.evaluate_policy import evaluate_run_on_sampled

    if args.plot or args.trace or args.video:
        raise LocoJumpError("--plot, --trace and --video are for --sequence, not --sampled")
    if args.paired:
        raise LocoJumpError("--paired needs a policy (--load_run RUN or --policy pretrained)")
    metrics = evaluate_run_on_sampled(args.sampled, None, None, args.sample_seed, args.device)
    _emit(metrics, args.json)
    return 0


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    video = None
    try:
        if args.num_envs < 1:
            raise LocoJumpError(f"--num_envs must be >= 1, got {args.num_envs}")
        if args.sequence is not None and not args.sequence.is_file():
            raise LocoJumpError(f"sequence file not found: {args.sequence}")
        if args.trace is not None:
            check_trace_path(args.trace)   # before the run, not after minutes of it
        if args.plot is not None:
            check_plot_path(args.plot)
        if args.load_run is not None or args.policy != "zero":
            return _evaluate_run(args)
        if args.sampled is not None:
            return _evaluate_sampled_zero(args)
        every = 0
        if args.video:
            from locojump.render import open_video

            every, video = open_video(args.video, args.video_envs, args.num_envs)   # fails before the run
        result = evaluate_sequence(args.sequence, args.num_envs, args.device, args.policy,
                                   not args.no_optimize_transitions, video_every=every,
                                   trace=args.trace is not None, video_envs=args.video_envs,
                                   frame_sink=video.append if video else None)
    except BaseException as e:
        if video is not None:
            video.abort()         # no partial video left behind, whatever stopped the run
        if not isinstance(e, (LocoJumpError, ValueError)):
            raise
        print(f"error: {e}", file=sys.stderr)
        return 2
    _emit(result.metrics, args.json)
    if args.plot:
        plot_result(result, args.plot)
    if video is not None:
        video.close()
    if args.trace:
        result.save_trace(args.trace)
    return 0


if __name__ == "__main__":
    sys.exit(main())
