"""The README's pictures: a short GIF of one env running a sequence and its tracking plot.

    python -m locojump.render.media --sequence examples/sequences/parkour.yaml \
        --gif docs/media/parkour.gif --plot docs/media/parkour_tracking.png

`python -m locojump.evaluate --video` makes the same pictures at full size; this one keeps the GIF small
enough for git (a smaller frame, half the frame rate) and writes the plot at screen resolution.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from locojump.errors import LocoJumpError, print_error


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="python -m locojump.render.media", description=__doc__.splitlines()[0])
    parser.add_argument("--sequence", required=True, type=Path, help="sequence YAML file")
    parser.add_argument("--gif", required=True, type=Path, help="the animation to write (.gif or .mp4)")
    parser.add_argument("--plot", type=Path, default=None, help="the tracking plot to write (.png)")
    parser.add_argument("--width", type=int, default=480, help="frame width in pixels (even)")
    parser.add_argument("--height", type=int, default=270, help="frame height in pixels (even)")
    parser.add_argument("--fps", type=float, default=12.5, help="frames per second of simulated time")
    parser.add_argument("--device", default="cpu", help="cpu | cuda (default: cpu)")
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from locojump.render import open_video

    video = None
    try:
        if not args.sequence.is_file():
            raise LocoJumpError(f"sequence file not found: {args.sequence}")
        every, video = open_video(args.gif, fps=args.fps)
        from locojump.evaluate import evaluate_sequence

        result = evaluate_sequence(args.sequence, num_envs=1, device=args.device, video_every=every,
                                   frame_sink=video.append, video_size=(args.width, args.height))
        video.close()
        if args.plot is not None:
            from locojump.tracking_plot import plot_result

            plot_result(result, args.plot)
    except LocoJumpError as e:
        if video is not None:
            video.abort()
        return print_error(e)
    print(f"wrote {args.gif} ({video.count} frames)" + (f" and {args.plot}" if args.plot else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
