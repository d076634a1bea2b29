"""Analytic, batched leg kinematics of the Go2 in the base frame.

Each Go2 leg is a hip joint rotating about the base x axis, then a thigh joint and a calf joint rotating
about the hip frame's y axis, the thigh joint sitting `thigh_offsets[leg]` (a lateral offset) from the hip
joint, the knee `l_thigh` below the thigh joint and the foot centre `l_calf` below the knee. All joint
frames of the URDF are axis-aligned with the base at zero angles, so the closed forms below are exact; the
tests check them against Pinocchio (built from the same URDF) and against the MuJoCo model.

The kernels are pure functions on tensors with any leading batch shape (`[..., 4, 3]` per-leg joint
angles, legs FL, FR, RL, RR); `Go2LegKinematics` only holds the constants, as tensors on one
device/dtype, so callers do not pass them around. Nothing here keeps state.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from locojump.assets.go2_description import Go2Description, go2_description

ArrayLike = torch.Tensor | np.ndarray | float


def _per_leg_joints(q: torch.Tensor) -> torch.Tensor:
    """Accept joint angles as [..., 12] (JOINT_NAMES order) or [..., 4, 3] and return [..., 4, 3]."""
    if q.shape[-1] == 12:
        return q.reshape(*q.shape[:-1], 4, 3)
    if q.shape[-2:] != (4, 3):
        raise ValueError(f"joint angles must be [..., 12] or [..., 4, 3], got {tuple(q.shape)}")
    return q


def _as_tensor(value: ArrayLike, like: torch.Tensor) -> torch.Tensor:
    return torch.as_tensor(value, dtype=like.dtype, device=like.device)


def foot_position_in_base(
    q: torch.Tensor,
    hip_offsets: ArrayLike,
    thigh_offsets: ArrayLike,
    l_thigh: float,
    l_calf: float,
) -> torch.Tensor:
    """Foot centres in the base frame, [..., 4, 3], from joint angles [..., 12] or [..., 4, 3].

    hip_offsets [4,3]: hip joint in the base frame; thigh_offsets [4,3]: thigh joint in the hip frame.
    The foot in the hip frame before the hip rotation is thigh_offset + (x, 0, z) with
    x = -l_thigh sin(q1) - l_calf sin(q1 + q2), z = -l_thigh cos(q1) - l_calf cos(q1 + q2); the hip joint
    then rotates it about x by q0.
    """
    q = _per_leg_joints(q)
    hip = _as_tensor(hip_offsets, q)
    thigh = _as_tensor(thigh_offsets, q)
    q0, q1, q2 = q.unbind(-1)
    x = thigh[:, 0] - l_thigh * torch.sin(q1) - l_calf * torch.sin(q1 + q2)
    py = thigh[:, 1].expand_as(q0)
    pz = thigh[:, 2] - l_thigh * torch.cos(q1) - l_calf * torch.cos(q1 + q2)
    s0, c0 = torch.sin(q0), torch.cos(q0)
    return hip + torch.stack([x, c0 * py - s0 * pz, s0 * py + c0 * pz], dim=-1)


def foot_jacobian_in_base(
    q: torch.Tensor,
    thigh_offsets: ArrayLike,
    l_thigh: float,
    l_calf: float,
) -> torch.Tensor:
    """Per-leg Jacobian J[..., leg, i, j] = d(foot position in base)_i / d(q_leg)_j, [..., 4, 3, 3].

    It is the derivative with the base held fixed, i.e. the foot velocity relative to the base expressed
    in base axes; it does not depend on the hip offsets.
    """
    q = _per_leg_joints(q)
    thigh = _as_tensor(thigh_offsets, q)
    q0, q1, q2 = q.unbind(-1)
    s0, c0 = torch.sin(q0), torch.cos(q0)
    s1, c1 = torch.sin(q1), torch.cos(q1)
    s12, c12 = torch.sin(q1 + q2), torch.cos(q1 + q2)
    py = thigh[:, 1].expand_as(q0)
    pz = thigh[:, 2] - l_thigh * c1 - l_calf * c12
    zero = torch.zeros_like(q0)
    # sagittal-plane derivatives (dx, dz) of the thigh and calf joints, then rotated by the hip angle
    dx1, dz1 = -l_thigh * c1 - l_calf * c12, l_thigh * s1 + l_calf * s12
    dx2, dz2 = -l_calf * c12, l_calf * s12
    col_hip = torch.stack([zero, -s0 * py - c0 * pz, c0 * py - s0 * pz], dim=-1)
    col_thigh = torch.stack([dx1, -s0 * dz1, c0 * dz1], dim=-1)
    col_calf = torch.stack([dx2, -s0 * dz2, c0 * dz2], dim=-1)
    return torch.stack([col_hip, col_thigh, col_calf], dim=-1)


def leg_inverse_kinematics(
    foot_pos_base: torch.Tensor,
    hip_offsets: ArrayLike,
    thigh_offsets: ArrayLike,
    l_thigh: float,
    l_calf: float,
    calf_min: ArrayLike = -math.pi,
    calf_max: ArrayLike = 0.0,
) -> torch.Tensor:
    """Joint angles [..., 4, 3] that put each foot centre at `foot_pos_base` [..., 4, 3] (base frame).

    Branch: the knee points backward (calf angle in [calf_min, calf_max] within [-pi, 0], as on the Go2)
    and the foot hangs below the hip axis in the leg plane, which is where the Go2 walks and jumps. With
    these choices the solution is unique, the thigh angle lies in [-pi/2, 3pi/2] and the hip angle in
    (-pi, pi].

    Out of reach: a target whose distance from the thigh joint is outside the shell
    [rho(calf_min), rho(calf_max)], rho(q2)^2 = l_thigh^2 + l_calf^2 + 2 l_thigh l_calf cos(q2), is moved
    radially about the thigh joint, within the leg plane, onto that shell (the knee angle is clamped to
    [calf_min, calf_max]); a target closer to the hip axis than the lateral thigh offset is first moved
    radially (in the y-z plane) onto that cylinder. So fk(ik(p)) is p inside the workspace and the nearest
    reachable point along the leg ray outside it. Hip and thigh joint limits are not enforced here (the
    reachable shell already keeps the Go2 inside them for feet below the hip). No input that is finite
    produces NaN: every square root and arccos argument is clamped and atan2(0, 0) is 0.
    """
    hip = _as_tensor(hip_offsets, foot_pos_base)
    thigh = _as_tensor(thigh_offsets, foot_pos_base)
    rel = foot_pos_base - hip
    tx, ty, tz = thigh.unbind(-1)
    x = rel[..., 0] - tx
    y, z_hip = rel[..., 1], rel[..., 2]
    # hip angle: rotate (ty, w) onto (y, z_hip), w < 0 the in-plane foot height below the hip axis
    w = -torch.sqrt(torch.clamp(y * y + z_hip * z_hip - ty * ty, min=0.0))
    q0 = torch.atan2(ty * z_hip - w * y, ty * y + w * z_hip)
    z = w - tz
    # knee angle from the distance thigh joint -> foot, clamped to the calf range (the reachable shell)
    cos_lo = torch.cos(_as_tensor(calf_min, foot_pos_base))
    cos_hi = torch.cos(_as_tensor(calf_max, foot_pos_base))
    cos_knee = (x * x + z * z - l_thigh**2 - l_calf**2) / (2.0 * l_thigh * l_calf)
    cos_knee = torch.clamp(torch.minimum(torch.maximum(cos_knee, cos_lo), cos_hi), -1.0, 1.0)
    q2 = -torch.acos(cos_knee)
    # thigh angle: direction of the foot from the thigh joint minus the knee's angular offset
    alpha = torch.atan2(-x, -z)
    beta = torch.atan2(l_calf * torch.sin(q2), l_thigh + l_calf * torch.cos(q2))
    q1 = alpha - beta
    return torch.stack([q0, q1, q2], dim=-1)


def joint_torques_from_forces(
    foot_jacobian: torch.Tensor,
    foot_forces: torch.Tensor,
    base_rotation: torch.Tensor | None = None,
) -> torch.Tensor:
    """Joint torques [..., 12] that make the legs sustain the ground reaction forces `foot_forces`.

    Sign convention: `foot_forces` [..., 4, 3] is the force the ground exerts ON each foot (what a
    centroidal QP solves for: +z holds the robot up). For the ground to push with f, the leg must push the
    ground with -f, so in static equilibrium tau = J^T (-f_base) = -J^T (R^T f_world), J the base-frame
    foot Jacobian [..., 4, 3, 3] and R the base orientation [..., 3, 3] (world <- base). Pass
    `base_rotation=None` when the forces are already in base axes. This equals the joint part of
    Pinocchio's RNEA with the external force f applied at the foot, at zero velocity and gravity.
    """
    if base_rotation is None:
        forces_base = foot_forces
    else:
        forces_base = torch.einsum("...ji,...lj->...li", base_rotation, foot_forces)
    tau = -torch.einsum("...lji,...lj->...li", foot_jacobian, forces_base)
    return tau.reshape(*tau.shape[:-2], 12)


class Go2LegKinematics:
    """The Go2 leg constants as tensors on one device/dtype, with the kinematics kernels bound to them."""

    def __init__(
        self,
        description: Go2Description | None = None,
        device: torch.device | str = "cpu",
        dtype: torch.dtype = torch.float32,
    ) -> None:
        desc = go2_description() if description is None else description
        self.description = desc
        self.device = torch.device(device)
        self.dtype = dtype
        tensor = lambda a: torch.as_tensor(np.asarray(a), dtype=dtype, device=self.device)  # noqa: E731
        self.hip_offsets = tensor(desc.hip_offsets)          # [4,3] base frame
        self.thigh_offsets = tensor(desc.thigh_offsets)      # [4,3] hip frame
        self.thigh_length = float(desc.thigh_length)
        self.calf_length = float(desc.calf_length)
        self.joint_lower = tensor(desc.joint_lower).reshape(4, 3)
        self.joint_upper = tensor(desc.joint_upper).reshape(4, 3)
        # The point the foot hangs under at zero hip angle: hip joint plus the lateral thigh offset. Raibert
        # foot placement uses it as "the hip" (CAJun's hip_offset includes the same lateral offset).
        self.shoulder_offsets = self.hip_offsets + self.thigh_offsets

    def fk(self, q: torch.Tensor) -> torch.Tensor:
        """Foot centres in the base frame [..., 4, 3] from q [..., 12] or [..., 4, 3]."""
        return foot_position_in_base(q, self.hip_offsets, self.thigh_offsets, self.thigh_length,
                                     self.calf_length)

    def jacobian(self, q: torch.Tensor) -> torch.Tensor:
        """Per-leg base-frame foot Jacobians [..., 4, 3, 3]."""
        return foot_jacobian_in_base(q, self.thigh_offsets, self.thigh_length, self.calf_length)

    def ik(self, foot_pos_base: torch.Tensor) -> torch.Tensor:
        """Joint angles [..., 4, 3] on the knee-backward branch, the knee angle kept in the calf range."""
        return leg_inverse_kinematics(foot_pos_base, self.hip_offsets, self.thigh_offsets,
                                      self.thigh_length, self.calf_length,
                                      calf_min=self.joint_lower[:, 2], calf_max=self.joint_upper[:, 2])

    def foot_position_in_world(self, base_pos: torch.Tensor, base_rotation: torch.Tensor,
                               q: torch.Tensor) -> torch.Tensor:
        """Foot centres in the world frame [..., 4, 3]; base_pos [..., 3], base_rotation [..., 3, 3]."""
        return base_pos.unsqueeze(-2) + torch.einsum("...ij,...lj->...li", base_rotation, self.fk(q))

    def shoulder_position_in_world(self, base_pos: torch.Tensor, base_rotation: torch.Tensor) -> torch.Tensor:
        """World position [..., 4, 3] of `shoulder_offsets` (the Raibert "hip") for a base pose."""
        return base_pos.unsqueeze(-2) + torch.einsum("...ij,lj->...li", base_rotation, self.shoulder_offsets)

    def joint_torques_from_forces(self, q: torch.Tensor, foot_forces: torch.Tensor,
                                  base_rotation: torch.Tensor | None = None) -> torch.Tensor:
        """tau [..., 12] = -J(q)^T R^T f for ground reaction forces f on the feet (see the function)."""
        return joint_torques_from_forces(self.jacobian(q), foot_forces, base_rotation)
