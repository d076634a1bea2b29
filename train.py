"""Train a LocoJump task.

    python train.py --task go2_locojump [--num_envs N] [--device auto|cpu|cuda] [--max_iterations K]

Picks CUDA when present; otherwise the CPU with a small default env count.
"""

from __future__ import annotations

import argparse
import sys

from locojump.errors import LocoJumpError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    parser.add_argument("--task", required=True, help="task name (see locojump/tasks.py)")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N")
    parser.add_argument("--num_envs", type=int, default=None, help="default: the task's GPU or CPU size")
    parser.add_argument("--max_iterations", type=int, default=None)
    parser.add_argument("--seed", type=int, default=None)
    parser.add_argument("--run_name", default="")
    parser.add_argument("--log_root", default="logs")
    parser.add_argument("--resume", action="store_true", help="resume from --load_run/--checkpoint")
    parser.add_argument("--load_run", default=None)
    parser.add_argument("--checkpoint", type=int, default=-1)
    parser.add_argument("--seconds", type=float, default=10.0, help="go2_stand only: demo length")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from locojump.tasks import get_task

        task = get_task(args.task)
        return task.train(args)
    except LocoJumpError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
