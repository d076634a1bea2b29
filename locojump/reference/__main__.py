"""`python -m locojump.reference build --sequence FILE --out ref.npz [--plot ref.png] [--dt 0.002]
[--no-optimize-transitions]`: build a reference from a YAML sequence and write it as an npz.

The npz is written under a temporary name in the target folder and renamed, so a failed run leaves
no half-written file. Bad input gives one error line on stderr and exit status 2.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from locojump.atomic import atomic_open, atomic_path
from locojump.errors import LocoJumpError


def _write_npz(path: Path, arrays: dict) -> None:
    with atomic_open(path, "wb") as f:   # a file object: np.savez adds no second .npz suffix
        np.savez(f, **arrays)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m locojump.reference")
    sub = parser.add_subparsers(dest="cmd", required=True)
    b = sub.add_parser("build", help="build a reference npz from a YAML sequence")
    b.add_argument("--sequence", required=True, type=Path)
    b.add_argument("--out", required=True, type=Path)
    b.add_argument("--plot", type=Path, default=None)
    b.add_argument("--dt", type=float, default=0.002)
    b.add_argument("--no-optimize-transitions", action="store_true")
    args = parser.parse_args(argv)

    from locojump.reference.builder import ReferenceConfig, build_reference
    from locojump.reference.sequence import SequenceError, load_sequence

    try:
        if not (np.isfinite(args.dt) and args.dt > 0):
            raise SequenceError(f"--dt must be a positive number of seconds, got {args.dt}")
        for flag, path in (("--out", args.out), ("--plot", args.plot)):
            # checked before building: atomic_path would create a missing folder, and a typo in it
            # should not cost a build
            if path is not None and not path.parent.is_dir():
                raise SequenceError(f"{flag}: output folder {path.parent} does not exist")
        spec = load_sequence(args.sequence)
        cfg = ReferenceConfig(optimize_transitions=not args.no_optimize_transitions)
        ref = build_reference(spec, args.dt, cfg)
        # both files or neither: the npz is renamed into place only once the plot is written too
        with atomic_path(args.out) as tmp_out:
            _write_npz(tmp_out, ref.arrays())
            if args.plot is not None:
                from locojump.reference.plot import plot_reference

                with atomic_path(args.plot) as tmp_plot:
                    try:
                        plot_reference(ref, tmp_plot)
                    except ValueError as e:   # matplotlib: an unknown format (suffix)
                        raise SequenceError(f"--plot {args.plot}: {e}") from e
    except (LocoJumpError, ValueError, OSError) as e:   # SequenceError is both a LocoJumpError and a ValueError
        msg = " ".join(str(e).split()) or type(e).__name__   # one line, whatever the message holds
        where = "" if str(args.sequence) in msg or msg.startswith("--") else f"{args.sequence}: "
        print(f"error: {where}{msg}", file=sys.stderr)
        return 2
    print(f"wrote {args.out} ({len(ref.t)} steps, {ref.t[-1]:.3f} s, {len(ref.segments)} segments)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
