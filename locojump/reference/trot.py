"""Trotting and standing primitives (report section II-C): forward motion only, body at constant height
(a trot into a jump may crouch at its end, see :func:`trot`).

Trot: a trapezoidal forward-velocity profile (ramp from the start speed to the commanded speed at a
bounded acceleration, cruise, ramp to the end speed) with the diagonal pairs FL+RR and FR+RL
alternating. Stand: hold the position on all four feet. Lateral and vertical velocity are zero.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from locojump.reference.segment import CONTROL_DT, Segment, StandTarget, TrotTarget, check_positive

DIAGONAL_A = np.array([True, False, False, True])   # FL + RR
DIAGONAL_B = np.array([False, True, True, False])   # FR + RL


@dataclass(frozen=True)
class TrotParams:
    """Gait timing and the ramp acceleration. period: one cycle of both diagonal pairs; duty: the
    stance fraction of each pair (above 0.5 both pairs are briefly down together)."""

    period: float = 0.4
    duty: float = 0.6
    accel: float = 1.5   # m/s^2, trapezoid ramp acceleration

    def __post_init__(self) -> None:
        check_positive("trot period", self.period)
        if not 0.0 < self.duty <= 1.0:
            raise ValueError(f"trot duty must be in (0, 1], got {self.duty}")
        check_positive("trot accel", self.accel)


@dataclass(frozen=True)
class TrapezoidProfile:
    """v(t): linear from v_start to v_cruise over t1, cruise, linear to v_end over the last t3."""

    v_start: float
    v_cruise: float
    v_end: float
    duration: float
    t1: float
    t3: float

    def velocity(self, t: np.ndarray) -> np.ndarray:
        t = np.clip(t, 0.0, self.duration)
        t_dec = self.duration - self.t3
        up = self.v_start + (self.v_cruise - self.v_start) * np.divide(t, self.t1, out=np.ones_like(t),
                                                                       where=self.t1 > 0)
        down = self.v_cruise + (self.v_end - self.v_cruise) * np.divide(
            t - t_dec, self.t3, out=np.zeros_like(t), where=self.t3 > 0)
        return np.where(t < self.t1, up, np.where(t > t_dec, down, self.v_cruise))

    def acceleration(self, t: np.ndarray) -> np.ndarray:
        a1 = (self.v_cruise - self.v_start) / self.t1 if self.t1 > 0 else 0.0
        a3 = (self.v_end - self.v_cruise) / self.t3 if self.t3 > 0 else 0.0
        return np.where(t < self.t1, a1, np.where(t > self.duration - self.t3, a3, 0.0))

    def distance(self, t: np.ndarray) -> np.ndarray:
        """Integral of v from 0 to t (piecewise quadratic, exact)."""
        t = np.clip(t, 0.0, self.duration)
        t_dec = self.duration - self.t3
        ta = np.minimum(t, self.t1)
        d = self.v_start * ta + 0.5 * (self.v_cruise - self.v_start) * np.divide(
            ta**2, self.t1, out=np.zeros_like(ta), where=self.t1 > 0)
        d += self.v_cruise * np.clip(np.minimum(t, t_dec) - self.t1, 0.0, None)
        tb = np.clip(t - t_dec, 0.0, None)
        d += self.v_cruise * tb + 0.5 * (self.v_end - self.v_cruise) * np.divide(
            tb**2, self.t3, out=np.zeros_like(tb), where=self.t3 > 0)
        return d


def trapezoid(v_start: float, v_cruise: float, v_end: float, duration: float,
              accel: float) -> TrapezoidProfile:
    """The profile, or a ValueError naming the shortest duration the ramps need at this acceleration."""
    if not (np.isfinite(duration) and duration > 0.0):
        raise ValueError(f"trot duration must be positive, got {duration}")
    t1 = abs(v_cruise - v_start) / accel
    t3 = abs(v_cruise - v_end) / accel
    if t1 + t3 > duration + 1e-12:
        raise ValueError(
            f"trot of {duration:.3f} s cannot go {v_start:.3f} -> {v_cruise:.3f} -> {v_end:.3f} m/s at "
            f"{accel} m/s^2: the ramps need at least {t1 + t3:.3f} s"
        )
    return TrapezoidProfile(v_start, v_cruise, v_end, duration, t1, t3)


def duration_ending_on_four_feet(duration: float, params: TrotParams, clock_start: float = 0.0) -> float:
    """The shortest trot of at least `duration` that ends as both diagonal pairs have been down
    together for their whole overlap ((duty - 1/2) of a period, every half period). `clock_start` is
    the gait clock at the trot's start (see :func:`trot`).

    Why: a pronk's stance needs all four feet on the ground at its first step; ending the trot in
    the middle of a swing makes the jump push off on one diagonal pair, which rolls the body.
    """
    overlap = (params.duty - 0.5) * params.period
    if overlap <= 0.0:
        return float(duration)
    half = 0.5 * params.period
    # the ends of the overlaps lie at gait clock k * half + overlap
    k = np.ceil((clock_start + duration - overlap) / half - 1e-9)
    while k * half + overlap - clock_start < duration - 1e-9:
        k += 1
    return float(max(k * half + overlap - clock_start, 0.0))


def trot_contacts(t: np.ndarray, params: TrotParams) -> np.ndarray:
    """[T, 4] bool at gait clock t: pair FL+RR in stance for the first `duty` of each period, FR+RL
    half a period later (t may be negative: the pattern is periodic)."""
    phase = np.mod(np.asarray(t, dtype=float) / params.period, 1.0)
    a = phase < params.duty
    b = np.mod(phase + 0.5, 1.0) < params.duty
    return np.where(a[:, None], DIAGONAL_A, False) | np.where(b[:, None], DIAGONAL_B, False)


def crouch_ramp(depth: float, ramp_time: float, duration: float):
    """(dz, dvz, daz)(t): a quintic lowering by `depth` over the last `ramp_time` of `duration`, with
    zero velocity and acceleration at both ends, so the reference stays continuous in p, v and a."""
    if depth == 0.0:
        return lambda t: (np.zeros_like(t), np.zeros_like(t), np.zeros_like(t))
    if not (np.isfinite(depth) and depth > 0.0):
        raise ValueError(f"trot crouch depth must be >= 0, got {depth}")
    if not (np.isfinite(ramp_time) and 0.0 < ramp_time <= duration):
        raise ValueError(f"trot crouch time must be in (0, duration = {duration:.3f}] s, got {ramp_time}")

    def ramp(t: np.ndarray):
        s = np.clip((t - (duration - ramp_time)) / ramp_time, 0.0, 1.0)
        h = s**3 * (10.0 - 15.0 * s + 6.0 * s**2)
        dh = 30.0 * s**2 * (1.0 - s) ** 2 / ramp_time
        ddh = 60.0 * s * (1.0 - s) * (1.0 - 2.0 * s) / ramp_time**2
        return depth * h, depth * dh, depth * ddh
    return ramp


def trot(p0: np.ndarray, v_start: float, v_cruise: float, v_end: float, duration: float,
         params: TrotParams | None = None, dt: float = CONTROL_DT, t_offset: float = 0.0,
         clock_start: float = 0.0, crouch: float = 0.0, crouch_time: float = 0.0) -> Segment:
    """Trot forward along x from p0 (held height and lateral position).

    `crouch` > 0 lowers the body by that much over the last `crouch_time` of the trot (a quintic, so
    p, v and a stay continuous): the wind-up of a jump whose planted feet could not otherwise reach its
    lift-off height (see ReferenceConfig.jump_crouch_max).

    `clock_start` is the gait clock of :func:`trot_contacts` at the trot's start: 0 starts with both
    pairs down and FR+RL about to lift; a trot whose gait began earlier (inside a landing) passes the
    clock it has reached.
    """
    params = params or TrotParams()
    p0 = np.asarray(p0, dtype=float).reshape(3)
    prof = trapezoid(float(v_start), float(v_cruise), float(v_end), float(duration), params.accel)
    lower = crouch_ramp(float(crouch), float(crouch_time), float(duration))

    def evaluate(t: np.ndarray):
        t = np.asarray(t, dtype=float).reshape(-1)
        pos = np.repeat(p0[None], t.size, axis=0)
        pos[:, 0] += prof.distance(t)
        vel = np.zeros((t.size, 3))
        vel[:, 0] = prof.velocity(t)
        acc = np.zeros((t.size, 3))
        acc[:, 0] = prof.acceleration(t)
        dz, dvz, daz = lower(t)
        pos[:, 2] -= dz
        vel[:, 2] -= dvz
        acc[:, 2] -= daz
        return pos, vel, acc, trot_contacts(t + clock_start, params)

    target: TrotTarget = {"speed": float(v_cruise), "v_start": float(v_start), "v_end": float(v_end),
              "distance": float(prof.distance(np.array([duration]))[0]), "period": params.period,
              "duty": params.duty, "clock_start": float(clock_start), "crouch": float(crouch)}
    seg = Segment("trot", float(duration), evaluate, target, dt, t_offset)
    seg.profile = prof  # type: ignore[attr-defined]
    return seg


def stand(p0: np.ndarray, duration: float, dt: float = CONTROL_DT, t_offset: float = 0.0) -> Segment:
    """Hold p0 on all four feet."""
    if not (np.isfinite(duration) and duration > 0.0):
        raise ValueError(f"stand duration must be positive, got {duration}")
    p0 = np.asarray(p0, dtype=float).reshape(3)

    def evaluate(t: np.ndarray):
        n = np.asarray(t).reshape(-1).size
        zeros = np.zeros((n, 3))
        return np.repeat(p0[None], n, axis=0), zeros, zeros.copy(), np.ones((n, 4), dtype=bool)

    target: StandTarget = {"position": p0.tolist()}
    return Segment("stand", float(duration), evaluate, target, dt, t_offset)
