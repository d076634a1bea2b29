"""A figure in the manner of the report's Figs. 5-7: x-z COM path over the terrain, velocities over
time, and the contact schedule as per-leg bars."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from locojump import LEG_NAMES
from locojump.reference.builder import Reference

_COLORS = {"stand": "tab:gray", "trot": "tab:blue", "jump": "tab:red", "transition": "tab:green"}


def plot_reference(ref: Reference, path: str | Path | None = None):
    """Draw the reference; save to `path` (PNG) when given. Returns the matplotlib figure."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(3, 1, figsize=(10, 9), gridspec_kw={"height_ratios": [2, 1.4, 1]})
    ax = axes[0]
    for x0, x1, h in ref.terrain.blocks:
        ax.fill_between([x0, x1], [h, h], [min(ref.terrain.blocks[:, 2].min(), 0.0) - 0.1] * 2,
                        color="0.85", edgecolor="0.5")
    for i, s in enumerate(ref.segments):
        sel = ref.segment == i
        ax.plot(ref.pos[sel, 0], ref.pos[sel, 2], color=_COLORS.get(s["type"], "k"), lw=1.8)
    for typ, c in _COLORS.items():
        ax.plot([], [], color=c, label=typ)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("COM z [m]")
    ax.set_title("COM path (sagittal plane) over the terrain")
    ax.legend(loc="upper left", ncol=4, fontsize=8)

    ax = axes[1]
    ax.plot(ref.t, ref.vel[:, 0], label="v_x")
    ax.plot(ref.t, ref.vel[:, 2], label="v_z")
    for s in ref.segments:
        ax.axvline(s["t_start"], color="0.8", lw=0.6)
    ax.set_ylabel("velocity [m/s]")
    ax.legend(loc="upper right", fontsize=8)

    ax = axes[2]
    for leg in range(4):
        on = ref.contact[:, leg].astype(int)
        edges = np.flatnonzero(np.diff(np.concatenate([[0], on, [0]])))
        spans = [(ref.t[a], (ref.t[min(b, len(ref.t) - 1)] - ref.t[a]) or ref.dt) for a, b in
                 zip(edges[0::2], edges[1::2], strict=True)]
        ax.broken_barh(spans, (3 - leg - 0.4, 0.8), color="k")
    ax.set_yticks([3, 2, 1, 0], list(LEG_NAMES))
    ax.set_xlabel("t [s]")
    ax.set_title("contact schedule", fontsize=9)
    for a in axes[1:]:
        a.set_xlim(ref.t[0], ref.t[-1])
    fig.tight_layout()
    if path is not None:
        fig.savefig(path, dpi=110)
        plt.close(fig)
    return fig
