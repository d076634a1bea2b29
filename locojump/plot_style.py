"""What every LocoJump figure shares: the leg order of contact charts (FL, FR, RL, RR from the top,
the order of LEG_NAMES), axis limits that fit the motion, and touchdowns found in contact logs."""

from __future__ import annotations

import numpy as np

from locojump import LEG_NAMES

PLANNED_STYLE = {"marker": "o", "ms": 9, "mfc": "none", "mec": "tab:green", "mew": 2.0, "ls": "none"}
ACTUAL_STYLE = {"marker": "x", "ms": 7, "color": "tab:red", "mew": 1.6, "ls": "none"}


def leg_row(leg: int) -> int:
    """Row of leg `leg` (index into LEG_NAMES) in a contact chart: FL on top, RR at the bottom."""
    return len(LEG_NAMES) - 1 - leg


def contact_spans(t: np.ndarray, on: np.ndarray) -> list[tuple[float, float]]:
    """(start, duration) of each run of True in `on` [T] sampled at times `t` [T]."""
    on = np.asarray(on, dtype=bool)
    if len(t) == 0:
        return []
    dt = float(t[1] - t[0]) if len(t) > 1 else 1.0
    edges = np.flatnonzero(np.diff(np.concatenate([[0], on.astype(int), [0]])))
    return [(float(t[a]), float((t[b - 1] - t[a]) + dt)) for a, b in zip(edges[0::2], edges[1::2], strict=True)]


def contact_chart(ax, t: np.ndarray, contact: np.ndarray, lane: tuple[float, float] = (-0.4, 0.8),
                  color: str = "k", label: str | None = None) -> None:
    """Bars of each leg's contact [T, 4] over time, one row per leg (leg_row); `lane` is (offset, height)
    within the row, so a reference and an actual chart can share the rows."""
    for leg in range(len(LEG_NAMES)):
        ax.broken_barh(contact_spans(t, contact[:, leg]), (leg_row(leg) + lane[0], lane[1]), color=color,
                       label=label if leg == 0 else None)
    ax.set_yticks([leg_row(i) for i in range(len(LEG_NAMES))], list(LEG_NAMES))
    ax.set_ylim(-0.6, len(LEG_NAMES) - 0.4)


def fit_limits(*arrays: np.ndarray, margin: float = 0.05, min_margin: float = 0.05) -> tuple[float, float]:
    """(low, high) around the finite values of `arrays`, widened by `margin` of their span (at least
    `min_margin`) on each side."""
    values = np.concatenate([np.asarray(a, dtype=float).ravel() for a in arrays])
    values = values[np.isfinite(values)]
    if values.size == 0:
        return 0.0, 1.0
    lo, hi = float(values.min()), float(values.max())
    pad = max(margin * (hi - lo), min_margin)
    return lo - pad, hi + pad


def flight_touchdowns(contact: np.ndarray, dt: float, min_flight: float = 0.05) -> np.ndarray:
    """Indices of the first step with a foot down after every flight (no foot down) of at least
    `min_flight` seconds, in contact [T, 4]; a trot's brief double-support gaps are not flights."""
    down = np.asarray(contact, dtype=bool).any(axis=-1)
    out, airborne = [], 0
    for i, d in enumerate(down):
        if d:
            if airborne * dt >= min_flight:
                out.append(i)
            airborne = 0
        else:
            airborne += 1
    return np.array(out, dtype=int)
