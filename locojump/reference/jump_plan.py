"""Whether and how a jump of a sequence is reachable from a start: its geometry, the ladder of eq. (4)
parameters, the crouch before it and the Raibert lead of the feet around it.

Every check here returns a value (None: out of reach) rather than raising: the planner tries many
parameters and starts, and a miss is an answer there, not an error.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import NamedTuple

import numpy as np

from locojump.reference.config import ReferenceConfig
from locojump.reference.pronk import (
    PronkParams,
    PronkPlan,
    flight_time,
    horizontal_span,
    stance_profile,
    try_plan_pronk,
)
from locojump.reference.sequence import PrimitiveSpec


class JumpGeometry(NamedTuple):
    """Where a jump started at rest vertically goes, with given eq. (4) parameters."""

    v_entry: float
    """Forward speed it starts with."""
    p_d: np.ndarray
    """[3] touchdown COM position."""
    ground: float
    """Ground height after it."""


class JumpRung(NamedTuple):
    """A jump that reaches its target from rest at its own entry speed: the eq. (4) parameters and the plan."""

    params: PronkParams
    v_entry: float
    plan: PronkPlan


def jump_geometry(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig,
                  pp: PronkParams) -> JumpGeometry | None:
    """The geometry of a jump started at rest vertically at pos; None when its touchdown lies above the
    flight's apex with these parameters."""
    m = cfg.model
    d, h = spec.params["distance"], spec.params.get("height", 0.0)
    st = stance_profile(pos, np.zeros(3), m, pp)
    z_lo, vz_lo = float(st.z(pp.stance_time)), float(st.vz(pp.stance_time))
    z_td = z_lo + h
    if h > 0.0 and cfg.step_up_touchdown_at_stance:
        z_td = min(z_td, ground + h + m.stance_height)
    t_fl = flight_time(vz_lo, z_lo, z_td, m.gravity) if vz_lo > 0 else None
    if t_fl is None:
        return None
    span, accel_span = horizontal_span(pp.stance_time, t_fl)
    v_entry = d / span
    if cfg.jump_entry_speed_max is not None and v_entry > cfg.jump_entry_speed_max:
        a_friction = cfg.jump_friction_use * m.mu * st.a_ground_min
        v_entry = max(cfg.jump_entry_speed_max, (d - a_friction * accel_span) / span)
    p_d = np.array([pos[0] + d, pos[1], z_td])
    return JumpGeometry(v_entry, p_d, ground + h)


def plan_is_finite(plan: PronkPlan) -> bool:
    """False for a plan with inf/NaN in it. Why: distances near the float range overflow (inf - inf), and
    plan_pronk's checks (a NaN compares False) would pass such a plan on."""
    parts = (plan.a_xy, plan.p_lo, plan.v_lo, plan.v_td, [plan.t_fl])
    return all(np.all(np.isfinite(a)) for a in parts)


def plan_from_rest(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig,
                   params: PronkParams) -> JumpRung | None:
    """The jump started at pos at its own entry speed with these parameters; None when out of reach."""
    geo = jump_geometry(spec, pos, ground, cfg, params)
    if geo is None:
        return None
    plan = try_plan_pronk(pos, np.array([geo.v_entry, 0.0, 0.0]), geo.p_d, cfg.model, params, ground)
    if plan is None or not plan_is_finite(plan):
        return None
    return JumpRung(params, geo.v_entry, plan)


def pronk_ladder(cfg: ReferenceConfig) -> Iterator[PronkParams]:
    """cfg.pronk to cfg.pronk_steep in cfg.pronk_ladder_steps, parameters interpolated linearly."""
    base, steep = cfg.pronk, cfg.pronk_steep
    for w in np.linspace(0.0, 1.0, cfg.pronk_ladder_steps):
        yield PronkParams(beta=float((1 - w) * base.beta + w * steep.beta),
                          gamma=float((1 - w) * base.gamma + w * steep.gamma),
                          stance_time=float((1 - w) * base.stance_time + w * steep.stance_time))


def feasible_jump(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> JumpRung | None:
    """The first rung of the ladder with which this jump reaches its target from pos; None when none does.

    Why a ladder: the take-off speed a Go2 really reaches is bounded by its knees' torque-speed envelope,
    so a jump should ask for no more vertical impulse than its target needs; only step-ups need more.
    """
    for params in pronk_ladder(cfg):
        rung = plan_from_rest(spec, pos, ground, cfg, params)
        if rung is not None:
            return rung
    return None


def pronk_params_for(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> PronkParams:
    """The parameters of :func:`feasible_jump`, or cfg.pronk when no rung works (building the jump then
    reports it)."""
    rung = feasible_jump(spec, pos, ground, cfg)
    return cfg.pronk if rung is None else rung.params


def unreachable_reason(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig) -> str:
    """Why no rung reaches the jump: 'height' when none even rises to the touchdown, else 'reach'."""
    if any(jump_geometry(spec, pos, ground, cfg, params) is not None for params in pronk_ladder(cfg)):
        return "reach"
    return "height"


def foot_lead(speed: float, cfg: ReferenceConfig, stance: float | None = None) -> float:
    """How far ahead of its nominal stance offset a foot lands at this forward speed, m (Raibert's
    speed x stance / 2, the stance capped at 2 foot_lead_time; `stance` None: the capped one)."""
    half_stance = cfg.foot_lead_time if stance is None else min(0.5 * stance, cfg.foot_lead_time)
    return float(np.clip(speed * half_stance, 0.0, cfg.foot_lead_max))


def jump_crouch(spec: PrimitiveSpec, pos: np.ndarray, ground: float, cfg: ReferenceConfig,
                rung: JumpRung) -> tuple[float, JumpRung | None]:
    """How far the trot into this jump crouches (ReferenceConfig.jump_crouch_max), m, and the jump from the
    crouched start (None when it does not crouch). `rung` is the jump from pos, uncrouched.

    The depth is 0 when the feet planted at the stance's start reach the lift-off height anyway, or when
    the jump would need other eq. (4) parameters from the crouched start. A jump that does not climb is
    the same from lower down (eq. (4) is invariant to the start height and its flight ends `height` below
    the lift-off), so the depth closes the reach gap exactly. A step-up climbs further from a crouch, which
    shortens its flight and raises its entry speed and stance travel; its depth is the one computed from
    the uncrouched plan (once: iterating does not converge), halved if the crouched jump is out of reach,
    and narrows the gap without closing it."""
    if not cfg.jump_crouch_max:
        return 0.0, None
    m = cfg.model
    params, v_entry, plan = rung
    behind = abs(plan.p_lo[0] - plan.p0[0]) - foot_lead(v_entry, cfg)
    # a step down keeps the fallback margin: its touchdown and landing transition sit lower by the crouch,
    # and the deepest drops that built with it found no landing transition (ReferenceConfig.reach_margin)
    margin = cfg.reach_margin if spec.params.get("height", 0.0) >= 0.0 else (cfg.reach_margin_fallback or 0.0)
    need = (plan.p_lo[2] - ground) - (float(m.reach_height(behind)) - margin)
    # the crouched stance's lowest point must stay within the planning model's height band
    above_floor = stance_profile(pos, np.zeros(3), m, params).extrema_z()[0] - (ground + m.z_min)
    depth = float(min(need, cfg.jump_crouch_max, above_floor))
    for d in (depth, 0.5 * depth):
        if d <= 1e-4:
            break
        low = feasible_jump(spec, pos - np.array([0.0, 0.0, d]), ground, cfg)
        if low is not None and low.params == params:
            return d, low
    return 0.0, None
