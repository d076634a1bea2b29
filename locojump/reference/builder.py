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

import numpy as np

from locojump.reference.junction import (
    TransitionRequest,
    solve_requests,
    transition_config_for,
    transition_segment,
)
from locojump.reference.pronk import (
    PronkParams,
    PronkPlan,
    evaluate_pronk,
    flight_time,
    horizontal_span,
    plan_pronk,
    pronk,
    stance_profile,
)
from locojump.reference.segment import CONTROL_DT, Segment
from locojump.reference.sequence import DROP_MAX, DURATION_MAX, PrimitiveSpec, SequenceError, SequenceSpec, as_spec
from locojump.reference.srb import PlanningModel, planning_model_from_go2
from locojump.reference.terrain import Terrain, TerrainBuilder
from locojump.reference.transition import TransitionConfig
from locojump.reference.trot import TrotParams, duration_ending_on_four_feet, stand, trot, trot_contacts


@dataclass
class ReferenceConfig:
    """Everything the generator needs beyond the sequence itself."""

    model: PlanningModel = field(default_factory=planning_model_from_go2)
    pronk: PronkParams = field(default_factory=PronkParams)
    trot: TrotParams = field(default_factory=TrotParams)
    transition: TransitionConfig | None = None  # None: defaults with the model's height band
    optimize_transitions: bool = True
    # the target x of a transition is x0 + (v0 + v_d)/2 * this; ~ the t_f the solver picks for a Go2
    # landing from the default pronk (0.24 s), so the horizontal force stays nearly constant
    transition_time_guess: float = 0.25
    # jumps that cfg.pronk cannot reach (step-ups) move towards this steeper, higher eq. (4) ramp
    pronk_steep: PronkParams = field(default_factory=lambda: PronkParams(beta=0.03, gamma=0.72, stance_time=0.30))
    pronk_ladder_steps: int = 11
    approach_by_trot: bool = True  # a jump from standing gets up to speed by trotting, not sliding
    # A trot after a landing starts its gait inside the landing transition: the first diagonal pair
    # lifts this long before the trot begins (at most one swing, (1 - duty) * period; None: at the
    # trot's start), but never earlier than `landing_settle` after touchdown, while the legs still
    # absorb the impact. Why: with the gait starting at the trot, the pair that stays down carries the
    # body alone for its last swing-time after a stance of transition + swing, by which time the COM has
    # passed its feet by ~0.25 m and sits off the diagonal's support line (the roll-over after a landing).
    trot_lead_in: float | None = 0.1
    landing_settle: float = 0.06
    # Where the feet really are around a step-up, for placing its edge: the swing legs put each foot
    # v * foot_lead_time (at most foot_lead_max) ahead of its nominal stance offset (the controller's
    # Raibert step: half of raibert_stance_max 0.24 s, clipped at LANDING_CLIP_X), and no foot may stand
    # closer than edge_margin to the edge. With nominal offsets the front feet landed on the step.
    foot_lead_time: float = 0.12
    foot_lead_max: float = 0.15
    edge_margin: float = 0.02
    # The fastest a trot runs into a jump (None: no cap). A jump whose natural entry speed (no forward
    # acceleration in its stance) is higher starts at this speed, or at the lowest speed friction allows
    # (`jump_friction_use` of mu times the stance's smallest vertical ground acceleration), and its
    # stance makes up the rest with eq. (3)'s constant forward acceleration. Why: over a 0.27 s stance at
    # the 1.39 m/s of a 0.6 m step-up the COM passes its planted feet by 0.37 m, beyond the rear legs' reach.
    # 0.8 m/s is the trot speed of the examples; the single pronk's own entry speed (0.78 m/s) is below it.
    jump_entry_speed_max: float | None = 0.8
    jump_friction_use: float = 0.9
    # A jump that follows a trot starts when the second diagonal pair lands; the first pair has then stood
    # for most of its stance and sits ~v * period / 2 behind it. Where that lag plus the jump's own stance
    # travel exceeds `jump_restep_span`, that pair steps again at the jump's start and lands
    # `jump_restep_time` into the stance (None: it always stays down). Measured: the single pronk
    # (0.35 m) jumps well without; a 0.6 m step-up entered at 1 m/s (0.54 m) lost a rear foot out of
    # reach mid-stance and rolled over.
    jump_restep_time: float | None = 0.08
    jump_restep_span: float = 0.4
    # A trot into a jump crouches by up to this much over its last `jump_crouch_time` (None: never) when
    # the diagonal pair that lands as the jump begins could not otherwise reach the lift-off height: that
    # pair stays down through the whole stance travel and ends (travel - Raibert lead) behind its hips,
    # where a leg straight at its knee limit holds the COM at most PlanningModel.reach_height, less
    # `reach_margin`. Eq. (4) then lifts off from lower down with the same vertical speed. Measured: the
    # parkour gap jump (0.35 m of stance travel, the pair 0.22 m behind its hips) left the ground 40 ms
    # early at about 0.85 of the vertical speed asked, and landed short with its rear feet in the gap.
    jump_crouch_max: float | None = 0.06
    jump_crouch_time: float = 0.4
    reach_margin: float = 0.0
    # The rear feet land up to this much behind where the SRB touchdown and the Raibert lead put them, so
    # no step edge or gap may start closer. Measured on the gap jump: the take-off reaches ~0.9 of eq. (4)'s
    # vertical speed, the COM lands 4-8 cm short and low, and the rear feet lag their swing curve.
    touchdown_margin: float = 0.07
    # A step-up touches down with the COM at stance height over the step (False: at the lift-off height,
    # legs extended). The flight then climbs 5 cm less than the full step, so the gentle eq. (4) ramp
    # reaches it; with the steep one the Go2's knees reached their extension limit before lift-off and it
    # took off with about 60 % of the vertical speed asked.
    step_up_touchdown_at_stance: bool = True
    trot_speed_max: float = 2.0    # m/s, the Go2's comfortable trotting range
    terrain_margin: float = 1.0    # ground before the start and after the end, m

    def transition_config(self) -> TransitionConfig:
        return self.transition or transition_config_for(self.model)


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
    segments: list[dict]  # {type, t_start, t_end, target, entry}
    terrain: Terrain
    pieces: list[Segment] = field(repr=False, default_factory=list)

    def junction_errors(self) -> np.ndarray:
        """[n_junctions, 2]: max |p jump| and max |v jump| across each junction, from the exact motions."""
        out = []
        for a, b in zip(self.pieces[:-1], self.pieces[1:], strict=True):
            pa, va = a.end_state
            pb, vb = b.start_state
            out.append([np.abs(pa - pb).max(), np.abs(va - vb).max()])
        return np.array(out).reshape(-1, 2)

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of the npz file (segments as a JSON string, terrain blocks [n,3])."""
        return {"t": self.t, "pos": self.pos, "vel": self.vel, "acc": self.acc, "rpy": self.rpy,
                "omega": self.omega, "contact": self.contact, "segment": self.segment,
                "dt": np.array(self.dt), "terrain": self.terrain.blocks,
                "segments": np.array(json.dumps(self.segments))}


# --------------------------------------------------------------------------------------------------
# planning (pass 1: every primitive built, transitions only requested)
# --------------------------------------------------------------------------------------------------


@dataclass
class _Piece:
    segment: Segment | None
    request: TransitionRequest | None
    entry: int   # index of the file entry it belongs to (a transition: the entry it leads into; -1 at end)
    gait_clock_end: float | None = None  # a landing transition into a trot: the trot's clock at its end


@dataclass
class _Plan:
    pieces: list[_Piece]
    terrain: Terrain
    spec: SequenceSpec | None = None   # what it was planned from: errors name its entries


def _jump_geometry(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig,
                   pp: PronkParams | None = None):
    """(entry speed, touchdown COM position, new ground) of a jump started at rest vertically at pos."""
    m, pp = cfg.model, pp or cfg.pronk
    d, h = spec.params["distance"], spec.params.get("height", 0.0)
    st = stance_profile(pos, np.zeros(3), m, pp)
    z_lo, vz_lo = float(st.z(pp.stance_time)), float(st.vz(pp.stance_time))
    z_td = z_lo + h
    if h > 0.0 and cfg.step_up_touchdown_at_stance:
        z_td = min(z_td, ground + h + m.stance_height)
    t_fl = flight_time(vz_lo, z_lo, z_td, m.gravity) if vz_lo > 0 else None
    if t_fl is None:
        # the touchdown lies above the flight's apex with these eq. (4) parameters; the ranges this jump
        # really reaches (over the whole ladder of parameters) are worked out for the message
        raise _JumpProblem(spec, "height")
    span, accel_span = horizontal_span(pp.stance_time, t_fl)
    v_entry = d / span
    if cfg.jump_entry_speed_max is not None and v_entry > cfg.jump_entry_speed_max:
        a_friction = cfg.jump_friction_use * m.mu * st.a_ground_min
        v_entry = max(cfg.jump_entry_speed_max, (d - a_friction * accel_span) / span)
    p_d = np.array([pos[0] + d, pos[1], z_td])
    return v_entry, p_d, ground + h


def _plan_from_rest(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig,
                    params: PronkParams) -> tuple[float, PronkPlan]:
    """(entry speed, plan) of a jump started at pos at its own entry speed; ValueError when out of reach."""
    v_entry, p_d, _ = _jump_geometry(spec, pos, ground, cfg, params)
    plan = plan_pronk(pos, np.array([v_entry, 0.0, 0.0]), p_d, cfg.model, params, ground=ground)
    _require_finite(plan)
    return v_entry, plan


def _require_finite(plan: PronkPlan) -> None:
    """ValueError for a plan with inf/NaN in it. Why: distances near the float range overflow (inf - inf),
    and plan_pronk's checks (a NaN compares False) would pass such a plan on."""
    parts = (plan.a_xy, plan.p_lo, plan.v_lo, plan.v_td, [plan.t_fl])
    if not all(np.all(np.isfinite(a)) for a in parts):
        raise ValueError("the jump plan is not finite")


def _entry_speed(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> float | None:
    if spec.type == "stand":
        return 0.0
    if spec.type == "jump":
        return _jump_geometry(spec, pos, ground, cfg, _pronk_params_for(spec, pos, ground, cfg))[0]
    return None


def _jump_crouch(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> float:
    """How far the trot into this jump crouches (ReferenceConfig.jump_crouch_max), m; 0 when the feet
    planted at the stance's start reach the lift-off height anyway, or when the jump would need other
    eq. (4) parameters from the crouched start.

    A jump that does not climb is the same from lower down (eq. (4) is invariant to the start height
    and its flight ends `height` below the lift-off), so the depth closes the reach gap exactly. A
    step-up climbs further from a crouch, which shortens its flight and raises its entry speed and
    stance travel; its depth is the one computed from the uncrouched plan (once: iterating does not
    converge), halved if the crouched jump is out of reach, and narrows the gap without closing it."""
    if not cfg.jump_crouch_max:
        return 0.0
    m = cfg.model
    params = _pronk_params_for(spec, pos, ground, cfg)
    try:
        v_entry, plan = _plan_from_rest(spec, pos, ground, cfg, params)
    except ValueError:
        return 0.0   # building the jump reports it
    behind = abs(plan.p_lo[0] - plan.p0[0]) - _foot_lead(v_entry, cfg)
    need = (plan.p_lo[2] - ground) - (float(m.reach_height(behind)) - cfg.reach_margin)
    # the crouched stance's lowest point must stay within the planning model's height band
    above_floor = stance_profile(pos, np.zeros(3), m, params).extrema_z()[0] - (ground + m.z_min)
    depth = float(min(need, cfg.jump_crouch_max, above_floor))
    for d in (depth, 0.5 * depth):
        if d <= 1e-4:
            break
        low = pos - np.array([0.0, 0.0, d])
        if _pronk_params_for(spec, low, ground, cfg) != params:
            continue
        try:
            _plan_from_rest(spec, low, ground, cfg, params)
        except ValueError:
            continue
        return d
    return 0.0


def _plan(spec: SequenceSpec, dt: float, cfg: ReferenceConfig) -> _Plan:
    """Plan every primitive (transitions only requested); a jump out of reach raises JumpRangeError."""
    _check_dt(dt)
    if spec.start_speed > cfg.trot_speed_max:
        raise SequenceError(f"{_file_prefix(spec)}start.speed = {spec.start_speed:g} m/s is above the fastest "
                            f"trot; it must be in [0, {cfg.trot_speed_max:g}] m/s (ReferenceConfig.trot_speed_max)")
    # the stands and trots alone: planning samples every piece at dt, so refuse before allocating
    timed = sum(ps.params.get("duration", 0.0) for ps in spec.primitives)
    if timed / dt > MAX_SAMPLES:
        raise SequenceError(f"{_file_prefix(spec)}the stands and trots alone last {timed:g} s: "
                            f"{timed / dt:.3g} samples at dt = {dt:g} s, more than {MAX_SAMPLES}; "
                            "shorten the sequence or raise dt")
    try:
        return _plan_pieces(spec, dt, cfg)
    except _JumpProblem as e:
        raise JumpRangeError(spec, e.spec, e.reason, dt, cfg) from None


def _plan_pieces(spec: SequenceSpec, dt: float, cfg: ReferenceConfig) -> _Plan:
    m = cfg.model
    pos = np.array([0.0, 0.0, m.stance_height])
    vel = np.array([spec.start_speed, 0.0, 0.0])
    ground = 0.0
    pieces: list[_Piece] = []
    terrain = TerrainBuilder(-cfg.terrain_margin)
    pending_trot: PrimitiveSpec | None = None
    settled = True      # at stance height over the ground with v_z = 0
    raw = False         # transitions not optimised and a jump has landed: the body keeps its landing height

    def add_transition(v_d: float, entry: int) -> None:
        nonlocal pos, vel
        pos_d = np.array([pos[0] + 0.5 * (vel[0] + v_d) * cfg.transition_time_guess, pos[1],
                          ground + m.stance_height])
        vel_d = np.array([v_d, 0.0, 0.0])
        pieces.append(_Piece(None, TransitionRequest(pos.copy(), vel.copy(), pos_d, vel_d, ground), entry))
        pos, vel = pos_d, vel_d

    def add_approach_trot(v_d: float, entry: int, crouch: float) -> None:
        # Reaching a jump's entry speed with the feet planted (a transition) drags the COM ahead of
        # the rear feet before the jump's own stance even starts; stepping to speed places the feet.
        nonlocal pos, vel
        duration = duration_ending_on_four_feet(abs(v_d - vel[0]) / cfg.trot.accel + cfg.trot.period, cfg.trot)
        seg = trot(pos, vel[0], v_d, v_d, duration, cfg.trot, dt, crouch=crouch,
                   crouch_time=min(cfg.jump_crouch_time, duration))
        seg.type = "approach"
        pieces.append(_Piece(seg, None, entry))
        pos, vel = seg.end_state

    def flush_trot(v_end: float | None, before_jump: bool = False, crouch: float = 0.0,
                   next_ps: PrimitiveSpec | None = None) -> None:
        nonlocal pos, vel, pending_trot
        ps = pending_trot
        if ps is None:
            return
        pending_trot = None
        v_cruise = ps.params["speed"]
        duration = ps.params["duration"]
        clock = 0.0
        if pieces and pieces[-1].gait_clock_end is not None:
            clock = pieces[-1].gait_clock_end
        if before_jump:
            duration = duration_ending_on_four_feet(duration, cfg.trot, clock)
        try:
            seg = trot(pos, vel[0], v_cruise, v_cruise if v_end is None else v_end, duration, cfg.trot, dt,
                       clock_start=clock, crouch=crouch, crouch_time=min(cfg.jump_crouch_time, duration))
        except ValueError as e:
            raise _trot_too_short(ps, float(vel[0]), v_end, next_ps, before_jump, clock, cfg, e) from e
        pieces.append(_Piece(seg, None, ps.index))
        pos, vel = seg.end_state

    for ps in _expand(spec.primitives):
        if ps.type == "trot" and ps.params["speed"] > cfg.trot_speed_max:
            raise SequenceError(f"{ps.where('speed')}: speed = {ps.params['speed']:g} m/s is above the fastest "
                                f"trot; it must be in [0, {cfg.trot_speed_max:g}] m/s "
                                "(ReferenceConfig.trot_speed_max)")
        raw_landing = not settled and not cfg.optimize_transitions   # it starts from the touchdown as is
        start_pos = pos.copy() if settled else np.array([pos[0], pos[1], ground + m.stance_height])
        if (ps.type == "jump" and not raw_landing
                and _feasible_pronk_params(ps, start_pos, ground, cfg) is None):
            # It will start at its entry speed from start_pos, so this is the very check that building it
            # would fail later; failing now keeps an unreachable entry speed out of the trot before it
            # (which would then be blamed) and out of an approach trot (a 3 m jump asked for 5.4 m/s).
            raise _JumpProblem(ps, "landing" if raw else _unreachable_reason(ps, start_pos, ground, cfg))
        try:
            r = _entry_speed(ps, start_pos, ground, cfg)
        except _JumpProblem as e:   # straight from a raw landing: its height is out of reach
            raise _JumpProblem(ps, "landing" if raw else e.reason) from None
        crouch = 0.0
        # a jump that a trot (or an approach trot) runs into may start from a crouch at its end
        if ps.type == "jump" and settled and (pending_trot is not None or
                                              (cfg.approach_by_trot and abs(vel[0] - r) > 1e-9)):
            crouch = _jump_crouch(ps, start_pos, ground, cfg)
            if crouch > 0.0:
                start_pos = start_pos - np.array([0.0, 0.0, crouch])
                r = _entry_speed(ps, start_pos, ground, cfg)
        if pending_trot is not None:
            flush_trot(r, before_jump=ps.type == "jump", crouch=crouch, next_ps=ps)
            crouch = 0.0
        if not settled:
            if cfg.optimize_transitions:
                add_transition(ps.params["speed"] if r is None else r, ps.index)
                if ps.type == "trot" and cfg.trot_lead_in is not None:
                    lead = float(np.clip(cfg.trot_lead_in, 0.0, (1.0 - cfg.trot.duty) * cfg.trot.period))
                    # FL+RR's swing starts at clock duty * period; `lead` of it lies in the transition
                    pieces[-1].gait_clock_end = _first_lift_off_clock(cfg.trot) + lead
            else:
                vel = np.array([0.0 if ps.type == "stand" else vel[0], 0.0, 0.0])
            settled = True
        elif r is not None and abs(vel[0] - r) > 1e-9:
            if ps.type == "jump" and cfg.approach_by_trot:
                add_approach_trot(r, ps.index, crouch)
            else:
                add_transition(r, ps.index)
        if ps.type == "trot":
            pending_trot = ps
        elif ps.type == "stand":
            seg = stand(pos, ps.params["duration"], dt)
            pieces.append(_Piece(seg, None, ps.index))
        else:
            pos, vel, ground = _add_jump(ps, pos, vel, ground, cfg, dt, pieces, terrain, raw)
            settled = False
            raw = not cfg.optimize_transitions
    flush_trot(None)
    if not settled and cfg.optimize_transitions:
        add_transition(0.0, -1)
    return _Plan(pieces, terrain.finish(pos[0] + cfg.terrain_margin), spec)


def _expand(prims: tuple[PrimitiveSpec, ...]):
    for ps in prims:
        n = int(ps.params.get("repeat", 1))
        for k in range(n):
            # each repetition says which one it is, so an error in the third of five names it
            yield ps if n == 1 else replace(ps, repetition=(k + 1, n))


def _pronk_params_for(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> PronkParams:
    """The first of a ladder from cfg.pronk to cfg.pronk_steep (parameters interpolated linearly) with
    which this jump is feasible.

    Why: the take-off speed a Go2 really reaches is bounded by its knees' torque-speed envelope, so a
    jump should ask for no more vertical impulse than its target needs; only step-ups need more.
    If none works, cfg.pronk is returned and building the jump raises its error (reachable ranges).
    """
    return _feasible_pronk_params(spec, pos, ground, cfg) or cfg.pronk


def _feasible_pronk_params(spec: PrimitiveSpec, pos: np.ndarray, ground: float,
                           cfg: ReferenceConfig) -> PronkParams | None:
    """The ladder of `_pronk_params_for`, None when no rung reaches the jump's target from pos."""
    for params in _pronk_ladder(cfg):
        try:
            _plan_from_rest(spec, pos, ground, cfg, params)
            return params
        except ValueError:
            continue
    return None


def _pronk_ladder(cfg: ReferenceConfig):
    """cfg.pronk to cfg.pronk_steep in cfg.pronk_ladder_steps, parameters interpolated linearly."""
    base, steep = cfg.pronk, cfg.pronk_steep
    for w in np.linspace(0.0, 1.0, cfg.pronk_ladder_steps):
        yield PronkParams(beta=float((1 - w) * base.beta + w * steep.beta),
                          gamma=float((1 - w) * base.gamma + w * steep.gamma),
                          stance_time=float((1 - w) * base.stance_time + w * steep.stance_time))


def _add_jump(ps: PrimitiveSpec, pos, vel, ground, cfg: ReferenceConfig, dt, pieces, terrain: TerrainBuilder,
              raw: bool = False):
    m = cfg.model
    try:
        params = _pronk_params_for(ps, pos, ground, cfg)
        v_entry, p_d, new_ground = _jump_geometry(ps, pos, ground, cfg, params)
        v0 = vel.copy()
        plan = plan_pronk(pos, v0, p_d, m, params, ground=ground)
        _require_finite(plan)
    except ValueError as e:
        # plan_pronk speaks of its start state (p0, v0): the user gets the ranges in the file's terms
        raise _JumpProblem(ps, "landing" if raw else "reach") from e
    restep, restep_time = None, cfg.jump_restep_time or 0.0
    if cfg.jump_restep_time is not None:
        # the trailing pair stepped v * period / 2 further back; it steps again only when that and the
        # jump's own stance travel together exceed what a planted leg spans
        lag = abs(v0[0]) * 0.5 * cfg.trot.period
        travel = abs(plan.p_lo[0] - plan.p0[0])
        if lag + travel > cfg.jump_restep_span:
            restep = _trailing_pair(pieces, cfg)
    x0, x_td = pos[0], plan.p_d[0]
    gap, h = ps.params.get("gap", 0.0), ps.params.get("height", 0.0)
    v_td = float(plan.v_lo[0])   # forward speed at lift-off = at touchdown
    # The ground no foot needs: from the last ground under the front feet through the stance (a re-stepped
    # front foot lands later and further on) to the first ground under the rear feet at touchdown.
    front_x = m.foot_x_front + _foot_lead(v_entry, cfg)
    if restep is not None:
        (p_s,), (v_s,), _, _ = evaluate_pronk(plan, np.array([restep_time]), m.gravity)
        front_x = max(front_x, p_s[0] - x0 + m.foot_x_front
                      + _foot_lead(v_s[0], cfg, plan.t_lo - restep_time))
    front_stance = x0 + front_x + m.foot_radius + cfg.edge_margin
    rear_touchdown = (x_td + m.foot_x_rear + _foot_lead(v_td, cfg) - m.foot_radius - cfg.edge_margin
                      - cfg.touchdown_margin)
    room = rear_touchdown - front_stance
    clears = True
    if gap > 0.0:
        if gap <= room:
            g0 = front_stance + 0.5 * (room - gap)   # centred in the foot-free span: every foot clears it
        else:
            # Still a gap under the flight (the sequence schema's meaning): from the nominal front feet
            # at take-off to before the touchdown COM, but the rear feet land in it (`rear_feet_clear`
            # False); the whole body crosses it from distance >= distance + gap - room.
            g0 = x0 + m.foot_x_front + m.foot_radius
            clears = False
            if g0 + gap > x_td:
                raise _JumpProblem(ps, "gap")
        terrain.gap(g0, g0 + gap, new_ground)
    elif abs(h) > 1e-12:
        if room < 0.0:
            raise _JumpProblem(ps, "room")
        terrain.step(front_stance + 0.5 * room, new_ground)
    try:
        seg = pronk(pos, v0, plan.p_d, m, params, dt, ground=ground, restep_legs=restep, restep_time=restep_time)
    except ValueError as e:   # restep_time outside (0, t_LO / 2]: the config's, not the file's
        raise SequenceError(f"{ps.where()}: ReferenceConfig.jump_restep_time = {restep_time:g} s does not fit "
                            f"this jump: it must be in (0, {0.5 * plan.t_lo:.3f}] s (half its stance)") from e
    seg.target.update({"distance": ps.params["distance"], "height": h, "gap": gap, "entry_speed": v_entry,
                       "rear_feet_clear": clears, "foot_free_span": [float(front_stance), float(rear_touchdown)]})
    pieces.append(_Piece(seg, None, ps.index))
    p_end, v_end = seg.end_state
    return p_end, v_end, new_ground


def _trailing_pair(pieces: list[_Piece], cfg: ReferenceConfig) -> np.ndarray | None:
    """[4] bool: the diagonal pair that a trot running into a jump left down longest, or None when the
    jump does not follow a trot (or the gait has no four-foot overlap to end on)."""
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


def _foot_lead(speed: float, cfg: ReferenceConfig, stance: float | None = None) -> float:
    """How far ahead of its nominal stance offset a foot lands at this forward speed, m (Raibert's
    speed x stance / 2, the stance capped at 2 foot_lead_time; `stance` None: the capped one)."""
    half_stance = cfg.foot_lead_time if stance is None else min(0.5 * stance, cfg.foot_lead_time)
    return float(np.clip(speed * half_stance, 0.0, cfg.foot_lead_max))


# --------------------------------------------------------------------------------------------------
# errors in the file's terms
# --------------------------------------------------------------------------------------------------

# At most this many samples in one reference (an hour at 2 ms, some 300 MB of arrays): the file bounds
# each duration and repeat count, but not how many primitives there are, nor dt.
MAX_SAMPLES = 2_000_000

_REASONS = {
    "height": "no take-off rises that high",
    "reach": "no take-off carries it there (the legs' reach over the planted feet and friction limit the stance)",
    "room": "a step needs the rear feet to land beyond where the front feet stood at take-off",
    "gap": "the gap would reach past the touchdown",
    "landing": "with transitions not optimised it starts from the height and speed of the last landing",
}


def _check_dt(dt: float) -> None:
    try:
        ok = math.isfinite(float(dt)) and float(dt) > 0.0
    except (TypeError, ValueError):
        ok = False
    if not ok:
        raise SequenceError(f"dt must be a positive, finite number of seconds, got {dt!r}")


def _file_prefix(spec: SequenceSpec) -> str:
    return f"{spec.source}: " if spec.source and spec.source != "<sequence>" else ""


class _JumpProblem(SequenceError):
    """Raised while planning a jump that cannot be built; `reason` (a key of _REASONS) says which check
    refused it. `_plan` turns it into a JumpRangeError, which knows the whole sequence."""

    def __init__(self, spec: PrimitiveSpec, reason: str) -> None:
        super().__init__(f"{spec.where()}: this jump is out of reach: {_REASONS[reason]}")
        self.spec, self.reason = spec, reason


class JumpRangeError(SequenceError):
    """A jump out of reach. Its message names the jump, what refused it, and the values of each of its
    fields (the others as given) with which it would be built there.

    The ranges take dozens of what-if plans, so they are worked out when the message is first read:
    the sampler redraws on every SequenceError and never reads one."""

    def __init__(self, sequence: SequenceSpec, spec: PrimitiveSpec, reason: str, dt: float,
                 cfg: ReferenceConfig, why: str | None = None) -> None:
        why = why or _REASONS[reason]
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


def _unreachable_reason(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> str:
    """'height' when no rung of the eq. (4) ladder even rises to the touchdown, else 'reach'."""
    for params in _pronk_ladder(cfg):
        try:
            _jump_geometry(spec, pos, ground, cfg, params)
        except _JumpProblem:
            continue
        return "reach"
    return "height"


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
                plan = _plan_pieces(self._trial(values, self.index + 1 + full_next), self.dt, self.cfg)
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


def _bisect(ok, good: float, bad: float, steps: int) -> float:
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


def _transition_error(plan: _Plan, j: int, dt: float, cfg: ReferenceConfig, label: str) -> SequenceError:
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
           else f"{_file_prefix(seq)}start.speed = {seq.start_speed:g} m/s")
    return SequenceError(f"{label}{src}, no transition {dst} {limits}")


def _solve(plans: list[_Plan], dt: float, cfg: ReferenceConfig, batched: bool) -> list:
    """Every plan's transitions, in order; a SequenceError names the first that has no solution."""
    owners = [(k, j) for k, plan in enumerate(plans) for j, p in enumerate(plan.pieces) if p.request is not None]
    requests = [plans[k].pieces[j].request for k, j in owners]
    tcfg = cfg.transition_config()

    def fail(k: int, j: int) -> SequenceError:
        label = f"sequence {k}: " if len(plans) > 1 and not _file_prefix(plans[k].spec) else ""
        return _transition_error(plans[k], j, dt, cfg, label)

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


# --------------------------------------------------------------------------------------------------
# assembly (pass 2: transitions solved, everything sampled on one grid)
# --------------------------------------------------------------------------------------------------


def _assemble(plan: _Plan, solutions: list, dt: float, cfg: ReferenceConfig) -> Reference:
    segs: list[Segment] = []
    meta: list[dict] = []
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
            pos[sel], vel[sel], acc[sel], contact[sel] = p, v, a, c
        meta.append({"type": seg.type, "t_start": float(starts[i]), "t_end": float(starts[i + 1]),
                     "target": _jsonable(seg.target), "entry": piece.entry})
    return Reference(dt=dt, t=t, pos=pos, vel=vel, acc=acc, rpy=np.zeros((n, 3)), omega=np.zeros((n, 3)),
                     contact=contact, segment=idx.astype(np.int64), segments=meta, terrain=plan.terrain,
                     pieces=segs)


def _first_lift_off_clock(params: TrotParams) -> float:
    """Gait clock at which the first diagonal pair (FL+RR) lifts off: the end of its stance."""
    return params.duty * params.period


def _lead_in_contacts(contact: np.ndarray, local_t: np.ndarray, duration: float, clock_end: float,
                      cfg: ReferenceConfig) -> np.ndarray:
    """Contacts of a landing transition whose tail already follows the next trot's gait clock.

    The clock runs backwards from `clock_end` at the transition's end; before `landing_settle` after
    touchdown (or before the lead-in) all four feet stay down, so a transition shorter than the lead-in
    gets a shorter first swing rather than an early lift-off."""
    clock = clock_end + (local_t - duration)
    gait = trot_contacts(clock, cfg.trot)
    started = (local_t >= cfg.landing_settle) & (clock >= _first_lift_off_clock(cfg.trot))
    return np.where(started[:, None], gait, contact)


def _jsonable(d: dict) -> dict:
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
                                                          and _file_prefix(sequence))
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
            raise SequenceError(f"{_file_prefix(plan.spec)}the reference would last {total:.1f} s: "
                                f"{total / dt:.3g} samples at dt = {dt:g} s, more than {MAX_SAMPLES}; "
                                "shorten the sequence or raise dt")
        out.append(_assemble(plan, mine, dt, cfg))
        k += n_req
    return out


def check_sequence(sequence: SequenceSpec | dict | str, cfg: ReferenceConfig | None = None,
                   dt: float = CONTROL_DT) -> list[dict]:
    """Raise SequenceError if a primitive of the sequence cannot be built (transitions not solved);
    otherwise return the `target` dict of each jump, in order (entry speed, touchdown, terrain flags)."""
    plan = _plan(as_spec(sequence), dt, cfg or ReferenceConfig())
    return [p.segment.target for p in plan.pieces if p.segment is not None and p.segment.type == "jump"]
