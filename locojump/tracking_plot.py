"""The tracking figure of `python -m locojump.evaluate --plot`: reference against actual COM path over
the terrain with planned and actual touchdowns, velocities, and the contact schedule, titled with the
run's metrics (the report's Figs. 5-7 with the errors on them)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from locojump.atomic import atomic_path
from locojump.plot_style import ACTUAL_STYLE, PLANNED_STYLE, contact_chart, fit_limits, flight_touchdowns


def metrics_title(metrics: dict) -> str:
    """Two lines: the sequence and its errors, then falls, completion and landing errors."""
    landing = [e for e in metrics.get("landing_errors") or [] if e is not None]
    name = Path(str(metrics.get("sequence", "run"))).stem
    first = (f"{name}: position MSE {metrics['position_mse']:.4f} m², velocity MSE {metrics['velocity_mse']:.4f} "
             f"(m/s)², orientation MSE {metrics['orientation_mse']:.4f} rad²")
    second = f"falls {metrics['falls']}/{metrics['num_envs']}, completed {100 * metrics['completed']:.0f} %"
    if landing:
        second += ", landing errors " + ", ".join(f"{e:.3f}" for e in landing) + " m"
    return first + "\n" + second


def actual_touchdowns(result) -> np.ndarray:
    """[M, 3] COM of every env at each touchdown after a flight (from the simulated foot contacts)."""
    dt = float(result.t[1] - result.t[0]) if len(result.t) > 1 else 0.002
    points = [result.com[idx, env] for env in range(result.com.shape[1])
              for idx in flight_touchdowns(result.contact[:, env], dt)]
    return np.array(points).reshape(-1, 3)


def plot_result(result, path: Path | None = None):
    """Draw an EvaluationResult (locojump.evaluate); save to `path` when given. Returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(4, 1, figsize=(10, 10.5), gridspec_kw={"height_ratios": [2, 1.1, 1.1, 1.1]})
    ax = axes[0]
    n_env = result.com.shape[1]
    xlim = fit_limits(result.com[..., 0], result.com_ref[..., 0])
    blocks = np.asarray(result.terrain, dtype=float).reshape(-1, 3)
    visible = blocks[(blocks[:, 1] > xlim[0]) & (blocks[:, 0] < xlim[1])]
    zlo, zhi = fit_limits(result.com[..., 2], result.com_ref[..., 2], visible[:, 2], margin=0.1)
    for x0, x1, top in visible:
        ax.fill_between([x0, x1], [top] * 2, [zlo - 1.0] * 2, color="0.85", edgecolor="0.55", lw=0.8)
    for i in range(n_env):
        ax.plot(result.com[:, i, 0], result.com[:, i, 2], color="tab:blue", lw=1.4 if i == 0 else 0.6,
                alpha=1.0 if i == 0 else 0.35, label="actual" + (" (env 0 bold)" if n_env > 1 else "") if i == 0
                else None)
    ax.plot(result.com_ref[:, 0, 0], result.com_ref[:, 0, 2], "k--", lw=1.2, label="reference")
    targets = np.asarray(result.landing_targets).reshape(-1, 3)
    if len(targets):
        ax.plot(targets[:, 0], targets[:, 2], **PLANNED_STYLE, label="planned touchdown")
    touchdowns = actual_touchdowns(result)
    if len(touchdowns):
        ax.plot(touchdowns[:, 0], touchdowns[:, 2], **ACTUAL_STYLE, label="actual touchdown")
    ax.set_xlim(*xlim), ax.set_ylim(zlo, zhi)
    ax.set_xlabel("x [m]"), ax.set_ylabel("COM z [m]")
    ax.legend(loc="upper left", fontsize=8, ncol=4)
    ax.set_title(metrics_title(result.metrics), fontsize=9.5)

    for ax, comp, name in ((axes[1], 0, "v_x"), (axes[2], 2, "v_z")):
        ax.plot(result.t, result.vel[:, 0, comp], color="tab:blue", lw=1, label="actual (env 0)")
        ax.plot(result.t, result.vel_ref[:, 0, comp], "k--", lw=1, label="reference")
        ax.set_ylabel(f"{name} [m/s]"), ax.legend(loc="upper right", fontsize=8)

    ax = axes[3]
    contact_chart(ax, result.t, result.contact_ref[:, 0], lane=(0.02, 0.36), color="k")
    contact_chart(ax, result.t, result.contact[:, 0], lane=(-0.38, 0.36), color="tab:blue")
    ax.set_xlabel("t [s]"), ax.set_title("foot contacts: reference (black, upper bar), actual env 0 (blue)", fontsize=9)
    for a in axes[1:]:
        a.set_xlim(result.t[0], result.t[-1])
    fig.tight_layout()
    if path is not None:
        path = Path(path)
        try:
            with atomic_path(path) as tmp:
                fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png")
        finally:
            plt.close(fig)
    return fig
