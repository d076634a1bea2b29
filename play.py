"""Run a trained LocoJump policy for one episode per env and print its tracking metrics as JSON.

    python play.py --task go2_locojump --load_run RUN [--checkpoint K] [--num_envs N] [--device auto]
                   [--log_root logs] [--export] [--video out.gif [--video_envs K]] [--zero_action]

Loads the run's saved configs and checkpoint from <log_root>/<task>/RUN (RUN -1: the latest run;
K -1: the latest checkpoint; RUN pretrained: the policy shipped in resources/policies/). --export writes
TorchScript and ONNX policies into RUN/exported/; --video films env 0 (or the first K envs, tiled).
--zero_action runs the same env and episodes with a zero action (the controller alone; for
go2_locojump_noref, its nominal targets), the baseline to read the policy's metrics against.
"""

from __future__ import annotations

import argparse
import sys

from locojump.errors import LocoJumpError, print_error


def build_parser() -> argparse.ArgumentParser:
    from locojump.tasks import task_table

    parser = argparse.ArgumentParser(
        prog="play.py", description=__doc__.splitlines()[0],
        epilog="registered tasks:\n" + task_table(), formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", required=True, help="task name (listed below)")
    parser.add_argument("--load_run", required=True,
                        help="run folder name under <log_root>/<task>/, -1 (the latest) or pretrained")
    parser.add_argument("--checkpoint", type=int, default=-1, help="model_<K>.pt; -1: the latest")
    parser.add_argument("--num_envs", type=int, default=None, help="default: the task's play size")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda | cuda:N")
    parser.add_argument("--log_root", default="logs", help="root of the run folders (default: logs)")
    parser.add_argument("--experiment_name", default=None,
                        help="log folder under --log_root (default: the task name)")
    parser.add_argument("--export", action="store_true", help="also write TorchScript and ONNX policies")
    parser.add_argument("--zero_action", action="store_true",
                        help="act with zeros instead of the policy: the controller alone, in the run's env on the "
                             "same episodes (the baseline of the run's metrics)")
    parser.add_argument("--video", default=None,
                        help="write a video of env 0 (.gif; .mp4 with imageio-ffmpeg: pip install -e '.[video]')")
    parser.add_argument("--video_envs", type=int, default=1, help="with --video: tile the first K envs side by side")
    parser.add_argument("--headless", action="store_true", help="accepted for legged_gym scripts; there is no viewer")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        from locojump.tasks import get_task

        task = get_task(args.task)
        if task.play is None:
            raise LocoJumpError(f"task {args.task!r} has nothing to play (it trains no policy)")
        return task.play(args)
    except LocoJumpError as e:
        return print_error(e)


if __name__ == "__main__":
    sys.exit(main())
