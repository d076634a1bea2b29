"""Random sequences for training (report section III-A): primitives drawn from configurable ranges.

The same seed gives the same sequences. A draw whose primitives cannot be built (out of reach, a
trot too short for its ramps, a gap too wide for the jump), or with a gap its jump's rear feet would
land in (`gaps_clear_every_foot`), or whose terrain needs more blocks than the scene has boxes
(`max_terrain_blocks`), is redrawn, at most `max_retries` times per sequence; transitions
are checked later, when the library solves them all in one batch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from locojump.assets.go2 import NUM_TERRAIN_BOXES
from locojump.reference.sequence import DURATION_MAX, SequenceError, parse_sequence


@dataclass  # not frozen: task configs set its fields one by one, legged_gym style
class SamplerConfig:
    n_primitives: tuple[int, int] = (2, 5)          # inclusive range
    type_weights: tuple[float, float, float] = (0.15, 0.45, 0.40)   # stand, trot, jump
    start_speed: tuple[float, float] = (0.0, 0.0)
    stand_duration: tuple[float, float] = (0.3, 1.0)
    trot_duration: tuple[float, float] = (1.5, 3.0)
    trot_speed: tuple[float, float] = (0.3, 1.2)
    jump_distance: tuple[float, float] = (0.3, 0.6)
    jump_height: tuple[float, float] = (0.0, 0.10)
    p_height: float = 0.3     # chance that a jump is a step
    jump_gap: tuple[float, float] = (0.05, 0.15)   # clearable by the longer jumps of jump_distance
    p_gap: float = 0.2        # chance that a (non-step) jump crosses a gap
    # redraw a gap that the rear feet would land in (the jump too short for the body to cross it)
    gaps_clear_every_foot: bool = True
    repeat: tuple[int, int] = (1, 3)
    # a stand of this duration before the first primitive and after the last, as every example has: an
    # episode ends with its reference, so without it few training episodes end on a landing into a stand.
    # A GPU fine-tune with (0.3, 1.0) tracked continuous jumping -11 to +5 % against the controller alone,
    # +20 to +27 % without (README, session 23). (0, 0): none, and the draws are those of before
    rest_duration: tuple[float, float] = (0.0, 0.0)
    max_retries: int = 50
    # redraw a sequence whose terrain needs more blocks than the simulated scene has boxes (each step or gap
    # starts a new block): with repeat up to 5 a draw can need 9 or more
    max_terrain_blocks: int = NUM_TERRAIN_BOXES

    def __post_init__(self) -> None:
        for name in ("n_primitives", "start_speed", "stand_duration", "trot_duration", "trot_speed",
                     "jump_distance", "jump_height", "jump_gap", "repeat"):
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise ValueError(f"SamplerConfig.{name} needs lo <= hi, got {(lo, hi)}")
        if self.n_primitives[0] < 1 or self.repeat[0] < 1 or self.max_retries < 1 or self.max_terrain_blocks < 1:
            raise ValueError("SamplerConfig needs n_primitives >= 1, repeat >= 1, max_retries >= 1 and "
                             "max_terrain_blocks >= 1")
        if tuple(self.rest_duration) != (0.0, 0.0) and not 0.0 < self.rest_duration[0] <= self.rest_duration[1] \
                <= DURATION_MAX:
            raise ValueError(f"SamplerConfig.rest_duration must be (0, 0) (no rest stands) or a range within "
                             f"(0, {DURATION_MAX:g}] s, got {self.rest_duration}")
        if min(self.type_weights) < 0 or sum(self.type_weights) <= 0:
            raise ValueError(f"SamplerConfig.type_weights must be >= 0, not all 0, got {self.type_weights}")


def _u(rng: np.random.Generator, r: tuple[float, float]) -> float:
    return float(round(rng.uniform(r[0], r[1]), 4))


def draw_sequence(rng: np.random.Generator, cfg: SamplerConfig) -> dict:
    """One sequence as a YAML-shaped mapping (no feasibility check)."""
    n = int(rng.integers(cfg.n_primitives[0], cfg.n_primitives[1] + 1))
    w = np.asarray(cfg.type_weights, dtype=float)
    types = rng.choice(["stand", "trot", "jump"], size=n, p=w / w.sum())
    prims = []
    for t in types:
        if t == "stand":
            prims.append({"type": "stand", "duration": _u(rng, cfg.stand_duration)})
        elif t == "trot":
            prims.append({"type": "trot", "duration": _u(rng, cfg.trot_duration),
                          "speed": _u(rng, cfg.trot_speed)})
        else:
            j = {"type": "jump", "distance": _u(rng, cfg.jump_distance)}
            u = rng.uniform()
            if u < cfg.p_height:
                j["height"] = _u(rng, cfg.jump_height)
            elif u < cfg.p_height + cfg.p_gap:
                j["gap"] = _u(rng, cfg.jump_gap)
            j["repeat"] = int(rng.integers(cfg.repeat[0], cfg.repeat[1] + 1))
            prims.append(j)
    if cfg.rest_duration[1] > 0.0:   # drawn last, so that the primitives match those drawn without rests
        prims = [{"type": "stand", "duration": _u(rng, cfg.rest_duration)}, *prims,
                 {"type": "stand", "duration": _u(rng, cfg.rest_duration)}]
    return {"start": {"speed": _u(rng, cfg.start_speed)}, "primitives": prims}


def sample_sequences(n: int, seed: int, cfg: SamplerConfig | None = None, ref_cfg=None) -> list[dict]:
    """n feasible sequences (their primitives build under `ref_cfg`), deterministic in `seed`."""
    from locojump.reference.builder import ReferenceConfig, checked_plan, jump_targets

    cfg = cfg or SamplerConfig()
    ref_cfg = ref_cfg or ReferenceConfig()
    rng = np.random.default_rng(seed)
    out = []
    for k in range(n):
        for _ in range(cfg.max_retries):
            seq = draw_sequence(rng, cfg)
            try:
                plan = checked_plan(parse_sequence(seq), ref_cfg)
            except SequenceError:
                continue
            if len(plan.terrain.blocks) > cfg.max_terrain_blocks:
                continue
            jumps = jump_targets(plan)
            if cfg.gaps_clear_every_foot and any(j["gap"] > 0.0 and not j["rear_feet_clear"] for j in jumps):
                continue
            out.append(seq)
            break
        else:
            raise ValueError(f"sequence {k}: no feasible draw in {cfg.max_retries} tries; widen the ranges "
                             "of SamplerConfig (or raise max_terrain_blocks, up to the scene's boxes) or relax "
                             "the planning model")
    return out
