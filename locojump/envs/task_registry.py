"""Built-in tasks. Each entry point imports its heavy modules only when it runs.

`go2_locojump` runs live under `<log_root>/go2_locojump/<date_time>[_<run_name>]/`: rsl-rl writes the
checkpoints `model_<it>.pt` and the TensorBoard events there; `train` adds the configs it does not
write (env_cfg.yaml, train_cfg.yaml, and the exact rsl-rl dict as rsl_rl_cfg.json), which `play` reads
back to rebuild the same env and policy.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import random
import re
import sys
from datetime import datetime
from pathlib import Path

from locojump.atomic import write_text_atomic
from locojump.errors import LocoJumpError
from locojump.tasks import Task, register

LOCOJUMP_EXPERIMENT = "go2_locojump"
ENV_CFG_FILE, TRAIN_CFG_FILE, RSL_RL_CFG_FILE = "env_cfg.yaml", "train_cfg.yaml", "rsl_rl_cfg.json"
_CHECKPOINT = re.compile(r"^model_(\d+)\.pt$")


def _train_stand(args: argparse.Namespace) -> int:
    from locojump.envs.device import resolve_device
    from locojump.envs.stand_demo import run_stand

    device = resolve_device(args.device)
    n = args.num_envs or (4096 if device.startswith("cuda") else 4)
    print(json.dumps(run_stand(n, args.seconds, device), indent=2))
    return 0


# ---------------------------------------------------------------------- run folders
def new_run_dir(experiment_dir: Path, run_name: str) -> Path:
    """`<date_time>[_<run_name>]`, with a counter if that name is taken (two runs in one second)."""
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    base = f"{stamp}_{run_name}" if run_name else stamp
    for k in range(1000):
        path = experiment_dir / (base if k == 0 else f"{base}-{k}")
        try:
            path.mkdir(parents=True, exist_ok=False)
            return path
        except FileExistsError:
            continue
    raise LocoJumpError(f"could not create a new run folder under {experiment_dir}")


def _runs(experiment_dir: Path) -> list[str]:
    if not experiment_dir.is_dir():
        return []
    return sorted(p.name for p in experiment_dir.iterdir() if p.is_dir() and not p.name.startswith("."))


def find_run(experiment_dir: Path, load_run: str | None) -> Path:
    """The named run, or the latest one for None / "-1"; a clear error listing what exists otherwise."""
    runs = _runs(experiment_dir)
    if load_run in (None, "-1"):
        if not runs:
            raise LocoJumpError(f"no runs in {experiment_dir}; train one first (python train.py --task "
                                f"{LOCOJUMP_EXPERIMENT})")
        return experiment_dir / runs[-1]
    path = experiment_dir / load_run
    if not path.is_dir():
        listing = ", ".join(runs) if runs else "none"
        raise LocoJumpError(f"run {load_run!r} not found in {experiment_dir}; existing runs: {listing}")
    return path


def find_checkpoint(run_dir: Path, checkpoint: int) -> Path:
    """model_<checkpoint>.pt, or the highest iteration for -1."""
    found = {int(m.group(1)): p for p in run_dir.iterdir() if (m := _CHECKPOINT.match(p.name))}
    if not found:
        raise LocoJumpError(f"run {run_dir.name} has no checkpoints (model_<it>.pt) in {run_dir}")
    if checkpoint == -1:
        return found[max(found)]
    if checkpoint not in found:
        raise LocoJumpError(f"checkpoint model_{checkpoint}.pt not in run {run_dir.name}; available: "
                            f"{', '.join(str(k) for k in sorted(found))}")
    return found[checkpoint]


def _seed_everything(seed: int) -> None:
    import numpy as np
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def _check_counts(args: argparse.Namespace) -> None:
    if args.num_envs is not None and args.num_envs < 1:
        raise LocoJumpError(f"--num_envs must be >= 1, got {args.num_envs}")
    if getattr(args, "max_iterations", None) is not None and args.max_iterations < 1:
        raise LocoJumpError(f"--max_iterations must be >= 1, got {args.max_iterations}")


# ---------------------------------------------------------------------- go2_locojump
def _train_locojump(args: argparse.Namespace, env_cfg=None, train_cfg=None) -> int:
    """Residual PPO. `env_cfg` / `train_cfg` (config objects) override the defaults, e.g. in tests."""
    import yaml
    from rsl_rl.runners import OnPolicyRunner

    from locojump.envs.device import resolve_device
    from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg
    from locojump.envs.locojump_env import Go2LocoJumpEnv

    _check_counts(args)
    device = resolve_device(args.device)
    on_gpu = device.startswith("cuda")
    env_cfg = env_cfg or Go2LocoJumpCfg()
    train_cfg = train_cfg or Go2LocoJumpPPOCfg()
    env_cfg.env.num_envs = args.num_envs or (env_cfg.env.num_envs if on_gpu else env_cfg.env.num_envs_cpu)
    if args.seed is not None:
        train_cfg.seed = args.seed
    if args.run_name:
        train_cfg.runner.run_name = args.run_name
    runner_cfg = train_cfg.runner
    default_iterations = runner_cfg.max_iterations if on_gpu else runner_cfg.max_iterations_cpu
    iterations = args.max_iterations or default_iterations
    runner_cfg.max_iterations = iterations
    experiment_dir = Path(args.log_root) / runner_cfg.experiment_name
    resume_from = None
    if args.resume:                                      # checked before the slow set-up
        resume_from = find_checkpoint(find_run(experiment_dir, args.load_run), args.checkpoint)

    _seed_everything(train_cfg.seed)
    env = Go2LocoJumpEnv(env_cfg, device, seed=train_cfg.seed)
    log_dir = new_run_dir(experiment_dir, runner_cfg.run_name)
    rsl_rl_cfg = train_cfg.to_rsl_rl_dict()
    write_text_atomic(log_dir / ENV_CFG_FILE, yaml.safe_dump(env_cfg.to_dict(), sort_keys=False))
    write_text_atomic(log_dir / TRAIN_CFG_FILE, yaml.safe_dump(train_cfg.to_dict(), sort_keys=False))
    write_text_atomic(log_dir / RSL_RL_CFG_FILE, json.dumps(rsl_rl_cfg, indent=2))

    runner = OnPolicyRunner(env, rsl_rl_cfg, str(log_dir), device=device)
    if resume_from is not None:
        print(f"resuming from {resume_from}")
        runner.load(str(resume_from), map_location=device)
    elif train_cfg.policy.zero_init_last_layer:
        zero_last_layer(runner.alg.actor)
    runner.learn(iterations, init_at_random_ep_len=runner_cfg.init_at_random_ep_len)
    print(f"run saved in {log_dir}")
    return 0


def zero_last_layer(actor) -> None:
    """Zero the weights and bias of the actor's output layer, so that the untrained policy's mean residual
    is exactly 0 and training starts at the model-based controller (a default-initialised actor's mean
    was 0.08 on average, up to 0.37, in units of the residual scales)."""
    import torch

    linear = [m for m in actor.mlp.modules() if isinstance(m, torch.nn.Linear)]
    with torch.no_grad():
        linear[-1].weight.zero_()
        linear[-1].bias.zero_()


def _load_run_configs(run_dir: Path):
    import yaml

    from locojump.envs.go2_locojump_config import Go2LocoJumpCfg, Go2LocoJumpPPOCfg

    configs = []
    for name, cls in ((ENV_CFG_FILE, Go2LocoJumpCfg), (TRAIN_CFG_FILE, Go2LocoJumpPPOCfg)):
        path = run_dir / name
        if not path.is_file():
            raise LocoJumpError(f"run {run_dir.name} lacks {name}; was it trained with train.py --task "
                                f"{LOCOJUMP_EXPERIMENT}?")
        cfg = cls()
        try:
            cfg.update_from_dict(yaml.safe_load(path.read_text()) or {})
        except KeyError as e:
            raise LocoJumpError(f"{path} does not match this version's config: {e}") from e
        configs.append(cfg)
    return configs


def _play_locojump(args: argparse.Namespace) -> int:
    """One episode per env with the trained policy (no noise, no friction randomisation); metrics as JSON."""
    from rsl_rl.runners import OnPolicyRunner

    from locojump.envs.device import resolve_device
    from locojump.envs.locojump_env import Go2LocoJumpEnv

    _check_counts(args)
    experiment_dir = Path(args.log_root) / LOCOJUMP_EXPERIMENT
    run_dir = find_run(experiment_dir, args.load_run)
    checkpoint = find_checkpoint(run_dir, args.checkpoint)
    env_cfg, train_cfg = _load_run_configs(run_dir)
    device = resolve_device(args.device)
    on_gpu = device.startswith("cuda")
    default_envs = env_cfg.env.num_envs_play if on_gpu else env_cfg.env.num_envs_cpu
    env_cfg.env.num_envs = args.num_envs or default_envs
    env_cfg.noise.add_noise = False
    env_cfg.domain_rand.randomize_friction = False
    env_cfg.reference.random_start = False

    _seed_everything(train_cfg.seed)
    env = Go2LocoJumpEnv(env_cfg, device, seed=train_cfg.seed)
    with contextlib.redirect_stdout(sys.stderr):     # rsl-rl prints its models; stdout stays pure JSON
        runner = OnPolicyRunner(env, train_cfg.to_rsl_rl_dict(), log_dir=None, device=device)
    runner.load(str(checkpoint), load_cfg={"actor": True}, map_location=device)
    policy = runner.get_inference_policy(device)

    metrics = run_episode(env, policy)
    metrics.update({"run": run_dir.name, "checkpoint": checkpoint.name, "device": device})
    if args.export:
        export_dir = run_dir / "exported"
        runner.export_policy_to_jit(str(export_dir), "policy.pt")
        runner.export_policy_to_onnx(str(export_dir), "policy.onnx")
        metrics["exported"] = sorted(p.name for p in export_dir.iterdir())
    print(json.dumps(metrics, indent=2))
    return 0


def run_episode(env, policy) -> dict:
    """Step every env until each has ended one episode; tracking metrics over those first episodes."""
    import time

    import torch

    n, dev = env.num_envs, env.device
    active = torch.ones(n, dtype=torch.bool, device=dev)
    sums = {k: torch.zeros(n, dtype=torch.float64, device=dev) for k in env.tracking_sq_errors}
    steps = torch.zeros(n, dtype=torch.float64, device=dev)
    ret = torch.zeros(n, dtype=torch.float64, device=dev)
    fell = torch.zeros(n, dtype=torch.bool, device=dev)
    completed = torch.zeros_like(fell)
    start = time.perf_counter()
    obs = env.get_observations()
    steps_taken = 0
    for _ in range(int(env.max_episode_length)):
        with torch.inference_mode():
            actions = policy(obs)
        obs, reward, dones, _ = env.step(actions)
        steps_taken += 1
        for k, v in env.tracking_sq_errors.items():
            sums[k] += torch.where(active, v, 0.0).double()
        steps += active.double()
        ret += torch.where(active, reward, 0.0).double()
        fell |= active & env.fall_buf
        completed |= active & env.reference_end_buf
        active &= ~dones
        if not bool(active.any()):
            break
    elapsed = time.perf_counter() - start
    count = steps.clamp(min=1)
    out = {f"{k}_mse": float((v / count).mean()) for k, v in sums.items()}
    out.update({
        "num_envs": n, "falls": int(fell.sum()), "completed": float(completed.float().mean()),
        "mean_episode_length_s": float(steps.mean()) * env.dt, "mean_return": float(ret.mean()),
        "policy_steps_per_s": steps_taken * n / elapsed,
    })
    return out


register(Task("go2_stand", "Go2 standing on joint PD + gravity compensation (no learning)", _train_stand))
register(Task(LOCOJUMP_EXPERIMENT, "Residual PPO on the centroidal-QP controller tracking random references",
              _train_locojump, _play_locojump))
