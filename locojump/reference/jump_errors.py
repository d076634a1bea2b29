"""Errors of a jump in the file's terms: which jump, what refused it, and the values of each of its fields
with which it would be built there.

The ranges come from the planner itself (what-if plans with one field changed, bisected to 1 mm), so the
message and the check cannot disagree; they take dozens of plans, so a :class:`JumpRangeError` works them
out only when its message is first read.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from locojump.reference.config import ReferenceConfig
from locojump.reference.junction import TransitionRequest, solve_requests
from locojump.reference.planner import REASONS, Plan, plan_pieces
from locojump.reference.sequence import DROP_MAX, PrimitiveSpec, SequenceError, SequenceSpec


def file_prefix(spec: SequenceSpec) -> str:
    """'path: ' for a sequence read from a file, else ''."""
    return f"{spec.source}: " if spec.source and spec.source != "<sequence>" else ""


class JumpRangeError(SequenceError):
    """A jump out of reach. Its message names the jump, what refused it, and the values of each of its
    fields (the others as given) with which it would be built there.

    The ranges take dozens of what-if plans, so they are worked out when the message is first read:
    the sampler redraws on every SequenceError and never reads one."""

    def __init__(self, sequence: SequenceSpec, spec: PrimitiveSpec, reason: str, dt: float,
                 cfg: ReferenceConfig, why: str | None = None) -> None:
        why = why or REASONS[reason]
        super().__init__(f"{spec.where()}: this jump is out of reach: {why}")
        self.entry, self.reason = spec.index, reason
        self.prefix = ""   # 'sequence k: ' when one of several sequences without a file
        self._inputs = (sequence, spec, reason, dt, cfg, why)
        self._message: str | None = None

    def __str__(self) -> str:
        if self._message is None:
            try:
                with np.errstate(all="ignore"):
                    self._message = _explain_jump(*self._inputs)
            except Exception:  # working out the ranges must never hide the error itself
                self._message = super().__str__()
        return self.prefix + self._message


# What-if grids for each jump field (the file's units, m): fine where jumps live, coarse beyond, down
# to the file's own limit for drops.
_GRIDS = {
    "distance": np.concatenate([[1e-3], np.arange(1, 61) * 0.05]),
    "height": np.unique(np.concatenate([[-DROP_MAX, -50.0, -20.0, -10.0, -5.0, -3.0, -2.0],
                                        np.round(np.arange(-50, 21) * 0.03, 6), [0.0]])),
    "gap": np.arange(0, 61) * 0.05,
}


class _WhatIf:
    """Would the sequence build with some fields of entry `index` changed? Everything before it is planned
    again (its entry speed shapes the trot before it). `plan_ok`: it plans up to and including the entry;
    `build_ok`: that, plus the entry after it, with their transitions solved (the landing of a jump may
    have no transition: a deep drop lands too hard). Results and transition solves are cached."""

    def __init__(self, seq: SequenceSpec, index: int, dt: float, cfg: ReferenceConfig) -> None:
        self.seq, self.index, self.dt, self.cfg = seq, index, dt, cfg
        self.orig = seq.primitives[index]
        self.tcfg = cfg.transition_config()
        # build_ok lands into the next entry; without_next() lands to standing still instead, for when the
        # next entry fails on its own (a jump out of reach) and would hide what this one's landing allows
        self.with_next = index + 1 < len(seq.primitives)
        self._cache: dict[tuple, bool] = {}
        self._solved: dict[tuple, bool] = {}

    def without_next(self) -> bool:
        """Land to standing still from now on; False when it already did."""
        was, self.with_next = self.with_next, False
        return was

    def _trial(self, values: dict[str, float], upto: int) -> SequenceSpec:
        trial = replace(self.orig, params={**self.orig.params, **{k: float(v) for k, v in values.items()}})
        prims = self.seq.primitives
        return SequenceSpec(prims[:self.index] + (trial,) + prims[self.index + 1:upto], self.seq.start_speed,
                            self.seq.source)

    def _check(self, values: dict[str, float], full: bool) -> bool:
        full_next = full and self.with_next
        key = (full, full_next, *sorted(values.items()))
        if key not in self._cache:
            try:
                plan = plan_pieces(self._trial(values, self.index + 1 + full_next), self.dt, self.cfg)
                self._cache[key] = not full or all(self._solves(p.request) for p in plan.pieces
                                                   if p.request is not None)
            except Exception:  # a value that breaks anything is not one to suggest
                self._cache[key] = False
        return self._cache[key]

    def _solves(self, req: TransitionRequest) -> bool:
        s0, s_d = req.local()
        key = (*np.round(s0, 9), *np.round(s_d, 9))
        if key not in self._solved:
            try:
                solve_requests([req], self.tcfg, batched=False)
                self._solved[key] = True
            except ValueError:
                self._solved[key] = False
        return self._solved[key]

    def plan_ok(self, **values: float) -> bool:
        return self._check(values, full=False)

    def build_ok(self, **values: float) -> bool:
        return self._check(values, full=True)


def _bisect(ok: Callable[[float], bool], good: float, bad: float, steps: int) -> float:
    """The boundary between a value that is ok and one that is not, on the ok side."""
    for _ in range(steps):
        mid = 0.5 * (good + bad)
        good, bad = (mid, bad) if ok(mid) else (good, mid)
    return good


def _allowed_set(w: _WhatIf, name: str, fixed: dict[str, float],
                 strict: bool = False) -> list[tuple[float, float, bool, bool]]:
    """The values of field `name` (the others fixed) with which the entry builds: [(lo, hi, lo at the grid's
    start, hi at its end)]. The grid and 14 bisection steps at each boundary find where it plans; then each
    end is checked with its transitions solved (a few solves, where a full grid would take hundreds) and
    moved inwards to 1 mm where they fail, from a point inside that builds. `strict` (the entry failed for
    its transitions, not its plan): a range with no point that builds is dropped, and the given value is
    cut out of the one it lies in."""
    grid = _GRIDS[name]
    good = [w.plan_ok(**fixed, **{name: float(x)}) for x in grid]

    def plan_ok(x: float) -> bool:
        return w.plan_ok(**fixed, **{name: x})

    def build_ok(x: float) -> bool:
        return w.build_ok(**fixed, **{name: x})

    def steps(a: float, b: float) -> int:   # bisection steps to 1 mm
        return max(1, math.ceil(math.log2(max(abs(b - a), 1e-3) / 1e-3)))

    runs, i = [], 0   # runs of grid points that plan: [first, last]
    while i < len(grid):
        if good[i]:
            j = i
            while j + 1 < len(grid) and good[j + 1]:
                j += 1
            runs.append((i, j))
            i = j
        i += 1
    given = w.orig.params.get(name, 0.0)
    out = []
    for i, j in runs:
        lo = float(grid[i]) if i == 0 else _bisect(plan_ok, float(grid[i]), float(grid[i - 1]), 14)
        hi = float(grid[j]) if j == len(grid) - 1 else _bisect(plan_ok, float(grid[j]), float(grid[j + 1]), 14)
        lo_end, hi_end = i == 0, j == len(grid) - 1
        inside = sorted((float(x) for x in grid[i:j + 1]), key=lambda x: (x != 0.0, abs(x - given)))[:3]
        ref = next((x for x in inside if build_ok(x)), None)
        if ref is None and w.without_next():
            ref = next((x for x in inside if build_ok(x)), None)
        if ref is None:
            if not strict:
                out.append((lo, hi, lo_end, hi_end))
            continue
        if strict and lo <= given <= hi:   # it failed: the side of the range it lies on ends before it
            if given < ref:
                lo, lo_end = _bisect(build_ok, ref, given, steps(ref, given)), False
            else:
                hi, hi_end = _bisect(build_ok, ref, given, steps(ref, given)), False
        if not build_ok(lo):
            lo, lo_end = _bisect(build_ok, ref, lo, steps(ref, lo)), False
        if not build_ok(hi):
            hi, hi_end = _bisect(build_ok, ref, hi, steps(ref, hi)), False
        out.append((lo, hi, lo_end, hi_end))
    return out


def _describe(name: str, sets: list[tuple[float, float, bool, bool]]) -> str:
    """'distance must be in (0, 1.118] m', 'height must be 0', 'no gap works' (bounds rounded inwards)."""
    if not sets:
        return f"no {name} works"
    texts = []
    for lo, hi, lo_end, hi_end in sets:
        lo_r = lo if lo_end else math.ceil(lo * 1000 - 1e-6) / 1000
        hi_r = hi if hi_end else math.floor(hi * 1000 + 1e-6) / 1000
        if lo_r >= hi_r:
            texts.append(f"{round(0.5 * (lo + hi), 3) + 0.0:g}")
        elif hi_end and name in ("distance", "gap"):
            texts.append(f">= {lo_r:g} (tried up to {hi_r:g})")
        elif lo_end and name == "distance":
            texts.append(f"in (0, {hi_r:g}]")
        else:
            texts.append(f"in [{lo_r:g}, {hi_r:g}]")
    if texts == ["0"] and name in ("height", "gap"):
        return f"{name} must be 0 (no {'step' if name == 'height' else 'gap'} fits)"
    return f"{name} must be " + " or ".join(texts) + " m"


def _highest_step(w: _WhatIf, height: float) -> tuple[float, float] | None:
    """(height, distance) of the highest step up to `height` that some distance plans here, or None."""
    best = None
    for d in np.arange(1, 21) * 0.1:
        if not w.plan_ok(distance=float(d), height=0.0):
            continue
        top = _bisect(lambda h, d=float(d): w.plan_ok(distance=d, height=h), 0.0, min(height, 1.0), 12)
        if top > 1e-3 and (best is None or top > best[0]):
            best = (top, float(d))
    return best


def _jump_context(seq: SequenceSpec, ps: PrimitiveSpec, cfg: ReferenceConfig) -> str:
    """Where the jump starts, in the file's terms: 'as the first primitive', 'after primitives[2] (trot...)'."""
    if ps.repetition and ps.repetition[0] > 1:
        text, after_jump = f"after its repetition {ps.repetition[0] - 1}", True
    elif ps.index == 0:
        speed = f" (start.speed {seq.start_speed:g} m/s)" if seq.start_speed else ""
        return f"as the first primitive{speed}"
    else:
        prev = seq.primitives[ps.index - 1]
        text, after_jump = f"after {prev.where(file=False)}", prev.type == "jump"
    if after_jump and not cfg.optimize_transitions:
        text += ", from its raw landing"
    return text


def _explain_jump(seq: SequenceSpec, ps: PrimitiveSpec, reason: str, dt: float, cfg: ReferenceConfig,
                  why: str) -> str:
    p = ps.params
    order = {"height": ["height", "distance", "gap"], "gap": ["gap", "distance", "height"],
             "transition": ["height", "distance", "gap"]}.get(reason, ["distance", "height", "gap"])
    fields = [f for f in order if f == "distance" or f in p]
    given = ", ".join(f"{f} {p[f]:g} m" for f in ("distance", "height", "gap") if f in p)
    w = _WhatIf(seq, ps.index, dt, cfg)
    parts = []
    for f in fields:
        fixed = {k: p[k] for k in fields if k != f}
        text = _describe(f, _allowed_set(w, f, fixed, strict=reason == "transition"))
        if f == "distance" and text.startswith("no ") and p.get("height", 0.0) > 0.0:
            best = _highest_step(w, p["height"])
            text = f"no distance reaches a {p['height']:g} m step" + (
                f" (the highest step from here is {math.floor(best[0] * 1000) / 1000:g} m, at distance "
                f"{best[1]:g} m)" if best else "")
        with_ = " and ".join(f"{k} {v:g} m" for k, v in fixed.items())
        parts.append(f"with {with_}, {text}" if with_ else text)
    return (f"{ps.where()}: a jump of {given} is out of reach {_jump_context(seq, ps, cfg)}: {why}; "
            + "; ".join(parts))


def transition_error(plan: Plan, j: int, dt: float, cfg: ReferenceConfig, label: str) -> SequenceError:
    """The error of the transition that is piece j of plan, named by the entries it joins; after a jump,
    with the ranges of that jump's fields whose landing has a transition (a JumpRangeError)."""
    seq, req, tcfg = plan.spec, plan.pieces[j].request, cfg.transition_config()
    entry = plan.pieces[j].entry
    dst = (f"into {seq.primitives[entry].where(file=False)} at {req.vel_d[0]:.2f} m/s" if entry >= 0
           else "to standing still at the end")
    limits = (f"keeps the COM within [{tcfg.z_min:.3f}, {tcfg.z_max:.3f}] m above the ground with the feet only "
              f"pushing, in {tcfg.t_f_min:g} to {tcfg.t_f_max:g} s")
    prev = plan.pieces[j - 1] if j > 0 else None
    if prev is not None and prev.segment is not None and prev.segment.type == "jump":
        why = (f"no transition from its landing ({req.vel0[0]:.2f} m/s forward, {-req.vel0[2]:.2f} m/s down) "
               f"{dst} {limits}")
        err = JumpRangeError(seq, seq.primitives[prev.entry], "transition", dt, cfg, why)
        err.prefix = label
        return err
    src = (f"{seq.primitives[prev.entry].where()}: from its end" if prev is not None and prev.entry >= 0
           else f"{file_prefix(seq)}start.speed = {seq.start_speed:g} m/s")
    return SequenceError(f"{label}{src}, no transition {dst} {limits}")
