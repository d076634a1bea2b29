"""The tracking figure of `python -m locojump.evaluate --plot`: reference against actual COM path over
the terrain with planned and actual touchdowns, velocities, and the contact schedule, titled with the
run's metrics (the report's Figs. 5-7 with the errors on them). A policy evaluation draws one line per
group (with --paired: the controller alone and with the policy) on the same axes, each against the
reference its own tracker read (the tracker holds or skips the reference by the feet, so the two
references can drift apart in time)."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from locojump.atomic import atomic_path
from locojump.errors import LocoJumpError
from locojump.plot_style import ACTUAL_STYLE, PLANNED_STYLE, contact_chart, fit_limits, flight_touchdowns


@dataclass
class PlotLine:
    """One group of robots in the figure: COM and velocity [T, n, 3] and foot contacts [T, n, 4] of its n
    envs against the reference they tracked, sampled at `t` [T]; the velocity and contact panels show its
    first env, which is env `env` of the run (named in the legends)."""

    label: str
    color: str
    t: np.ndarray = field(repr=False)
    com: np.ndarray = field(repr=False)
    com_ref: np.ndarray = field(repr=False)
    vel: np.ndarray = field(repr=False)
    vel_ref: np.ndarray = field(repr=False)
    contact: np.ndarray = field(repr=False)
    contact_ref: np.ndarray = field(repr=False)
    env: int = 0


def plot_formats() -> list[str]:
    """The file suffixes matplotlib can write a figure as (.png, .pdf, .svg, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    return sorted(f".{name}" for name in FigureCanvasBase.get_supported_filetypes())


def check_plot_path(path: Path) -> Path:
    """`path` as a Path if matplotlib can write its format (no suffix: PNG), else a LocoJumpError; checked
    before a run so that a typo in the name does not cost the run."""
    path = Path(path)
    if path.suffix and path.suffix.lower() not in plot_formats():
        raise LocoJumpError(f"plots are written as .png, .pdf, .svg or another matplotlib format "
                            f"({' '.join(plot_formats())}); got {path.name!r}")
    return path


def outcome_text(metrics: dict) -> str:
    """Falls, completion and landing errors, e.g. "falls 0/16, completed 100 %, landing errors 0.041 m"."""
    landing = [e for e in metrics.get("landing_errors") or [] if e is not None]
    text = f"falls {metrics['falls']}/{metrics['num_envs']}, completed {100 * metrics['completed']:.0f} %"
    if landing:
        text += ", landing errors " + ", ".join(f"{e:.3f}" for e in landing) + " m"
    return text


def metrics_title(metrics: dict) -> str:
    """Two lines: the sequence and its errors, then falls, completion and landing errors."""
    name = Path(str(metrics.get("sequence", "run"))).stem
    first = (f"{name}: position MSE {metrics['position_mse']:.4f} m², velocity MSE {metrics['velocity_mse']:.4f} "
             f"(m/s)², orientation MSE {metrics['orientation_mse']:.4f} rad²")
    return first + "\n" + outcome_text(metrics)


def groups_title(metrics: dict, labels: dict[str, str]) -> str:
    """A policy evaluation's title: the sequence and the run's checkpoint, then one line per group of
    `metrics` named in `labels` ({"zero": "controller alone", ...}). Three significant digits: a
    trot's position MSE is a few 1e-4 m², where four decimals would hide the difference."""
    name = Path(str(metrics.get("sequence", "run"))).stem
    lines = [f"{name}: run {metrics.get('run')}, {metrics.get('checkpoint')}"]
    for key, label in labels.items():
        m = metrics[key]
        lines.append(f"{label}: position MSE {m['position_mse']:.3g} m², velocity MSE {m['velocity_mse']:.3g} "
                     f"(m/s)², orientation MSE {m['orientation_mse']:.3g} rad², {outcome_text(m)}")
    return "\n".join(lines)


def actual_touchdowns(line: PlotLine) -> np.ndarray:
    """[M, 3] COM of every env of a PlotLine at each touchdown after a flight (from the simulated foot
    contacts)."""
    dt = float(line.t[1] - line.t[0]) if len(line.t) > 1 else 0.002
    points = [line.com[idx, env] for env in range(line.com.shape[1])
              for idx in flight_touchdowns(line.contact[:, env], dt)]
    return np.array(points).reshape(-1, 3)


def plot_result(result, path: Path | None = None):
    """Draw an EvaluationResult (locojump.evaluate); save to `path` when given. Returns the figure."""
    line = PlotLine("actual", "tab:blue", result.t, result.com, result.com_ref, result.vel, result.vel_ref,
                    result.contact, result.contact_ref)
    return plot_lines([line], result.terrain, result.landing_targets, metrics_title(result.metrics), path)


def plot_lines(lines: list[PlotLine], terrain: np.ndarray, landing_targets: np.ndarray, title: str,
               path: Path | None = None):
    """The tracking figure of `lines` over `terrain` ([n, 3] blocks x0, x1, top) with the planned
    touchdowns `landing_targets` [J, 3]; one contact panel per line. With one line, the reference is
    black; with several, each line's reference is dashed in its colour, and a panel of each line's COM
    position error over time shows where one tracks better (millimetres the path panel cannot show).
    Saved to `path` (atomically) when given. Returns the figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    single = len(lines) == 1
    ratios = [2] + ([] if single else [1.1]) + [1.1, 1.1] + [1.1] * len(lines)
    fig, axes = plt.subplots(len(ratios), 1, figsize=(10, 10.5 + (0 if single else 2.2) * len(lines)),
                             gridspec_kw={"height_ratios": ratios})
    ax, *time_axes = axes
    error_ax = None if single else time_axes[0]
    vx_ax, vz_ax, *contact_axes = time_axes[0 if single else 1:]
    xlim = fit_limits(*[a[..., 0] for line in lines for a in (line.com, line.com_ref)])
    blocks = np.asarray(terrain, dtype=float).reshape(-1, 3)
    visible = blocks[(blocks[:, 1] > xlim[0]) & (blocks[:, 0] < xlim[1])]
    zlo, zhi = fit_limits(*[a[..., 2] for line in lines for a in (line.com, line.com_ref)], visible[:, 2],
                          margin=0.1)
    for x0, x1, top in visible:
        ax.fill_between([x0, x1], [top] * 2, [zlo - 1.0] * 2, color="0.85", edgecolor="0.55", lw=0.8)
    for line in lines:
        n_env = line.com.shape[1]
        for i in range(n_env):
            ax.plot(line.com[:, i, 0], line.com[:, i, 2], color=line.color, lw=1.4 if i == 0 else 0.6,
                    alpha=1.0 if i == 0 else 0.35,
                    label=line.label + (" (env 0 bold)" if n_env > 1 else "") if i == 0 else None)
    # the reference's path is the same for every line (only its timing differs): one label for all
    for k, line in enumerate(lines):
        ax.plot(line.com_ref[:, 0, 0], line.com_ref[:, 0, 2], "k--", lw=1.2, label="reference" if k == 0 else None)
    targets = np.asarray(landing_targets).reshape(-1, 3)
    if len(targets):
        ax.plot(targets[:, 0], targets[:, 2], **PLANNED_STYLE, label="planned touchdown")
    for line in lines:
        touchdowns = actual_touchdowns(line)
        if len(touchdowns):
            style = ACTUAL_STYLE if single else {**ACTUAL_STYLE, "color": line.color}
            ax.plot(touchdowns[:, 0], touchdowns[:, 2], **style,
                    label="actual touchdown" + ("" if single else f" ({line.label})"))
    ax.set_xlim(*xlim), ax.set_ylim(zlo, zhi)
    ax.set_xlabel("x [m]"), ax.set_ylabel("COM z [m]")
    ax.legend(loc="upper left", fontsize=8, ncol=4)
    ax.set_title(title, fontsize=9.5 if single else 8.5)
    if error_ax is not None:
        for line in lines:
            error = np.linalg.norm(line.com[:, 0] - line.com_ref[:, 0], axis=-1)
            error_ax.plot(line.t, 1000 * error, color=line.color, lw=1, label=f"{line.label} (env {line.env})")
        error_ax.set_ylim(bottom=0), error_ax.set_ylabel("|p - p_ref| [mm]")
        error_ax.legend(loc="upper right", fontsize=8)

    for ax, comp, name in ((vx_ax, 0, "v_x"), (vz_ax, 2, "v_z")):
        for line in lines:
            ax.plot(line.t, line.vel[:, 0, comp], color=line.color, lw=1, label=f"{line.label} (env {line.env})")
        for line in lines:
            ax.plot(line.t, line.vel_ref[:, 0, comp], "--", color="k" if single else line.color, lw=1,
                    label="reference" if single else f"reference ({line.label})")
        ax.set_ylabel(f"{name} [m/s]"), ax.legend(loc="upper right", fontsize=8, ncol=1 if single else 2)

    for ax, line in zip(contact_axes, lines, strict=True):
        contact_chart(ax, line.t, line.contact_ref[:, 0], lane=(0.02, 0.36), color="k")
        contact_chart(ax, line.t, line.contact[:, 0], lane=(-0.38, 0.36), color=line.color)
        ax.set_title(f"foot contacts: reference (black, upper bar), {line.label} env {line.env} "
                     f"({line.color.removeprefix('tab:')})", fontsize=9)
    contact_axes[-1].set_xlabel("t [s]")
    # each line ends with its env's first episode: the time axis spans the longest
    drawn = [line.t for line in lines if len(line.t)]
    if drawn:
        for a in time_axes:
            a.set_xlim(min(t[0] for t in drawn), max(t[-1] for t in drawn))
    fig.tight_layout()
    if path is not None:
        path = Path(path)
        try:
            with atomic_path(path) as tmp:
                fig.savefig(tmp, dpi=110, format=path.suffix.lstrip(".") or "png")
        finally:
            plt.close(fig)
    return fig
