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
from dataclasses import dataclass, field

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
from locojump.reference.sequence import PrimitiveSpec, SequenceError, SequenceSpec, as_spec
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
        apex = vz_lo**2 / (2 * m.gravity) if vz_lo > 0 else 0.0
        raise SequenceError(f"{spec.where()}: jump height {h} m is out of reach: with the pronk parameters "
                            f"(beta={pp.beta}, gamma={pp.gamma}, t_LO={pp.stance_time} s) the COM rises "
                            f"at most {apex:.3f} m above lift-off; allowed heights are <= {apex:.3f} m")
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
    return v_entry, plan_pronk(pos, np.array([v_entry, 0.0, 0.0]), p_d, cfg.model, params, ground=ground)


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
    m = cfg.model
    pos = np.array([0.0, 0.0, m.stance_height])
    vel = np.array([spec.start_speed, 0.0, 0.0])
    ground = 0.0
    pieces: list[_Piece] = []
    terrain = TerrainBuilder(-cfg.terrain_margin)
    pending_trot: PrimitiveSpec | None = None
    settled = True      # at stance height over the ground with v_z = 0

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

    def flush_trot(v_end: float | None, before_jump: bool = False, crouch: float = 0.0) -> None:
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
            raise SequenceError(f"{ps.where()}: {e} (lengthen it or raise trot accel)") from e
        pieces.append(_Piece(seg, None, ps.index))
        pos, vel = seg.end_state

    for ps in _expand(spec.primitives):
        if ps.type == "trot" and ps.params["speed"] > cfg.trot_speed_max:
            raise SequenceError(f"{ps.where()}: trot speed {ps.params['speed']} m/s is above the allowed "
                                f"{cfg.trot_speed_max} m/s")
        start_pos = pos.copy() if settled else np.array([pos[0], pos[1], ground + m.stance_height])
        r = _entry_speed(ps, start_pos, ground, cfg)
        crouch = 0.0
        # a jump that a trot (or an approach trot) runs into may start from a crouch at its end
        if ps.type == "jump" and settled and (pending_trot is not None or
                                              (cfg.approach_by_trot and abs(vel[0] - r) > 1e-9)):
            crouch = _jump_crouch(ps, start_pos, ground, cfg)
            if crouch > 0.0:
                start_pos = start_pos - np.array([0.0, 0.0, crouch])
                r = _entry_speed(ps, start_pos, ground, cfg)
        if pending_trot is not None:
            flush_trot(r, before_jump=ps.type == "jump", crouch=crouch)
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
            pos, vel, ground = _add_jump(ps, pos, vel, ground, cfg, dt, pieces, terrain)
            settled = False
    flush_trot(None)
    if not settled and cfg.optimize_transitions:
        add_transition(0.0, -1)
    return _Plan(pieces, terrain.finish(pos[0] + cfg.terrain_margin))


def _expand(prims: tuple[PrimitiveSpec, ...]):
    for ps in prims:
        for _ in range(int(ps.params.get("repeat", 1))):
            yield ps


def _pronk_params_for(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> PronkParams:
    """The first of a ladder from cfg.pronk to cfg.pronk_steep (parameters interpolated linearly) with
    which this jump is feasible.

    Why: the take-off speed a Go2 really reaches is bounded by its knees' torque-speed envelope, so a
    jump should ask for no more vertical impulse than its target needs; only step-ups need more.
    If none works, cfg.pronk is returned and building the jump raises its error (reachable ranges).
    """
    base, steep = cfg.pronk, cfg.pronk_steep
    for w in np.linspace(0.0, 1.0, cfg.pronk_ladder_steps):
        params = PronkParams(beta=float((1 - w) * base.beta + w * steep.beta),
                             gamma=float((1 - w) * base.gamma + w * steep.gamma),
                             stance_time=float((1 - w) * base.stance_time + w * steep.stance_time))
        try:
            _plan_from_rest(spec, pos, ground, cfg, params)
            return params
        except ValueError:
            continue
    return base


def _add_jump(ps: PrimitiveSpec, pos, vel, ground, cfg: ReferenceConfig, dt, pieces, terrain: TerrainBuilder):
    m = cfg.model
    try:
        params = _pronk_params_for(ps, pos, ground, cfg)
        v_entry, p_d, new_ground = _jump_geometry(ps, pos, ground, cfg, params)
        v0 = vel.copy()
        plan = plan_pronk(pos, v0, p_d, m, params, ground=ground)
    except ValueError as e:
        if isinstance(e, SequenceError):
            raise
        mode = "" if cfg.optimize_transitions else " (unoptimised: it starts from the raw landing)"
        raise SequenceError(f"{ps.where()}: jump{mode}: {e}") from e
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
                raise SequenceError(
                    f"{ps.where()}: a gap of {gap} m starting at the front feet ({g0 - x0:.3f} m past the "
                    f"jump start) ends {g0 + gap - x0:.3f} m ahead, past the touchdown at {x_td - x0:.3f} m; "
                    f"allowed gaps for this distance are <= {max(x_td - g0, 0.0):.3f} m (or jump further)")
        terrain.gap(g0, g0 + gap, new_ground)
    elif abs(h) > 1e-12:
        if room < 0.0:
            raise SequenceError(
                f"{ps.where()}: a {h} m step needs the rear feet to land past where the front feet stood: "
                f"distance must be >= {ps.params['distance'] - room:.3f} m")
        terrain.step(front_stance + 0.5 * room, new_ground)
    try:
        seg = pronk(pos, v0, plan.p_d, m, params, dt, ground=ground, restep_legs=restep, restep_time=restep_time)
    except ValueError as e:
        raise SequenceError(f"{ps.where()}: jump: {e} (ReferenceConfig.jump_restep_time)") from e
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
    if not dt > 0.0:
        raise ValueError(f"dt must be positive, got {dt}")
    plans = [_plan(as_spec(s), dt, cfg) for s in sequences]
    requests = [p.request for plan in plans for p in plan.pieces if p.request is not None]
    try:
        sols = solve_requests(requests, cfg.transition_config(), batched=batched)
    except ValueError as e:
        raise SequenceError(str(e)) from e
    out, k = [], 0
    for plan in plans:
        n_req = sum(p.request is not None for p in plan.pieces)
        out.append(_assemble(plan, sols[k:k + n_req], dt, cfg))
        k += n_req
    return out


def check_sequence(sequence: SequenceSpec | dict | str, cfg: ReferenceConfig | None = None,
                   dt: float = CONTROL_DT) -> list[dict]:
    """Raise SequenceError if a primitive of the sequence cannot be built (transitions not solved);
    otherwise return the `target` dict of each jump, in order (entry speed, touchdown, terrain flags)."""
    plan = _plan(as_spec(sequence), dt, cfg or ReferenceConfig())
    return [p.segment.target for p in plan.pieces if p.segment is not None and p.segment.type == "jump"]
