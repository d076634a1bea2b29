"""A trained residual policy on one sequence, and the same robots with a zero residual beside it.

    python -m locojump.evaluate --sequence F --load_run RUN [--checkpoint K] [--paired]

The robots run through the RL env the policy was trained in (rebuilt from the run's saved configs, with
observation noise and friction randomisation off), so the policy sees exactly the observations it was
trained on. With `paired`, the first half of the envs gets a zero residual (the model-based controller
alone) and the second half the policy, on the same reference from the same start: the two metric sets
differ only by the residual. Metrics are those of `evaluate_sequence` (locojump.metrics), sampled at the
policy rate.
"""

from __future__ import annotations

import contextlib
import sys
from pathlib import Path

import numpy as np
import torch

from locojump.errors import LocoJumpError
from locojump.progress import Ticker


def _group_metrics(sums: dict[str, torch.Tensor], steps: torch.Tensor, fell: torch.Tensor, done: torch.Tensor,
                   landing: list[torch.Tensor], ids: slice) -> dict:
    count = steps[ids].clamp(min=1)
    out = {f"{k}_mse": float((v[ids] / count).mean()) for k, v in sums.items()}
    out.update({"falls": int(fell[ids].sum()), "completed": float(done[ids].float().mean()),
                "num_envs": int(steps[ids].numel())})
    errors = []
    for e in landing:
        values = e[ids].cpu().numpy()
        errors.append(float(np.nanmean(values)) if np.isfinite(values).any() else None)
    out["landing_errors"] = errors
    return out


def evaluate_run_on_sequence(sequence: str | Path, run_dir: Path, checkpoint: Path, num_envs: int = 16,
                             device: str = "auto", paired: bool = False, max_time_factor: float = 1.5) -> dict:
    """Metrics of the run's policy on `sequence` ({"policy": {...}}), and with `paired` also of the zero
    residual on the same reference ({"zero": {...}, "policy": {...}})."""
    from locojump.envs.device import resolve_device
    from locojump.envs.locojump_env import Go2LocoJumpEnv
    from locojump.reference import ReferenceLibrary, build_reference, load_sequence
    from locojump.training.locojump_task import load_run_configs
    from locojump.training.runner import LocoJumpRunner, read_checkpoint

    env_cfg, train_cfg = load_run_configs(run_dir)
    read_checkpoint(checkpoint, map_location="cpu")
    device = resolve_device(device)
    reference = build_reference(load_sequence(sequence), cfg=env_cfg.reference.builder)
    library = ReferenceLibrary.from_references([reference], device=device)
    group = num_envs
    env_cfg.env.num_envs = 2 * group if paired else group
    env_cfg.noise.add_noise = False
    env_cfg.domain_rand.randomize_friction = False
    env_cfg.reference.random_start = False
    length_s = float(library.lengths[0]) * library.dt
    env_cfg.env.episode_length_s = max_time_factor * length_s
    env = Go2LocoJumpEnv(env_cfg, device, library=library, seed=train_cfg.seed)
    with contextlib.redirect_stdout(sys.stderr):     # rsl-rl prints its models; stdout stays pure JSON
        runner = LocoJumpRunner(env, train_cfg.to_rsl_rl_dict(), log_dir=None, device=device)
    runner.load(str(checkpoint), load_cfg={"actor": True}, map_location=device)
    policy = runner.get_inference_policy(device)

    n, dev = env.num_envs, env.device
    active = torch.ones(n, dtype=torch.bool, device=dev)
    fell, done = torch.zeros_like(active), torch.zeros_like(active)
    sums = {k: torch.zeros(n, dtype=torch.float64, device=dev) for k in env.tracking_sq_errors}
    steps = torch.zeros(n, dtype=torch.float64, device=dev)
    jumps = [(int(round(s["t_end"] / library.dt)), torch.as_tensor(np.asarray(s["target"]["p_d"], dtype=float),
                                                                   dtype=torch.float32, device=dev))
             for s in reference.segments if s["type"] == "jump"]
    landing = [torch.full((n,), float("nan"), dtype=torch.float64, device=dev) for _ in jumps]
    obs = env.get_observations()
    ticker = Ticker(f"evaluate {Path(str(sequence)).name}")
    for k in range(int(env.max_episode_length)):
        ticker.tick(k * env.dt, env.max_episode_length * env.dt, " s of reference")
        with torch.inference_mode():
            actions = policy(obs).clone()
            if paired:
                actions[:group] = 0.0
        ptr_before = env.tracker.ptr.clone()
        obs, _, dones, _ = env.step(actions)
        for j, (td, target) in enumerate(jumps):
            crossing = (ptr_before < td) & (env.tracker.ptr >= td) & active & ~dones
            landing[j] = torch.where(crossing & landing[j].isnan(), (env.com_pos - target).norm(dim=-1).double(),
                                     landing[j])
        for key, value in env.tracking_sq_errors.items():
            sums[key] += torch.where(active, value, 0.0).double()
        steps += active.double()
        fell |= active & env.fall_buf
        done |= active & env.reference_end_buf
        active &= ~dones
        if not bool(active.any()):
            break
    common = {"sequence": str(sequence), "run": run_dir.name, "checkpoint": checkpoint.name, "device": device,
              "reference_duration_s": length_s, "sampled_at_s": env.dt}
    if not paired:
        return {**common, "policy": _group_metrics(sums, steps, fell, done, landing, slice(0, n))}
    return {**common, "zero": _group_metrics(sums, steps, fell, done, landing, slice(0, group)),
            "policy": _group_metrics(sums, steps, fell, done, landing, slice(group, n))}


def resolve_run(load_run: str, checkpoint: int, log_root: Path, experiment_name: str | None) -> tuple[Path, Path]:
    """(run folder, checkpoint path) as train/play find them; one-line errors otherwise."""
    from locojump.training.locojump_task import TASK
    from locojump.training.runs import find_checkpoint, find_run

    if not load_run:
        raise LocoJumpError("--load_run is needed to evaluate a trained policy")
    run_dir = find_run(Path(log_root) / (experiment_name or TASK), load_run, TASK)
    return run_dir, find_checkpoint(run_dir, checkpoint)
