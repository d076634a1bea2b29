"""The train / play flow of every PPO task, given its env and config classes (a `TaskSpec`).

A run lives under `<log_root>/<experiment_name>/<date_time>[_<run_name>]/`: the runner writes the
checkpoints `model_<it>.pt` and the TensorBoard events there; `train` adds the configs rsl-rl does not
write (env_cfg.yaml, train_cfg.yaml, and the exact rsl-rl dict as rsl_rl_cfg.json), which `play` reads
back to rebuild the same env and policy. Checkpoints are atomic, `--resume` continues at the next
iteration, and Ctrl-C (SIGINT) during training stops at the next env step, saves a final checkpoint of
the last completed iteration and exits 130; a second Ctrl-C stops at once. `play` runs one episode per
env (`for_evaluation` settings) and prints its metrics as JSON, optionally exporting and filming.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import random
import shutil
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from locojump.atomic import write_text_atomic
from locojump.errors import LocoJumpError, TrainingInterrupted
from locojump.progress import Ticker
from locojump.training.runs import (
    ENV_CFG_FILE,
    RSL_RL_CFG_FILE,
    TRAIN_CFG_FILE,
    find_checkpoint,
    find_run,
    new_run_dir,
)

EXIT_INTERRUPTED = 130


def seed_everything(seed: int) -> None:
    import numpy as np
    import torch

    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def check_counts(args: argparse.Namespace) -> None:
    if args.num_envs is not None and args.num_envs < 1:
        raise LocoJumpError(f"--num_envs must be >= 1, got {args.num_envs}")
    if getattr(args, "max_iterations", None) is not None and args.max_iterations < 1:
        raise LocoJumpError(f"--max_iterations must be >= 1, got {args.max_iterations}")


@contextlib.contextmanager
def _stop_on_sigint(env):
    """First SIGINT: ask the env to stop at its next step (TrainingInterrupted); the second: at once."""
    def request_stop(signum, frame):
        env.stop_requested = True
        signal.signal(signal.SIGINT, signal.default_int_handler)
        print("\ninterrupt: saving a final checkpoint after this env step (Ctrl-C again to stop now)",
              file=sys.stderr, flush=True)

    previous = signal.signal(signal.SIGINT, request_stop)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


@dataclass(frozen=True)
class TaskSpec:
    """What differs between PPO tasks: the name, the config classes and how to build the env."""

    name: str
    env_cfg: type             # a BaseConfig with env.num_envs[_cpu|_play] and for_evaluation()
    train_cfg: type           # a BaseConfig with runner, policy and to_rsl_rl_dict() (Go2LocoJumpPPOCfg's)
    make_env: Callable        # (env_cfg, device, seed) -> an rsl-rl VecEnv


def train(spec: TaskSpec, args: argparse.Namespace, env_cfg=None, train_cfg=None) -> int:
    """PPO on `spec`'s env. `env_cfg` / `train_cfg` (config objects) override the defaults, e.g. in tests; a
    resume takes the resumed run's saved configs instead. Then `args.set` (KEY=VALUE) and the flags apply."""
    import yaml

    from locojump.envs.device import resolve_device
    from locojump.training.overrides import apply_overrides
    from locojump.training.runner import LocoJumpRunner, read_checkpoint, zero_last_layer

    check_counts(args)
    device = resolve_device(args.device)
    on_gpu = device.startswith("cuda")
    env_cfg = env_cfg or spec.env_cfg()
    train_cfg = train_cfg or spec.train_cfg()
    resume_from = None
    if args.resume:                                      # checked before the slow set-up
        name = getattr(args, "experiment_name", None) or train_cfg.runner.experiment_name
        resumed_run = find_run(Path(args.log_root) / name, args.load_run, spec.name)
        resume_from = find_checkpoint(resumed_run, args.checkpoint)
        read_checkpoint(resume_from, map_location="cpu")
        # a resume continues the run as it was configured (its saved files), not with today's defaults;
        # --set and the flags below change it from there
        env_cfg, train_cfg = load_run_configs(spec, resumed_run)
    apply_overrides(env_cfg, train_cfg, getattr(args, "set", None) or [])
    env_cfg.env.num_envs = args.num_envs or (env_cfg.env.num_envs if on_gpu else env_cfg.env.num_envs_cpu)
    if getattr(args, "compile_backend", None):
        if not hasattr(env_cfg.env, "compile_backend"):
            raise LocoJumpError(f"--compile_backend: task {args.task!r} has no compiled step math; leave it out")
        env_cfg.env.compile_backend = args.compile_backend
    if args.seed is not None:
        train_cfg.seed = args.seed
    if args.run_name:
        train_cfg.runner.run_name = args.run_name
    if getattr(args, "experiment_name", None):
        train_cfg.runner.experiment_name = args.experiment_name
    runner_cfg = train_cfg.runner
    iterations = args.max_iterations or (runner_cfg.max_iterations if on_gpu else runner_cfg.max_iterations_cpu)
    runner_cfg.max_iterations = iterations
    experiment_dir = Path(args.log_root) / runner_cfg.experiment_name

    seed_everything(train_cfg.seed)
    env = spec.make_env(env_cfg, device, train_cfg.seed)
    log_dir = new_run_dir(experiment_dir, runner_cfg.run_name)
    try:                               # a run that fails to start leaves no half-made folder behind
        rsl_rl_cfg = train_cfg.to_rsl_rl_dict()
        write_text_atomic(log_dir / ENV_CFG_FILE, yaml.safe_dump(env_cfg.to_dict(), sort_keys=False))
        write_text_atomic(log_dir / TRAIN_CFG_FILE, yaml.safe_dump(train_cfg.to_dict(), sort_keys=False))
        write_text_atomic(log_dir / RSL_RL_CFG_FILE, json.dumps(rsl_rl_cfg, indent=2))
        runner = LocoJumpRunner(env, rsl_rl_cfg, str(log_dir), device=device)
        if resume_from is not None:
            print(f"resuming from {resume_from}")
            runner.resume(str(resume_from), map_location=device)
        elif train_cfg.policy.zero_init_last_layer:
            zero_last_layer(runner.alg.actor.mlp)
    except BaseException:
        shutil.rmtree(log_dir, ignore_errors=True)
        raise
    start = time.perf_counter()
    try:
        with _stop_on_sigint(env):
            runner.learn(iterations, init_at_random_ep_len=runner_cfg.init_at_random_ep_len)
    except TrainingInterrupted:
        path = log_dir / f"model_{runner.current_learning_iteration}.pt"
        runner.save(str(path))
        print(f"interrupted after {time.perf_counter() - start:.0f} s; saved {path}", file=sys.stderr)
        return EXIT_INTERRUPTED
    print(f"run saved in {log_dir} ({time.perf_counter() - start:.0f} s of training)")
    return 0


def load_run_configs(spec: TaskSpec, run_dir: Path) -> list:
    """[env_cfg, train_cfg] a run was trained with, rebuilt from its saved files."""
    import yaml

    configs = []
    for name, cls in ((ENV_CFG_FILE, spec.env_cfg), (TRAIN_CFG_FILE, spec.train_cfg)):
        path = run_dir / name
        if not path.is_file():
            raise LocoJumpError(f"run {run_dir.name} lacks {name}; was it trained with train.py --task {spec.name}?")
        cfg = cls()
        try:
            cfg.update_from_dict(yaml.safe_load(path.read_text()) or {})
        except (KeyError, TypeError, ValueError, yaml.YAMLError) as e:
            raise LocoJumpError(f"{path} does not match this version's config: {e}") from e
        configs.append(cfg)
    return configs


def load_inference_policy(env, train_cfg, checkpoint: Path, device: str):
    """(runner, policy): a runner on `env` holding `checkpoint`'s actor (with its normaliser), and its
    inference policy (obs -> action). rsl-rl prints its models; they go to stderr so stdout stays JSON."""
    from locojump.training.runner import LocoJumpRunner

    with contextlib.redirect_stdout(sys.stderr):
        runner = LocoJumpRunner(env, train_cfg.to_rsl_rl_dict(), log_dir=None, device=device)
    runner.load(str(checkpoint), load_cfg={"actor": True}, map_location=device)
    return runner, runner.get_inference_policy(device)


def zero_policy(env):
    """obs -> a zero action for every env: the controller alone (the untrained actor's output, exactly)."""
    import torch

    zeros = torch.zeros(env.num_envs, env.num_actions, device=env.device)
    return lambda obs: zeros


def play(spec: TaskSpec, args: argparse.Namespace) -> int:
    """One episode per env with the trained policy (the env config's `for_evaluation`); metrics as JSON."""
    from locojump.envs.device import resolve_device
    from locojump.training.runner import read_checkpoint

    check_counts(args)
    zero_action = getattr(args, "zero_action", False)
    if zero_action and args.export:
        raise LocoJumpError("--zero_action plays no policy, so there is nothing to --export; give one of the two")
    experiment_dir = Path(args.log_root) / (getattr(args, "experiment_name", None) or spec.name)
    run_dir = find_run(experiment_dir, args.load_run, spec.name)
    checkpoint = find_checkpoint(run_dir, args.checkpoint)
    env_cfg, train_cfg = load_run_configs(spec, run_dir)
    read_checkpoint(checkpoint, map_location="cpu")     # a bad file fails before the slow set-up
    device = resolve_device(args.device)
    default_envs = env_cfg.env.num_envs_play if device.startswith("cuda") else env_cfg.env.num_envs_cpu
    env_cfg.env.num_envs = args.num_envs or default_envs
    env_cfg.for_evaluation()
    reference = getattr(env_cfg, "reference", None)
    if reference is not None and hasattr(reference, "library_size"):
        # No more references than envs: a library is the first sequences its seed draws (a prefix), so these
        # are the training library's first ones, and sampling all 4 096 of a GPU run took ~50 s
        reference.library_size = min(reference.library_size, env_cfg.env.num_envs)
        reference.library_size_cpu = min(reference.library_size_cpu, env_cfg.env.num_envs)

    video, every = None, 0
    if getattr(args, "video", None):
        from locojump.render import open_video

        every, video = open_video(Path(args.video), args.video_envs, env_cfg.env.num_envs)  # fails before the run
    try:
        seed_everything(train_cfg.seed)
        env = spec.make_env(env_cfg, device, train_cfg.seed)
        runner, policy = load_inference_policy(env, train_cfg, checkpoint, device)
        if zero_action:
            policy = zero_policy(env)
        recorder = None
        if video is not None:
            from locojump.render.recorder import WorldRecorder

            recorder = WorldRecorder(env.world, None, args.video_envs, every)
        metrics = run_episode(env, policy, recorder, video.append if video else None, every)
        if recorder is not None:
            recorder.close()
    except BaseException:
        if video is not None:
            video.abort()         # no partial video left behind
        raise
    if video is not None:
        metrics["video"] = str(video.close())
    metrics.update({"run": run_dir.name, "checkpoint": checkpoint.name, "device": device,
                    "policy": "zero" if zero_action else "checkpoint"})
    if args.export:
        export_dir = run_dir / "exported"
        runner.export_policy_to_jit(str(export_dir), "policy.pt")
        runner.export_policy_to_onnx(str(export_dir), "policy.onnx")
        metrics["exported"] = sorted(p.name for p in export_dir.iterdir())
    print(json.dumps(metrics, indent=2))
    return 0


def run_episode(env, policy, recorder=None, frame_sink=None, frame_every: int = 0) -> dict:
    """Step every env until each has ended one episode; tracking metrics over those first episodes. With a
    `recorder` (locojump.render.recorder.WorldRecorder), a frame every `frame_every` physics steps goes to
    `frame_sink`."""
    import torch

    from locojump.metrics import FirstEpisodeSums

    n = env.num_envs
    episodes = FirstEpisodeSums(env)
    ret = torch.zeros(n, dtype=torch.float64, device=env.device)
    start = time.perf_counter()
    obs = env.get_observations()
    steps_taken = 0
    ticker = Ticker("play")
    for _ in range(int(env.max_episode_length)):
        ticker.tick(steps_taken * env.dt, env.max_episode_length * env.dt, " s of episode")
        with torch.inference_mode():
            actions = policy(obs)
        obs, reward, dones, _ = env.step(actions)
        if recorder is not None and (steps_taken * env.decimation) % frame_every < env.decimation:
            frame_sink(recorder.render())
        steps_taken += 1
        ret += torch.where(episodes.active, reward, 0.0).double()
        episodes.add_step(env, dones)
        if not bool(episodes.active.any()):
            break
    elapsed = time.perf_counter() - start
    out = episodes.metrics()
    out.update({
        "mean_episode_length_s": float(episodes.steps.mean()) * env.dt, "mean_return": float(ret.mean()),
        "policy_steps_per_s": steps_taken * n / elapsed,
        # the task's episode terms over the same first episodes (e.g. go2_locojump_noref's Episode/jumps and
        # Episode/jump_apex_error, which the command tracking errors above do not show)
        "episode": episodes.episode_means(),
    })
    return out
