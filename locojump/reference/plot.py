"""A figure in the manner of the report's Figs. 5-7: x-z COM path over the terrain, velocities over
time, and the contact schedule as per-leg bars (FL on top, as in every LocoJump figure)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from locojump.plot_style import PLANNED_STYLE, contact_chart, fit_limits
from locojump.reference.builder import Reference

_COLORS = {"stand": "tab:gray", "trot": "tab:blue", "jump": "tab:red", "transition": "tab:green"}


def reference_title(ref: Reference) -> str:
    """Duration, distance and the jumps of the reference."""
    jumps = [s["target"] for s in ref.segments if s["type"] == "jump"]
    text = f"reference: {ref.t[-1]:.2f} s, {ref.pos[-1, 0] - ref.pos[0, 0]:.2f} m, {len(jumps)} jump(s)"
    if jumps:
        text += " (" + ", ".join(f"{j.get('distance', 0):.2f} m" + (f" over a {j['gap']:.2f} m gap" if j.get("gap")
                                                                    else "") for j in jumps) + ")"
    return text


def plot_reference(ref: Reference, path: str | Path | None = None):
    """Draw the reference; save to `path` (PNG) when given. Returns the matplotlib figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), gridspec_kw={"height_ratios": [2, 1.4, 1]})
    ax = axes[0]
    xlim = fit_limits(ref.pos[:, 0])
    blocks = np.asarray(ref.terrain.blocks, dtype=float).reshape(-1, 3)
    visible = blocks[(blocks[:, 1] > xlim[0]) & (blocks[:, 0] < xlim[1])]
    zlo, zhi = fit_limits(ref.pos[:, 2], visible[:, 2], margin=0.1)
    for x0, x1, h in visible:
        ax.fill_between([x0, x1], [h, h], [zlo - 1.0] * 2, color="0.85", edgecolor="0.5")
    for i, s in enumerate(ref.segments):
        sel = ref.segment == i
        ax.plot(ref.pos[sel, 0], ref.pos[sel, 2], color=_COLORS.get(s["type"], "k"), lw=1.8)
    for typ, c in _COLORS.items():
        ax.plot([], [], color=c, label=typ)
    targets = np.array([s["target"]["p_d"] for s in ref.segments if s["type"] == "jump"]).reshape(-1, 3)
    if len(targets):
        ax.plot(targets[:, 0], targets[:, 2], **PLANNED_STYLE, label="planned touchdown")
    ax.set_xlim(*xlim), ax.set_ylim(zlo, zhi)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("COM z [m]")
    ax.set_title(reference_title(ref), fontsize=10)
    ax.legend(loc="upper left", ncol=5, fontsize=8)

    ax = axes[1]
    ax.plot(ref.t, ref.vel[:, 0], label="v_x")
    ax.plot(ref.t, ref.vel[:, 2], label="v_z")
    for s in ref.segments:
        ax.axvline(s["t_start"], color="0.8", lw=0.6)
    ax.set_ylabel("velocity [m/s]")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[2]
    contact_chart(ax, ref.t, ref.contact)
    ax.set_xlabel("t [s]")
    ax.set_title("contact schedule", fontsize=9)
    for a in axes[1:]:
        a.set_xlim(ref.t[0], ref.t[-1])
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
