"""Pronking jump primitive: the heuristic stance acceleration of eq. (4) and the projectile of eq. (3).

Gravity convention: eq. (4) gives the *ground-force* vertical acceleration
a_g(t) = (beta + gamma t / t_LO) (1/m) sum_i phi_i(t) f_max,i >= 0; the COM accelerates at a_g - g.
Stance (all four feet, 0 <= t < t_LO) is integrated in closed form from (p0, v0); the vertical
lift-off state then fixes the flight time to the landing height through the vertical part of eq. (3),
and one constant forward/lateral acceleration over the stance is solved from its horizontal part so
the COM touches down exactly at p_d. The vertical profile does not depend on the target, which is
what lets a sequence pick the landing height and the entry speed before building the jump.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from locojump.reference.segment import CONTROL_DT, PronkTarget, Segment, check_positive
from locojump.reference.srb import PlanningModel

ALL_FEET = np.ones(4, dtype=bool)


@dataclass(frozen=True)
class PronkParams:
    """Eq. (4) parameters. Defaults: from the Go2 standing pose at rest the COM crouches about 1.5 cm and
    lifts off at v_z = 1.28 m/s (0.3 s of flight on level ground). Why not a higher jump: near lift-off
    the knees extend at close to their 15.7 rad/s limit, where the motors' torque-speed envelope leaves
    little torque; with the earlier (0.03, 0.72, 0.30) the Go2 reached only ~1.2 of the 1.77 m/s asked."""

    beta: float = 0.12
    gamma: float = 0.50
    stance_time: float = 0.25  # t_LO, s

    def __post_init__(self) -> None:
        if not (np.isfinite(self.beta) and np.isfinite(self.gamma) and self.beta >= 0.0
                and self.beta + self.gamma >= 0.0):
            raise ValueError(
                f"pronk needs beta >= 0 and beta + gamma >= 0 (the ground only pushes), "
                f"got beta={self.beta}, gamma={self.gamma}"
            )
        check_positive("pronk stance_time", self.stance_time)


@dataclass(frozen=True)
class StanceProfile:
    """The vertical stance of eq. (4) from a given start, independent of the target."""

    z0: float
    vz0: float
    a0: float       # COM vertical acceleration at t = 0: beta A - g
    jerk: float     # gamma A / t_LO
    t_lo: float
    a_ground_min: float  # smallest ground-force acceleration over the stance

    def z(self, t: np.ndarray) -> np.ndarray:
        return self.z0 + self.vz0 * t + 0.5 * self.a0 * t**2 + self.jerk * t**3 / 6.0

    def vz(self, t: np.ndarray) -> np.ndarray:
        return self.vz0 + self.a0 * t + 0.5 * self.jerk * t**2

    def az(self, t: np.ndarray) -> np.ndarray:
        return self.a0 + self.jerk * t

    def extrema_z(self) -> tuple[float, float]:
        """(min, max) of z over [0, t_LO]: endpoints and the roots of v_z (closed form)."""
        cand = [0.0, self.t_lo]
        if abs(self.jerk) > 1e-12:
            disc = self.a0**2 - 2.0 * self.jerk * self.vz0
            if disc >= 0.0:
                cand += [(-self.a0 + s * np.sqrt(disc)) / self.jerk for s in (-1.0, 1.0)]
        elif abs(self.a0) > 1e-12:
            cand.append(-self.vz0 / self.a0)
        ts = np.array([c for c in cand if 0.0 <= c <= self.t_lo])
        zs = self.z(ts)
        return float(zs.min()), float(zs.max())


def stance_profile(p0: np.ndarray, v0: np.ndarray, model: PlanningModel,
                   params: PronkParams) -> StanceProfile:
    """Vertical stance from eq. (4) with phi_i = 1 for all four feet."""
    a_scale = model.f_max_total / model.mass
    return StanceProfile(
        z0=float(p0[2]), vz0=float(v0[2]), a0=params.beta * a_scale - model.gravity,
        jerk=params.gamma * a_scale / params.stance_time, t_lo=params.stance_time,
        a_ground_min=min(params.beta, params.beta + params.gamma) * a_scale,
    )


def flight_time(vz_lo: float, z_lo: float, z_td: float, g: float) -> float | None:
    """The later root of z_td = z_lo + vz_lo dt - g dt^2 / 2, or None when z_td is above the apex."""
    disc = vz_lo * vz_lo + 2.0 * g * (z_lo - z_td)
    if disc < 0.0:
        return None
    return float((vz_lo + np.sqrt(disc)) / g)


@dataclass(frozen=True)
class PronkPlan:
    """The solved jump: stance acceleration, lift-off and touchdown states."""

    p0: np.ndarray
    v0: np.ndarray
    p_d: np.ndarray
    a_xy: np.ndarray        # [2] constant forward/lateral COM acceleration during stance
    stance: StanceProfile
    t_lo: float
    t_fl: float
    p_lo: np.ndarray
    v_lo: np.ndarray
    v_td: np.ndarray

    @property
    def duration(self) -> float:
        return self.t_lo + self.t_fl


def horizontal_span(t_lo: float, t_fl: float) -> tuple[float, float]:
    """(c0, c1) of x_td - x0 = v0 (t_lo + t_fl) + a * k with k = t_lo (t_lo / 2 + t_fl)."""
    return t_lo + t_fl, t_lo * (0.5 * t_lo + t_fl)


def _reach_message(p0, v0, model: PlanningModel, params: PronkParams, ground: float, why: str) -> str:
    """The reachable distances/heights from this start, for the error message."""
    st = stance_profile(p0, v0, model, params)
    vz_lo, z_lo = float(st.vz(st.t_lo)), float(st.z(st.t_lo))
    speed = float(np.hypot(v0[0], v0[1]))
    parts = [f"pronk from p0={np.round(p0, 3).tolist()}, v0={np.round(v0, 3).tolist()} "
             f"(beta={params.beta}, gamma={params.gamma}, t_LO={params.stance_time} s) cannot reach "
             f"the target: {why}."]
    ok_vertical = vz_lo > 0.0 and vz_lo <= model.takeoff_speed_max
    lo_z, hi_z = st.extrema_z()
    ok_vertical &= lo_z >= ground + model.z_min - 1e-9 and hi_z <= ground + model.z_max + 1e-9
    if not ok_vertical:
        parts.append(f" From this start state no target is reachable (lift-off v_z={vz_lo:.3f} m/s must "
                     f"be in (0, {model.takeoff_speed_max:.3f}], stance COM height [{lo_z - ground:.3f}, "
                     f"{hi_z - ground:.3f}] m above ground must stay in [{model.z_min:.3f}, "
                     f"{model.z_max:.3f}]).")
        return "".join(parts)
    apex = z_lo + vz_lo**2 / (2.0 * model.gravity)
    parts.append(f" Reachable touchdown heights: p_z <= {apex:.3f} m "
                 f"(apex; {apex - z_lo:.3f} m above lift-off).")
    a_max = _a_xy_limit(speed, st, model, params)
    for dz in (0.0, min(0.10, apex - z_lo)):
        t_fl = flight_time(vz_lo, z_lo, z_lo + dz, model.gravity)
        if t_fl is None or a_max is None:
            continue
        c0, c1 = horizontal_span(st.t_lo, t_fl)
        parts.append(f" At touchdown {dz:+.3f} m from lift-off height, forward distances "
                     f"[{speed * c0 - a_max[0] * c1:.3f}, {speed * c0 + a_max[1] * c1:.3f}] m.")
    if a_max is None:
        parts.append(" No forward acceleration keeps the stance travel within the legs' span.")
    return "".join(parts)


def _a_xy_limit(speed: float, st: StanceProfile, model: PlanningModel,
                params: PronkParams) -> tuple[float, float] | None:
    """(decel, accel) magnitudes allowed along the motion: friction mu a_g,min and stance travel."""
    t = params.stance_time
    fr = model.mu * st.a_ground_min
    # |speed t + a t^2 / 2| <= stance_travel_max
    hi = min(fr, 2.0 * (model.stance_travel_max - speed * t) / t**2)
    lo = min(fr, 2.0 * (model.stance_travel_max + speed * t) / t**2)
    if hi < -lo:
        return None
    return lo, hi


def plan_pronk(p0: np.ndarray, v0: np.ndarray, p_d: np.ndarray, model: PlanningModel,
               params: PronkParams | None = None, ground: float | None = None) -> PronkPlan:
    """Solve eq. (3)-(4) for a jump from (p0, v0) touching down with the COM at p_d.

    `ground` is the ground height under the stance (default: p0_z - stance height). Raises ValueError
    naming the reachable distances and heights when the target is out of reach.
    """
    params = params or PronkParams()
    p0, v0, p_d = (np.asarray(a, dtype=float).reshape(3) for a in (p0, v0, p_d))
    for name, a in (("p0", p0), ("v0", v0), ("p_d", p_d)):
        if not np.all(np.isfinite(a)):
            raise ValueError(f"pronk {name} must be finite, got {a.tolist()}")
    ground = float(p0[2] - model.stance_height) if ground is None else float(ground)
    out = _solve_pronk(p0, v0, p_d, model, params, ground)
    if isinstance(out, str):
        raise ValueError(_reach_message(p0, v0, model, params, ground, out))
    return out


def try_plan_pronk(p0: np.ndarray, v0: np.ndarray, p_d: np.ndarray, model: PlanningModel, params: PronkParams,
                   ground: float) -> PronkPlan | None:
    """:func:`plan_pronk`, None where it would raise. Why: a planner that tries many parameters and starts
    only asks whether a jump is reachable; a miss is an answer there, not an error to catch."""
    p0, v0, p_d = (np.asarray(a, dtype=float).reshape(3) for a in (p0, v0, p_d))
    if not all(np.all(np.isfinite(a)) for a in (p0, v0, p_d)):
        return None
    out = _solve_pronk(p0, v0, p_d, model, params, float(ground))
    return None if isinstance(out, str) else out


def _solve_pronk(p0: np.ndarray, v0: np.ndarray, p_d: np.ndarray, model: PlanningModel, params: PronkParams,
                 ground: float) -> PronkPlan | str:
    """The plan of :func:`plan_pronk` for finite [3] p0, v0, p_d, or why the target is out of reach."""
    st = stance_profile(p0, v0, model, params)
    t_lo = params.stance_time
    vz_lo, z_lo = float(st.vz(t_lo)), float(st.z(t_lo))
    if vz_lo <= 0.0:
        return f"not enough impulse (lift-off v_z={vz_lo:.3f} m/s)"
    if vz_lo > model.takeoff_speed_max:
        return (f"lift-off v_z={vz_lo:.3f} m/s exceeds the leg extension speed "
                f"{model.takeoff_speed_max:.3f} m/s")
    lo_z, hi_z = st.extrema_z()
    if hi_z > ground + model.z_max + 1e-9:
        return (f"lift-off height {hi_z - ground:.3f} m above ground is beyond the legs' reach "
                f"{model.z_max:.3f} m")
    if lo_z < ground + model.z_min - 1e-9:
        return f"the stance crouches to {lo_z - ground:.3f} m above ground, below {model.z_min:.3f} m"
    t_fl = flight_time(vz_lo, z_lo, float(p_d[2]), model.gravity)
    if t_fl is None:
        return f"touchdown height {p_d[2]:.3f} m is above the apex (negative discriminant)"
    c0, c1 = horizontal_span(t_lo, t_fl)
    a_xy = (p_d[:2] - p0[:2] - v0[:2] * c0) / c1
    a_ground_min = st.a_ground_min
    if np.hypot(*a_xy) > model.mu * a_ground_min + 1e-9:
        return (f"forward/lateral acceleration {np.hypot(*a_xy):.3f} m/s^2 exceeds friction "
                f"mu*a_z,min = {model.mu}*{a_ground_min:.3f} = {model.mu * a_ground_min:.3f} m/s^2")
    travel = v0[:2] * t_lo + 0.5 * a_xy * t_lo**2
    if np.hypot(*travel) > model.stance_travel_max + 1e-9:
        return (f"the COM would travel {np.hypot(*travel):.3f} m over the planted feet, more than the "
                f"legs span ({model.stance_travel_max:.3f} m)")
    p_lo = np.array([*(p0[:2] + travel), z_lo])
    v_lo = np.array([*(v0[:2] + a_xy * t_lo), vz_lo])
    v_td = np.array([v_lo[0], v_lo[1], vz_lo - model.gravity * t_fl])
    return PronkPlan(p0=p0, v0=v0, p_d=p_d, a_xy=a_xy, stance=st, t_lo=t_lo, t_fl=t_fl,
                     p_lo=p_lo, v_lo=v_lo, v_td=v_td)


def evaluate_pronk(plan: PronkPlan, t: np.ndarray, g: float):
    """(pos, vel, acc, contact) of a planned jump at local times t in [0, t_LO + t_FL]."""
    t = np.asarray(t, dtype=float).reshape(-1)
    st = plan.stance
    stance = t < plan.t_lo
    ts = np.minimum(t, plan.t_lo)
    tf = np.maximum(t - plan.t_lo, 0.0)
    pos = np.empty((t.size, 3))
    vel = np.empty((t.size, 3))
    acc = np.zeros((t.size, 3))
    pos[:, :2] = plan.p0[:2] + plan.v0[:2] * ts[:, None] + 0.5 * plan.a_xy * ts[:, None] ** 2
    pos[:, :2] += plan.v_lo[:2] * tf[:, None]
    vel[:, :2] = np.where(stance[:, None], plan.v0[:2] + plan.a_xy * ts[:, None], plan.v_lo[:2])
    acc[:, :2] = np.where(stance[:, None], plan.a_xy, 0.0)
    pos[:, 2] = np.where(stance, st.z(ts), plan.p_lo[2] + plan.v_lo[2] * tf - 0.5 * g * tf**2)
    vel[:, 2] = np.where(stance, st.vz(ts), plan.v_lo[2] - g * tf)
    acc[:, 2] = np.where(stance, st.az(ts), -g)
    contact = np.repeat(stance[:, None], 4, axis=1)
    return pos, vel, acc, contact


def pronk(p0: np.ndarray, v0: np.ndarray, p_d: np.ndarray, model: PlanningModel,
          params: PronkParams | None = None, dt: float = CONTROL_DT, t_offset: float = 0.0,
          ground: float | None = None, restep_legs: np.ndarray | None = None,
          restep_time: float = 0.0) -> Segment:
    """The jump as a Segment: stance on all four feet to lift-off, then flight to touchdown at p_d.

    `restep_legs` [4] bool (with `restep_time` in (0, t_LO / 2]): these legs swing at the start of the
    stance and touch down `restep_time` into it (the diagonal pair a trot left far behind steps under
    the body again). The vertical profile keeps eq. (4) with every phi_i = 1: in the first part of the
    stance it asks for so little force (beta + gamma t / t_LO of the four legs' f_max) that the other
    two legs carry it within their own f_max.
    """
    plan = plan_pronk(p0, v0, p_d, model, params, ground)
    restep = np.zeros(4, dtype=bool) if restep_legs is None else np.asarray(restep_legs, dtype=bool).reshape(4)
    if restep.any() and not (np.isfinite(restep_time) and 0.0 < restep_time <= 0.5 * plan.t_lo):
        raise ValueError(f"pronk restep_time must be in (0, t_LO/2 = {0.5 * plan.t_lo:.3f}] s, "
                         f"got {restep_time}")

    def evaluate(t: np.ndarray):
        pos, vel, acc, contact = evaluate_pronk(plan, t, model.gravity)
        if restep.any():
            stepping = (np.asarray(t, dtype=float).reshape(-1) < restep_time)[:, None] & restep
            contact = contact & ~stepping
        return pos, vel, acc, contact

    target: PronkTarget = {"p_d": plan.p_d.tolist(), "t_lo": plan.t_lo, "t_fl": plan.t_fl,
              "v_lo": plan.v_lo.tolist(), "v_td": plan.v_td.tolist(), "a_xy": plan.a_xy.tolist(),
              "restep_legs": restep.tolist(), "restep_time": float(restep_time if restep.any() else 0.0)}
    seg = Segment("jump", plan.duration, evaluate, target, dt, t_offset)
    seg.plan = plan  # type: ignore[attr-defined]
    return seg
