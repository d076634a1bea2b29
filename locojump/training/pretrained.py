"""Ship a trained run as the repository's pretrained policy (`--load_run pretrained`).

    python -m locojump.training.pretrained --load_run RUN [--checkpoint K] [--experiment_name E]

Copies the run's configs and a slim copy of one checkpoint (the actor and its observation normaliser:
no critic, no optimiser state, a fraction of the size) to resources/policies/<task>/, replacing what
was there only once the new set is complete.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

from locojump.errors import LocoJumpError, print_error
from locojump.training.runs import (
    ENV_CFG_FILE,
    RSL_RL_CFG_FILE,
    TRAIN_CFG_FILE,
    find_checkpoint,
    find_run,
    pretrained_dir,
)

TASK = "go2_locojump"


def ship_policy(run_dir: Path, checkpoint: Path, dest: Path) -> Path:
    """The run's configs and the actor of `checkpoint` into `dest` (written beside it, then renamed)."""
    import torch

    from locojump.training.runner import actor_only_checkpoint, read_checkpoint, save_checkpoint

    slim = actor_only_checkpoint(read_checkpoint(checkpoint, map_location="cpu"))
    dest.parent.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=f".{dest.name}-", dir=dest.parent))
    staging.chmod(0o755)          # mkdtemp makes it private; the shipped folder is for every user of the clone
    try:
        for name in (ENV_CFG_FILE, TRAIN_CFG_FILE, RSL_RL_CFG_FILE):
            if not (run_dir / name).is_file():
                raise LocoJumpError(f"run {run_dir.name} lacks {name}; was it trained with train.py?")
            shutil.copy2(run_dir / name, staging / name)
        save_checkpoint(slim, staging / checkpoint.name)
        torch.load(staging / checkpoint.name, weights_only=True)      # what play will do
        old = dest.with_name(f".{dest.name}-old")
        shutil.rmtree(old, ignore_errors=True)
        if dest.exists():
            dest.rename(old)
        staging.rename(dest)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return dest


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m locojump.training.pretrained", description=__doc__.splitlines()[0])
    parser.add_argument("--load_run", required=True, help="run folder to ship; -1: the latest")
    parser.add_argument("--checkpoint", type=int, default=-1, help="model_<K>.pt; -1: the latest")
    parser.add_argument("--log_root", default="logs")
    parser.add_argument("--experiment_name", default=None, help="log folder under --log_root (default: the task)")
    args = parser.parse_args(argv)
    try:
        run_dir = find_run(Path(args.log_root) / (args.experiment_name or TASK), args.load_run, TASK)
        checkpoint = find_checkpoint(run_dir, args.checkpoint)
        dest = ship_policy(run_dir, checkpoint, pretrained_dir(TASK))
        print(f"shipped {run_dir.name}/{checkpoint.name} to {dest}")
        return 0
    except LocoJumpError as e:
        return print_error(e)


if __name__ == "__main__":
    sys.exit(main())
