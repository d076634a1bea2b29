"""Run folders: `<log_root>/<experiment>/<date_time>[_<run_name>]/` with checkpoints `model_<it>.pt` and
the configs that rebuild the run (env_cfg.yaml, train_cfg.yaml, rsl_rl_cfg.json).

The run named `pretrained` is the policy shipped with the repository, resources/policies/<task>/, laid
out as a run folder (its configs and one checkpoint), so `--load_run pretrained` works anywhere."""

from __future__ import annotations

import re
from datetime import datetime
from pathlib import Path

from locojump.assets.paths import REPO_ROOT
from locojump.errors import LocoJumpError

ENV_CFG_FILE, TRAIN_CFG_FILE, RSL_RL_CFG_FILE = "env_cfg.yaml", "train_cfg.yaml", "rsl_rl_cfg.json"
CHECKPOINT_NAME = re.compile(r"^model_(\d+)\.pt$")
PRETRAINED_RUN = "pretrained"


def pretrained_dir(task: str) -> Path:
    return REPO_ROOT / "resources" / "policies" / task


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


def list_runs(experiment_dir: Path) -> list[str]:
    if not experiment_dir.is_dir():
        return []
    return sorted(p.name for p in experiment_dir.iterdir() if p.is_dir() and not p.name.startswith("."))


def find_run(experiment_dir: Path, load_run: str | None, task: str) -> Path:
    """The named run, or the latest one for None / "-1"; a clear error listing what exists otherwise."""
    if load_run == PRETRAINED_RUN:
        path = pretrained_dir(task)
        if not path.is_dir():
            raise LocoJumpError(f"no pretrained policy for {task} in {path}; ship a trained run there with "
                                f"python -m locojump.training.pretrained --load_run RUN, or pass --load_run RUN")
        return path
    runs = list_runs(experiment_dir)
    if load_run in (None, "-1"):
        if not runs:
            raise LocoJumpError(f"no runs in {experiment_dir}; train one first (python train.py --task {task})")
        return experiment_dir / runs[-1]
    path = experiment_dir / load_run
    if not path.is_dir():
        listing = ", ".join(runs) if runs else "none"
        raise LocoJumpError(f"run {load_run!r} not found in {experiment_dir}; existing runs: {listing}")
    return path


def checkpoints(run_dir: Path) -> dict[int, Path]:
    """{iteration: path} of the run's complete checkpoints (temporary files of a save never match)."""
    return {int(m.group(1)): p for p in run_dir.iterdir() if (m := CHECKPOINT_NAME.match(p.name))}


def find_checkpoint(run_dir: Path, checkpoint: int) -> Path:
    """model_<checkpoint>.pt, or the highest iteration for -1."""
    found = checkpoints(run_dir)
    if not found:
        raise LocoJumpError(f"run {run_dir.name} has no checkpoints (model_<it>.pt) in {run_dir}")
    if checkpoint == -1:
        return found[max(found)]
    if checkpoint not in found:
        raise LocoJumpError(f"checkpoint model_{checkpoint}.pt not in run {run_dir.name}; available: "
                            f"{', '.join(str(k) for k in sorted(found))}")
    return found[checkpoint]
