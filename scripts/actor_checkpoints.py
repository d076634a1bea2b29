"""Pack a run's checkpoints, all but the newest, as actor-only copies into one tar (for evaluation).

    python scripts/actor_checkpoints.py logs/go2_locojump/<run> out.tar

A full `model_<it>.pt` is ~7.6 MB, three quarters of it the optimiser's state; evaluation and play load
only the actor (with its normaliser), ~1.3 MB. The GPU machine returns at most 8 files of 16 MiB, so a
training chunk sends its newest checkpoint whole (to resume from) and the others this way, to pick the
best iteration afterwards: the policy has peaked well before the end of a run (iteration 144 of 288).
Members are runs/<run>/model_<it>.pt, as in train_chunk.sh's run.tar.
"""

from __future__ import annotations

import argparse
import re
import sys
import tarfile
import tempfile
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from locojump.atomic import atomic_path  # noqa: E402
from locojump.training.runner import actor_only_checkpoint, read_checkpoint  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("tar", type=Path)
    args = parser.parse_args()
    found = sorted((int(m.group(1)), p) for p in args.run_dir.glob("model_*.pt")
                   if (m := re.fullmatch(r"model_(\d+)\.pt", p.name)))
    if not found:
        parser.error(f"{args.run_dir} holds no model_<it>.pt checkpoints")
    with tempfile.TemporaryDirectory() as stage, atomic_path(args.tar) as tmp, tarfile.open(tmp, "w") as tar:
        for _, path in found[:-1]:
            small = Path(stage) / path.name
            torch.save(actor_only_checkpoint(read_checkpoint(path, map_location="cpu")), small)
            tar.add(small, arcname=f"runs/{args.run_dir.name}/{path.name}")
    print(f"{args.tar}: {len(found) - 1} actor-only checkpoints of {args.run_dir.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
