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


def rpy_to_matrix(rpy: torch.Tensor) -> torch.Tensor:
    """[...,3] roll, pitch, yaw -> [...,3,3] rotation R = Rz(yaw) Ry(pitch) Rx(roll) (body to world)."""
    r, p, y = rpy.unbind(-1)
    cr, sr, cp, sp, cy, sy = r.cos(), r.sin(), p.cos(), p.sin(), y.cos(), y.sin()
    row0 = torch.stack([cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr], dim=-1)
    row1 = torch.stack([sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr], dim=-1)
    row2 = torch.stack([-sp, cp * sr, cp * cr], dim=-1)
    return torch.stack([row0, row1, row2], dim=-2)


def as_rotation_matrix(rot: torch.Tensor) -> torch.Tensor:
    """[B,3,3] rotation matrices pass through; [B,3] is read as roll-pitch-yaw (by rank, since a batch of
    three rpy vectors is also 3 x 3)."""
    return rot if rot.dim() == 3 else rpy_to_matrix(rot)


def rotation_error(rot: torch.Tensor, rot_ref: torch.Tensor) -> torch.Tensor:
    """World-frame rotation vector e with exp([e]x) R = R_ref, i.e. log(R_ref R^T); [B,3].

    Why not an rpy difference: it is frame-consistent (a world-frame angular acceleration along e turns R
    toward R_ref), has no wrap-around at +-pi in yaw and no gimbal singularity. For small errors it
    equals the rpy difference mapped to world-frame angular velocity. Accepts rotation matrices [B,3,3]
    or rpy [B,3] for either argument.
    """
    R = as_rotation_matrix(rot)
    Rr = as_rotation_matrix(rot_ref)
    Re = Rr @ R.transpose(-1, -2)
    vee = torch.stack(
        [Re[..., 2, 1] - Re[..., 1, 2], Re[..., 0, 2] - Re[..., 2, 0], Re[..., 1, 0] - Re[..., 0, 1]], dim=-1
    )
    cos = (Re.diagonal(dim1=-2, dim2=-1).sum(-1) - 1.0) * 0.5
    sin2 = vee.norm(dim=-1)  # 2 sin(theta)
    theta = torch.atan2(0.5 * sin2, cos)  # accurate over [0, pi], unlike acos near 0 and pi
    small = sin2 < 1e-7
    ratio = theta / torch.where(small, torch.ones_like(sin2), sin2)
    e = torch.where(small.unsqueeze(-1), 0.5 * vee, ratio.unsqueeze(-1) * vee)
    # near pi vee ~ 2 sin(theta) a is ill-conditioned: take the axis from the symmetric part,
    # (Re + Re^T) / 2 = cos(theta) I + (1 - cos(theta)) a a^T, and only its sign from vee
    near_pi = cos < -0.9
    eye3 = torch.eye(3, dtype=Re.dtype, device=Re.device)
    one_m_cos = torch.where(near_pi, 1.0 - cos, torch.ones_like(cos)).unsqueeze(-1).unsqueeze(-1)
    aat = (0.5 * (Re + Re.transpose(-1, -2)) - cos.unsqueeze(-1).unsqueeze(-1) * eye3) / one_m_cos
    k = aat.diagonal(dim1=-2, dim2=-1).argmax(dim=-1, keepdim=True)
    col = torch.gather(aat, -1, k.unsqueeze(-2).expand(*aat.shape[:-1], 1)).squeeze(-1)
    axis = col / col.norm(dim=-1, keepdim=True).clamp(min=1e-12)
    sign = torch.where((axis * vee).sum(-1, keepdim=True) < 0, -1.0, 1.0).to(Re.dtype)
    e_pi = sign * theta.unsqueeze(-1) * axis
    return torch.where(near_pi.unsqueeze(-1), e_pi, e)
