"""Pass 1 of the reference builder: every primitive of a sequence built in order, transitions only requested.

A :class:`_Planner` is the state of the body after the pieces planned so far (position, velocity, ground,
whether it stands settled, the trot still to be built); each primitive moves it on. The rules it applies
(junctions, approach trots, crouches, re-steps, terrain around jumps) are those of the builder's module
docstring; every knob is a :class:`~locojump.reference.config.ReferenceConfig` field with its reason.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass, replace

import numpy as np

from locojump.reference.config import ReferenceConfig
from locojump.reference.jump_plan import (
    feasible_jump,
    foot_lead,
    jump_crouch,
    jump_geometry,
    plan_is_finite,
    pronk_params_for,
    unreachable_reason,
)
from locojump.reference.junction import TransitionRequest
from locojump.reference.pronk import PronkPlan, evaluate_pronk, pronk, try_plan_pronk
from locojump.reference.segment import Segment
from locojump.reference.sequence import DURATION_MAX, PrimitiveSpec, SequenceError, SequenceSpec
from locojump.reference.terrain import Terrain, TerrainBuilder
from locojump.reference.trot import (
    DIAGONAL_A,
    TrotParams,
    duration_ending_on_four_feet,
    stand,
    trot,
    trot_contacts,
)


@dataclass
class Piece:
    """One piece of a plan: a built segment, or a transition still to be solved."""

    segment: Segment | None
    request: TransitionRequest | None
    entry: int   # index of the file entry it belongs to (a transition: the entry it leads into; -1 at end)
    gait_clock_end: float | None = None  # a landing transition into a trot: the trot's clock at its end
    # a landing transition into a chained jump: the legs that re-step inside it (ReferenceConfig.chain_restep_swing)
    restep_legs: np.ndarray | None = None
    # and the pair that re-steps after them inside it, where the jump has no room to re-step it at its start
    # (ReferenceConfig.chain_restep_both)
    restep_then: np.ndarray | None = None


@dataclass
class Plan:
    """The pieces of a sequence, its terrain, and what it was planned from (errors name its entries)."""

    pieces: list[Piece]
    terrain: Terrain
    spec: SequenceSpec | None = None


REASONS = {
    "height": "no take-off rises that high",
    "reach": "no take-off carries it there (the legs' reach over the planted feet and friction limit the stance)",
    "room": "a step needs the rear feet to land beyond where the front feet stood at take-off",
    "gap": "the gap would reach past the touchdown",
    "landing": "with transitions not optimised it starts from the height and speed of the last landing",
}
"""Why a jump cannot be built, by the check that refused it."""


class JumpProblem(SequenceError):
    """Raised while planning a jump that cannot be built; `reason` (a key of REASONS) says which check
    refused it. The builder turns it into a JumpRangeError, which knows the whole sequence."""

    def __init__(self, spec: PrimitiveSpec, reason: str) -> None:
        super().__init__(f"{spec.where()}: this jump is out of reach: {REASONS[reason]}")
        self.spec, self.reason = spec, reason


def plan_pieces(spec: SequenceSpec, dt: float, cfg: ReferenceConfig) -> Plan:
    """Plan every primitive of the sequence (transitions only requested); JumpProblem for a jump out of
    reach, SequenceError for anything else that cannot be built."""
    planner = _Planner(spec, dt, cfg)
    for ps in _expand(spec.primitives):
        planner.add(ps)
    return planner.finish()


def first_lift_off_clock(params: TrotParams) -> float:
    """Gait clock at which the first diagonal pair (FL+RR) lifts off: the end of its stance."""
    return params.duty * params.period


def _expand(prims: tuple[PrimitiveSpec, ...]) -> Iterator[PrimitiveSpec]:
    for ps in prims:
        n = int(ps.params.get("repeat", 1))
        for k in range(n):
            # each repetition says which one it is, so an error in the third of five names it
            yield ps if n == 1 else replace(ps, repetition=(k + 1, n))


class _Planner:
    """The body's state between primitives, and the rules that move it on."""

    def __init__(self, spec: SequenceSpec, dt: float, cfg: ReferenceConfig) -> None:
        self.spec, self.dt, self.cfg = spec, dt, cfg
        self.pos = np.array([0.0, 0.0, cfg.model.stance_height])
        self.vel = np.array([spec.start_speed, 0.0, 0.0])
        self.ground = 0.0
        self.pieces: list[Piece] = []
        self.terrain = TerrainBuilder(-cfg.terrain_margin)
        self.pending_trot: PrimitiveSpec | None = None   # built once the next entry speed is known
        self.settled = True   # at stance height over the ground with v_z = 0
        self.raw = False      # transitions not optimised and a jump has landed: the body keeps its landing height

    def add(self, ps: PrimitiveSpec) -> None:
        """Plan one primitive: its entry speed, the trot before it, the junction into it, then itself."""
        cfg = self.cfg
        if ps.type == "trot" and ps.params["speed"] > cfg.trot_speed_max:
            raise SequenceError(f"{ps.where('speed')}: speed = {ps.params['speed']:g} m/s is above the fastest "
                                f"trot; it must be in [0, {cfg.trot_speed_max:g}] m/s "
                                "(ReferenceConfig.trot_speed_max)")
        r, crouch = self._entry(ps)
        if self.pending_trot is not None:
            self._flush_trot(r, before_jump=ps.type == "jump", crouch=crouch, next_ps=ps)
            crouch = 0.0
        self._join(ps, r, crouch)
        if ps.type == "trot":
            self.pending_trot = ps
        elif ps.type == "stand":
            self.pieces.append(Piece(stand(self.pos, ps.params["duration"], self.dt), None, ps.index))
        else:
            self._add_jump(ps)
            self.settled = False
            self.raw = not cfg.optimize_transitions

    def finish(self) -> Plan:
        """The plan, after the last trot and the transition to standing still after a last jump."""
        self._flush_trot(None)
        if not self.settled and self.cfg.optimize_transitions:
            self._add_transition(0.0, -1)
        return Plan(self.pieces, self.terrain.finish(self.pos[0] + self.cfg.terrain_margin), self.spec)

    def _entry(self, ps: PrimitiveSpec) -> tuple[float | None, float]:
        """(forward speed the primitive starts with, None: any; how far the trot into it crouches, m)."""
        if ps.type == "stand":
            return 0.0, 0.0
        if ps.type == "trot":
            return None, 0.0
        cfg, m, ground = self.cfg, self.cfg.model, self.ground
        raw_landing = not self.settled and not cfg.optimize_transitions   # it starts from the touchdown as is
        start = self.pos.copy() if self.settled else np.array([self.pos[0], self.pos[1], ground + m.stance_height])
        rung = feasible_jump(ps, start, ground, cfg)
        if rung is None:
            if not raw_landing:
                # It will start at its entry speed from `start`, so this is the very check that building it
                # would fail later; failing now keeps an unreachable entry speed out of the trot before it
                # (which would then be blamed) and out of an approach trot (a 3 m jump asked for 5.4 m/s).
                raise JumpProblem(ps, "landing" if self.raw else unreachable_reason(ps, start, ground, cfg))
            geo = jump_geometry(ps, start, ground, cfg, cfg.pronk)
            if geo is None:   # straight from a raw landing: its height is out of reach
                raise JumpProblem(ps, "landing" if self.raw else "height")
            return geo.v_entry, 0.0
        # a jump that a trot (or an approach trot) runs into may start from a crouch at its end, and a chained
        # one's landing transition may end as low (ReferenceConfig.chain_crouch; not before a step down)
        after_trot = self.settled and (self.pending_trot is not None
                                       or (cfg.approach_by_trot and abs(self.vel[0] - rung.v_entry) > 1e-9))
        chained = (not self.settled and cfg.chain_crouch and cfg.optimize_transitions
                   and ps.params.get("height", 0.0) >= 0.0)
        if after_trot or chained:
            crouch, low = jump_crouch(ps, start, ground, cfg, rung)
            if low is not None:
                return low.v_entry, crouch
        return rung.v_entry, 0.0

    def _join(self, ps: PrimitiveSpec, r: float | None, crouch: float) -> None:
        """Whatever takes the body from where it is to the primitive's start at its entry speed r."""
        cfg = self.cfg
        if not self.settled:
            if cfg.optimize_transitions:
                self._add_transition(ps.params["speed"] if r is None else r, ps.index, crouch)
                if ps.type == "trot" and cfg.trot_lead_in is not None:
                    lead = float(np.clip(cfg.trot_lead_in, 0.0, (1.0 - cfg.trot.duty) * cfg.trot.period))
                    # FL+RR's swing starts at clock duty * period; `lead` of it lies in the transition
                    self.pieces[-1].gait_clock_end = first_lift_off_clock(cfg.trot) + lead
                if ps.type == "jump" and self._chain_needs_restep(ps, r):
                    self.pieces[-1].restep_legs = DIAGONAL_A.copy()
            else:
                self.vel = np.array([0.0 if ps.type == "stand" else self.vel[0], 0.0, 0.0])
            self.settled = True
        elif r is not None and abs(self.vel[0] - r) > 1e-9:
            if ps.type == "jump" and cfg.approach_by_trot:
                self._add_approach_trot(r, ps.index, crouch)
            else:
                self._add_transition(r, ps.index)

    def _add_transition(self, v_d: float, entry: int, crouch: float = 0.0) -> None:
        cfg, pos, vel = self.cfg, self.pos, self.vel
        pos_d = np.array([pos[0] + 0.5 * (vel[0] + v_d) * cfg.transition_time_guess, pos[1],
                          self.ground + cfg.model.stance_height - crouch])
        vel_d = np.array([v_d, 0.0, 0.0])
        self.pieces.append(Piece(None, TransitionRequest(pos.copy(), vel.copy(), pos_d, vel_d, self.ground), entry))
        self.pos, self.vel = pos_d, vel_d

    def _add_approach_trot(self, v_d: float, entry: int, crouch: float) -> None:
        # Reaching a jump's entry speed with the feet planted (a transition) drags the COM ahead of
        # the rear feet before the jump's own stance even starts; stepping to speed places the feet.
        cfg = self.cfg
        duration = duration_ending_on_four_feet(abs(v_d - self.vel[0]) / cfg.trot.accel + cfg.trot.period, cfg.trot)
        seg = trot(self.pos, self.vel[0], v_d, v_d, duration, cfg.trot, self.dt, crouch=crouch,
                   crouch_time=min(cfg.jump_crouch_time, duration))
        seg.type = "approach"
        self.pieces.append(Piece(seg, None, entry))
        self.pos, self.vel = seg.end_state

    def _flush_trot(self, v_end: float | None, before_jump: bool = False, crouch: float = 0.0,
                    next_ps: PrimitiveSpec | None = None) -> None:
        """Build the pending trot, ending at v_end (None: at its own speed)."""
        ps, cfg = self.pending_trot, self.cfg
        if ps is None:
            return
        self.pending_trot = None
        v_cruise = ps.params["speed"]
        duration = ps.params["duration"]
        clock = 0.0
        if self.pieces and self.pieces[-1].gait_clock_end is not None:
            clock = self.pieces[-1].gait_clock_end
        if before_jump:
            duration = duration_ending_on_four_feet(duration, cfg.trot, clock)
        try:
            seg = trot(self.pos, self.vel[0], v_cruise, v_cruise if v_end is None else v_end, duration, cfg.trot,
                       self.dt, clock_start=clock, crouch=crouch, crouch_time=min(cfg.jump_crouch_time, duration))
        except ValueError as e:
            raise _trot_too_short(ps, float(self.vel[0]), v_end, next_ps, before_jump, clock, cfg, e) from e
        self.pieces.append(Piece(seg, None, ps.index))
        self.pos, self.vel = seg.end_state

    def _add_jump(self, ps: PrimitiveSpec) -> None:
        """The jump from where the body is, with the terrain it asks for around it."""
        cfg, m, pos, ground = self.cfg, self.cfg.model, self.pos, self.ground
        params = pronk_params_for(ps, pos, ground, cfg)
        geo = jump_geometry(ps, pos, ground, cfg, params)
        v0 = self.vel.copy()
        plan = None if geo is None else try_plan_pronk(pos, v0, geo.p_d, m, params, ground)
        if geo is None or plan is None or not plan_is_finite(plan):
            # the pronk's own message speaks of its start state (p0, v0): the user gets the ranges in the
            # file's terms
            raise JumpProblem(ps, "landing" if self.raw else "reach")
        restep, restep_time, required = None, cfg.jump_restep_time or 0.0, False
        last = self.pieces[-1] if self.pieces else None
        if cfg.jump_restep_time is not None:
            # the trailing pair stepped v * period / 2 further back; it steps again only when that and the
            # jump's own stance travel together exceed what a planted leg spans
            lag = abs(v0[0]) * 0.5 * cfg.trot.period
            travel = abs(plan.p_lo[0] - plan.p0[0])
            if lag + travel > cfg.jump_restep_span:
                restep = self._trailing_pair()
            required = lag + travel > cfg.jump_restep_required_span and restep is not None
            if last is not None and last.restep_legs is not None:
                # the pair that stayed down through the landing transition steps at the jump's start
                restep, required = ~last.restep_legs, False
        front_stance, rear_touchdown = self._foot_free_span(plan, geo.v_entry, restep, restep_time)
        if restep is not None and not required and not self._room_for(ps, front_stance, rear_touchdown):
            # A re-stepped front foot stands further on and can leave no room for the jump's step or gap;
            # where the re-step is not required (ReferenceConfig.jump_restep_required_span) the jump is
            # built without it rather than refused. A chained jump's pair re-steps in the landing
            # transition instead, after the other pair (ReferenceConfig.chain_restep_both); else, as before,
            # neither pair does.
            restep = None
            if last is not None and last.restep_legs is not None:
                if cfg.chain_restep_both:
                    last.restep_then = ~last.restep_legs
                else:
                    last.restep_legs = None
            front_stance, rear_touchdown = self._foot_free_span(plan, geo.v_entry, restep, restep_time)
        clears = self._lay_terrain(ps, plan, front_stance, rear_touchdown, geo.ground)
        try:
            seg = pronk(pos, v0, plan.p_d, m, params, self.dt, ground=ground, restep_legs=restep,
                        restep_time=restep_time)
        except ValueError as e:   # restep_time outside (0, t_LO / 2]: the config's, not the file's
            raise SequenceError(f"{ps.where()}: ReferenceConfig.jump_restep_time = {restep_time:g} s does not "
                                f"fit this jump: it must be in (0, {0.5 * plan.t_lo:.3f}] s (half its stance)") from e
        seg.target.update({"distance": ps.params["distance"], "height": ps.params.get("height", 0.0),
                           "gap": ps.params.get("gap", 0.0), "entry_speed": geo.v_entry, "rear_feet_clear": clears,
                           "foot_free_span": [float(front_stance), float(rear_touchdown)]})
        self.pieces.append(Piece(seg, None, ps.index))
        self.pos, self.vel = seg.end_state
        self.ground = geo.ground

    def _chain_needs_restep(self, ps: PrimitiveSpec, v_entry: float | None) -> bool:
        """Whether the feet planted at a landing would carry the COM through the landing transition and the
        next jump's stance further than `jump_restep_span` (ReferenceConfig.chain_restep_swing says why)."""
        cfg = self.cfg
        if cfg.chain_restep_swing is None or cfg.jump_restep_time is None or v_entry is None:
            return False
        start = np.array([self.pos[0], self.pos[1], self.ground + cfg.model.stance_height])
        rung = feasible_jump(ps, start, self.ground, cfg)
        if rung is None:
            return False
        transition = 0.5 * (abs(self.vel[0]) + abs(v_entry)) * cfg.transition_time_guess
        travel = abs(rung.plan.p_lo[0] - rung.plan.p0[0])
        span = cfg.jump_restep_span if cfg.chain_restep_span is None else cfg.chain_restep_span
        return transition + travel > span

    def _foot_free_span(self, plan: PronkPlan, v_entry: float, restep: np.ndarray | None,
                        restep_time: float) -> tuple[float, float]:
        """The ground no foot needs around a jump, (start, end) in x: from the last ground under the front
        feet through the stance (a re-stepped front foot lands later and further on) to the first ground
        under the rear feet at touchdown, with the margins of ReferenceConfig."""
        cfg, m = self.cfg, self.cfg.model
        x0, x_td = plan.p0[0], plan.p_d[0]
        v_td = float(plan.v_lo[0])   # forward speed at lift-off = at touchdown
        front_x = m.foot_x_front + foot_lead(v_entry, cfg)
        if restep is not None:
            (p_s,), (v_s,), _, _ = evaluate_pronk(plan, np.array([restep_time]), m.gravity)
            front_x = max(front_x, p_s[0] - x0 + m.foot_x_front + foot_lead(v_s[0], cfg, plan.t_lo - restep_time))
        front_stance = x0 + front_x + m.foot_radius + cfg.edge_margin
        rear_touchdown = (x_td + m.foot_x_rear + foot_lead(v_td, cfg) - m.foot_radius - cfg.edge_margin
                          - cfg.touchdown_margin)
        return front_stance, rear_touchdown

    def _room_for(self, ps: PrimitiveSpec, front_stance: float, rear_touchdown: float) -> bool:
        """Whether the foot-free span holds the jump's gap (every foot clearing it) or its step."""
        gap, h = ps.params.get("gap", 0.0), ps.params.get("height", 0.0)
        room = rear_touchdown - front_stance
        if gap > 0.0:
            return gap <= room
        return abs(h) <= 1e-12 or room >= 0.0

    def _lay_terrain(self, ps: PrimitiveSpec, plan: PronkPlan, front_stance: float, rear_touchdown: float,
                     new_ground: float) -> bool:
        """Put the jump's gap or step into the terrain; False when the rear feet land in the gap."""
        m = self.cfg.model
        x0, x_td = plan.p0[0], plan.p_d[0]
        gap, h = ps.params.get("gap", 0.0), ps.params.get("height", 0.0)
        room = rear_touchdown - front_stance
        if gap > 0.0:
            if gap <= room:
                g0 = front_stance + 0.5 * (room - gap)   # centred in the foot-free span: every foot clears it
                self.terrain.gap(g0, g0 + gap, new_ground)
                return True
            # Still a gap under the flight (the sequence schema's meaning): from the nominal front feet
            # at take-off to before the touchdown COM, but the rear feet land in it (`rear_feet_clear`
            # False); the whole body crosses it from distance >= distance + gap - room.
            g0 = x0 + m.foot_x_front + m.foot_radius
            if g0 + gap > x_td:
                raise JumpProblem(ps, "gap")
            self.terrain.gap(g0, g0 + gap, new_ground)
            return False
        if abs(h) > 1e-12:
            if room < 0.0:
                raise JumpProblem(ps, "room")
            self.terrain.step(front_stance + 0.5 * room, new_ground)
        return True

    def _trailing_pair(self) -> np.ndarray | None:
        """[4] bool: the diagonal pair that a trot running into a jump left down longest, or None when the
        jump does not follow a trot (or the gait has no four-foot overlap to end on)."""
        pieces, cfg = self.pieces, self.cfg
        if not pieces or pieces[-1].segment is None or pieces[-1].segment.type not in ("trot", "approach"):
            return None
        seg = pieces[-1].segment
        overlap = (cfg.trot.duty - 0.5) * cfg.trot.period
        if overlap <= 0.0:
            return None
        # A trot before a jump ends as its overlap ends: the pair that was down just before the overlap began
        # is the one that landed half a period earlier.
        clock_end = seg.target["clock_start"] + seg.duration
        return trot_contacts(np.array([clock_end - overlap - 0.25 * min(overlap, seg.dt)]), cfg.trot)[0]


def _trot_too_short(ps: PrimitiveSpec, v_start: float, v_end: float | None, next_ps: PrimitiveSpec | None,
                    before_jump: bool, clock: float, cfg: ReferenceConfig, error: Exception) -> SequenceError:
    """The error of a trot whose speed ramps do not fit its duration, with the shortest one that fits."""
    v_cruise, duration, accel = ps.params["speed"], ps.params["duration"], cfg.trot.accel
    v_to = v_cruise if v_end is None else float(v_end)
    need = (abs(v_cruise - v_start) + abs(v_cruise - v_to)) / accel
    if not need > duration:   # not the ramps (trot() checks the crouch too): say what it said
        return SequenceError(f"{ps.where()}: {error}")
    shortest = need
    if before_jump:
        # a trot into a jump is lengthened to its next four-foot end: a bit shorter in the file may do
        lo, hi = 0.0, need
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if duration_ending_on_four_feet(mid, cfg.trot, clock) >= need - 1e-12 else (mid, hi)
        shortest = hi
    then = (f" and then to {v_to:.2f} m/s (the speed {next_ps.where(file=False)} starts with)"
            if next_ps is not None and v_end is not None else "")
    msg = (f"{ps.where('duration')}: duration = {duration:g} s is too short to ramp, at {accel:g} m/s^2 "
           f"(TrotParams.accel), from {v_start:.2f} m/s to its speed {v_cruise:g} m/s{then}; it must be >= "
           f"{math.ceil(shortest * 1000) / 1000:g} s")
    if shortest > DURATION_MAX:
        msg += f", more than a primitive may last ({DURATION_MAX:g} s): lower the speeds"
    return SequenceError(msg)
