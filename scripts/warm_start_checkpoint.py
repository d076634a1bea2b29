"""A checkpoint to fine-tune from, made of an actor-only checkpoint and a full one of the same run.

    python scripts/warm_start_checkpoint.py ACTOR_ONLY.pt FULL.pt OUT.pt

A training chunk keeps its intermediate checkpoints actor-only (`scripts/actor_checkpoints.py`), so the
iteration picked and shipped cannot be resumed by itself. OUT takes from ACTOR_ONLY the actor, its
observation normaliser and the iteration (training resumes at the next one), and from FULL the critic and
the env's training state (the curriculum levels); the optimiser's moments start from zero (FULL's belong to
other actor weights), with FULL's learning rate. The critic was fitted to a later policy of the same run,
a close start that PPO's first iterations correct. Both must be of one task (the shapes are checked).
Tried once (session 22, README "the shipped policy fine-tuned"): at 256 envs on the CPU the fine-tune from
such a checkpoint was unstable, where resuming the full checkpoint itself was not; at 4 096 envs it is untried.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from locojump.atomic import atomic_path  # noqa: E402
from locojump.errors import LocoJumpError  # noqa: E402
from locojump.training.runner import read_checkpoint  # noqa: E402


def warm_start_checkpoint(actor_only: dict, full: dict) -> dict:
    """The resumable checkpoint: `actor_only`'s actor and iteration, `full`'s critic and env state, a fresh
    optimiser with `full`'s parameter groups."""
    missing = [k for k in ("critic_state_dict", "optimizer_state_dict") if k not in full]
    if missing:
        raise LocoJumpError(f"the full checkpoint lacks {', '.join(missing)}: give a model_<it>.pt that "
                            "training saved whole (the newest of a chunk), not an actor-only copy")
    ours, theirs = actor_only["actor_state_dict"], full["actor_state_dict"]
    if ours.keys() != theirs.keys() or any(ours[k].shape != theirs[k].shape for k in ours):
        raise LocoJumpError("the two checkpoints' actors differ in shape: they are not of one task")
    optimizer = {"state": {}, "param_groups": full["optimizer_state_dict"]["param_groups"]}
    return {"actor_state_dict": ours, "critic_state_dict": full["critic_state_dict"],
            "optimizer_state_dict": optimizer, "iter": actor_only["iter"], "infos": None,
            **({"env_state": full["env_state"]} if "env_state" in full else {})}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("actor_only", type=Path, help="the iteration to fine-tune (its actor is kept)")
    parser.add_argument("full", type=Path, help="a whole checkpoint of the same run (its critic is kept)")
    parser.add_argument("out", type=Path, help="model_<it>.pt to write, in a run folder beside its configs")
    args = parser.parse_args()
    try:
        full = read_checkpoint(args.full, "cpu")
        state = warm_start_checkpoint(read_checkpoint(args.actor_only, "cpu"), full)
    except LocoJumpError as e:
        parser.error(str(e))
    with atomic_path(args.out) as tmp:
        torch.save(state, tmp)
    print(f"{args.out}: actor of iteration {state['iter']}, critic of iteration {full['iter']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
