"""Train a LocoJump task.

    python train.py --task go2_locojump [--num_envs N] [--device auto|cpu|cuda] [--max_iterations K]
    python train.py --task go2_locojump --resume --load_run RUN [--checkpoint K]

Picks CUDA when present; otherwise the CPU with a small default env count. Ctrl-C saves a final
checkpoint and exits 130.
"""

from __future__ import annotations

import argparse
import sys

from locojump.errors import LocoJumpError, print_error


def build_parser() -> argparse.ArgumentParser:
    from locojump.tasks import task_table

    parser = argparse.ArgumentParser(
        prog="train.py", description=__doc__.splitlines()[0],
        epilog="registered tasks:\n" + task_table(), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", required=True, help="task name (listed below)")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N (default: auto)")
    parser.add_argument("--num_envs", type=int, default=None,
                        help="parallel envs (default: the task's GPU or CPU size)")
    parser.add_argument("--max_iterations", type=int, default=None,
                        help="PPO iterations (default: the task's GPU or CPU budget)")
    parser.add_argument("--seed", type=int, default=None, help="random seed (default: the task config's)")
    parser.add_argument("--run_name", default="", help="suffix of the run folder <date_time>_<run_name>")
    parser.add_argument("--experiment_name", default=None,
                        help="log folder under --log_root (default: the task name)")
    parser.add_argument("--log_root", default="logs", help="root of the run folders (default: logs)")
    parser.add_argument("--resume", action="store_true", help="continue from --load_run / --checkpoint")
    parser.add_argument("--load_run", default=None, help="run folder to resume from; -1: the latest")
    parser.add_argument("--checkpoint", type=int, default=-1, help="model_<K>.pt to resume from; -1: the latest")
    parser.add_argument("--headless", action="store_true", help="accepted for legged_gym scripts; there is no viewer")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="change one config field, e.g. --set rewards.tracking_sigma.pos=0.0025 (env config) or "
                             "--set algorithm.entropy_coef=0.01 (PPO config); repeatable; saved with the run")
    parser.add_argument("--compile_backend", default=None,
                        help="torch.compile backend of the env's step math (cfg.env.compile_backend), e.g. inductor "
                             "on a GPU (default: the task config's, eager)")
    parser.add_argument("--seconds", type=float, default=10.0, help="go2_stand only: demo length in seconds")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from locojump.tasks import get_task

        return get_task(args.task).train(args)
    except LocoJumpError as e:
        return print_error(e)


if __name__ == "__main__":
    sys.exit(main())
