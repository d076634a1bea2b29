"""Training curves of a run as one PNG: reward terms, tracking errors and terminations per iteration.

    python -m locojump.training.curves --load_run RUN [--load_run RUN2 ...] --out docs/media/training_curves.png

Reads the TensorBoard events rsl-rl wrote in the run folders. Several runs (the chunks of one training
run, each resumed from the last) are joined on their iteration numbers; the x-axis is the iteration.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from locojump.errors import LocoJumpError, print_error

PANELS = {
    "Reward terms (per s of episode)": "Episode_Reward/",
    "Tracking error (m, m/s, rad)": "Metrics/",
    "Episode endings (fraction)": "Episode_Termination/",
}
SKIP = {"Metrics/qp_failure_rate", "Metrics/qp_interior_point_iterations", "Metrics/residual_norm",
        "Episode_Reward/total"}


def read_scalars(run_dirs: list[Path]) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """{tag: (iterations, values)} over all runs' event files, later runs overriding repeated iterations."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    merged: dict[str, dict[int, float]] = {}
    for run in run_dirs:
        if not any(run.glob("events.out.tfevents.*")):
            raise LocoJumpError(f"{run} has no TensorBoard events (events.out.tfevents.*)")
        acc = EventAccumulator(str(run), size_guidance={"scalars": 0})
        acc.Reload()
        for tag in acc.Tags()["scalars"]:
            merged.setdefault(tag, {}).update({e.step: e.value for e in acc.Scalars(tag)})
    return {tag: (np.array(sorted(v)), np.array([v[k] for k in sorted(v)])) for tag, v in merged.items()}


def _smooth(y: np.ndarray, window: int) -> np.ndarray:
    if len(y) < window or window < 2:
        return y
    kernel = np.ones(window) / window
    return np.convolve(np.pad(y, (window // 2, window - 1 - window // 2), mode="edge"), kernel, mode="valid")


def plot_curves(scalars: dict[str, tuple[np.ndarray, np.ndarray]], out: Path, title: str = "") -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from locojump.atomic import atomic_path

    fig, axes = plt.subplots(1, len(PANELS) + 1, figsize=(5 * (len(PANELS) + 1), 3.6))
    tags = [t for t in scalars if t not in SKIP]
    total = scalars.get("Episode_Reward/total") or scalars.get("Train/mean_reward")
    if total is not None:
        axes[0].plot(total[0], _smooth(total[1], 20), color="k")
    axes[0].set_title("Episode reward (per s)" if "Episode_Reward/total" in scalars else "Mean reward")
    for ax, (name, prefix) in zip(axes[1:], PANELS.items(), strict=True):
        for tag in sorted(t for t in tags if t.startswith(prefix)):
            x, y = scalars[tag]
            ax.plot(x, _smooth(y, 20), label=tag[len(prefix):], lw=1.2)
        ax.set_title(name)
        ax.legend(fontsize=6, ncol=2)
    for ax in axes:
        ax.set_xlabel("PPO iteration")
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(out) as tmp:
        fig.savefig(tmp, dpi=90, format=out.suffix.lstrip(".") or "png")
    plt.close(fig)
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m locojump.training.curves", description=__doc__.splitlines()[0])
    parser.add_argument("--load_run", action="append", required=True, help="run folder (repeat for chunks)")
    parser.add_argument("--log_root", default="logs")
    parser.add_argument("--experiment_name", default="go2_locojump")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--title", default="")
    args = parser.parse_args(argv)
    try:
        runs = [p if (p := Path(r)).is_dir() else Path(args.log_root) / args.experiment_name / r
                for r in args.load_run]
        missing = [str(r) for r in runs if not r.is_dir()]
        if missing:
            raise LocoJumpError(f"run folder(s) not found: {', '.join(missing)}")
        plot_curves(read_scalars(runs), args.out, args.title)
    except LocoJumpError as e:
        return print_error(e)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
