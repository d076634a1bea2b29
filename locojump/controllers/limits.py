"""Actuator limits applied to the whole torque command."""

from __future__ import annotations

import torch


def torque_speed_limits(torque: torch.Tensor, joint_vel: torch.Tensor, torque_max: torch.Tensor,
                        speed_max: torch.Tensor) -> torch.Tensor:
    """Clip torques [B,12] to a linear torque-speed envelope of the motors.

    A motor driving in the direction it already turns has torque_max at rest and none at speed_max
    (back-EMF); braking torque (opposite to the motion) stays available in full. MuJoCo does not
    enforce the URDF's speed limits, so this envelope is what keeps the joints within them.
    """
    driving_fraction = torch.clamp(1.0 - joint_vel.abs() / speed_max, 0.0, 1.0)
    upper = torch.where(joint_vel > 0, torque_max * driving_fraction, torque_max)
    lower = torch.where(joint_vel < 0, -torque_max * driving_fraction, -torque_max)
    return torch.maximum(torch.minimum(torque, upper), lower)
