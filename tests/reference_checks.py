"""Reading a built reference the way the tests check it: its junctions from the exact motions, and its
terrain's height and gaps along x (the package itself only hands the terrain blocks to the env)."""

from __future__ import annotations

import numpy as np

from locojump.reference.builder import Reference
from locojump.reference.terrain import Terrain


def junction_errors(ref: Reference) -> np.ndarray:
    """[n_junctions, 2]: max |p jump| and max |v jump| across each junction, from the exact motions."""
    out = []
    for a, b in zip(ref.pieces[:-1], ref.pieces[1:], strict=True):
        pa, va = a.end_state
        pb, vb = b.state_at(0.0)
        out.append([np.abs(pa - pb).max(), np.abs(va - vb).max()])
    return np.array(out).reshape(-1, 2)


def height_at(terrain: Terrain, x: np.ndarray | float) -> np.ndarray:
    """Ground top height under x; NaN over a gap or off the ends."""
    x = np.atleast_1d(np.asarray(x, dtype=float))
    out = np.full(x.shape, np.nan)
    for x0, x1, h in terrain.blocks:
        out[(x >= x0) & (x <= x1)] = h
    return out


def gaps(terrain: Terrain) -> list[tuple[float, float]]:
    """(x_start, x_end) of every interval between consecutive blocks."""
    b = terrain.blocks
    return [(float(b[i, 1]), float(b[i + 1, 0])) for i in range(len(b) - 1) if b[i + 1, 0] > b[i, 1] + 1e-12]
