"""One definition of what LocoJump measures: tracking errors against the reference, a fall, and how
far the tracker moved off the plan's clock.

The RL env (rewards, terminations, logs), `play` and `python -m locojump.evaluate` all use these, so a
"fall" or a "position error" means the same wherever it is reported.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch


def wrap_angle(a: torch.Tensor) -> torch.Tensor:
    """Angles to (-pi, pi], so a yaw error of 2 pi - eps reads as -eps."""
    return torch.atan2(torch.sin(a), torch.cos(a))


def tracking_sq_errors(com_pos: torch.Tensor, com_vel: torch.Tensor, rpy: torch.Tensor, ref_pos: torch.Tensor,
                       ref_vel: torch.Tensor, ref_rpy: torch.Tensor) -> dict[str, torch.Tensor]:
    """Squared errors [N] of the COM against the reference itself: position (m^2), velocity ((m/s)^2) and
    orientation (roll-pitch-yaw, wrapped, rad^2). Position MSE over an episode is the report's figure."""
    return {"position": ((com_pos - ref_pos) ** 2).sum(-1),
            "velocity": ((com_vel - ref_vel) ** 2).sum(-1),
            "orientation": (wrap_angle(rpy - ref_rpy) ** 2).sum(-1)}


@dataclass
class FallCriteria:
    """When a robot has fallen. The task config's `termination` section holds the values a run uses."""

    max_tilt_deg: float = 60.0      # roll or pitch beyond this
    min_base_height: float = 0.05   # m of base above the ground under it (trunk down, or into a gap)
    base_contact: bool = True       # the trunk touching the ground or terrain


def crossed_events(ptr_before: torch.Tensor, ptr_after: torch.Tensor, event_steps: torch.Tensor) -> torch.Tensor:
    """[N, J] bool: which of each env's reference events (steps [N, J], -1: none) its tracker passed in
    this step, ptr_before < step <= ptr_after. The tracker holds at a touchdown until the foot lands (or
    its window ends), so passing a touchdown step is the moment the robot lands."""
    return (ptr_before[:, None] < event_steps) & (ptr_after[:, None] >= event_steps) & (event_steps >= 0)


def reference_time_shift(ptr_before: torch.Tensor, ptr_after: torch.Tensor, steps: int,
                         physics_dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """([N], [N]) seconds of reference the tracker skipped ahead (early touchdowns) and held back (late
    touchdowns), net, while the robot ran `steps` physics steps: a robot on the plan's timing moves the
    pointer exactly `steps`. Feet put down early move the reference ahead of the robot, and late ones
    leave it behind; both show up in the tracking errors, and these say which of the two it was."""
    shift = (ptr_after - ptr_before - steps).float() * physics_dt
    return shift.clamp(min=0.0), (-shift).clamp(min=0.0)


def fallen(criteria: FallCriteria, rpy: torch.Tensor, base_height: torch.Tensor,
           base_touches_ground: torch.Tensor | None) -> torch.Tensor:
    """[N] bool: the robot has fallen by `criteria` (tilt, base height, trunk contact)."""
    tilt = math.radians(criteria.max_tilt_deg)
    fall = (rpy[:, 0].abs() > tilt) | (rpy[:, 1].abs() > tilt) | (base_height < criteria.min_base_height)
    if criteria.base_contact and base_touches_ground is not None:
        fall = fall | base_touches_ground
    return fall
