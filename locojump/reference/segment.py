"""The common currency of the reference generator: one primitive as a continuous-time motion.

A `Segment` keeps its motion as a function of local time (so junctions can be checked exactly and a
whole sequence sampled on one uniform global grid) and also carries its samples at the requested dt,
which is what the primitives' callers mostly want. Legs are ordered FL, FR, RL, RR.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TypedDict

import numpy as np

# evaluate(t [T]) -> (pos [T,3], vel [T,3], acc [T,3], contact [T,4] bool)
Evaluator = Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]

CONTROL_DT = 0.002  # the controller/simulation step of the package (500 Hz, as CAJun)


class StandTarget(TypedDict):
    position: list[float]
    """[3] COM position held."""


class TrotTarget(TypedDict):
    speed: float
    """Cruise speed, m/s."""
    v_start: float
    v_end: float
    distance: float
    """Forward distance covered, m."""
    period: float
    duty: float
    clock_start: float
    """Gait clock at the trot's start, s."""
    crouch: float
    """How far it lowers the COM at its end, m."""


class TransitionTarget(TypedDict):
    pos_d: list[float]
    """[3] COM position at its end."""
    vel_d: list[float]
    t_f: float
    """Duration the solver chose, s."""
    cost: float


class PronkTarget(TypedDict):
    p_d: list[float]
    """[3] touchdown COM position."""
    t_lo: float
    t_fl: float
    v_lo: list[float]
    v_td: list[float]
    a_xy: list[float]
    """[2] constant forward/lateral COM acceleration of the stance."""
    restep_legs: list[bool]
    restep_time: float


class JumpTarget(PronkTarget, total=False):
    """A jump of a sequence: the pronk's target and what the builder placed around it."""

    distance: float
    height: float
    gap: float
    entry_speed: float
    rear_feet_clear: bool
    """False when the gap is wider than the span no foot needs and the rear feet land in it."""
    foot_free_span: list[float]
    """[x start, x end] of the ground no foot needs."""


SegmentTarget = StandTarget | TrotTarget | TransitionTarget | JumpTarget
"""What a segment aims at, by its type; plain dicts, so a reference's segments stay JSON."""


def check_positive(name: str, value: float) -> None:
    """ValueError unless value is finite and > 0 (a primitive's duration-like parameters)."""
    if not (np.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be positive, got {value}")


def local_times(duration: float, dt: float, t_offset: float = 0.0, include_end: bool = False) -> np.ndarray:
    """Sample times t_offset + k dt in [0, duration) (or [0, duration] with include_end).

    `t_offset` in [0, dt) lets consecutive segments share one uniform global grid when their
    durations are not multiples of dt.
    """
    if not dt > 0.0:
        raise ValueError(f"dt must be positive, got {dt}")
    n = int(np.ceil((duration - t_offset) / dt - 1e-9))
    t = t_offset + dt * np.arange(max(n, 0))
    if include_end and (t.size == 0 or duration - t[-1] > 1e-9 * max(1.0, duration)):
        t = np.append(t, duration)
    return t


@dataclass
class Segment:
    """One primitive (or transition) of a reference, COM in the world frame.

    `evaluate` is exact at any local time in [0, duration]; `t, pos, vel, acc, contact` are its
    samples at `dt` from `t_offset` (end excluded: it is the next segment's start).
    """

    type: str
    duration: float
    evaluate: Evaluator
    target: SegmentTarget
    dt: float = CONTROL_DT
    t_offset: float = 0.0
    t: np.ndarray = field(init=False)
    pos: np.ndarray = field(init=False)
    vel: np.ndarray = field(init=False)
    acc: np.ndarray = field(init=False)
    contact: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.duration) and self.duration >= 0.0):
            raise ValueError(f"{self.type} segment duration must be finite and >= 0, got {self.duration}")
        self.resample(self.dt, self.t_offset)

    def resample(self, dt: float, t_offset: float = 0.0, include_end: bool = False) -> None:
        self.dt, self.t_offset = dt, t_offset
        self.t = local_times(self.duration, dt, t_offset, include_end)
        self.pos, self.vel, self.acc, self.contact = self.evaluate(self.t)

    def state_at(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """(pos [3], vel [3]) at local time t."""
        p, v, _, _ = self.evaluate(np.array([float(t)]))
        return p[0], v[0]

    @property
    def end_state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.state_at(self.duration)

