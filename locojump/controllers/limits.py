"""Actuator limits applied to the whole torque command."""

from __future__ import annotations

import torch


def available_torque(joint_vel: torch.Tensor, torque_max: torch.Tensor, speed_max: torch.Tensor,
                     knee_fraction: float = 0.5) -> tuple[torch.Tensor, torch.Tensor]:
    """(lower, upper) torque bounds [B,12] of the envelope of `torque_speed_limits` at this speed."""
    if not 0.0 <= knee_fraction < 1.0:
        raise ValueError(f"knee_fraction must be in [0, 1), got {knee_fraction}")
    excess = (joint_vel.abs() / speed_max - knee_fraction) / (1.0 - knee_fraction)
    driving_fraction = torch.clamp(1.0 - excess, 0.0, 1.0)
    upper = torch.where(joint_vel > 0, torque_max * driving_fraction, torque_max)
    lower = torch.where(joint_vel < 0, -torque_max * driving_fraction, -torque_max)
    return lower, upper


def torque_speed_limits(torque: torch.Tensor, joint_vel: torch.Tensor, torque_max: torch.Tensor,
                        speed_max: torch.Tensor, knee_fraction: float = 0.5) -> torch.Tensor:
    """Clip torques [B,12] to the motors' torque-speed envelope.

    A motor driving in the direction it already turns has its full torque up to `knee_fraction` of
    speed_max, then a linear drop to none at speed_max (back-EMF, the usual shape of a quasi-direct
    drive's curve); braking torque (opposite to the motion) stays available in full. MuJoCo does not
    enforce the URDF's speed limits, so this envelope is what keeps the joints within them.
    """
    lower, upper = available_torque(joint_vel, torque_max, speed_max, knee_fraction)
    return torch.maximum(torch.minimum(torque, upper), lower)
