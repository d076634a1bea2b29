"""Quaternion and Euler helpers (batched, pure). Quaternions are wxyz as in MuJoCo."""

from __future__ import annotations

import torch


def quat_to_matrix(quat: torch.Tensor) -> torch.Tensor:
    """[..., 4] wxyz -> [..., 3, 3] rotation (body to world)."""
    q = quat / quat.norm(dim=-1, keepdim=True)
    w, x, y, z = q.unbind(-1)
    return torch.stack([
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ], dim=-1).reshape(*q.shape[:-1], 3, 3)


def matrix_to_rpy(rot: torch.Tensor) -> torch.Tensor:
    """[..., 3, 3] -> roll, pitch, yaw [..., 3] for R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll = torch.atan2(rot[..., 2, 1], rot[..., 2, 2])
    pitch = torch.asin(torch.clamp(-rot[..., 2, 0], -1.0, 1.0))
    yaw = torch.atan2(rot[..., 1, 0], rot[..., 0, 0])
    return torch.stack([roll, pitch, yaw], dim=-1)


def rpy_to_quat(rpy: torch.Tensor) -> torch.Tensor:
    """roll, pitch, yaw [..., 3] -> wxyz [..., 4]."""
    half = 0.5 * rpy
    cr, sr = half[..., 0].cos(), half[..., 0].sin()
    cp, sp = half[..., 1].cos(), half[..., 1].sin()
    cy, sy = half[..., 2].cos(), half[..., 2].sin()
    return torch.stack([
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ], dim=-1)
