"""Turn a sequence into one continuous reference: primitives, automatic transitions, terrain.

Junction rule. Every primitive states the forward speed it must start with: stand 0, jump its entry
speed, trot any (it ramps from what it gets). A jump's entry speed is the one at which it needs no
forward stance acceleration (distance / (t_LO + t_FL)), capped at `jump_entry_speed_max`: above the
cap its stance accelerates forward at eq. (3)'s constant rate, within a share of friction. A trot ends
at the next primitive's entry speed (its own speed when the next takes any, or at the end). A jump ends
in flight, so after it an eq. (6) transition on all four feet takes the touchdown state to the next
start state (stance height over the new ground, v_z = 0, the next entry speed; at rest after the last
jump). A transition is also inserted where a stand or the initial speed does not match the next entry
speed, except before a jump: there a short trot ramp (`approach`) steps up to the entry speed, so the
jump's stance starts with the feet placed under the moving body (`approach_by_trot`). A jump after a
trot may re-step the diagonal pair the trot left behind (`jump_restep_time`), and the trot (or approach)
into a jump crouches at its end when the pair planted at the jump's start could not otherwise reach the
lift-off height over the stance travel (`jump_crouch_max`, `PlanningModel.reach_height`). With
`optimize_transitions=False` nothing is inserted after a landing (report Fig. 5): the next primitive
restarts from the touchdown position and forward speed (a stand from rest), and the landing's vertical
velocity is simply dropped, which is the discontinuity the optimised transition removes.

Terrain. Around every jump lies a span no foot needs: from the front feet in the jump's stance to the
rear feet at touchdown, each at its nominal stance offset plus the lead of the Raibert step at that
speed (`ReferenceConfig.foot_lead_time`), with `edge_margin` to spare at both ends and `touchdown_margin`
more before the rear feet's touchdown (the Go2 lands short of the SRB plan). A jump's `height` raises
(or lowers) the ground for good, with the edge midway in that span (which must not be empty). A
`gap` is centred in the span when it fits (every foot clears it); otherwise it keeps the sequence
schema's meaning, a gap under the flight from the front edge of the front feet at take-off to before
the touchdown COM, and the jump's target says `rear_feet_clear: False`. The ground after a gap is at
the jump's new height.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TypedDict

import numpy as np

from locojump.reference.config import ReferenceConfig
from locojump.reference.jump_errors import JumpRangeError, file_prefix, transition_error
from locojump.reference.junction import solve_requests, transition_segment
from locojump.reference.planner import JumpProblem, Plan, first_lift_off_clock, plan_pieces
from locojump.reference.segment import CONTROL_DT, JumpTarget, Segment, SegmentTarget
from locojump.reference.sequence import SequenceError, SequenceSpec, as_spec
from locojump.reference.terrain import Terrain
from locojump.reference.trot import trot_contacts

__all__ = ["JumpRangeError", "Reference", "ReferenceConfig", "SegmentInfo", "build_reference", "build_references",
           "check_sequence", "checked_plan", "jump_targets"]


class SegmentInfo(TypedDict):
    """One entry of :attr:`Reference.segments` (also saved, as JSON, with the reference)."""

    type: str
    """'stand', 'trot', 'approach', 'jump' or 'transition'."""
    t_start: float
    t_end: float
    target: SegmentTarget
    entry: int
    """Index of the file entry it belongs to (a transition: the one it leads into; -1 at the end)."""


@dataclass
class Reference:
    """A sampled reference on the uniform grid t = k dt (world frame, legs FL FR RL RR)."""

    dt: float
    t: np.ndarray        # [T]
    pos: np.ndarray      # [T, 3]
    vel: np.ndarray      # [T, 3]
    acc: np.ndarray      # [T, 3] COM acceleration, gravity included (free fall: -g)
    rpy: np.ndarray      # [T, 3] upright: zeros
    omega: np.ndarray    # [T, 3] zeros
    contact: np.ndarray  # [T, 4] bool
    segment: np.ndarray  # [T] int, index into `segments`
    segments: list[SegmentInfo]
    terrain: Terrain
    pieces: list[Segment] = field(repr=False, default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of the npz file (segments as a JSON string, terrain blocks [n,3])."""
        return {"t": self.t, "pos": self.pos, "vel": self.vel, "acc": self.acc, "rpy": self.rpy,
                "omega": self.omega, "contact": self.contact, "segment": self.segment,
                "dt": np.array(self.dt), "terrain": self.terrain.blocks,
                "segments": np.array(json.dumps(self.segments))}


# At most this many samples in one reference (an hour at 2 ms, some 300 MB of arrays): the file bounds
# each duration and repeat count, but not how many primitives there are, nor dt.
MAX_SAMPLES = 2_000_000


def _check_dt(dt: float) -> None:
    try:
        ok = math.isfinite(float(dt)) and float(dt) > 0.0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise SequenceError(f"dt must be a positive, finite number of seconds, got {dt!r}")


def _plan(spec: SequenceSpec, dt: float, cfg: ReferenceConfig) -> Plan:
    """Plan every primitive (transitions only requested); a jump out of reach raises JumpRangeError."""
    _check_dt(dt)
    if spec.start_speed > cfg.trot_speed_max:
        raise SequenceError(f"{file_prefix(spec)}start.speed = {spec.start_speed:g} m/s is above the fastest "
                            f"trot; it must be in [0, {cfg.trot_speed_max:g}] m/s (ReferenceConfig.trot_speed_max)")
    # the stands and trots alone: planning samples every piece at dt, so refuse before allocating
    timed = sum(ps.params.get("duration", 0.0) for ps in spec.primitives)
    if timed / dt > MAX_SAMPLES:
        raise SequenceError(f"{file_prefix(spec)}the stands and trots alone last {timed:g} s: "
                            f"{timed / dt:.3g} samples at dt = {dt:g} s, more than {MAX_SAMPLES}; "
                            "shorten the sequence or raise dt")
    fallback = cfg.reach_margin_fallback
    if fallback is not None and (fallback != cfg.reach_margin or cfg.chain_crouch) and cfg.jump_crouch_max:
        # ReferenceConfig.reach_margin_fallback: what builds is what builds with the fallback margin and no
        # chained crouch (its JumpRangeError otherwise); the deeper crouches are used wherever they build too
        old = _plan(spec, dt, replace(cfg, reach_margin=fallback, reach_margin_fallback=None, chain_crouch=False))
        try:
            return plan_pieces(spec, dt, cfg)
        except JumpProblem:
            return old
    try:
        return plan_pieces(spec, dt, cfg)
    except JumpProblem as e:
        raise JumpRangeError(spec, e.spec, e.reason, dt, cfg) from None


def _solve(plans: list[Plan], dt: float, cfg: ReferenceConfig, batched: bool) -> list:
    """Every plan's transitions, in order; a SequenceError names the first that has no solution."""
    owners = [(k, j) for k, plan in enumerate(plans) for j, p in enumerate(plan.pieces) if p.request is not None]
    requests = [plans[k].pieces[j].request for k, j in owners]
    tcfg = cfg.transition_config()

    def fail(k: int, j: int) -> SequenceError:
        label = f"sequence {k}: " if len(plans) > 1 and not file_prefix(plans[k].spec) else ""
        return transition_error(plans[k], j, dt, cfg, label)

    if not batched:   # one at a time, as solve_requests would: the first that fails is the one to name
        out = []
        for (k, j), req in zip(owners, requests, strict=True):
            try:
                out += solve_requests([req], tcfg, batched=False)
            except ValueError as e:
                raise fail(k, j) from e
        return out
    try:
        return solve_requests(requests, tcfg, batched=True)
    except ValueError as e:
        for (k, j), req in zip(owners, requests, strict=True):   # which one: solve each alone
            try:
                solve_requests([req], tcfg, batched=True)
            except ValueError:
                raise fail(k, j) from e
        raise SequenceError(f"the transitions could not be solved together: {e}") from e




def _assemble(plan: Plan, solutions: list, dt: float, cfg: ReferenceConfig) -> Reference:
    segs: list[Segment] = []
    meta: list[SegmentInfo] = []
    it = iter(solutions)
    for piece in plan.pieces:
        seg = piece.segment if piece.segment is not None else transition_segment(piece.request, next(it), dt)
        segs.append(seg)
    starts = np.concatenate([[0.0], np.cumsum([s.duration for s in segs])])
    total = float(starts[-1])
    n = int(np.floor(total / dt + 1e-9)) + 1
    t = dt * np.arange(n)
    idx = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(segs) - 1)
    pos, vel, acc = (np.zeros((n, 3)) for _ in range(3))
    contact = np.zeros((n, 4), dtype=bool)
    for i, (seg, piece) in enumerate(zip(segs, plan.pieces, strict=True)):
        sel = idx == i
        if sel.any():
            local = np.clip(t[sel] - starts[i], 0.0, seg.duration)
            p, v, a, c = seg.evaluate(local)
            if piece.gait_clock_end is not None:
                c = _lead_in_contacts(c, local, seg.duration, piece.gait_clock_end, cfg)
            if piece.restep_legs is not None and piece.restep_then is not None:
                c = _chain_double_restep_contacts(c, local, seg.duration, piece.restep_legs, piece.restep_then, cfg)
            elif piece.restep_legs is not None:
                c = _chain_restep_contacts(c, local, seg.duration, piece.restep_legs, cfg)
            pos[sel], vel[sel], acc[sel], contact[sel] = p, v, a, c
        meta.append({"type": seg.type, "t_start": float(starts[i]), "t_end": float(starts[i + 1]),
                     "target": _jsonable(seg.target), "entry": piece.entry})
    return Reference(dt=dt, t=t, pos=pos, vel=vel, acc=acc, rpy=np.zeros((n, 3)), omega=np.zeros((n, 3)),
                     contact=contact, segment=idx.astype(np.int64), segments=meta, terrain=plan.terrain,
                     pieces=segs)


def _lead_in_contacts(contact: np.ndarray, local_t: np.ndarray, duration: float, clock_end: float,
                      cfg: ReferenceConfig) -> np.ndarray:
    """Contacts of a landing transition whose tail already follows the next trot's gait clock.

    The clock runs backwards from `clock_end` at the transition's end; before `landing_settle` after
    touchdown (or before the lead-in) all four feet stay down, so a transition shorter than the lead-in
    gets a shorter first swing rather than an early lift-off."""
    clock = clock_end + (local_t - duration)
    gait = trot_contacts(clock, cfg.trot)
    started = (local_t >= cfg.landing_settle) & (clock >= first_lift_off_clock(cfg.trot))
    return np.where(started[:, None], gait, contact)


def _chain_restep_contacts(contact: np.ndarray, local_t: np.ndarray, duration: float, legs: np.ndarray,
                           cfg: ReferenceConfig) -> np.ndarray:
    """Contacts of a landing transition into a chained jump: `legs` swing from `landing_settle` after
    touchdown for at most `chain_restep_swing`, landing `chain_restep_margin` before the jump (no swing
    when less than `chain_restep_min` is left for it: a stride that short would not move the foot)."""
    start = cfg.landing_settle
    end = min(start + float(cfg.chain_restep_swing or 0.0), duration - cfg.chain_restep_margin)
    if end - start < cfg.chain_restep_min:
        return contact
    swinging = ((local_t >= start) & (local_t < end))[:, None] & np.asarray(legs, dtype=bool)
    return contact & ~swinging


def _chain_double_restep_contacts(contact: np.ndarray, local_t: np.ndarray, duration: float, first: np.ndarray,
                                  then: np.ndarray, cfg: ReferenceConfig) -> np.ndarray:
    """Contacts of a landing transition in which both diagonal pairs re-step (ReferenceConfig.chain_restep_both):
    from `landing_settle` after touchdown to `chain_restep_margin` before the jump, `first` swings through the
    first half and `then` through the second (no swing when a half is shorter than `chain_restep_min`)."""
    start, end = cfg.landing_settle, duration - cfg.chain_restep_margin
    mid = 0.5 * (start + end)
    if mid - start < cfg.chain_restep_min:
        return contact
    swinging = (((local_t >= start) & (local_t < mid))[:, None] & np.asarray(first, dtype=bool)) | (
        ((local_t >= mid) & (local_t < end))[:, None] & np.asarray(then, dtype=bool))
    return contact & ~swinging


def _jsonable(d: SegmentTarget) -> SegmentTarget:
    out = {}
    for k, v in d.items():
        if isinstance(v, np.ndarray):
            v = v.tolist()
        elif isinstance(v, np.generic):
            v = v.item()
        out[k] = v
    return out


def build_reference(sequence: SequenceSpec | dict | str, dt: float = CONTROL_DT,
                    cfg: ReferenceConfig | None = None) -> Reference:
    """One reference from a sequence (spec, YAML mapping or file path); transitions by CasADi/Ipopt."""
    return build_references([sequence], dt, cfg, batched=False)[0]


def build_references(sequences: list, dt: float = CONTROL_DT, cfg: ReferenceConfig | None = None,
                     batched: bool = True) -> list[Reference]:
    """Many references; all their transitions go to one solver call (batched torch by default)."""
    cfg = cfg or ReferenceConfig()
    _check_dt(dt)
    plans = []
    for k, sequence in enumerate(sequences):
        try:
            plans.append(_plan(as_spec(sequence), dt, cfg))
        except SequenceError as e:
            named = isinstance(sequence, (str, Path)) or (isinstance(sequence, SequenceSpec)
                                                          and file_prefix(sequence))
            if len(sequences) == 1 or named:   # the message names the file already
                raise
            if isinstance(e, JumpRangeError):   # keep its message lazy
                e.prefix = f"sequence {k}: "
                raise
            raise SequenceError(f"sequence {k}: {e}") from e
    sols = _solve(plans, dt, cfg, batched)
    out, k = [], 0
    for plan in plans:
        n_req = sum(p.request is not None for p in plan.pieces)
        mine = sols[k:k + n_req]
        total = sum(p.segment.duration for p in plan.pieces if p.segment is not None) + sum(s.t_f for s in mine)
        if total / dt > MAX_SAMPLES:
            raise SequenceError(f"{file_prefix(plan.spec)}the reference would last {total:.1f} s: "
                                f"{total / dt:.3g} samples at dt = {dt:g} s, more than {MAX_SAMPLES}; "
                                "shorten the sequence or raise dt")
        out.append(_assemble(plan, mine, dt, cfg))
        k += n_req
    return out


def check_sequence(sequence: SequenceSpec | dict | str, cfg: ReferenceConfig | None = None,
                   dt: float = CONTROL_DT) -> list[JumpTarget]:
    """Raise SequenceError if a primitive of the sequence cannot be built (transitions not solved);
    otherwise return the `target` dict of each jump, in order (entry speed, touchdown, terrain flags)."""
    return jump_targets(checked_plan(sequence, cfg, dt))


def checked_plan(sequence: SequenceSpec | dict | str, cfg: ReferenceConfig | None = None,
                 dt: float = CONTROL_DT) -> Plan:
    """The plan `check_sequence` checks (its pieces, without solved transitions, and its terrain)."""
    return _plan(as_spec(sequence), dt, cfg or ReferenceConfig())


def jump_targets(plan: Plan) -> list[JumpTarget]:
    """The `target` dict of each jump of a plan, in order."""
    return [p.segment.target for p in plan.pieces if p.segment is not None and p.segment.type == "jump"]
